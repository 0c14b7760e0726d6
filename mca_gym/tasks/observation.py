"""Observation layout of MCAWaypoint: named fields, their Dict space and the flat Box form.

Everything is expressed in the vehicle's own frame (origin O_m, X axis along the heading),
so learned and analytic policies read the same quantities (see the README for the table):

===============  ==========  =================================================================
key              shape       content (units)
===============  ==========  =================================================================
ego              (2,)        actual speed v (m/s), actual steering angle gamma (rad)
waypoint         (5,)        current waypoint: x, y (m), cos and sin of theta_T - theta, v_T (m/s)
next_waypoint    (5,)        the waypoint after it, same fields (a copy of the current one at the end)
is_final         (1,)        1.0 when the current waypoint is the last one, else 0.0
obstacles        (K, 8)      K nearest ellipses: centre x, y (m), cos 2(Omega - theta),
                             sin 2(Omega - theta), semi-axes a, b (m), velocity vx, vy (m/s);
                             rows beyond the number of obstacles are zero
obstacle_mask    (K,)        1.0 for a real obstacle row, 0.0 for padding
lidar            (n_rays,)   ranges (m) in [0, max_range], ray k at heading -pi + 2 pi k / n_rays
===============  ==========  =================================================================

The doubled angle 2(Omega - theta) describes an ellipse's orientation without the pi ambiguity
of Omega. The flat form concatenates the fields in the order of the table (row-major for
``obstacles``); :meth:`ObservationLayout.unflatten` turns flat observations (single or batched)
back into the named fields.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
import math
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
from gymnasium import spaces

from mca_gym.simulator.sensors import obstacle_offsets, rank_obstacles

if TYPE_CHECKING:
    from mca_gym.simulator.sensors import Lidar
    from mca_gym.tasks.waypoint import WaypointTask
    from mca_gym.simulator.world import World

POSITION_BOUND = 500.0
"""Bound of the ego-frame positions in the observation space, in m (values are clipped to it)."""
SPEED_BOUND = 10.0
"""Bound of obstacle velocities in the observation space, in m/s."""
AXIS_BOUND = 100.0
"""Bound of the semi-axes in the observation space, in m."""

OBSTACLE_COLUMNS = ("x", "y", "cos2omega", "sin2omega", "a", "b", "vx", "vy")


@dataclass(frozen=True)
class ObservationLayout:
    """Field names, shapes and bounds of the observation, for given sensor sizes."""

    n_rays: int
    n_obstacles: int
    v_max: float
    gamma_max: float
    max_range: float

    @classmethod
    def from_flat_space(cls, space: spaces.Space, n_obstacles: int) -> "ObservationLayout":
        """The layout of a flat MCAWaypoint observation space with ``n_obstacles`` obstacle rows.

        v_max and gamma_max are read from the ego bounds, the lidar's range from the last bound and
        the number of rays from the size. ValueError (naming the field) when the space is not such a layout.
        """
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"observation_space must be a flat Box of an MCAWaypoint env, got {space!r}")
        if isinstance(n_obstacles, bool) or int(n_obstacles) != n_obstacles or n_obstacles < 0:
            raise ValueError(f"n_obstacles must be an integer >= 0, got {n_obstacles!r}")
        no_rays = cls(n_rays=0, n_obstacles=int(n_obstacles), v_max=1.0, gamma_max=1.0, max_range=1.0)
        n_rays = space.shape[0] - no_rays.size  # the lidar is the only field whose size is left
        if n_rays < 1:
            raise ValueError(f"n_obstacles={n_obstacles} leaves {n_rays} lidar rays in an observation of size {space.shape[0]}")
        layout = cls(
            n_rays=n_rays, n_obstacles=int(n_obstacles), v_max=float(space.high[0]), gamma_max=float(space.high[1]),
            max_range=float(space.high[-1]),
        )
        flat = layout.flat_space()
        if not (np.array_equal(flat.low, space.low) and np.array_equal(flat.high, space.high)):
            raise ValueError(
                f"observation_space is not MCAWaypoint's flat layout with n_obstacles={n_obstacles} and {n_rays} lidar rays"
            )
        return layout

    def fields(self) -> list[tuple[str, tuple[int, ...], np.ndarray, np.ndarray]]:
        """(name, shape, low, high) of every field, in flat order."""
        return self._fields

    @cached_property
    def _fields(self) -> list[tuple[str, tuple[int, ...], np.ndarray, np.ndarray]]:
        P, k = POSITION_BOUND, self.n_obstacles
        wp_low = np.array([-P, -P, -1.0, -1.0, 0.0], dtype=np.float32)
        wp_high = np.array([P, P, 1.0, 1.0, self.v_max], dtype=np.float32)
        ob_low = np.array([-P, -P, -1.0, -1.0, 0.0, 0.0, -SPEED_BOUND, -SPEED_BOUND], dtype=np.float32)
        ob_high = np.array([P, P, 1.0, 1.0, AXIS_BOUND, AXIS_BOUND, SPEED_BOUND, SPEED_BOUND], dtype=np.float32)
        return [
            ("ego", (2,), np.array([0.0, -self.gamma_max], np.float32), np.array([self.v_max, self.gamma_max], np.float32)),
            ("waypoint", (5,), wp_low, wp_high),
            ("next_waypoint", (5,), wp_low, wp_high),
            ("is_final", (1,), np.zeros(1, np.float32), np.ones(1, np.float32)),
            ("obstacles", (k, 8), np.tile(ob_low, (k, 1)), np.tile(ob_high, (k, 1))),
            ("obstacle_mask", (k,), np.zeros(k, np.float32), np.ones(k, np.float32)),
            ("lidar", (self.n_rays,), np.zeros(self.n_rays, np.float32), np.full(self.n_rays, self.max_range, np.float32)),
        ]

    @cached_property
    def slices(self) -> dict[str, slice]:
        """Slice of each field in the flat vector."""
        out, start = {}, 0
        for name, shape, _, _ in self.fields():
            size = int(np.prod(shape))
            out[name] = slice(start, start + size)
            start += size
        return out

    @cached_property
    def _views(self) -> list[tuple[str, slice, tuple[int, ...] | None]]:
        """(name, slice, shape or None for a 1-D field) of every field, for :meth:`unflatten`."""
        return [(name, self.slices[name], shape if len(shape) > 1 else None) for name, shape, _, _ in self.fields()]

    @cached_property
    def size(self) -> int:
        """Length of the flat vector."""
        return sum(int(np.prod(shape)) for _, shape, _, _ in self.fields())

    def dict_space(self) -> spaces.Dict:
        """The Dict observation space (keys in flat order)."""
        return spaces.Dict(
            {name: spaces.Box(low, high, shape, dtype=np.float32) for name, shape, low, high in self.fields()}
        )

    def flat_space(self) -> spaces.Box:
        """The flat Box observation space."""
        lows = np.concatenate([low.ravel() for _, _, low, _ in self.fields()])
        highs = np.concatenate([high.ravel() for _, _, _, high in self.fields()])
        return spaces.Box(lows, highs, dtype=np.float32)

    def clip_low_high(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat lower and upper bounds, to clip a built observation into the space."""
        space = self.flat_space()
        return space.low, space.high

    def unflatten(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        """Named fields of flat observations of shape (size,) or (batch, size) (views, no copy)."""
        arr = np.asarray(flat)
        if arr.shape[-1] != self.size:
            raise ValueError(f"flat observation must have last dimension {self.size}, got shape {arr.shape}")
        if arr.ndim == 1:  # one observation (every env step): slices, reshaped only where 2-D
            return {name: arr[sl] if shape is None else arr[sl].reshape(shape) for name, sl, shape in self._views}
        batch = arr.shape[:-1]
        slices = self.slices
        return {name: arr[..., slices[name]].reshape(batch + shape) for name, shape, _, _ in self._fields}

    def flatten(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Flat vector(s) from named fields (single or with a common batch dimension)."""
        parts = []
        for name, shape, _, _ in self.fields():
            value = np.asarray(obs[name], dtype=np.float32)
            batch = value.shape[: value.ndim - len(shape)]
            parts.append(value.reshape(batch + (-1,)))
        return np.concatenate(parts, axis=-1)


def fill_obstacles(
    flat: np.ndarray, sl: dict[str, slice], world: "World", x: float, y: float, c: float, s: float, theta: float, k: int,
    rel: np.ndarray | None = None, score: np.ndarray | None = None,
) -> None:
    """Write the ``obstacles`` rows and ``obstacle_mask`` of the k nearest ellipses seen from (x, y, theta).

    ``c`` and ``s`` are cos(theta) and sin(theta); ``flat`` must hold zeros in those fields.
    ``rel`` and ``score`` are :func:`mca_gym.simulator.sensors.obstacle_offsets` at (x, y) if already known.
    """
    if not world.n_obstacles or k <= 0:
        return
    if rel is None or score is None:
        rel, score = obstacle_offsets(world, x, y)
    idx = rank_obstacles(score, k)
    n = len(idx)
    ang = 2.0 * (world.obstacle_angles[idx] - theta)
    rows: list[float] = []
    rel_rows = rel.tolist()
    # One row per obstacle, in plain floats (a handful of rows: cheaper than numpy calls); the
    # rotation into the ego frame is x' = c x + s y, y' = -s x + c y, for the centre and the velocity.
    for j, cos2, sin2 in zip(idx.tolist(), np.cos(ang).tolist(), np.sin(ang).tolist()):
        rx, ry = rel_rows[j]
        vx, vy, a, b = world.obstacle_rows[j]
        rows += (c * rx + s * ry, c * ry - s * rx, cos2, sin2, a, b, c * vx + s * vy, c * vy - s * vx)
    start = sl["obstacles"].start
    flat[start : start + 8 * n] = rows
    start = sl["obstacle_mask"].start
    flat[start : start + n] = 1.0


def fill_waypoint_observation(
    flat: np.ndarray, sl: dict[str, slice], world: "World", task: "WaypointTask", lidar: "Lidar", k: int,
    obstacle_map: Any = None,
) -> np.ndarray:
    """Fill ``flat`` (zeros, MCAWaypoint's :class:`ObservationLayout`) for vehicle 0; return its lidar scan.

    One pass of geometry (:func:`mca_gym.simulator.sensors.obstacle_offsets`) serves the obstacle rows and the lidar.
    ``obstacle_map`` (e.g. :class:`mca_gym.disturbances.ObstacleMap`), when given, is what the map
    sensor reports instead of the world's ellipses; the lidar still sees the world.
    """
    s = world.vehicles[0]
    c, sn = math.cos(s.theta), math.sin(s.theta)
    head = [s.v, s.gamma]  # ego, waypoint, next_waypoint and is_final lie one after the other
    for offset in (0, 1):
        tx, ty, tth, tv = task.target(offset)
        dx, dy = tx - s.x, ty - s.y
        rel = tth - s.theta
        head += (c * dx + sn * dy, -sn * dx + c * dy, math.cos(rel), math.sin(rel), tv)
    head.append(1.0 if task.is_final else 0.0)
    flat[: sl["is_final"].stop] = head
    rel_o, score = obstacle_offsets(world, s.x, s.y)
    if obstacle_map is None:
        fill_obstacles(flat, sl, world, s.x, s.y, c, sn, s.theta, k, rel_o, score)
    else:
        fill_obstacles(flat, sl, obstacle_map, s.x, s.y, c, sn, s.theta, k)
    scan = lidar.scan_from(world, 0, rel_o, score)
    flat[sl["lidar"]] = scan
    return scan
