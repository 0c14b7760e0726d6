"""Contacts and clearance of N vehicle circles, in closed form (no physics engine).

The vehicle is the circle of radius R_R at O_m. Its clearance is the distance from O_m to the
nearest obstacle ellipse or wall segment minus R_R, capped at
:data:`mca_gym.simulator.world.CLEARANCE_CAP`; it touches something when the clearance is negative.

The pymunk env measures against 64-gons that straddle the ellipses (within about 2 mm of
them, :data:`mca_gym.simulator.world.ELLIPSE_VERTICES`), so the two agree to that band.

Point-to-ellipse distance (:func:`point_ellipse_distance`) uses the fixed-point iteration on
the ellipse's evolute (C. Chatfield, "A simple method for distance to ellipse", 2017): in the
first quadrant of the ellipse frame, the nearest boundary point is refined by moving along the
circle of curvature; it converges for every point, inside or outside, without trigonometry.
Only the obstacles that can be nearest (their lower bound, centre distance minus the larger
semi-axis, below the smallest upper bound: the nearest wall, or a centre distance minus the
smaller semi-axis) are refined.
"""

from __future__ import annotations

import numpy as np

from mca_gym.batched.state import BatchState, ObstacleGeometry, take
from mca_gym.simulator.world import CLEARANCE_CAP

EVOLUTE_ITERATIONS = 6
"""Iterations of the evolute method (each gains several digits; 6 reach ~1e-12 m here)."""


def _evolute(qx: np.ndarray, qy: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tx, ty, signed distance): the nearest boundary point (a tx, b ty) to (qx, qy) >= 0, in the first quadrant."""
    tx = np.full_like(qx, np.sqrt(0.5))
    ty = tx.copy()
    a2b2 = a * a - b * b
    for _ in range(EVOLUTE_ITERATIONS):
        x, y = a * tx, b * ty
        ex = a2b2 * tx**3 / a
        ey = -a2b2 * ty**3 / b
        rx, ry = x - ex, y - ey
        dx, dy = qx - ex, qy - ey
        r = np.hypot(rx, ry)
        q = np.hypot(dx, dy)
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.where(q > 0.0, r / q, 0.0)
        tx = np.clip((dx * k + ex) / a, 0.0, 1.0)
        ty = np.clip((dy * k + ey) / b, 0.0, 1.0)
        t = np.hypot(tx, ty)
        tx, ty = tx / t, ty / t
    dist = np.hypot(qx - a * tx, qy - b * ty)
    inside = (qx / a) ** 2 + (qy / b) ** 2 < 1.0
    return tx, ty, np.where(inside, -dist, dist)


def point_ellipse_distance(px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed distance (m, negative inside) from points (px, py), given in each ellipse's own
    frame, to the boundary of the ellipse with semi-axes (a, b); elementwise."""
    return _evolute(np.abs(px), np.abs(py), a, b)[2]


def nearest_ellipse_point(
    px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The boundary point (nx, ny) nearest to (px, py), both in the ellipse's own frame, and the
    signed distance (m, negative inside) between them; elementwise for semi-axes (a, b)."""
    tx, ty, distance = _evolute(np.abs(px), np.abs(py), a, b)
    return np.copysign(a * tx, px), np.copysign(b * ty, py), distance


def point_segment_distance(px: np.ndarray, py: np.ndarray, wx: np.ndarray, wy: np.ndarray, ex: np.ndarray, ey: np.ndarray) -> np.ndarray:
    """Distance (m) from points (px, py) to the segments from (wx, wy) along (ex, ey); broadcasts."""
    rx, ry = px - wx, py - wy
    t = np.clip((rx * ex + ry * ey) / (ex * ex + ey * ey), 0.0, 1.0)
    return np.hypot(rx - t * ex, ry - t * ey)


def obstacle_distances(state: BatchState, geo: ObstacleGeometry, bound: np.ndarray) -> np.ndarray:
    """Distance (m) from each O_m to its nearest obstacle ellipse, or ``bound`` when that is nearer, (n,)."""
    rows = geo.rows
    lower = geo.dist - state.amax[rows]
    upper = np.minimum((geo.dist - state.amin[rows]).min(axis=1), bound)
    f = np.flatnonzero(lower <= upper[:, None])
    if not len(f):
        return upper
    m = lower.shape[1]
    rx, ry = -geo.relx.reshape(-1).take(f), -geo.rely.reshape(-1).take(f)
    c, s = take(state.ocos, rows, f), take(state.osin, rows, f)
    d = point_ellipse_distance(c * rx + s * ry, -s * rx + c * ry, take(state.a, rows, f), take(state.b, rows, f))
    out = np.full(lower.shape, np.inf)
    out.reshape(-1)[f] = d
    return np.minimum(out.min(axis=1), upper) if m else upper


def clearance(state: BatchState, radius: float, geo: ObstacleGeometry) -> np.ndarray:
    """Clearance (m) of each vehicle circle: nearest obstacle or wall minus R_R, capped, (n,)."""
    rows = geo.rows
    walls = point_segment_distance(
        state.x[rows, None], state.y[rows, None], state.wx[rows], state.wy[rows], state.ex[rows], state.ey[rows]
    ).min(axis=1)
    nearest = obstacle_distances(state, geo, walls)
    return np.minimum(nearest - radius, CLEARANCE_CAP)
