"""A features extractor for MCAWaypoint's flat observation: fixed unit scales plus the waypoints' bearing.

PPO's learners on MCAWaypoint-v0 miss the final waypoint by aim: traced on validation, they hold
its bearing 7-8 degrees off instead of nulling it, 1.2 m off at 10 m, and then circle it on full
lock (``baselines/rl/README.md``). The flat observation gives the waypoint's ego-frame x, y; the
MCA's attraction law (eq. 8-13) steers on the bearing atan2(y, x). A network can learn that angle
from x and y, but with VecNormalize's running statistics in front it sees shifted, rescaled x and
y, and the angle is a ratio of two of them.

:class:`WaypointGeometryExtractor` is a parameter-free first layer of the SB3 policy. From the raw
flat observation (the same one every policy gets: no privileged input) it outputs

* every field divided by a fixed unit (lengths by ``length_scale``, speeds by v_max, the steering
  angle by gamma_max, lidar ranges by the sensor's range), clipped to +-``clip``;
* for the current and the next waypoint: cos and sin of the bearing alpha = atan2(y, x),
  alpha / pi and log(1 + d), with d = sqrt(x^2 + y^2) in m.

:class:`NavigationGeometryExtractor` (``navigation_geometry``) adds the same kind of geometry for
each obstacle row: the signed distance from the vehicle's centre to the ellipse's boundary (the
evolute iteration of :func:`mca_gym.batched.contacts.nearest_ellipse_point`), scaled and as
log(1 + d), and cos, sin of the bearing of its nearest boundary point. The rows give the centre,
the doubled orientation and the semi-axes, so this too is computed from the observation alone.

Both replace observation normalization, so they must be used with ``normalize: {norm_obs: false}``
(``baselines.rl.config`` refuses the pair otherwise). They are pickled with the model by reference,
so a checkpoint loads with ``sb3:PPO:PATH`` wherever ``baselines`` is installed.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from mca_gym.batched.contacts import nearest_ellipse_point
from mca_gym.config import SensorConfig
from mca_gym.tasks.observation import ObservationLayout

GEOMETRY_COLUMNS = ("cos_bearing", "sin_bearing", "bearing_over_pi", "log1p_distance")
"""The features appended for each of the two waypoints, in order."""
OBSTACLE_COLUMNS = ("distance_over_length", "log1p_distance", "cos_bearing", "sin_bearing")
"""The features appended for each obstacle row, in order (:func:`ellipse_geometry`)."""


def unit_scales(layout: ObservationLayout, length_scale: float) -> np.ndarray:
    """The fixed unit of each flat column: the divisor that brings it to order one."""
    v, g, r, length = layout.v_max, layout.gamma_max, layout.max_range, float(length_scale)
    per_field = {
        "ego": [v, g],
        "waypoint": [length, length, 1.0, 1.0, v],
        "next_waypoint": [length, length, 1.0, 1.0, v],
        "is_final": [1.0],
        "obstacles": [length, length, 1.0, 1.0, length, length, v, v] * layout.n_obstacles,
        "obstacle_mask": [1.0] * layout.n_obstacles,
        "lidar": [r] * layout.n_rays,
    }
    return np.concatenate([np.asarray(per_field[name], dtype=np.float32) for name, _, _, _ in layout.fields()])


def waypoint_geometry(xy: torch.Tensor) -> torch.Tensor:
    """cos, sin of the bearing alpha = atan2(y, x), alpha / pi and log(1 + d) of ego-frame points (..., 2)."""
    x, y = xy[..., 0], xy[..., 1]
    alpha = torch.atan2(y, x)
    d = torch.sqrt(x * x + y * y)
    return torch.stack((torch.cos(alpha), torch.sin(alpha), alpha / math.pi, torch.log1p(d)), dim=-1)


def ellipse_geometry(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (m, negative inside) from the ego origin to ellipses given as observation rows
    (..., 8), and the ego-frame bearing (rad) of each one's nearest boundary point.

    A row is centre x, y, cos 2 phi, sin 2 phi, semi-axes a, b, ... with phi the ellipse's orientation
    in the ego frame; the nearest point is :func:`mca_gym.batched.contacts.nearest_ellipse_point`'s.
    Numpy, not torch: a policy batch is a handful of rows, where torch's per-call overhead is ~10x.
    """
    rows = np.asarray(rows, dtype=np.float64)
    x, y, cos2, sin2, a, b = (rows[..., i] for i in range(6))
    phi = 0.5 * np.arctan2(sin2, cos2)
    c, s = np.cos(phi), np.sin(phi)
    with np.errstate(divide="ignore", invalid="ignore"):  # padding rows (a = b = 0) give NaN, masked later
        nx, ny, distance = nearest_ellipse_point(-(c * x + s * y), -(-s * x + c * y), a, b)
    return distance, np.arctan2(y + s * nx + c * ny, x + c * nx - s * ny)


class WaypointGeometryExtractor(BaseFeaturesExtractor):
    """Fixed-scale flat observation plus both waypoints' bearing and log distance (see the module docstring)."""

    obstacle_columns: tuple[str, ...] = ()
    """The features appended for each obstacle row (:class:`NavigationGeometryExtractor`'s)."""

    def __init__(
        self,
        observation_space: spaces.Box,
        n_obstacles: int = SensorConfig().n_obstacles,
        length_scale: float = 10.0,
        clip: float = 5.0,
    ) -> None:
        """Args: the env's flat observation space; its number of obstacle rows; the length unit in m (> 0);
        the bound of the scaled columns (> 0)."""
        layout = ObservationLayout.from_flat_space(observation_space, n_obstacles)
        for name, value in (("length_scale", length_scale), ("clip", clip)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        extra = 2 * len(GEOMETRY_COLUMNS) + layout.n_obstacles * len(self.obstacle_columns)
        super().__init__(observation_space, features_dim=layout.size + extra)
        self.clip, self.length_scale, self.n_obstacles = float(clip), float(length_scale), layout.n_obstacles
        self.register_buffer("inv_scale", torch.as_tensor(1.0 / unit_scales(layout, length_scale)), persistent=False)
        self._xy = [layout.slices[name].start for name in ("waypoint", "next_waypoint")]
        self._rows, self._mask = layout.slices["obstacles"], layout.slices["obstacle_mask"]

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(batch, size) raw observations -> (batch, size + 8) features."""
        scaled = torch.clamp(observations * self.inv_scale, -self.clip, self.clip)
        geometry = [waypoint_geometry(observations[:, i : i + 2]) for i in self._xy]
        return torch.cat([scaled, *geometry], dim=-1)


class NavigationGeometryExtractor(WaypointGeometryExtractor):
    """:class:`WaypointGeometryExtractor`'s features plus, for each obstacle row, its signed boundary
    distance d / ``length_scale`` (clipped to +-``clip``), log(1 + max(d, 0)) and cos, sin of its
    nearest point's bearing.

    Padding rows (mask 0) read as an obstacle ``clip`` length units away, straight behind nothing:
    distance ``clip``, log(1 + clip * length_scale), bearing features 0.
    """

    obstacle_columns = OBSTACLE_COLUMNS

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(batch, size) raw observations -> (batch, size + 8 + 4 K) features."""
        base = super().forward(observations)
        if not self.n_obstacles:
            return base
        raw = observations.detach().cpu().numpy()
        distance, bearing = ellipse_geometry(raw[:, self._rows].reshape(-1, self.n_obstacles, 8))
        real = raw[:, self._mask] > 0.5
        scaled = np.where(real, np.clip(distance / self.length_scale, -self.clip, self.clip), self.clip)
        features = np.stack(
            (
                scaled,
                np.log1p(np.maximum(scaled, 0.0) * self.length_scale),
                np.where(real, np.cos(bearing), 0.0),
                np.where(real, np.sin(bearing), 0.0),
            ),
            axis=-1,
        ).reshape(len(raw), -1)
        return torch.cat([base, torch.as_tensor(features, dtype=base.dtype, device=base.device)], dim=-1)


FEATURES_EXTRACTORS = {"waypoint_geometry": WaypointGeometryExtractor, "navigation_geometry": NavigationGeometryExtractor}
"""Names allowed for ``policy_kwargs.features_extractor_class`` in the hyperparameter YAML."""
