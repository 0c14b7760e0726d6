"""Lidar returns as points, segmented into one cluster per obstacle (paper sec. II-C.1).

A ray that returns less than the sensor's range hit something; its point is
``r (cos phi, sin phi)`` in the vehicle's frame, ``phi`` the ray's angle. Consecutive rays
(in angle, wrapping round the 360 degrees) whose points lie closer than a jump threshold
belong to the same cluster; a ray that returns nothing, or a range jump, starts a new one.

The threshold grows with the range, since neighbouring rays on one surface lie about
``r dphi / cos(incidence)`` apart: ``clip(JUMP_FACTOR r dphi, JUMP_MIN, JUMP_MAX)``. It stays
below the 4 m the layouts keep between any two static obstacles (the generator's
``PASS_GAP``), so points of two obstacles never join; one obstacle split in two (a grazing
ray) is joined again by the tracker, whose gate takes both pieces to the same track.

Walls are told apart by their straightness (:func:`split_walls`): an obstacle next to a wall
can fall into the wall's cluster, and is cut out of it.
"""

from __future__ import annotations

import numpy as np

JUMP_FACTOR = 2.5
"""Threshold between neighbouring points, in units of the ray spacing at their range (r dphi)."""
JUMP_MIN = 0.6
"""Least jump threshold, in m."""
JUMP_MAX = 3.0
"""Largest jump threshold, in m (below the layouts' 4 m gap between obstacles)."""


def scan_points(
    ranges: np.ndarray, angles: np.ndarray, max_range: float, miss_band: float = 1e-3
) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 2), in m in the scan's frame, and ray indices (n,) of the rays that hit something.

    A ray hits when its range is below ``max_range - miss_band`` (m): at least the float32
    rounding of the observation (1 mm), and more where range noise can pull a ray that returned
    nothing below its maximum.
    """
    r = np.asarray(ranges, dtype=float)
    hit = np.flatnonzero(r < max_range - miss_band)
    rr, phi = r[hit], np.asarray(angles, dtype=float)[hit]
    return np.column_stack((rr * np.cos(phi), rr * np.sin(phi))), hit


def jump_threshold(r: np.ndarray | float, ray_spacing: float) -> np.ndarray:
    """Largest distance (m) between two neighbouring points of one cluster, at range ``r`` (m)."""
    return np.clip(JUMP_FACTOR * np.asarray(r, dtype=float) * ray_spacing, JUMP_MIN, JUMP_MAX)


def segment(points: np.ndarray, rays: np.ndarray, n_rays: int) -> list[np.ndarray]:
    """Clusters of a scan: lists of row indices into ``points``, neighbours in angle joined.

    Args:
        points: (n, 2) hit points (m) in ray order, from :func:`scan_points`.
        rays: (n,) their ray indices, increasing.
        n_rays: rays in the full 360-degree scan (the last ray neighbours the first).
    """
    n = len(points)
    if n == 0:
        return []
    spacing = 2.0 * np.pi / n_rays
    r = np.hypot(points[:, 0], points[:, 1])
    nxt = np.roll(np.arange(n), -1)
    gap = np.linalg.norm(points[nxt] - points, axis=1)
    adjacent = (rays[nxt] - rays) % n_rays == 1
    joined = adjacent & (gap <= jump_threshold(np.maximum(r, r[nxt]), spacing))
    if n == 1 or joined.all():
        return [np.arange(n)]
    # Start at a break so that a cluster across the first/last ray stays whole.
    first = int(np.flatnonzero(~joined)[0]) + 1
    clusters: list[np.ndarray] = []
    current: list[int] = []
    for k in range(n):
        i = (first + k) % n
        current.append(i)
        if not joined[i]:
            clusters.append(np.array(current))
            current = []
    if current:
        clusters.append(np.array(current))
    return clusters


WALL_SPAN = 1.0
"""Least span (m) of three consecutive collinear points taken as a wall."""
WALL_TOLERANCE = 0.02
"""Most distance (m) of the middle point from the chord of its neighbours for them to be collinear.

An outline of the layouts' ellipses (b / a >= 0.4, a <= 2.5 m) has a curvature radius of at most
a^2 / b = 6.25 m, so three of its points spanning 1 m lie at least 2 cm off a line (the sagitta
1^2 / (8 x 6.25) m): wall points are told from an obstacle's outline by that test."""


def split_walls(points: np.ndarray, cluster: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """A cluster's obstacle parts (runs of row indices) and its wall points (row indices).

    A point is a wall point when it is one of three consecutive points of the cluster that are
    collinear (:data:`WALL_TOLERANCE`) over more than :data:`WALL_SPAN`; walls are not obstacles
    of the MCA (the map sensor reports none either). The rest of the cluster splits where wall
    points were taken out.
    """
    n = len(cluster)
    wall = np.zeros(n, dtype=bool)
    if n >= 3:
        p = points[cluster]
        a, m, b = p[:-2], p[1:-1], p[2:]
        chord = b - a
        span = np.hypot(chord[:, 0], chord[:, 1])
        off = np.abs(chord[:, 0] * (m - a)[:, 1] - chord[:, 1] * (m - a)[:, 0]) / np.maximum(span, 1e-12)
        line = (span > WALL_SPAN) & (off < WALL_TOLERANCE)
        for k in np.flatnonzero(line):
            wall[k : k + 3] = True
    parts: list[np.ndarray] = []
    run: list[int] = []
    for idx, is_wall in zip(cluster.tolist(), wall.tolist()):
        if is_wall:
            if run:
                parts.append(np.array(run))
            run = []
        else:
            run.append(idx)
    if run:
        parts.append(np.array(run))
    return parts, cluster[wall]
