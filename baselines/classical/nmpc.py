"""Nonlinear model predictive control on the tricycle model, solved with CasADi's Opti and IPOPT.

At every control step, in the ego frame of the observation (vehicle at the origin heading
along +x, the frame frozen for the whole plan), one optimal control problem over ``horizon``
steps of ``step`` seconds (multiple shooting) is solved:

- **Model** (:func:`model_step`): the exact solution of eq. 6 for inputs (v_k, gamma_k) held
  over a step, the circular arc of curvature tan(gamma) / l_b (eq. 7), as
  :func:`mca_gym.simulator.vehicle.integrate_arc` computes it, with the chord's sinc written as
  its series (smooth at gamma = 0; the truncation error is below 1e-9 m over the vehicle's range).
- **Actuator limits**: v in [v_min, v_max], |gamma| <= gamma_max, and the rates: the first input
  lies within one control period T_s of the measured (v, gamma) (what the actuators reach before
  the next decision), each later one within one ``step`` of the previous,
  |dv| <= a_max dt and |dgamma| <= gammadot_max dt.
- **Obstacles** (:func:`ellipse_constraint`): every state of the plan stays outside each
  observed ellipse grown by the vehicle's circle R_R + ``margin``. The grown ellipse is the outer
  ellipse of the Minkowski sum of the ellipse and that disc (Kurzhanski & Valyi 1997),
  semi-axes A^2 = (1 + 1/p) a^2 + (1 + p) r^2 and B^2 = (1 + 1/p) b^2 + (1 + p) r^2 with
  p = max(a, b) / r, exact along the major axis (:func:`grown_axes`): the plain (a + r, b + r)
  ellipse cuts the corners of that sum. A moving ellipse is predicted at constant velocity (the
  observation's vx, vy). The ``n_wall_points`` lidar returns nearest the vehicle that lie
  farther than ``lidar_match`` from every ellipse (walls) are discs of radius 0 grown the same
  way. Each step's constraints share one slack s_k >= 0, weighed by ``w_slack`` (L1): a plan
  that starts inside a margin still has a solution, and it leaves the margin as fast as it can.
- **Reference** (:func:`reference_path`): the polyline from the vehicle through the current and
  next waypoints (continued along the next waypoint's heading theta_T, or ending at the final
  waypoint), walked with the speed profile min(v_max, sqrt(v_T^2 + 2 a_max d)) toward each
  waypoint's v_T (:func:`~baselines.classical.speed.reference_speed`), starting from the
  measured speed and accelerating at most at a_max.
- **Cost** (:func:`plan_cost`): ``w_position`` |p_k - r_k|^2 + ``w_speed`` (v_k - v_ref,k)^2 +
  ``w_steering`` gamma_k^2 + ``w_steering_rate`` (dgamma / dt)^2 + ``w_accel`` (dv / dt)^2 over
  the horizon (the rates from the measured inputs for k = 0, over T_s), plus ``w_terminal``
  |p_N - r_N|^2 and the slacks.

The solver is warm-started from the previous solution shifted by T_s (inputs interpolated, the
states rolled out again from the origin of the new frame). When IPOPT fails (an error status
other than "acceptable", or a plan outside the constraints by more than the solver's tolerance), the
previous plan, shifted, is kept and its input at the current time commanded (braking when it
runs out); :attr:`MPCSolver.last` says so (``fallback``). Its weakness is the reference's: a
time-indexed path through an obstacle pulls the plan around it only as far as the horizon
sees, and IPOPT returns a local optimum (one side of an obstacle, chosen by the warm start).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, fields
from typing import Any

import casadi as ca
import numpy as np

from baselines.classical.clearance import ellipse_distances
from baselines.classical.policy import ClassicalPolicy
from baselines.classical.speed import reference_speed
from baselines.classical.view import EgoView, decode
from mca_gym.simulator.vehicle import VehicleParams
from mca_gym.validation import check_integer, check_number

#: Where unused obstacle slots are put (ego frame, m): far enough never to bind.
FAR = 1.0e4
#: IPOPT statuses whose solution is used.
ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class MPCConfig:
    """Parameters of the MPC (chosen on the ``validation`` layouts only; see each field)."""

    horizon: int = 12
    """N, steps of the plan."""
    step: float = 0.2
    """dt in s of a plan step (2 T_s): N dt = 2.4 s, 4.8 m at v_max, beyond the 2 m braking
    distance v_max^2 / (2 a_max)."""
    margin: float = 0.6
    """Clearance in m added to R_R around every obstacle: the plan keeps to it, so it must exceed
    the env's 0.5 m safety margin. On the first 14 validation layouts of MCAWaypoint-v0, 0.3
    gave a least clearance of 0.29 m (inside that margin), 0.6 one of 0.60 m, both 100% success."""
    detour_push: float = 1.1
    """Reference points inside a grown obstacle are moved out to this multiple of its boundary
    (:func:`detour`)."""
    n_wall_points: int = 8
    """Lidar returns (walls) constrained, nearest first."""
    lidar_match: float = 0.5
    """A lidar return closer than this (m) to an observed ellipse is that ellipse, not a wall."""
    w_position: float = 1.0
    """Weight of |p_k - r_k|^2 (1/m^2)."""
    w_terminal: float = 2.0
    """Weight of |p_N - r_N|^2 (1/m^2)."""
    w_speed: float = 0.5
    """Weight of (v_k - v_ref,k)^2 (s^2/m^2)."""
    w_steering: float = 0.1
    """Weight of gamma_k^2 (1/rad^2)."""
    w_steering_rate: float = 6.0
    """Weight of (dgamma/dt)^2 (s^2/rad^2). On the same 14 layouts, 2.0 (with margin 0.3 and a
    radial :func:`detour`, both changed since) gave a mean RMS steering rate of 0.22 rad/s,
    6.0 (with the defaults) 0.15 rad/s."""
    w_accel: float = 0.2
    """Weight of (dv/dt)^2 (s^4/m^2)."""
    w_slack: float = 1000.0
    """Weight of each step's obstacle slack (L1)."""
    stall_speed: float = 0.3
    """A reference slower than this on average (m/s) never counts as stalled (the final stop)."""
    stall_ratio: float = 0.5
    """A plan whose mean speed is below this share of the reference's has stalled (stopped in
    front of an obstacle, where the steering has no effect at v = 0): it is solved again from
    a swerve to either side and the cheaper plan kept."""
    max_iter: int = 40
    """IPOPT iteration limit (an iteration count, not a time: the runs stay deterministic)."""
    tol: float = 1e-4
    """IPOPT's tolerance."""

    def __post_init__(self) -> None:
        check_integer(self.horizon, "MPCConfig.horizon", 1, 200)
        check_integer(self.n_wall_points, "MPCConfig.n_wall_points", 0, 360)
        check_integer(self.max_iter, "MPCConfig.max_iter", 1, 10_000)
        check_number(self.step, "MPCConfig.step", 0.0, 10.0, low_open=True)
        check_number(self.tol, "MPCConfig.tol", 0.0, 1.0, low_open=True)
        for f in fields(self):
            if f.name in ("margin", "lidar_match", "stall_speed", "stall_ratio", "detour_push") or f.name.startswith("w_"):
                check_number(getattr(self, f.name), f"MPCConfig.{f.name}", 0.0)


# ----------------------------------------------------------------------------- model


def model_step(x: Any, y: Any, theta: Any, v: Any, gamma: Any, wheelbase: float, dt: float) -> tuple[Any, Any, Any]:
    """Pose after ``dt`` s at constant (v, gamma): the arc of eq. 6, for floats or CasADi symbols.

    The chord of an arc of heading change d_theta is v dt sinc(d_theta / 2), along
    theta + d_theta / 2; sinc(h) = 1 - h^2/6 + h^4/120 - h^6/5040 (|h| <= 0.5 over a 1 s step of
    the default vehicle: error below 4e-8 of the chord).
    """
    d_theta = v * ca.tan(gamma) / wheelbase * dt
    half = 0.5 * d_theta
    h2 = half * half
    chord = v * dt * (1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0)))
    mid = theta + half
    return x + chord * ca.cos(mid), y + chord * ca.sin(mid), theta + d_theta


# ----------------------------------------------------------------------------- obstacles


def grown_axes(a: np.ndarray, b: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Semi-axes (A, B) of the outer ellipse of an ellipse (a, b) grown by a disc of radius r.

    A^2 = (1 + 1/p) a^2 + (1 + p) r^2, B^2 likewise with b, p = max(a, b) / r (Kurzhanski &
    Valyi's outer ellipse of the Minkowski sum, which holds for every p > 0; this p makes
    A = a + r, exact along the major axis); a disc (a = b = 0) gives A = B = r.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    big = np.maximum(a, b)
    p = big / r
    inv = np.where(big > 0.0, r / np.maximum(big, 1e-300), 0.0)  # 1 / p; a disc has a = b = 0
    return np.sqrt((1.0 + inv) * a * a + (1.0 + p) * r * r), np.sqrt((1.0 + inv) * b * b + (1.0 + p) * r * r)


def ellipse_constraint(x: Any, y: Any, h: Any, k: Any, big_a: Any, big_b: Any, cos_om: Any, sin_om: Any) -> Any:
    """((x')/A)^2 + ((y')/B)^2 - 1 for (x', y') = (x, y) in the frame of the ellipse (h, k, Omega):
    >= 0 outside the ellipse of semi-axes (A, B), for floats or CasADi symbols."""
    dx, dy = x - h, y - k
    u = (cos_om * dx + sin_om * dy) / big_a
    w = (-sin_om * dx + cos_om * dy) / big_b
    return u * u + w * w - 1.0


def obstacle_rows(view: EgoView, params: VehicleParams, config: MPCConfig, slots: int) -> np.ndarray:
    """(slots, 8) rows (h, k, vx, vy, A, B, cos Omega, sin Omega): the grown ellipses, then the
    nearest wall returns, then far padding."""
    r = params.radius + config.margin
    rows = np.zeros((slots, 8))
    rows[:, 0], rows[:, 4], rows[:, 5], rows[:, 6] = FAR, 1.0, 1.0, 1.0
    ell = view.ellipses
    n = 0
    if len(ell):
        big_a, big_b = grown_axes(ell[:, 2], ell[:, 3], r)
        velocities = view.ellipse_velocities if len(view.ellipse_velocities) else np.zeros((len(ell), 2))
        block = np.column_stack([ell[:, 0], ell[:, 1], velocities, big_a, big_b, np.cos(ell[:, 4]), np.sin(ell[:, 4])])
        n = min(len(block), slots)
        rows[:n] = block[:n]
    pts = view.lidar_points
    if config.n_wall_points and len(pts) and n < slots:
        if len(ell):
            pts = pts[ellipse_distances(pts, ell).min(axis=1) > config.lidar_match]
        pts = pts[np.argsort(np.hypot(pts[:, 0], pts[:, 1]), kind="stable")][: min(config.n_wall_points, slots - n)]
        m = len(pts)
        rows[n : n + m] = np.column_stack([pts, np.zeros((m, 2)), np.full((m, 2), r), np.ones(m), np.zeros(m)])
    return rows


# ----------------------------------------------------------------------------- reference


def _polyline(view: EgoView, reach: float) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Vertices of the reference polyline and the (arc length, v_T) of each waypoint on it."""
    wx, wy, _, wv = view.waypoint
    nx, ny, nth, nv = view.next_waypoint
    pts = [(0.0, 0.0), (wx, wy)]
    limits = [(math.hypot(wx, wy), wv)]
    final = view.is_final or wv == 0.0
    if not final and math.hypot(nx - wx, ny - wy) > 1e-9:
        pts.append((nx, ny))
        limits.append((limits[0][0] + math.hypot(nx - wx, ny - wy), nv))
        final = nv == 0.0
    if not final:
        hx, hy = pts[-1]
        pts.append((hx + reach * math.cos(nth), hy + reach * math.sin(nth)))
    return np.array(pts), limits


def _point_at(pts: np.ndarray, s: float) -> tuple[float, float]:
    seg = np.diff(pts, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    for (x0, y0), (dx, dy), length in zip(pts[:-1], seg, lengths):
        if s <= length and length > 0.0:
            return x0 + dx * s / length, y0 + dy * s / length
        s -= length
    return float(pts[-1, 0]), float(pts[-1, 1])


def reference_path(view: EgoView, params: VehicleParams, config: MPCConfig) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) reference points r_1..r_N and (N,) speeds v_ref along the waypoint polyline.

    The point moves from the vehicle at speed min(v + a_max t, profile), the profile being the
    fastest speed that still slows to each waypoint's v_T by it (the polyline ends at the final
    waypoint, where v_T = 0).
    """
    dt = config.step
    pts, limits = _polyline(view, reach=params.v_max * dt * config.horizon + 1.0)
    seg = np.diff(pts, axis=0)
    total = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
    s, v = 0.0, max(view.speed, 0.0)
    ref, speeds = np.zeros((config.horizon, 2)), np.zeros(config.horizon)
    for k in range(config.horizon):
        profile = min(
            [reference_speed(at - s, v_t, params) for at, v_t in limits if at >= s] or [params.v_max]
        )
        v = min(v + params.accel_max * dt, profile, params.v_max)
        s = min(s + v * dt, total)
        ref[k] = _point_at(pts, s)
        speeds[k] = v
    return ref, speeds


def detour(ref: np.ndarray, rows: np.ndarray, step: float, push: float) -> np.ndarray:
    """The (N, 2) reference points moved sideways out of the grown obstacles (:func:`obstacle_rows`).

    A point r_k inside an obstacle (at its predicted place at t_k = (k + 1) step) is moved along
    the normal of the reference's direction there (r_k - r_(k-1), r_0 the vehicle), away from the
    side of the obstacle's centre, to ``push`` times the grown boundary: the reference goes
    round the obstacle on the side where the polyline passes it, at the same progress. A
    time-indexed reference straight through an obstacle makes braking cheaper than any detour
    the horizon sees, and one moved radially piles up on the obstacle's near face: both stop
    the vehicle in front of it.
    """
    ref = np.asarray(ref, dtype=float)
    out = ref.copy()
    steps = np.diff(np.vstack([np.zeros((1, 2)), ref]), axis=0)
    for k in range(len(out)):
        t = (k + 1) * step
        dx, dy = steps[k] if np.hypot(*steps[k]) > 1e-9 else (1.0, 0.0)
        norm = math.hypot(dx, dy)
        nx, ny = -dy / norm, dx / norm  # left of the reference's direction
        for h, kk, vx, vy, big_a, big_b, co, si in rows.tolist():
            cx, cy = h + vx * t, kk + vy * t
            px, py = out[k, 0] - cx, out[k, 1] - cy
            u0, w0 = (co * px + si * py) / big_a, (-si * px + co * py) / big_b
            c = u0 * u0 + w0 * w0 - push * push
            if c >= 0.0:
                continue
            side = 1.0 if nx * px + ny * py >= 0.0 else -1.0  # away from the centre
            nu, nw = side * (co * nx + si * ny) / big_a, side * (-si * nx + co * ny) / big_b
            a, b = nu * nu + nw * nw, 2.0 * (u0 * nu + w0 * nw)
            lam = (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
            out[k] = (out[k, 0] + lam * side * nx, out[k, 1] + lam * side * ny)
    return out


# ----------------------------------------------------------------------------- cost


def plan_cost(
    xy: Any, v: Any, gamma: Any, ref: Any, v_ref: Any, v0: Any, gamma0: Any,
    config: MPCConfig, control_period: float,
) -> Any:
    """The cost of one plan (module docstring), for numbers or CasADi symbols, slacks excluded.

    ``xy`` holds the N states after each step (N rows of (x, y)), ``v`` and ``gamma`` the N
    inputs, ``ref`` and ``v_ref`` the reference; (v0, gamma0) are the measured inputs.
    """
    n = config.horizon
    cost = 0.0
    prev_v, prev_g, period = v0, gamma0, control_period
    for k in range(n):
        ex, ey = xy[k][0] - ref[k][0], xy[k][1] - ref[k][1]
        w = config.w_position + (config.w_terminal if k == n - 1 else 0.0)
        dv, dg = (v[k] - prev_v) / period, (gamma[k] - prev_g) / period
        cost = cost + w * (ex * ex + ey * ey) + config.w_speed * (v[k] - v_ref[k]) ** 2
        cost = cost + config.w_steering * gamma[k] ** 2 + config.w_steering_rate * dg * dg + config.w_accel * dv * dv
        prev_v, prev_g, period = v[k], gamma[k], config.step
    return cost


# ----------------------------------------------------------------------------- solver


@functools.lru_cache(maxsize=8)
def build_problem(params: VehicleParams, config: MPCConfig, control_period: float, slots: int) -> ca.Function:
    """The optimal control problem as one CasADi function (Opti, SX through ``expand``, IPOPT).

    ``mpc(meas, ref, v_ref, obs, x0, u0, s0) -> (u, x, s, cost)``: measured (v, gamma) (2,), the
    reference points (2, N) and speeds (N,), the obstacle rows of :func:`obstacle_rows`
    transposed (8, slots), and the initial guesses of the states (3, N), inputs (2, N) and
    slacks (N,). Built once per process for each set of arguments.
    """
    p, c, n = params, config, config.horizon
    opti = ca.Opti()
    X = opti.variable(3, n)  # states after each step
    U = opti.variable(2, n)  # (v, gamma) held over each step
    S = opti.variable(n)  # obstacle slack of each step
    meas, ref, v_ref, obs = opti.parameter(2), opti.parameter(2, n), opti.parameter(n), opti.parameter(8, slots)
    pose = (0.0, 0.0, 0.0)
    for k in range(n):
        opti.subject_to(X[:, k] == ca.vertcat(*model_step(*pose, U[0, k], U[1, k], p.wheelbase, c.step)))
        pose = (X[0, k], X[1, k], X[2, k])
    opti.subject_to(opti.bounded(p.v_min, U[0, :], p.v_max))
    opti.subject_to(opti.bounded(-p.gamma_max, U[1, :], p.gamma_max))
    for row, limit in ((0, p.accel_max), (1, p.steer_rate_max)):
        opti.subject_to(opti.bounded(-limit * control_period, U[row, 0] - meas[row], limit * control_period))
        if n > 1:
            opti.subject_to(opti.bounded(-limit * c.step, U[row, 1:] - U[row, :-1], limit * c.step))
    opti.subject_to(S >= 0)
    for k in range(n):
        t = (k + 1) * c.step
        for j in range(slots):
            h, kk, vx, vy, big_a, big_b, co, si = (obs[i, j] for i in range(8))
            opti.subject_to(ellipse_constraint(X[0, k], X[1, k], h + vx * t, kk + vy * t, big_a, big_b, co, si) >= -S[k])
    cost = plan_cost(
        [(X[0, k], X[1, k]) for k in range(n)], [U[0, k] for k in range(n)], [U[1, k] for k in range(n)],
        [(ref[0, k], ref[1, k]) for k in range(n)], [v_ref[k] for k in range(n)], meas[0], meas[1], c, control_period,
    )
    total = cost + c.w_slack * ca.sum1(S)
    opti.minimize(total)
    ipopt = {"print_level": 0, "sb": "yes", "max_iter": c.max_iter, "tol": c.tol, "mu_init": 1e-2,
             "acceptable_tol": 10 * c.tol, "acceptable_iter": 3}
    opti.solver("ipopt", {"expand": True, "print_time": 0, "error_on_fail": False}, ipopt)
    return opti.to_function(
        "mpc", [meas, ref, v_ref, obs, X, U, S], [U, X, S, total],
        ["meas", "ref", "v_ref", "obs", "x0", "u0", "s0"], ["u", "x", "s", "cost"],
    )


@dataclass
class SolveInfo:
    """What the last :meth:`MPCSolver.command` did."""

    status: str = ""
    """IPOPT's return status ("" before the first solve)."""
    iterations: int = 0
    solve_time: float = 0.0
    """CPU time of this process over the step's solves, in s (reported, never used by the
    controller; CPU time, not wall time, so that a shared machine's waits are not counted)."""
    fallback: bool = False
    """True when the previous plan, shifted, was used instead of this solve."""
    solves: int = 0
    """IPOPT solves made (1, or 3 when the first stalled or failed)."""


class MPCSolver:
    """One vehicle's MPC: the problem of :func:`build_problem` and the plan it keeps between steps."""

    def __init__(self, params: VehicleParams, config: MPCConfig, control_period: float, slots: int) -> None:
        self.params, self.config, self.control_period, self.slots = params, config, float(control_period), int(slots)
        self.function = build_problem(params, config, self.control_period, self.slots)
        self.plan: np.ndarray | None = None
        """(N, 2) inputs (v, gamma) of the plan in use; None before the first."""
        self.age = 0.0
        """Time in s since :attr:`plan` was computed."""
        self.last = SolveInfo()
        self.fallbacks = 0
        """How many commands came from a shifted plan (or a brake) since the last reset."""

    def reset(self) -> None:
        """Forget the plan (a new episode)."""
        self.plan, self.age, self.fallbacks, self.last = None, 0.0, 0, SolveInfo()

    def rollout(self, u: np.ndarray) -> np.ndarray:
        """(N, 3) states the (N, 2) inputs give from the origin."""
        x = np.zeros((len(u), 3))
        pose = (0.0, 0.0, 0.0)
        for k, (v, gamma) in enumerate(u.tolist()):
            pose = model_step(*pose, v, gamma, self.params.wheelbase, self.config.step)
            x[k] = pose
        return x

    def guesses(self, view: EgoView, v_ref: np.ndarray) -> list[np.ndarray]:
        """Initial inputs (N, 2) to solve from: the plan shifted by its age (without one, the
        measured inputs held), then, used only if that solve stalls, a swerve to either side
        at the reference speed, the steering ramping at its rate limit."""
        n, dt, p = self.config.horizon, self.config.step, self.params
        if self.plan is None:
            first = np.tile([view.speed, view.steering], (n, 1))
        else:
            grid = np.arange(n) * dt
            first = np.column_stack([np.interp(grid + self.age, grid, self.plan[:, i]) for i in range(2)])
        out = [first]
        ramp = p.steer_rate_max * (self.control_period + dt * np.arange(n))
        for side in (1.0, -1.0):
            out.append(np.column_stack([v_ref, np.clip(view.steering + side * ramp, -p.gamma_max, p.gamma_max)]))
        return out

    def solve(self, view: EgoView, u_guess: np.ndarray, ref: np.ndarray, v_ref: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, float, bool, str, int]:
        """(inputs (N, 2), cost, usable, status, iterations) of one IPOPT solve from ``u_guess``."""
        n = self.config.horizon
        u, _, _, cost = self.function(
            [view.speed, view.steering], ref.T, v_ref, obs.T, self.rollout(u_guess).T, u_guess.T, np.zeros(n)
        )
        stats = self.function.stats()
        u = np.array(u).T
        status = str(stats.get("return_status", ""))
        ok = status in ACCEPTED and bool(np.all(np.isfinite(u))) and self.within_limits(u, view)
        return u, float(cost), ok, status, int(stats.get("iter_count", 0))

    def stalled(self, u: np.ndarray, v_ref: np.ndarray) -> bool:
        """Whether a plan stops where the reference moves on (mean speed below ``stall_ratio`` of the reference's)."""
        return float(v_ref.mean()) > self.config.stall_speed and float(u[:, 0].mean()) < self.config.stall_ratio * float(v_ref.mean())

    def command(self, view: EgoView) -> tuple[float, float]:
        """(v, gamma) of the plan at the current time, after solving for this observation."""
        c, p = self.config, self.params
        if self.plan is not None:
            self.age += self.control_period
        ref, v_ref = reference_path(view, p, c)
        obs = obstacle_rows(view, p, c, self.slots)
        ref = detour(ref, obs, c.step, c.detour_push)
        start = time.process_time()
        guesses = self.guesses(view, v_ref)
        best = self.solve(view, guesses[0], ref, v_ref, obs)
        iterations, solves = best[4], 1
        if not best[2] or self.stalled(best[0], v_ref):
            for guess in guesses[1:]:
                other = self.solve(view, guess, ref, v_ref, obs)
                iterations, solves = iterations + other[4], solves + 1
                if other[2] and (not best[2] or other[1] < best[1]):
                    best = other
        u, _, ok, status, _ = best
        self.last = SolveInfo(status, iterations, time.process_time() - start, not ok, solves)
        if ok:
            self.plan, self.age = u, 0.0
        else:
            self.fallbacks += 1
        i = int(self.age / c.step + 1e-9)
        if self.plan is None or i >= c.horizon:
            return p.v_min, view.steering  # no plan left: brake, steering held
        v, gamma = self.plan[i]
        return float(v), float(gamma)

    def within_limits(self, u: np.ndarray, view: EgoView) -> bool:
        """Whether the (N, 2) inputs keep the ranges and the first step's rate limits (to 1e-6)."""
        p, eps = self.params, 1e-6
        reach = np.array([p.accel_max, p.steer_rate_max]) * self.control_period + eps
        first = bool((np.abs(u[0] - [view.speed, view.steering]) <= reach).all())
        ranges = (u[:, 0] >= p.v_min - eps).all() and (u[:, 0] <= p.v_max + eps).all() and (np.abs(u[:, 1]) <= p.gamma_max + eps).all()
        return first and bool(ranges)


class MPCPolicy(ClassicalPolicy):
    """Nonlinear MPC (module docstring) with SB3's ``predict``; one warm-started solver per batch index."""

    @staticmethod
    def default_config(control_period: float) -> MPCConfig:
        return MPCConfig()

    def __init__(self, layout: Any, params: VehicleParams, control_period: float, config: MPCConfig | None = None) -> None:
        super().__init__(layout, params, control_period, config)
        if not isinstance(self.config, MPCConfig):
            raise ValueError(f"MPCPolicy config must be an MPCConfig, got {type(self.config).__name__}")
        self.slots = layout.n_obstacles + self.config.n_wall_points
        self.solvers: list[MPCSolver] = []

    def solver(self, index: int = 0) -> MPCSolver:
        """The solver of batch index ``index`` (made on first use)."""
        while len(self.solvers) <= index:
            self.solvers.append(MPCSolver(self.params, self.config, self.control_period, self.slots))
        return self.solvers[index]

    def command(self, view: EgoView) -> tuple[float, float]:
        return self.solver(0).command(view)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """SB3's predict; an ``episode_start`` flag (one per batch index) forgets that index's plan."""
        views, batched = decode(observation, self.layout)
        starts = np.zeros(len(views), bool) if episode_start is None else np.broadcast_to(np.asarray(episode_start, bool).ravel(), (len(views),))
        actions = np.zeros((len(views), 2), dtype=np.float32)
        for i, view in enumerate(views):
            solver = self.solver(i)
            if starts[i]:
                solver.reset()
            actions[i] = self.to_action(*solver.command(view), view)
        return (actions if batched else actions[0]), state
