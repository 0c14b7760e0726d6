"""Plane geometry shared by the world, the sensors, the task and the controllers.

Angles are in radians; :func:`wrap_angle` maps to (-pi, pi].
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """Wrap a scalar angle to (-pi, pi] (rad)."""
    if -math.pi < angle <= math.pi:
        return angle
    wrapped = math.fmod(angle + math.pi, TWO_PI)
    if wrapped <= 0.0:
        wrapped += TWO_PI
    return wrapped - math.pi


def wrap_angle_array(angle: np.ndarray) -> np.ndarray:
    """Wrap an array of angles to (-pi, pi] (rad), elementwise."""
    a = np.asarray(angle, dtype=float)
    inside = (a > -math.pi) & (a <= math.pi)
    return np.where(inside, a, math.pi - np.mod(math.pi - a, TWO_PI))


def portable_atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """atan2(y, x) elementwise with the C library's ``atan2`` (rad), the same bits on every CPU.

    numpy's ``arctan2`` (and ``arctan``, ``exp``, ``log``, ``power``) runs other kernels on an
    AVX-512 CPU than on an AVX2 one, and they round differently in the last bit; a controller
    that feeds such a bit back into the loop (an iterative solver above all) then drives another
    trajectory from one machine to the next. The scalar libm function is what numpy's AVX2 and
    baseline paths call, so this gives their values everywhere. For the few values a controller
    converts per step; not for large arrays.
    """
    y, x = np.broadcast_arrays(np.asarray(y, dtype=float), np.asarray(x, dtype=float))
    return np.array([math.atan2(a, b) for a, b in zip(y.ravel().tolist(), x.ravel().tolist())], dtype=float).reshape(y.shape)


def portable_arctan(x: np.ndarray) -> np.ndarray:
    """arctan(x) elementwise with the C library's ``atan`` (rad); see :func:`portable_atan2`."""
    x = np.asarray(x, dtype=float)
    return np.array([math.atan(v) for v in x.ravel().tolist()], dtype=float).reshape(x.shape)


def to_frame(x: float, y: float, ox: float, oy: float, otheta: float) -> tuple[float, float]:
    """Coordinates of the world point (x, y) in the frame at (ox, oy) rotated by otheta."""
    dx, dy = x - ox, y - oy
    c, s = math.cos(otheta), math.sin(otheta)
    return c * dx + s * dy, -s * dx + c * dy


def point_segment_distance(px: float, py: float, p: tuple[float, float], q: tuple[float, float]) -> float:
    """Distance from the point (px, py) to the segment pq, in m (pq of nonzero length)."""
    ux, uy = q[0] - p[0], q[1] - p[1]
    t = ((px - p[0]) * ux + (py - p[1]) * uy) / (ux * ux + uy * uy)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(px - (p[0] + t * ux), py - (p[1] + t * uy))


def point_ellipse_distance(
    px: float, py: float, center: tuple[float, float], axes: tuple[float, float], angle: float
) -> float:
    """Exact distance from the point (px, py) to the closed ellipse (h, k, a, b, Omega), in m (0 inside).

    The point is taken to the ellipse's own frame and to its first quadrant; the nearest
    boundary point is then the root of a monotone function of one variable, found by bisection
    to machine precision (D. Eberly, "Distance from a point to an ellipse", 2013).
    """
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = px - center[0], py - center[1]
    lx, ly = abs(c * dx + s * dy), abs(-s * dx + c * dy)
    a, b = float(axes[0]), float(axes[1])
    if a < b:  # the major axis along x
        a, b, lx, ly = b, a, ly, lx
    if (lx / a) ** 2 + (ly / b) ** 2 <= 1.0:
        return 0.0
    if ly == 0.0:  # on the major axis, outside: the nearest point is the vertex (a, 0)
        return lx - a
    if lx == 0.0:  # on the minor axis, outside: the nearest point is the co-vertex (0, b)
        return ly - b
    # The nearest point is (r0 z0 / (t + r0), z1 / (t + 1)) scaled by (b, b), where t > 0 is the
    # root of g(t) = (r0 z0 / (t + r0))^2 + (z1 / (t + 1))^2 - 1, decreasing in t.
    z0, z1 = lx / a, ly / b
    r0 = (a / b) ** 2
    n0 = r0 * z0
    lo, hi = 0.0, math.hypot(n0, z1) - 1.0
    t = hi
    for _ in range(2000):
        t = 0.5 * (lo + hi)
        if t == lo or t == hi:
            break
        g = (n0 / (t + r0)) ** 2 + (z1 / (t + 1.0)) ** 2 - 1.0
        if g > 0.0:
            lo = t
        elif g < 0.0:
            hi = t
        else:
            break
    nx, ny = r0 * lx / (t + r0), ly / (t + 1.0)
    return math.hypot(nx - lx, ny - ly)


ELLIPSE_BISECTION_STEPS = 60
"""Bisection steps of :func:`ellipse_distances`: 60 halve the bracket of the root below 1e-17 of
its width, as exact as the scalar loop of :func:`point_ellipse_distance`."""


def ellipse_distances(points: np.ndarray, ellipses: np.ndarray) -> np.ndarray:
    """(N, n) distances in m from N points (N, 2) to n ellipses (n, 5) = (x, y, a, b, Omega); 0 inside.

    :func:`point_ellipse_distance` over arrays (Eberly, 2013): the same monotone root of one
    variable, by a fixed number of bisection steps.
    """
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
    for _ in range(ELLIPSE_BISECTION_STEPS):
        t = 0.5 * (lo + hi)
        g = (n0 / (t + r0)) ** 2 + (z1 / (t + 1.0)) ** 2 - 1.0
        lo = np.where(g > 0.0, t, lo)
        hi = np.where(g > 0.0, hi, t)
    t = 0.5 * (lo + hi)
    d = np.hypot(r0 * lx / (t + r0) - lx, ly / (t + 1.0) - ly)
    return np.where(inside, 0.0, d)



def points_ellipse_distances(
    points: np.ndarray, center: tuple[float, float], axes: tuple[float, float], angle: float
) -> np.ndarray:
    """(N,) distances in m from N points (N, 2) to one ellipse, 0 inside (:func:`ellipse_distances`)."""
    return ellipse_distances(points, np.array([[center[0], center[1], axes[0], axes[1], angle]]))[:, 0]
