"""The range sensor of N vehicles at once: :class:`mca_gym.simulator.sensors.Lidar`'s closed form, batched.

The ray-ellipse (a quadratic in the ellipse's scaled frame) and ray-segment intersections are
the formulas of :mod:`mca_gym.simulator.sensors`, term for term. What is batched is the bookkeeping: the
(vehicle, object) pairs within range are listed once (``np.nonzero``), and each pair is tested
only against the rays inside the angular sector it can occupy, the sector subtended by the
obstacle's bounding circle (radius max(a, b)) or by the part of the wall within range. The
ranges of the (pair, ray) entries are then reduced with ``np.minimum.at``. A ray outside that
sector cannot meet the object, so the culling changes no range.
"""

from __future__ import annotations

import math

import numpy as np

from mca_gym.batched.state import BatchState, ObstacleGeometry, take

SECTOR_MARGIN = 1e-6
"""Angular slack added to each sector, in rad (rays grazing the sector's edge are kept)."""


def _ray_entries(env: np.ndarray, lo: np.ndarray, hi: np.ndarray, theta: np.ndarray, n_rays: int) -> tuple[np.ndarray, np.ndarray]:
    """(pair index, ray index) of every ray of ``env``'s vehicle whose heading lies in [lo, hi] (rad)."""
    step = 2.0 * math.pi / n_rays
    base = theta[env] - math.pi  # heading of ray 0
    k_lo = np.ceil((lo - base) / step - SECTOR_MARGIN / step).astype(np.int64)
    k_hi = np.floor((hi - base) / step + SECTOR_MARGIN / step).astype(np.int64)
    count = np.clip(k_hi - k_lo + 1, 0, n_rays)
    pair = np.repeat(np.arange(len(env)), count)
    first = np.cumsum(count) - count
    ray = (k_lo[pair] + np.arange(len(pair)) - first[pair]) % n_rays
    return pair, ray


def scan(state: BatchState, geo: ObstacleGeometry, relative_angles: np.ndarray, max_range: float) -> np.ndarray:
    """Ranges (m) seen by each vehicle of ``geo.rows``, shape (n, n_rays), each in [0, max_range]."""
    rows = geo.rows
    x, y, theta = state.x[rows], state.y[rows], state.theta[rows]
    n, n_rays = len(x), len(relative_angles)
    angles = relative_angles[None, :] + theta[:, None]
    out = np.full((n, n_rays), max_range)
    flat = out.reshape(-1)
    _ellipses(state, geo, theta, angles, max_range, flat)
    _walls(state, rows, x, y, theta, angles, max_range, flat)
    return out


def _ellipses(state, geo, theta, angles, max_range, flat) -> None:
    n_rays = angles.shape[1]
    rows = geo.rows
    amax = state.amax[rows]
    f = np.flatnonzero(geo.dist - amax < max_range)
    if not len(f):
        return
    env = f // amax.shape[1]
    relx, rely, dist = geo.relx.reshape(-1).take(f), geo.rely.reshape(-1).take(f), geo.dist.reshape(-1).take(f)
    amax = amax.reshape(-1).take(f)
    bearing = np.arctan2(rely, relx)
    with np.errstate(invalid="ignore"):
        half = np.where(dist > amax, np.arcsin(np.minimum(amax / dist, 1.0)), math.pi)
    pair, ray = _ray_entries(env, bearing - half, bearing + half, theta, n_rays)
    if not len(pair):
        return
    a, b = take(state.a, rows, f), take(state.b, rows, f)
    c, s, omega = take(state.ocos, rows, f), take(state.osin, rows, f), take(state.om, rows, f)
    # Ray origin in each ellipse's frame, scaled to the unit circle (as in mca_gym.simulator.sensors).
    ox = -(c * relx + s * rely) / a
    oy = -(-s * relx + c * rely) / b
    qc_pair = ox * ox + oy * oy - 1.0
    e_env = env[pair]
    local = angles.reshape(-1).take(e_env * n_rays + ray) - omega[pair]
    ux = np.cos(local) / a[pair]
    uy = np.sin(local) / b[pair]
    qa = ux * ux + uy * uy
    qb = ox[pair] * ux + oy[pair] * uy
    qc = qc_pair[pair]
    disc = qb * qb - qa * qc
    with np.errstate(invalid="ignore"):
        t = (-qb - np.sqrt(disc)) / qa
    t = np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)
    t = np.where(qc < 0.0, 0.0, t)  # origin inside the ellipse
    np.minimum.at(flat, e_env * n_rays + ray, t)


def _walls(state, rows, x, y, theta, angles, max_range, flat) -> None:
    n_rays = angles.shape[1]
    px = state.wx[rows] - x[:, None]
    py = state.wy[rows] - y[:, None]
    ex, ey = state.ex[rows], state.ey[rows]
    # The part of each segment inside the range circle: u in [u0, u1] of p + u e.
    ee = ex * ex + ey * ey
    pe = px * ex + py * ey
    disc = pe * pe - ee * (px * px + py * py - max_range * max_range)
    env, wall = np.nonzero(disc > 0.0)
    if not len(env):
        return
    px, py, ex, ey = px[env, wall], py[env, wall], ex[env, wall], ey[env, wall]
    ee, pe, root = ee[env, wall], pe[env, wall], np.sqrt(disc[env, wall])
    u0 = np.maximum((-pe - root) / ee, 0.0)
    u1 = np.minimum((-pe + root) / ee, 1.0)
    keep = u0 <= u1
    if not keep.all():
        env, px, py, ex, ey, ee, u0, u1 = (v[keep] for v in (env, px, py, ex, ey, ee, u0, u1))
        if not len(env):
            return
    b0 = np.arctan2(py + u0 * ey, px + u0 * ex)
    b1 = np.arctan2(py + u1 * ey, px + u1 * ex)
    width = np.abs(np.arctan2(np.sin(b1 - b0), np.cos(b1 - b0)))  # a segment subtends less than pi
    lo = np.where(np.sin(b1 - b0) >= 0.0, b0, b1)
    on_line = np.abs(px * ey - py * ex) <= 1e-12 * ee
    width = np.where(on_line, 2.0 * math.pi, width)
    pair, ray = _ray_entries(env, lo, lo + width, theta, n_rays)
    if not len(pair):
        return
    e_env = env[pair]
    ang = angles[e_env, ray]
    dx, dy = np.cos(ang), np.sin(ang)
    px, py, ex, ey = px[pair], py[pair], ex[pair], ey[pair]
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (px * ey - py * ex) / denom
        u = (px * dy - py * dx) / denom
    hit = (np.abs(denom) > 1e-12) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    np.minimum.at(flat, e_env * n_rays + ray, np.where(hit, t, np.inf))
