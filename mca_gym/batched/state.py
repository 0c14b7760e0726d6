"""Struct-of-arrays state of N MCAWaypoint episodes: the vehicles, their tasks and their layouts.

Every field is one numpy array with the environment index first. Layouts differ in their
numbers of waypoints, obstacles and walls, so those arrays are padded to the largest count
loaded so far (the capacity grows when a larger layout arrives). Padding obstacles and walls
lie :data:`FAR` metres away, so the contact and lidar arithmetic needs no mask for them;
``ob_valid`` marks the real obstacle rows for the observation.
"""

from __future__ import annotations

import numpy as np

from mca_gym.batched.layout import LayoutArrays

FAR = 1.0e7
"""Where padding obstacles and walls sit, in m (beyond any sensor range or clearance cap)."""

_VEHICLE = {"x": float, "y": float, "theta": float, "v": float, "gamma": float, "time": float,
            "wp": np.int64, "elapsed": np.int64, "n_wp": np.int64, "max_steps": np.int64,
            "e_dis": float, "e_angle": float, "done": bool}
_WAYPOINT = ("tx", "ty", "tth", "tv", "tcos", "tsin")
_OBSTACLE = ("cx", "cy", "a", "b", "om", "vx", "vy", "ocos", "osin", "amax", "amin")
_WALL = ("wx", "wy", "ex", "ey")
_PAD_OBSTACLE = {"cx": FAR, "cy": FAR, "a": 1.0, "b": 1.0, "ocos": 1.0, "amax": 1.0, "amin": 1.0}
_PAD_WALL = {"wx": FAR, "wy": FAR, "ex": 1.0}


def take(arr: np.ndarray, rows, flat_index: np.ndarray) -> np.ndarray:
    """Elements ``flat_index`` of the rows ``rows`` of a 2-D field, flattened row-major."""
    return arr[rows].reshape(-1).take(flat_index)


class ObstacleGeometry:
    """Vehicle-to-obstacle-centre vectors and distances of one step, shared by the contacts,
    the lidar and the obstacle rows: ``relx``, ``rely`` = centre - O_m and ``dist``, each (n, M)."""

    def __init__(self, state: "BatchState", rows=slice(None)) -> None:
        self.rows = rows
        self.relx = state.cx[rows] - state.x[rows, None]
        self.rely = state.cy[rows] - state.y[rows, None]
        self.dist = np.hypot(self.relx, self.rely)


class BatchState:
    """Arrays of N episodes (see the module docstring); fields are plain attributes."""

    def __init__(self, n: int) -> None:
        self.n = int(n)
        for name, dtype in _VEHICLE.items():
            setattr(self, name, np.zeros(self.n, dtype=dtype))
        self.n_waypoint_slots = self.n_obstacle_slots = self.n_wall_slots = 0
        self._resize(1, 1, 1)

    # ------------------------------------------------------------- capacity
    def _resize(self, w: int, m: int, s: int) -> None:
        """Grow the padded arrays to at least (w, m, s) slots, keeping their content."""
        w, m, s = max(w, self.n_waypoint_slots), max(m, self.n_obstacle_slots), max(s, self.n_wall_slots)
        for names, old, new, pad in (
            (_WAYPOINT, self.n_waypoint_slots, w, {}),
            (_OBSTACLE, self.n_obstacle_slots, m, _PAD_OBSTACLE),
            (_WALL, self.n_wall_slots, s, _PAD_WALL),
        ):
            if new == old:
                continue
            for name in names:
                arr = np.full((self.n, new), pad.get(name, 0.0))
                if old:
                    arr[:, :old] = getattr(self, name)
                setattr(self, name, arr)
        if m != self.n_obstacle_slots:
            valid = np.zeros((self.n, m), dtype=bool)
            if self.n_obstacle_slots:
                valid[:, : self.n_obstacle_slots] = self.ob_valid
            self.ob_valid = valid
        self.n_waypoint_slots, self.n_obstacle_slots, self.n_wall_slots = w, m, s

    # --------------------------------------------------------------- loading
    def load(self, i: int, layout: LayoutArrays) -> None:
        """Put episode ``i`` at the start of ``layout`` (vehicle at rest, first waypoint)."""
        self._resize(layout.n_waypoints, layout.n_obstacles, layout.n_walls)
        self.x[i], self.y[i], self.theta[i] = layout.start
        self.v[i] = self.gamma[i] = self.time[i] = 0.0
        self.wp[i] = self.elapsed[i] = 0
        self.done[i] = False
        self.n_wp[i], self.max_steps[i] = layout.n_waypoints, layout.max_steps
        self.e_dis[i], self.e_angle[i] = layout.e_dis, layout.e_angle
        t = layout.targets
        w = len(t)
        # Slots past the last waypoint repeat it, so index + 1 is always a valid slot.
        for name, col in (("tx", t[:, 0]), ("ty", t[:, 1]), ("tth", t[:, 2]), ("tv", t[:, 3]),
                          ("tcos", np.cos(t[:, 2])), ("tsin", np.sin(t[:, 2]))):
            row = getattr(self, name)[i]
            row[:w] = col
            row[w:] = col[-1]
        ob = layout.obstacles
        m = len(ob)
        for name in _OBSTACLE:
            getattr(self, name)[i, m:] = _PAD_OBSTACLE.get(name, 0.0)
        if m:
            cols = {"cx": ob[:, 0], "cy": ob[:, 1], "a": ob[:, 2], "b": ob[:, 3], "om": ob[:, 4],
                    "vx": ob[:, 5], "vy": ob[:, 6], "ocos": np.cos(ob[:, 4]), "osin": np.sin(ob[:, 4]),
                    "amax": ob[:, 2:4].max(axis=1), "amin": ob[:, 2:4].min(axis=1)}
            for name, col in cols.items():
                getattr(self, name)[i, :m] = col
        self.ob_valid[i] = False
        self.ob_valid[i, :m] = True
        wl = layout.walls
        s = len(wl)
        for name in _WALL:
            getattr(self, name)[i, s:] = _PAD_WALL.get(name, 0.0)
        if s:
            self.wx[i, :s], self.wy[i, :s] = wl[:, 0], wl[:, 1]
            self.ex[i, :s], self.ey[i, :s] = wl[:, 2] - wl[:, 0], wl[:, 3] - wl[:, 1]
