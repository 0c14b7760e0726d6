"""The optional numba backend of the batched core (``MCAWaypointVectorEnv(backend="numba")``).

Two compiled loops over the episodes replace the numpy passes of one step:
:func:`advance_and_update` (eq. 6-7 with the rate limits, moving obstacles, Algorithm 1) and
:func:`sense` (clearance and the flat observation with the lidar). The scalar formulas are
those of the package, compiled as they are: :func:`mca_gym.simulator.vehicle.integrate_arc`,
:func:`mca_gym.simulator.vehicle.rate_limit`; the angle wrap, the ray-ellipse and
ray-segment intersections and the evolute iteration are written term for term as in
:func:`mca_gym.simulator.geometry.wrap_angle_array`, :mod:`mca_gym.simulator.sensors` and :mod:`mca_gym.batched.contacts`. A numpy and a numba run of the
same episodes agree to ~1e-12 (libm rounding), which the parity tests check.

Why: numpy pays a few microseconds per call, and a step is a few hundred calls, which bounds
small batches; compiled loops also skip the obstacles out of range ray by ray.

Cost: importing numba takes ~0.3-1 s; the first use compiles for ~10-20 s and writes numba's
cache beside this module (``__pycache__``), so later processes load the compiled code in well
under a second. numba is not a dependency of the package (``pip install numba``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mca_gym.simulator.geometry import TWO_PI
from mca_gym.simulator.vehicle import integrate_arc, rate_limit

_jit = numba.njit(cache=True, nogil=True)
_arc = _jit(integrate_arc)
_rate = _jit(rate_limit)


@_jit
def _wrap(angle):
    """:func:`mca_gym.simulator.geometry.wrap_angle_array` for one angle (numba has no math.fmod)."""
    if -math.pi < angle <= math.pi:
        return angle
    return math.pi - (math.pi - angle) % TWO_PI


@_jit
def advance_and_update(
    ax, ay, x, y, theta, v, gamma, time, elapsed, wp, n_wp, done, e_dis, e_angle,
    tx, ty, tth, tcos, tsin, cx, cy, vx, vy, any_moving,
    v_min, v_max, gamma_max, accel_max, steer_rate_max, wheelbase, control_period, n_substeps,
    d_before, d_after, switched, success, distance, heading_error, inside,
):  # fmt: skip
    """One control period and Algorithm 1 for every episode, in place (see the module docstring)."""
    dt = control_period / n_substeps
    for i in range(len(x)):
        j = wp[i]
        d_before[i] = math.hypot(tx[i, j] - x[i], ty[i, j] - y[i])
        v_cmd = v_min + 0.5 * (ax[i] + 1.0) * (v_max - v_min)
        g_cmd = ay[i] * gamma_max
        v_cmd = min(max(v_cmd, v_min), v_max)
        g_cmd = min(max(g_cmd, -gamma_max), gamma_max)
        xi, yi, ti, vi, gi = x[i], y[i], theta[i], v[i], gamma[i]
        for _ in range(n_substeps):
            vi = _rate(vi, v_cmd, accel_max, dt)
            gi = _rate(gi, g_cmd, steer_rate_max, dt)
            xi, yi, ti = _arc(xi, yi, ti, vi, gi, wheelbase, dt)
        ti = math.atan2(math.sin(ti), math.cos(ti))
        x[i], y[i], theta[i], v[i], gamma[i] = xi, yi, ti, vi, gi
        time[i] += control_period
        elapsed[i] += 1
        if any_moving:
            for m in range(cx.shape[1]):
                cx[i, m] += vx[i, m] * control_period
                cy[i, m] += vy[i, m] * control_period
        d = math.hypot(tx[i, j] - xi, ty[i, j] - yi)
        d_after[i] = d
        e = _wrap(tth[i, j] - ti)
        x_t = tcos[i, j] * (xi - tx[i, j]) + tsin[i, j] * (yi - ty[i, j])
        near = d <= e_dis[i]
        ins = near and abs(e) <= e_angle[i]
        final = j == n_wp[i] - 1
        succ = (not done[i]) and final and near
        adv = (not done[i]) and (not final) and (ins or x_t >= 0.0)
        if adv:
            wp[i] = j + 1
        if succ:
            done[i] = True
        switched[i] = adv or succ
        success[i] = succ
        distance[i] = d
        heading_error[i] = e
        inside[i] = ins or succ


@_jit
def _ellipse_distance(px, py, a, b, iterations):
    """Signed distance from (px, py), in the ellipse's frame, to its boundary (contacts.point_ellipse_distance)."""
    qx, qy = abs(px), abs(py)
    tx = math.sqrt(0.5)
    ty = tx
    a2b2 = a * a - b * b
    for _ in range(iterations):
        x, y = a * tx, b * ty
        ex = a2b2 * tx**3 / a
        ey = -a2b2 * ty**3 / b
        rx, ry = x - ex, y - ey
        dx, dy = qx - ex, qy - ey
        r = math.hypot(rx, ry)
        q = math.hypot(dx, dy)
        k = r / q if q > 0.0 else 0.0
        tx = min(max((dx * k + ex) / a, 0.0), 1.0)
        ty = min(max((dy * k + ey) / b, 0.0), 1.0)
        t = math.hypot(tx, ty)
        tx, ty = tx / t, ty / t
    dist = math.hypot(qx - a * tx, qy - b * ty)
    return -dist if (qx / a) ** 2 + (qy / b) ** 2 < 1.0 else dist


@_jit
def sense(
    rows, x, y, theta, v, gamma, wp, n_wp, tx, ty, tth, tv,
    cx, cy, a, b, om, vx, vy, ocos, osin, amax, amin, valid, wx, wy, ex, ey,
    rel_angles, max_range, k, radius, cap, iterations, slices, low, high, out_obs, out_clear,
):  # fmt: skip
    """Clearance and flat observation of the episodes ``rows`` into ``out_clear`` and ``out_obs``.

    ``slices`` holds the start of each field: ego, waypoint, next_waypoint, is_final, obstacles,
    obstacle_mask, lidar.
    """
    m_slots, s_slots, n_rays = cx.shape[1], wx.shape[1], len(rel_angles)
    score = np.empty(m_slots)
    order = np.empty(m_slots, dtype=np.int64)
    obs = np.zeros(out_obs.shape[1])
    dxs, dys, angs = np.empty(n_rays), np.empty(n_rays), np.empty(n_rays)
    for r in range(len(rows)):
        i = rows[r]
        xi, yi, ti = x[i], y[i], theta[i]
        c, s = math.cos(ti), math.sin(ti)
        obs[:] = 0.0
        # ---- clearance: walls exactly, then the ellipses that can be nearest
        nearest = np.inf
        for w in range(s_slots):
            rx, ry = xi - wx[i, w], yi - wy[i, w]
            t = min(max((rx * ex[i, w] + ry * ey[i, w]) / (ex[i, w] * ex[i, w] + ey[i, w] * ey[i, w]), 0.0), 1.0)
            nearest = min(nearest, math.hypot(rx - t * ex[i, w], ry - t * ey[i, w]))
        upper = nearest
        for m in range(m_slots):
            upper = min(upper, math.hypot(cx[i, m] - xi, cy[i, m] - yi) - amin[i, m])
        best = upper
        for m in range(m_slots):
            relx, rely = cx[i, m] - xi, cy[i, m] - yi
            dist = math.hypot(relx, rely)
            score[m] = dist - amax[i, m] if valid[i, m] else np.inf
            if dist - amax[i, m] <= upper:
                lx = ocos[i, m] * -relx + osin[i, m] * -rely
                ly = -osin[i, m] * -relx + ocos[i, m] * -rely
                best = min(best, _ellipse_distance(lx, ly, a[i, m], b[i, m], iterations))
        out_clear[r] = min(best - radius, cap)
        # ---- ego and waypoints
        obs[slices[0]] = v[i]
        obs[slices[0] + 1] = gamma[i]
        last = n_wp[i] - 1
        for f in range(2):
            j = min(wp[i] + f, last)
            dx, dy = tx[i, j] - xi, ty[i, j] - yi
            rel = tth[i, j] - ti
            o = slices[1 + f]
            obs[o] = c * dx + s * dy
            obs[o + 1] = -s * dx + c * dy
            obs[o + 2] = math.cos(rel)
            obs[o + 3] = math.sin(rel)
            obs[o + 4] = tv[i, j]
        obs[slices[3]] = 1.0 if wp[i] == last else 0.0
        # ---- the k nearest obstacles (stable: ties keep index order)
        for m in range(m_slots):
            order[m] = m
        for p in range(1, m_slots):
            cur = order[p]
            q = p - 1
            while q >= 0 and score[order[q]] > score[cur]:
                order[q + 1] = order[q]
                q -= 1
            order[q + 1] = cur
        for p in range(min(k, m_slots)):
            m = order[p]
            if not valid[i, m]:
                break
            relx, rely = cx[i, m] - xi, cy[i, m] - yi
            ang = 2.0 * (om[i, m] - ti)
            o = slices[4] + 8 * p
            obs[o] = c * relx + s * rely
            obs[o + 1] = -s * relx + c * rely
            obs[o + 2] = math.cos(ang)
            obs[o + 3] = math.sin(ang)
            obs[o + 4] = a[i, m]
            obs[o + 5] = b[i, m]
            obs[o + 6] = c * vx[i, m] + s * vy[i, m]
            obs[o + 7] = -s * vx[i, m] + c * vy[i, m]
            obs[slices[5] + p] = 1.0
        # ---- lidar (mca_gym.simulator.sensors' formulas; rays that miss a bounding circle are skipped)
        o = slices[6]
        for q in range(n_rays):
            angs[q] = rel_angles[q] + ti
            dxs[q] = math.cos(angs[q])
            dys[q] = math.sin(angs[q])
            obs[o + q] = max_range
        for m in range(m_slots):
            relx, rely = cx[i, m] - xi, cy[i, m] - yi
            dist = math.hypot(relx, rely)
            if not dist - amax[i, m] < max_range:
                continue
            am, bm = a[i, m], b[i, m]
            ox = -(ocos[i, m] * relx + osin[i, m] * rely) / am
            oy = -(-osin[i, m] * relx + ocos[i, m] * rely) / bm
            qc = ox * ox + oy * oy - 1.0
            reach = amax[i, m] * (1.0 + 1e-9) + 1e-12
            for q in range(n_rays):
                if qc < 0.0:
                    obs[o + q] = 0.0
                    continue
                along = relx * dxs[q] + rely * dys[q]
                if along < -reach or abs(relx * dys[q] - rely * dxs[q]) > reach:
                    continue
                local = angs[q] - om[i, m]
                ux = math.cos(local) / am
                uy = math.sin(local) / bm
                qa = ux * ux + uy * uy
                qb = ox * ux + oy * uy
                disc = qb * qb - qa * qc
                if disc >= 0.0:
                    t = (-qb - math.sqrt(disc)) / qa
                    if t >= 0.0 and t < obs[o + q]:
                        obs[o + q] = t
        for w in range(s_slots):
            px, py = wx[i, w] - xi, wy[i, w] - yi
            exw, eyw = ex[i, w], ey[i, w]
            rx, ry = -px, -py
            t = min(max((rx * exw + ry * eyw) / (exw * exw + eyw * eyw), 0.0), 1.0)
            if math.hypot(rx - t * exw, ry - t * eyw) >= max_range:
                continue
            for q in range(n_rays):
                denom = dxs[q] * eyw - dys[q] * exw
                if abs(denom) > 1e-12:
                    t = (px * eyw - py * exw) / denom
                    u = (px * dys[q] - py * dxs[q]) / denom
                    if t >= 0.0 and u >= 0.0 and u <= 1.0 and t < obs[o + q]:
                        obs[o + q] = t
        for f in range(len(obs)):
            out_obs[r, f] = min(max(obs[f], low[f]), high[f])
