"""The physical world: a pymunk space with elliptic obstacles, walls and car-like vehicles.

The space is built anew for every episode (a fresh space is what makes a seeded episode repeat
exactly). Obstacles are convex polygons of ``ELLIPSE_VERTICES`` vertices that straddle their
ellipses (vertices just outside, edge midpoints just inside: for semi-axes up to 3 m the
boundaries lie within about 2 mm of each other); static
ones hang on the space's static body and moving ones on kinematic bodies with a constant
velocity. Walls are segments. Each vehicle is a kinematic body carrying a circle of radius R_R,
moved along the exact arcs of :mod:`mca_gym.simulator.vehicle`. Contacts and clearances are pymunk
queries (``shape_query``, ``point_query_nearest``); nothing here re-implements collision tests.

For the sensors the world also keeps the obstacles' ellipse parameters as numpy arrays,
advanced with the same constant velocities as their pymunk bodies.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np
import pymunk

from mca_gym.simulator.vehicle import VehicleParams, integrate_arc, rate_limit

if TYPE_CHECKING:  # the scenario layer sits above the simulator; only its type is named here
    from mca_gym.scenarios.schema import Obstacle

ELLIPSE_VERTICES = 64
"""Vertices of the polygon that stands for an ellipse in pymunk."""

CLEARANCE_CAP = 100.0
"""Clearance reported when nothing lies within this distance, in m."""

NEAR_QUERY = 5.0
"""Reach (m) of the first, cheap clearance query (:meth:`World.clearance`)."""

CONTACT_SLACK = 1e-3
"""Clearance (m) above which :meth:`World.contact` skips pymunk's contact query (none can be found)."""

try:  # pymunk's own cffi bindings, for the clearance query of every step
    from pymunk._chipmunk_cffi import ffi as _ffi, lib as _cp
except ImportError:  # pragma: no cover
    _ffi = _cp = None

_set_position = pymunk.Body.position.fset
_set_angle = pymunk.Body.angle.fset


@dataclass
class VehicleState:
    """Pose and actual inputs of one vehicle (plain floats: the hot path allocates nothing)."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    gamma: float = 0.0
    v_cmd: float = 0.0
    gamma_cmd: float = 0.0


@functools.lru_cache(maxsize=8)
def _unit_circle(n: int) -> tuple[tuple[float, float], ...]:
    """(cos phi_i, sin phi_i) of phi_i = 2 pi i / n, the directions of a polygon's vertices."""
    return tuple((math.cos(2.0 * math.pi * i / n), math.sin(2.0 * math.pi * i / n)) for i in range(n))


@functools.lru_cache(maxsize=1024)
def ellipse_polygon(axes: tuple[float, float], angle: float, n: int = ELLIPSE_VERTICES) -> tuple[tuple[float, float], ...]:
    """Vertices of a polygon that straddles the ellipse (centred at the origin), in m.

    The vertices of the inscribed polygon are scaled by 2 / (1 + cos(pi / n)), which splits the
    polygon's deviation evenly between outside (vertices) and inside (edge midpoints). Results
    are cached (a layout played again builds its shapes from the same vertices).
    """
    grow = 2.0 / (1.0 + math.cos(math.pi / n))
    a, b = axes[0] * grow, axes[1] * grow
    c, s = math.cos(angle), math.sin(angle)
    pts = []
    for cos_phi, sin_phi in _unit_circle(n):
        lx, ly = a * cos_phi, b * sin_phi
        pts.append((c * lx - s * ly, s * lx + c * ly))
    return tuple(pts)


class World:
    """Obstacles, walls and vehicles in one pymunk space, advanced one control period at a time."""

    def __init__(
        self,
        obstacles: Sequence[Obstacle],
        walls: Sequence[tuple[tuple[float, float], tuple[float, float]]],
        starts: Sequence[tuple[float, float, float]],
        params: VehicleParams,
        control_period: float = 0.1,
        n_substeps: int = 2,
    ) -> None:
        if n_substeps < 1:
            raise ValueError(f"n_substeps must be >= 1, got {n_substeps}")
        self.params = params
        self.control_period = control_period
        self.n_substeps = n_substeps
        self.time = 0.0
        self.space = pymunk.Space()
        n_obs = len(obstacles)
        self.obstacle_centers = np.array([o.center for o in obstacles], dtype=float).reshape(n_obs, 2)
        self.obstacle_axes = np.array([o.axes for o in obstacles], dtype=float).reshape(n_obs, 2)
        self.obstacle_angles = np.array([o.angle for o in obstacles], dtype=float).reshape(n_obs)
        self.obstacle_velocities = np.array([o.velocity for o in obstacles], dtype=float).reshape(n_obs, 2)
        self._moving = np.flatnonzero(np.any(self.obstacle_velocities != 0.0, axis=1))
        self.obstacle_cos = np.cos(self.obstacle_angles)
        self.obstacle_sin = np.sin(self.obstacle_angles)
        self.obstacle_max_axis = self.obstacle_axes.max(axis=1) if n_obs else np.empty(0)
        self.walls = np.array(walls, dtype=float).reshape(len(walls), 2, 2)
        self.wall_box_min = self.walls.min(axis=1)
        """Lower corner of each wall's bounding box, (M, 2), in m."""
        self.wall_box_max = self.walls.max(axis=1)
        # What the sensors read of the static geometry, computed once per world: each ellipse's
        # rotation rows and semi-axes stacked (7, N), each wall's start and edge vector.
        self.ellipse_table = np.vstack(
            [self.obstacle_cos, -self.obstacle_sin, self.obstacle_sin, self.obstacle_cos,
             self.obstacle_axes.T, self.obstacle_angles[None, :]]
        ).reshape(7, n_obs)
        """Rows cos, -sin, sin, cos of Omega, then a, b, Omega of every obstacle (read by the lidar)."""
        self.wall_starts = self.walls[:, 0, :, None]
        """(M, 2, 1) first end of every wall, in m."""
        self.wall_edges = self.walls[:, 1, :, None] - self.walls[:, 0, :, None]
        """(M, 2, 1) vector from each wall's first end to its second, in m."""
        self._wall_reach: dict[float, list[tuple[float, float, float, float]]] = {}
        self.obstacle_rows = [tuple(r) for r in np.hstack([self.obstacle_velocities, self.obstacle_axes]).tolist()]
        """(vx, vy, a, b) of every obstacle as plain floats (read by the map sensor)."""
        static = self.space.static_body
        for ob in obstacles:
            verts = ellipse_polygon(ob.axes, ob.angle)
            if ob.moving:
                body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
                body.position = ob.center
                body.velocity = ob.velocity
                shape = pymunk.Poly(body, verts)
                self.space.add(body, shape)
            else:
                cx, cy = ob.center
                shape = pymunk.Poly(static, [(cx + vx, cy + vy) for vx, vy in verts])
                self.space.add(shape)
        for p, q in walls:
            self.space.add(pymunk.Segment(static, p, q, 0.0))
        self.vehicles: list[VehicleState] = []
        self.trails: list[list[tuple[float, float]]] = []
        """Positions (x, y) of each vehicle after every control period, for drawing."""
        self._bodies: list[pymunk.Body] = []
        self._shapes: list[pymunk.Circle] = []
        self._filters: list[pymunk.ShapeFilter] = []
        for i, (x, y, theta) in enumerate(starts):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position = (x, y)
            body.angle = theta
            shape = pymunk.Circle(body, params.radius)
            # A shape's own group is excluded from its queries, so a vehicle never sees itself.
            shape_filter = pymunk.ShapeFilter(group=i + 1)
            shape.filter = shape_filter
            self.space.add(body, shape)
            self.vehicles.append(VehicleState(float(x), float(y), float(theta)))
            self.trails.append([(float(x), float(y))])
            self._bodies.append(body)
            self._shapes.append(shape)
            self._filters.append(shape_filter)
        self.space.reindex_static()
        for body in self._bodies:
            self.space.reindex_shapes_for_body(body)

    @property
    def n_obstacles(self) -> int:
        """Number of elliptic obstacles."""
        return len(self.obstacle_axes)

    def step(self, commands: Sequence[tuple[float, float]]) -> None:
        """Advance one control period with one (v_cmd, gamma_cmd) per vehicle (m/s, rad).

        Within each of the ``n_substeps`` substeps the actual inputs move toward the command under
        the rate limits |dv/dt| <= a_max and |dgamma/dt| <= gamma_dot_max, then stay constant while
        the vehicle moves along the exact arc of eq. 6. Commands are saturated to the vehicle's
        ranges here, so the limits hold whatever a policy asks.
        """
        p = self.params
        dt = self.control_period / self.n_substeps
        vehicles = self.vehicles
        for state, (v_cmd, gamma_cmd) in zip(vehicles, commands):
            state.v_cmd = min(max(v_cmd, p.v_min), p.v_max)
            state.gamma_cmd = min(max(gamma_cmd, -p.gamma_max), p.gamma_max)
        moving = len(self._moving) > 0
        last = self.n_substeps - 1
        for k in range(self.n_substeps):
            for state in vehicles:
                state.v = rate_limit(state.v, state.v_cmd, p.accel_max, dt)
                state.gamma = rate_limit(state.gamma, state.gamma_cmd, p.steer_rate_max, dt)
                state.x, state.y, state.theta = integrate_arc(
                    state.x, state.y, state.theta, state.v, state.gamma, p.wheelbase, dt
                )
            # Kinematic bodies meet no impulses, and nothing queries the space between substeps:
            # the vehicles' bodies need their pose only before the last pymunk step, and the
            # earlier steps only move the moving obstacles' bodies (none: nothing to step).
            if k == last:
                for state, body in zip(vehicles, self._bodies):
                    _set_position(body, (state.x, state.y))
                    _set_angle(body, state.theta)
                self.space.step(dt)
            elif moving:
                self.space.step(dt)
        if moving:
            self.obstacle_centers[self._moving] += self.obstacle_velocities[self._moving] * self.control_period
        self.time += self.control_period
        for state, trail in zip(vehicles, self.trails):
            state.theta = math.atan2(math.sin(state.theta), math.cos(state.theta))
            trail.append((state.x, state.y))

    def wall_reach(self, max_range: float) -> list[tuple[float, float, float, float]]:
        """Each wall's bounding box grown by ``max_range``: (x_lo, y_lo, x_hi, y_hi), in m (cached)."""
        boxes = self._wall_reach.get(max_range)
        if boxes is None:
            lo, hi = self.wall_box_min - max_range, self.wall_box_max + max_range
            boxes = [(float(a[0]), float(a[1]), float(b[0]), float(b[1])) for a, b in zip(lo, hi)]
            self._wall_reach[max_range] = boxes
        return boxes

    def collision(self, i: int = 0) -> bool:
        """Whether vehicle ``i``'s circle touches an obstacle, a wall or another vehicle (pymunk query)."""
        return bool(self.space.shape_query(self._shapes[i]))

    def clearance(self, i: int = 0) -> float:
        """Distance from vehicle ``i``'s circle to the nearest other shape, in m (< 0 when overlapping).

        Capped at :data:`CLEARANCE_CAP`.
        """
        s = self.vehicles[i]
        if _cp is None:  # pragma: no cover - a pymunk without its cffi module
            info = self.space.point_query_nearest((s.x, s.y), CLEARANCE_CAP + self.params.radius, self._filters[i])
            return CLEARANCE_CAP if info is None else info.distance - self.params.radius
        # Space.point_query_nearest's own C call, without the Python result objects it builds;
        # first within NEAR_QUERY (few shapes to measure), then, if nothing is there, within the
        # cap. The nearest shape and its distance do not depend on how far the query looks.
        info = _ffi.new("cpPointQueryInfo *")
        space, point, flt = self.space._space, (s.x, s.y), self._filters[i]
        if not _cp.cpSpacePointQueryNearest(space, point, NEAR_QUERY, flt, info):
            if not _cp.cpSpacePointQueryNearest(space, point, CLEARANCE_CAP + self.params.radius, flt, info):
                return CLEARANCE_CAP
        return info.distance - self.params.radius

    def contact(self, i: int = 0) -> tuple[bool, float]:
        """``(collision(i), clearance(i))``, with the contact query only where a contact is possible.

        pymunk reports a contact only where its collision test finds the shapes within R_R of the
        centre, and that distance is never below the exact one of the point query: with a
        clearance above :data:`CONTACT_SLACK` there is none to look for.
        """
        clearance = self.clearance(i)
        if clearance > CONTACT_SLACK:
            return False, clearance
        return self.collision(i), clearance
