"""Distances from many points to the obstacles seen in one observation, vectorized.

:func:`ellipse_distances` is :func:`mca_gym.simulator.geometry.ellipse_distances`, the exact
point-to-ellipse distance (D. Eberly, "Distance from a point to an ellipse", 2013) over arrays;
:func:`obstacle_clearance` adds the lidar returns, which also see the walls.
"""

from __future__ import annotations

import numpy as np

from mca_gym.simulator.geometry import ellipse_distances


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
