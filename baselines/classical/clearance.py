"""Distances from many points to the obstacles seen in one observation, vectorized.

:func:`ellipse_distances` is the exact point-to-ellipse distance of
:func:`mca_gym.simulator.geometry.point_ellipse_distance` (D. Eberly, "Distance from a point to an
ellipse", 2013) over arrays: the same monotone root of one variable, found by a fixed number of
bisection steps (60 halve the bracket below 1e-17 of its width, as exact as the scalar loop).
:func:`obstacle_clearance` adds the lidar returns, which also see the walls.
"""

from __future__ import annotations

import numpy as np

#: Bisection steps of :func:`ellipse_distances`.
BISECTION_STEPS = 60


def ellipse_distances(points: np.ndarray, ellipses: np.ndarray) -> np.ndarray:
    """(N, n) distances in m from N points (N, 2) to n ellipses (n, 5) = (x, y, a, b, Omega); 0 inside."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    ellipses = np.asarray(ellipses, dtype=float).reshape(-1, 5)
    if not len(points) or not len(ellipses):
        return np.zeros((len(points), len(ellipses)))
    h, k, a, b, om = (ellipses[:, i][None, :] for i in range(5))
    c, s = np.cos(om), np.sin(om)
    dx, dy = points[:, :1] - h, points[:, 1:] - k
    lx, ly = np.abs(c * dx + s * dy), np.abs(-s * dx + c * dy)
    swap = a < b  # the major axis along x
    a, b, lx, ly = np.where(swap, b, a), np.where(swap, a, b), np.where(swap, ly, lx), np.where(swap, lx, ly)
    a, b = np.broadcast_to(a, lx.shape), np.broadcast_to(b, lx.shape)
    b = np.maximum(b, 1e-12)
    z0, z1 = lx / a, ly / b
    inside = z0 * z0 + z1 * z1 <= 1.0
    r0 = (a / b) ** 2
    n0 = r0 * z0
    lo = np.zeros_like(lx)
    hi = np.maximum(np.hypot(n0, z1) - 1.0, 0.0)
    for _ in range(BISECTION_STEPS):
        t = 0.5 * (lo + hi)
        g = (n0 / (t + r0)) ** 2 + (z1 / (t + 1.0)) ** 2 - 1.0
        lo = np.where(g > 0.0, t, lo)
        hi = np.where(g > 0.0, hi, t)
    t = 0.5 * (lo + hi)
    d = np.hypot(r0 * lx / (t + r0) - lx, ly / (t + 1.0) - ly)
    return np.where(inside, 0.0, d)


def obstacle_clearance(points: np.ndarray, ellipses: np.ndarray, lidar_points: np.ndarray, far: float) -> np.ndarray:
    """(N,) distance in m from each point to the nearest ellipse or lidar return, at most ``far``."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.full(len(points), float(far))
    if len(ellipses):
        out = np.minimum(out, ellipse_distances(points, ellipses).min(axis=1))
    lidar_points = np.asarray(lidar_points, dtype=float).reshape(-1, 2)
    if len(lidar_points):
        diff = points[:, None, :] - lidar_points[None, :, :]
        out = np.minimum(out, np.sqrt((diff * diff).sum(axis=2)).min(axis=1))
    return out
