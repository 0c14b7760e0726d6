"""The flat MCAWaypoint observation of N vehicles at once.

Same fields, order and clipping as :func:`mca_gym.tasks.observation.fill_waypoint_observation` with
the layout of :class:`mca_gym.tasks.observation.ObservationLayout`: ego, waypoint, next waypoint,
is_final, the K nearest obstacle rows (ranked by centre distance minus the larger semi-axis,
ties in index order) with their mask, and the lidar, all in the vehicle's frame.
"""

from __future__ import annotations

import numpy as np

from mca_gym.batched.lidar import scan
from mca_gym.batched.state import BatchState, ObstacleGeometry, take
from mca_gym.tasks.observation import ObservationLayout


def observe(state: BatchState, geo: ObstacleGeometry, layout: ObservationLayout, relative_angles: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Flat float32 observations of the episodes ``geo.rows``, shape (n, layout.size)."""
    sl = layout.slices
    rows = geo.rows
    x, y, theta = state.x[rows], state.y[rows], state.theta[rows]
    n = len(x)
    out = np.zeros((n, layout.size), dtype=np.float32)
    c, s = np.cos(theta), np.sin(theta)
    out[:, sl["ego"].start] = state.v[rows]
    out[:, sl["ego"].start + 1] = state.gamma[rows]
    wp, last = state.wp[rows], state.n_wp[rows] - 1
    slots = state.tx.shape[1]
    for key, offset in (("waypoint", 0), ("next_waypoint", 1)):
        f = np.minimum(wp + offset, last) + np.arange(n) * slots
        dx, dy = take(state.tx, rows, f) - x, take(state.ty, rows, f) - y
        rel = take(state.tth, rows, f) - theta
        k = sl[key].start
        out[:, k] = c * dx + s * dy
        out[:, k + 1] = -s * dx + c * dy
        out[:, k + 2] = np.cos(rel)
        out[:, k + 3] = np.sin(rel)
        out[:, k + 4] = take(state.tv, rows, f)
    out[:, sl["is_final"].start] = wp == last
    _fill_obstacles(out, sl, state, geo, theta, c, s, layout.n_obstacles)
    out[:, sl["lidar"]] = scan(state, geo, relative_angles, layout.max_range)
    np.clip(out, low, high, out=out)
    return out


def _fill_obstacles(out, sl, state, geo, theta, c, s, k) -> None:
    rows = geo.rows
    valid = state.ob_valid[rows]
    n, m = valid.shape
    score = np.where(valid, geo.dist - state.amax[rows], np.inf)
    order = np.argsort(score, axis=1, kind="stable")[:, :k]
    f = (order + (np.arange(n) * m)[:, None]).reshape(-1)
    kk = order.shape[1]
    mask = valid.reshape(-1).take(f).reshape(n, kk)

    def field(arr):
        return take(arr, rows, f).reshape(n, kk)

    relx, rely = geo.relx.reshape(-1).take(f).reshape(n, kk), geo.rely.reshape(-1).take(f).reshape(n, kk)
    vx, vy = field(state.vx), field(state.vy)
    ang = 2.0 * (field(state.om) - theta[:, None])
    c, s = c[:, None], s[:, None]
    start = sl["obstacles"].start
    ob = out[:, start : start + 8 * kk].reshape(n, kk, 8)  # a view: rows of 8 floats
    ob[:, :, 0] = c * relx + s * rely
    ob[:, :, 1] = -s * relx + c * rely
    ob[:, :, 2] = np.cos(ang)
    ob[:, :, 3] = np.sin(ang)
    ob[:, :, 4] = field(state.a)
    ob[:, :, 5] = field(state.b)
    ob[:, :, 6] = c * vx + s * vy
    ob[:, :, 7] = -s * vx + c * vy
    ob *= mask[:, :, None]
    mstart = sl["obstacle_mask"].start
    out[:, mstart : mstart + kk] = mask
