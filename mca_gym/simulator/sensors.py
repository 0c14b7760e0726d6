"""The vehicle's sensor block (paper sec. II-C.1): a range sensor and a map of obstacle ellipses.

The range sensor (:class:`Lidar`) casts rays from O_m and returns the distance to the first
obstacle ellipse, wall segment or other vehicle's circle, up to ``max_range`` (the paper's
LIDAR reaches 10 m). Intersections are computed in closed form and vectorized over rays and
objects with numpy (a ray against an ellipse is a quadratic in the ellipse's scaled frame).
They agree with the pymunk collision shapes to within the polygon error of
:data:`mca_gym.simulator.world.ELLIPSE_VERTICES` (about 1 cm).

The map sensor (:func:`nearest_obstacles`) gives the ellipse parameters of the K nearest
obstacles, as an offline road map would (sec. II-A).
"""

from __future__ import annotations

import math

import numpy as np

from mca_gym.simulator.world import World


class Lidar:
    """A planar range sensor with ``n_rays`` rays spread evenly over 360 degrees."""

    def __init__(self, n_rays: int = 36, max_range: float = 10.0) -> None:
        """Args: n_rays >= 1; max_range in m (> 0). Ray k points at heading theta - pi + 2 pi k / n."""
        if int(n_rays) != n_rays or n_rays < 1:
            raise ValueError(f"n_rays must be a positive integer, got {n_rays!r}")
        if not (math.isfinite(max_range) and max_range > 0.0):
            raise ValueError(f"max_range must be positive, got {max_range!r}")
        self.n_rays = int(n_rays)
        self.max_range = float(max_range)
        self.relative_angles = -math.pi + 2.0 * math.pi * np.arange(self.n_rays) / self.n_rays
        """Ray directions relative to the vehicle's heading, in rad."""
        self._far = np.full(self.n_rays, self.max_range)

    def scan(self, world: World, i: int = 0) -> np.ndarray:
        """Ranges (m) seen by vehicle ``i``, shape (n_rays,), each in [0, max_range]."""
        s = world.vehicles[i]
        rel, score = obstacle_offsets(world, s.x, s.y)
        return self.scan_from(world, i, rel, score)

    def scan_from(self, world: World, i: int, rel: np.ndarray, score: np.ndarray) -> np.ndarray:
        """:meth:`scan` given the :func:`obstacle_offsets` of vehicle ``i`` (shared with the map sensor)."""
        s = world.vehicles[i]
        x, y = s.x, s.y
        angles = self.relative_angles + s.theta
        ranges = self._far.copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            if len(score):
                near = (score < self.max_range).nonzero()[0]
                if len(near):
                    _rays_to_ellipses(angles, rel, near, world.ellipse_table, ranges)
            boxes = world.wall_reach(self.max_range) if len(world.walls) else ()
            near_walls = [j for j, (x0, y0, x1, y1) in enumerate(boxes) if x0 <= x <= x1 and y0 <= y <= y1]
            if near_walls:
                _rays_to_segments(x, y, np.cos(angles), np.sin(angles), world, near_walls, ranges)
            if len(world.vehicles) > 1:
                others = np.array([(o.x, o.y) for j, o in enumerate(world.vehicles) if j != i])
                _rays_to_circles(x, y, np.cos(angles), np.sin(angles), others, world.params.radius, ranges)
        return ranges


def obstacle_offsets(world: World, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
    """Every obstacle centre relative to (x, y), (N, 2) in m, and its rank score (N,) in m.

    The score is the centre distance minus the larger semi-axis, a lower bound of the distance
    to the ellipse's boundary: the lidar skips obstacles scored beyond its range, and
    :func:`nearest_obstacles` ranks by it. One pass serves both sensors.
    """
    rel = world.obstacle_centers - (x, y)
    return rel, np.hypot(rel[:, 0], rel[:, 1]) - world.obstacle_max_axis


def _rays_to_ellipses(angles: np.ndarray, rel: np.ndarray, near: np.ndarray, table: np.ndarray, out: np.ndarray) -> None:
    """Ranges to the ellipses ``near``: the ray from the origin, scaled to each unit circle, as a quadratic.

    The x and y halves of each step are stacked on a leading axis (one numpy call for both);
    every element is computed by the same operations, in the same order, as written out in
    the comments.
    """
    if len(near) < len(rel):
        rel, table = rel[near], table[:, near]
    # Ray origin in each ellipse's frame, scaled to the unit circle:
    # ox = -(c rx + s ry) / a, oy = -(-s rx + c ry) / b.
    o = -(table[0:2] * rel[:, 0] + table[2:4] * rel[:, 1]) / table[4:6]
    local = angles[None, :] - table[6][:, None]
    u = np.empty((2,) + local.shape)
    np.cos(local, out=u[0])
    np.sin(local, out=u[1])
    u /= table[4:6, :, None]  # ux = cos / a, uy = sin / b
    uu = u * u
    qa = uu[0] + uu[1]  # ux ux + uy uy
    u *= o[:, :, None]
    qb = u[0] + u[1]  # ox ux + oy uy
    oo = o * o
    qc = (oo[0] + oo[1] - 1.0)[:, None]  # ox ox + oy oy - 1
    disc = qb * qb - qa * qc
    t = (-qb - np.sqrt(disc)) / qa
    t = np.where(t >= 0.0, t, np.inf)  # a miss (disc < 0) gives NaN, which fails the test too
    if qc.min() < 0.0:
        t[qc[:, 0] < 0.0] = 0.0  # origin inside the ellipse
    np.minimum(out, t.min(axis=0), out=out)


def _rays_to_segments(
    x: float, y: float, dx: np.ndarray, dy: np.ndarray, world: World, near: list[int], out: np.ndarray
) -> None:
    start, edge = world.wall_starts[near], world.wall_edges[near]
    px, py = start[:, 0] - x, start[:, 1] - y
    ex, ey = edge[:, 0], edge[:, 1]
    denom = dx[None, :] * ey - dy[None, :] * ex
    t = (px * ey - py * ex) / denom
    u = (px * dy[None, :] - py * dx[None, :]) / denom
    hit = (np.abs(denom) > 1e-12) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    np.minimum(out, np.where(hit, t, np.inf).min(axis=0), out=out)


def _rays_to_circles(
    x: float, y: float, dx: np.ndarray, dy: np.ndarray, centers: np.ndarray, radius: float, out: np.ndarray
) -> None:
    ox = (x - centers[:, 0])[:, None]
    oy = (y - centers[:, 1])[:, None]
    qb = ox * dx[None, :] + oy * dy[None, :]
    qc = ox * ox + oy * oy - radius * radius
    disc = qb * qb - qc
    t = -qb - np.sqrt(disc)
    t = np.where(t >= 0.0, t, np.inf)  # a miss (disc < 0) gives NaN, which fails the test too
    if qc.min() < 0.0:
        t[qc[:, 0] < 0.0] = 0.0  # origin inside the circle
    np.minimum(out, t.min(axis=0), out=out)


def nearest_obstacles(world: World, x: float, y: float, k: int) -> np.ndarray:
    """Indices of the k obstacles nearest to (x, y), nearest first (fewer if there are fewer).

    "Nearest" ranks by centre distance minus the larger semi-axis, a cheap lower bound of the
    distance to the ellipse's boundary (the score of :func:`obstacle_offsets`).
    """
    if world.n_obstacles == 0 or k <= 0:
        return np.empty(0, dtype=np.intp)
    return rank_obstacles(obstacle_offsets(world, x, y)[1], k)


def rank_obstacles(score: np.ndarray, k: int) -> np.ndarray:
    """The k indices of lowest ``score``, lowest first (ties in index order)."""
    return score.argsort(kind="stable")[:k]
