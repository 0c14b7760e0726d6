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

:class:`NavigationLookaheadExtractor` (``navigation_lookahead``) adds a look ahead, for the corner the
``navigation_geometry`` learners cut (``baselines/rl/README.md``: 14 of their 16 validation
collisions are side contacts while turning toward a waypoint behind the obstacle). For each of six
steering targets (-1, -1/2, 0, 1/2, 1 times gamma_max, and the current gamma held) it rolls the
tricycle of eq. 6 forward from the ego origin at the current speed, the steering moving toward
the target at the steering-rate limit, and reports the bounding circle's clearance (boundary
distance minus R_R) to the observed ellipses, each moved at its observed velocity: the least
clearance over the horizon and the first time it is negative (:func:`arc_clearances`). It reads the
observation and the vehicle's parameters (the catalogue ones unless given), nothing else; walls,
which only the lidar sees, are left out.

The obstacle and arc features are numpy, computed from each batch. Two things keep their cost
down in training, neither changing a value: a memo of each observation's features, kept for one
update in training mode (PPO's epochs) or, with ``memo_scope="run"``, for the whole run (an
off-policy replay buffer's transitions; :class:`WaypointGeometryExtractor`), and
:func:`set_lookahead_backend` ("numba", ``train --lookahead-backend numba``) swaps
:func:`arc_clearances` for its compiled twin in :mod:`baselines.rl.lookahead_kernels`
(``python -m benchmarks.bench_lookahead`` times both).

All three replace observation normalization, so they must be used with ``normalize: {norm_obs: false}``
(``baselines.rl.config`` refuses the pair otherwise). They are pickled with the model by reference,
so a checkpoint loads with ``sb3:PPO:PATH`` wherever ``baselines`` is installed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from baselines.rl.row_memo import RowMemo
from mca_gym.batched.contacts import nearest_ellipse_point, point_ellipse_distance
from mca_gym.batched.dynamics import integrate_arc, rate_limit
from mca_gym.config import SensorConfig
from mca_gym.simulator.vehicle import VehicleParams
from mca_gym.tasks.observation import ObservationLayout
from mca_gym.validation import check_integer, check_number

GEOMETRY_COLUMNS = ("cos_bearing", "sin_bearing", "bearing_over_pi", "log1p_distance")
"""The features appended for each of the two waypoints, in order."""
OBSTACLE_COLUMNS = ("distance_over_length", "log1p_distance", "cos_bearing", "sin_bearing")
"""The features appended for each obstacle row, in order (:func:`ellipse_geometry`)."""
ARC_STEERING = (-1.0, -0.5, 0.0, 0.5, 1.0, None)
"""The steering targets of :class:`NavigationLookaheadExtractor`'s arcs, in units of gamma_max (None: the current gamma)."""
MAX_ARC_SAMPLES = 1000
"""The most look-ahead steps an arc may take."""
ARC_COLUMNS = ("least_clearance_over_length", "first_contact_over_horizon")
"""The features appended for each arc, in order (:func:`arc_clearances`)."""
LOOKAHEAD_BACKENDS = ("numpy", "numba")
"""The forms of the look-ahead: :func:`arc_clearances` (the default) or its compiled twin in
:mod:`baselines.rl.lookahead_kernels` (the same values to ~1e-12; 2.5-7x faster here, the more so on small batches; needs numba)."""
_lookahead = {"backend": "numpy", "function": None}
MEMO_SIZE = 65_536
"""The most observations an extractor keeps by default (one PPO rollout of the shipped runs is 4,096);
past it the oldest are dropped first (e.g. in a long imitation fit in one mode)."""
MEMO_SCOPES = ("update", "run")
"""How long an extractor keeps each observation's numpy features (:class:`WaypointGeometryExtractor`)."""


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
    """cos, sin of the bearing alpha = atan2(y, x), alpha / pi and log(1 + d) of ego-frame points (..., 2).

    Computed in float64 and returned in ``xy``'s dtype, with cos alpha = x / d and sin alpha =
    y / d (1 and 0 at d = 0, as atan2(0, 0) = 0): division and square root are correctly
    rounded, and the two transcendental functions left (atan2, log1p) differ between torch's
    CPU kernels (scalar ``ATEN_CPU_CAPABILITY=default``, AVX2, AVX-512) by an ulp of float64,
    which the cast to float32 hides. In float32 they differed by an ulp of float32, and a
    closed-loop episode then drifted by up to a relative 3e-2 from one CPU to another
    (:mod:`mca_gym.leaderboard.numerics`).
    """
    xy64 = xy.to(torch.float64)
    x, y = xy64[..., 0], xy64[..., 1]
    d = torch.sqrt(x * x + y * y)
    safe = torch.where(d > 0.0, d, torch.ones_like(d))
    cos = torch.where(d > 0.0, x / safe, torch.ones_like(d))
    sin = torch.where(d > 0.0, y / safe, torch.zeros_like(d))
    alpha = torch.atan2(y, x)
    return torch.stack((cos, sin, alpha / math.pi, torch.log1p(d)), dim=-1).to(xy.dtype)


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


def arc_clearances(
    rows: np.ndarray,
    mask: np.ndarray,
    ego: np.ndarray,
    targets: np.ndarray,
    vehicle: VehicleParams,
    horizon: float,
    n_samples: int,
    cap: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Least clearance (m, at most ``cap``) of the bounding circle over each look-ahead arc, and the first
    time (s) it is negative (``inf`` if never), both (batch, n_arcs).

    ``rows`` (batch, K, 8) and ``mask`` (batch, K) are the observation's obstacle rows; ``ego`` (batch, 2)
    its actual v, gamma; ``targets`` (batch, n_arcs) steering targets in rad. Each arc starts at the ego
    origin (O_m, heading 0) and takes ``n_samples`` steps of horizon / n_samples: gamma moves toward its
    target at ``vehicle.steer_rate_max`` (:func:`mca_gym.batched.dynamics.rate_limit`), then O_m follows
    the exact arc of eq. 6 at the held speed (:func:`~mca_gym.batched.dynamics.integrate_arc`). At each
    step's end the clearance is the signed distance to each real ellipse, its centre moved by its
    observed velocity times the elapsed time, minus R_R; padding rows count as infinitely far. Only the
    pairs whose lower bound (centre distance minus the larger semi-axis) is below ``cap`` + R_R are
    refined with :func:`mca_gym.batched.contacts.point_ellipse_distance`: the others cannot change a
    value capped at ``cap``.
    """
    rows, ego, targets = (np.asarray(x, dtype=np.float64) for x in (rows, ego, targets))
    batch, n_arcs = targets.shape
    dt = horizon / n_samples
    v = np.broadcast_to(ego[:, :1], (batch, n_arcs))
    gamma = np.broadcast_to(ego[:, 1:2], (batch, n_arcs)).copy()
    x, y, theta = (np.zeros((batch, n_arcs)) for _ in range(3))
    path = np.empty((2, n_samples, batch, n_arcs))
    for k in range(n_samples):
        gamma = rate_limit(gamma, targets, vehicle.steer_rate_max, dt)
        x, y, theta = integrate_arc(x, y, theta, v, gamma, vehicle.wheelbase, dt)
        path[0, k], path[1, k] = x, y
    t = dt * np.arange(1, n_samples + 1)[:, None, None, None]  # against (samples, batch, arcs, K)
    cx, cy, cos2, sin2, a, b, vx, vy = (rows[None, :, None, :, i] for i in range(8))
    rx = path[0, ..., None] - (cx + vx * t)
    ry = path[1, ..., None] - (cy + vy * t)
    shape = rx.shape
    a, b = np.broadcast_to(a, shape), np.broadcast_to(b, shape)
    lower = np.hypot(rx, ry) - np.maximum(a, b)
    real = np.broadcast_to(np.asarray(mask)[None, :, None, :] > 0.5, shape)
    distance = np.where(real, lower, np.inf)
    near = np.flatnonzero(real & (lower < cap + vehicle.radius))
    if len(near):
        phi = 0.5 * np.arctan2(np.broadcast_to(sin2, shape).take(near), np.broadcast_to(cos2, shape).take(near))
        c, s = np.cos(phi), np.sin(phi)
        px, py, an, bn = rx.take(near), ry.take(near), a.take(near), b.take(near)
        with np.errstate(divide="ignore", invalid="ignore"):
            exact = point_ellipse_distance(c * px + s * py, -s * px + c * py, an, bn)
        # the iteration is 0/0 at a circle's centre, where the distance is -a
        distance.reshape(-1)[near] = np.where(np.isnan(exact), -np.minimum(an, bn), exact)
    clearance = np.minimum(distance.min(axis=-1) - vehicle.radius, cap)  # (samples, batch, arcs)
    hit = clearance < 0.0
    first = np.where(hit.any(axis=0), dt * (hit.argmax(axis=0) + 1), np.inf)
    return clearance.min(axis=0), first


def set_lookahead_backend(backend: str) -> None:
    """Make every :class:`NavigationLookaheadExtractor` of this process use ``backend`` (one of
    :data:`LOOKAHEAD_BACKENDS`). A process setting, like torch's thread count, not a saved kwarg: a model
    trained with either form loads and evaluates with the default one.

    Raises:
        ValueError: naming ``backend`` if it is unknown, or if it is "numba" and numba is not installed.
    """
    if backend not in LOOKAHEAD_BACKENDS:
        raise ValueError(f"backend must be one of {LOOKAHEAD_BACKENDS}, got {backend!r}")
    function = None
    if backend == "numba":
        try:
            from baselines.rl.lookahead_kernels import arc_clearances as function
        except ImportError as exc:
            raise ValueError(f"backend 'numba' needs the numba package (pip install numba): {exc}") from exc
    _lookahead.update(backend=backend, function=function)


def lookahead_backend() -> str:
    """The look-ahead form this process uses (:func:`set_lookahead_backend`)."""
    return _lookahead["backend"]


class WaypointGeometryExtractor(BaseFeaturesExtractor):
    """Fixed-scale flat observation plus both waypoints' bearing and log distance (see the module docstring).

    The subclasses append columns computed in numpy (:meth:`numpy_features`), which have no parameters
    and no gradient, and which a memo keyed by the observation's bytes computes once per observation
    (values are the same either way):

    * ``memo_scope="update"`` (the default): in training mode only (``module.train()``, which SB3 sets
      for its gradient steps), emptied when the mode changes. PPO's epochs pass every rollout
      observation through the extractor ``n_epochs`` times and never again; rollouts, ``predict`` and
      evaluation (eval mode) compute afresh.
    * ``memo_scope="run"``: in every mode, kept across updates. An off-policy learner resamples each
      replay-buffer transition many times, through the actor, the critic and the target critic (which
      SB3 keeps in eval mode); its rollouts fill the memo. Meant for training: a model saved with it
      keeps it when loaded, the numbers it gives being the same.

    At most ``memo_size`` observations are kept (None: :data:`MEMO_SIZE`), the oldest dropped first;
    for ``"run"`` the replay buffer's size is the natural choice.
    """

    obstacle_columns: tuple[str, ...] = ()
    """The features appended for each obstacle row (:class:`NavigationGeometryExtractor`'s)."""

    def __init__(
        self,
        observation_space: spaces.Box,
        n_obstacles: int = SensorConfig().n_obstacles,
        length_scale: float = 10.0,
        clip: float = 5.0,
        memo_scope: str = "update",
        memo_size: int | None = None,
    ) -> None:
        """Args: the env's flat observation space; its number of obstacle rows; the length unit in m (> 0);
        the bound of the scaled columns (> 0); the memo's lifetime (one of :data:`MEMO_SCOPES`) and its
        most observations (integer >= 1, None: :data:`MEMO_SIZE` at the time of use)."""
        layout = ObservationLayout.from_flat_space(observation_space, n_obstacles)
        for name, value in (("length_scale", length_scale), ("clip", clip)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if memo_scope not in MEMO_SCOPES:
            raise ValueError(f"memo_scope must be one of {MEMO_SCOPES}, got {memo_scope!r}")
        if memo_size is not None:
            memo_size = check_integer(memo_size, "memo_size", 1, 10**9)
        extra = 2 * len(GEOMETRY_COLUMNS) + layout.n_obstacles * len(self.obstacle_columns)
        super().__init__(observation_space, features_dim=layout.size + extra)
        self.clip, self.length_scale, self.n_obstacles = float(clip), float(length_scale), layout.n_obstacles
        self.register_buffer("inv_scale", torch.as_tensor(1.0 / unit_scales(layout, length_scale)), persistent=False)
        self._xy = [layout.slices[name].start for name in ("waypoint", "next_waypoint")]
        self._ego, self._rows, self._mask = (layout.slices[k] for k in ("ego", "obstacles", "obstacle_mask"))
        self.memo_scope, self.memo_size = memo_scope, memo_size
        self._memo = RowMemo()
        """The numpy features already computed, by observation bytes (float32, as used)."""
        self._memo_backend = lookahead_backend()

    def numpy_features(self, raw: np.ndarray) -> np.ndarray:
        """(batch, size) raw observations -> the features computed in numpy, (batch, 0) here (the subclasses' hook)."""
        return np.empty((len(raw), 0))

    def train(self, mode: bool = True) -> WaypointGeometryExtractor:
        """``nn.Module.train``; with ``memo_scope="update"`` a change of mode also empties the memo."""
        if mode != self.training and self.memo_scope == "update":
            self._memo.clear()
        return super().train(mode)

    def _memoized(self, raw: np.ndarray) -> np.ndarray:
        """:meth:`numpy_features` of the rows not in the memo, the others' from it (see the class docstring)."""
        if self._memo_backend != lookahead_backend():  # kept values are one form's
            self._memo.clear()
            self._memo_backend = lookahead_backend()
        return self._memo(raw, self.numpy_features, self.memo_size or MEMO_SIZE)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(batch, size) raw observations -> (batch, size + 8) features, then :meth:`numpy_features`' columns."""
        scaled = torch.clamp(observations * self.inv_scale, -self.clip, self.clip)
        geometry = [waypoint_geometry(observations[:, i : i + 2]) for i in self._xy]
        base = torch.cat([scaled, *geometry], dim=-1)
        if self.features_dim == base.shape[-1]:
            return base
        raw = observations.detach().cpu().numpy()
        features = self._memoized(raw) if self.training or self.memo_scope == "run" else self.numpy_features(raw)
        return torch.cat([base, torch.as_tensor(features, dtype=base.dtype, device=base.device)], dim=-1)


class NavigationGeometryExtractor(WaypointGeometryExtractor):
    """:class:`WaypointGeometryExtractor`'s features plus, for each obstacle row, its signed boundary
    distance d / ``length_scale`` (clipped to +-``clip``), log(1 + max(d, 0)) and cos, sin of its
    nearest point's bearing.

    Padding rows (mask 0) read as an obstacle ``clip`` length units away, straight behind nothing:
    distance ``clip``, log(1 + clip * length_scale), bearing features 0.

    """

    obstacle_columns = OBSTACLE_COLUMNS

    def numpy_features(self, raw: np.ndarray) -> np.ndarray:
        """(batch, size) raw observations -> (batch, 4 K) obstacle features, in float64."""
        if not self.n_obstacles:
            return np.empty((len(raw), 0))
        distance, bearing = ellipse_geometry(raw[:, self._rows].reshape(-1, self.n_obstacles, 8))
        real = raw[:, self._mask] > 0.5
        scaled = np.where(real, np.clip(distance / self.length_scale, -self.clip, self.clip), self.clip)
        return np.stack(
            (
                scaled,
                np.log1p(np.maximum(scaled, 0.0) * self.length_scale),
                np.where(real, np.cos(bearing), 0.0),
                np.where(real, np.sin(bearing), 0.0),
            ),
            axis=-1,
        ).reshape(len(raw), -1)



class NavigationLookaheadExtractor(NavigationGeometryExtractor):
    """:class:`NavigationGeometryExtractor`'s features plus, for each steering target of
    :data:`ARC_STEERING`, :func:`arc_clearances`' least clearance (capped at ``cap``) / ``length_scale``
    (clipped to +-``clip``) and its first-contact time / ``horizon`` (1 when none).
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        n_obstacles: int = SensorConfig().n_obstacles,
        length_scale: float = 10.0,
        clip: float = 5.0,
        horizon: float = 3.0,
        n_samples: int = 12,
        cap: float = 3.0,
        vehicle: VehicleParams | Mapping[str, float] | None = None,
        memo_scope: str = "update",
        memo_size: int | None = None,
    ) -> None:
        """Args: as :class:`WaypointGeometryExtractor`; the look-ahead in s (> 0); its number of steps
        (integer >= 1); the clearance above which an arc reads as free, in m (> 0); the vehicle's
        parameters, or a mapping of :class:`VehicleParams` fields (None: the catalogue vehicle); the
        memo's scope and size (as :class:`WaypointGeometryExtractor`)."""
        horizon, cap = check_number(horizon, "horizon", 0.0, low_open=True), check_number(cap, "cap", 0.0, low_open=True)
        n_samples = check_integer(n_samples, "n_samples", 1, MAX_ARC_SAMPLES)
        if isinstance(vehicle, Mapping):
            unknown = set(vehicle) - {f.name for f in fields(VehicleParams)}
            if unknown:
                raise ValueError(f"vehicle has unknown VehicleParams field(s) {sorted(unknown)}")
            vehicle = VehicleParams(**vehicle)
        if vehicle is not None and not isinstance(vehicle, VehicleParams):
            raise ValueError(f"vehicle must be a VehicleParams, a mapping of its fields or None, got {vehicle!r}")
        super().__init__(observation_space, n_obstacles, length_scale, clip, memo_scope, memo_size)
        self._features_dim += len(ARC_STEERING) * len(ARC_COLUMNS)
        self.horizon, self.n_samples, self.cap = horizon, n_samples, cap
        self.vehicle = vehicle or VehicleParams()

    def numpy_features(self, raw: np.ndarray) -> np.ndarray:
        """(batch, size) raw observations -> (batch, 4 K + 12) obstacle and arc features, in float64."""
        raw = raw.astype(np.float64)
        ego = raw[:, self._ego]
        gamma_max = self.vehicle.gamma_max
        targets = np.stack([ego[:, 1] if u is None else np.full(len(raw), u * gamma_max) for u in ARC_STEERING], axis=-1)
        if self.n_obstacles:
            least, first = (_lookahead["function"] or arc_clearances)(
                raw[:, self._rows].reshape(len(raw), self.n_obstacles, 8), raw[:, self._mask], ego, targets,
                self.vehicle, self.horizon, self.n_samples, self.cap,
            )
        else:
            least, first = np.full(targets.shape, self.cap), np.full(targets.shape, np.inf)
        arcs = np.stack(
            (np.clip(least / self.length_scale, -self.clip, self.clip), np.minimum(first / self.horizon, 1.0)), axis=-1
        ).reshape(len(raw), -1)
        return np.concatenate([super().numpy_features(raw), arcs], axis=-1)


FEATURES_EXTRACTORS = {
    "waypoint_geometry": WaypointGeometryExtractor,
    "navigation_geometry": NavigationGeometryExtractor,
    "navigation_lookahead": NavigationLookaheadExtractor,
}
"""Names allowed for ``policy_kwargs.features_extractor_class`` in the hyperparameter YAML."""
