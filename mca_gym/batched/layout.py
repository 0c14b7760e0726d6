"""Per-layout arrays of the batched core, computed once per layout and cached.

A :class:`LayoutArrays` holds what the batched step needs of one :class:`~mca_gym.scenarios.schema.Scenario`
as flat numpy arrays: the targets of Algorithm 1 (eq. 14 headings from
:class:`mca_gym.tasks.waypoint.WaypointTask`), the obstacle ellipses with their lidar coefficients, and
the wall segments. :class:`LayoutCache` keeps the arrays of recently used layout seeds, so a
reset costs a few row copies instead of a layout generation (2-3 ms).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from mca_gym.scenarios.generator import generate_scenario
from mca_gym.scenarios.schema import Scenario
from mca_gym.tasks.waypoint import WaypointTask
from mca_gym.simulator.vehicle import VehicleParams


@dataclass(frozen=True)
class LayoutArrays:
    """One layout as arrays (W waypoints, M obstacles, S walls); units m, rad, s, m/s."""

    start: np.ndarray
    """(3,) start pose (x, y, theta)."""
    targets: np.ndarray
    """(W, 4) waypoints (x_T, y_T, theta_T, v_T), theta_T by eq. 14."""
    e_dis: float
    e_angle: float
    max_steps: int
    """Control steps before truncation: ceil(time_limit / T_s)."""
    obstacles: np.ndarray
    """(M, 7) ellipses (h, k, a, b, Omega, vx, vy)."""
    walls: np.ndarray
    """(S, 4) segments (x1, y1, x2, y2)."""

    @property
    def n_waypoints(self) -> int:
        return len(self.targets)

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacles)

    @property
    def n_walls(self) -> int:
        return len(self.walls)


def layout_arrays(scenario: Scenario, control_period: float) -> LayoutArrays:
    """The arrays of ``scenario`` (the targets exactly as :class:`WaypointTask` computes them)."""
    task = WaypointTask(scenario.start[:2], np.array(scenario.waypoints), scenario.e_dis, scenario.e_angle)
    obstacles = np.array(
        [(*o.center, *o.axes, o.angle, *o.velocity) for o in scenario.obstacles], dtype=float
    ).reshape(len(scenario.obstacles), 7)
    walls = np.array([(*p, *q) for p, q in scenario.walls], dtype=float).reshape(len(scenario.walls), 4)
    return LayoutArrays(
        start=np.array(scenario.start, dtype=float),
        targets=np.array(task.targets, dtype=float),
        e_dis=float(scenario.e_dis),
        e_angle=float(scenario.e_angle),
        max_steps=int(math.ceil(scenario.time_limit / control_period - 1e-9)),
        obstacles=obstacles,
        walls=walls,
    )


class LayoutCache:
    """Least-recently-used cache of :class:`LayoutArrays` by layout seed, for one difficulty."""

    def __init__(self, difficulty: str, params: VehicleParams, control_period: float, size: int = 4096) -> None:
        if int(size) != size or size < 0:
            raise ValueError(f"layout_cache_size must be a non-negative integer, got {size!r}")
        self.difficulty = difficulty
        self.params = params
        self.control_period = control_period
        self.size = int(size)
        self._items: OrderedDict[int, LayoutArrays] = OrderedDict()

    def __len__(self) -> int:
        return len(self._items)

    def get(self, layout_seed: int) -> LayoutArrays:
        """The arrays of the generated layout ``layout_seed`` (generated on a miss)."""
        item = self._items.get(layout_seed)
        if item is not None:
            self._items.move_to_end(layout_seed)
            return item
        item = layout_arrays(generate_scenario(layout_seed, self.difficulty, self.params), self.control_period)
        if self.size:
            self._items[layout_seed] = item
            if len(self._items) > self.size:
                self._items.popitem(last=False)
        return item
