"""Tests of the control law of eq. 8-13 (baselines.mca_analytic.control_law)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.mca_analytic.control_law import (
    Gains,
    RecoveryGains,
    Regularization,
    distance_weight,
    fade_in,
    lyapunov,
    recovery_control,
    regularized_inverse,
    satisfies_condition_9,
    target_reaching_control,
    tracking_errors,
)
from baselines.mca_analytic.selection import WAYPOINT_GAINS
from mca_gym.simulator.vehicle import VehicleParams, integrate_arc, rate_limit

PARAMS = VehicleParams()
L_B = PARAMS.wheelbase
T_S = 0.1


def literal_eq_10_13(pose, target, k: Gains, wheelbase: float) -> tuple[float, float]:
    """Eq. 10-13 transcribed as printed, with 1/r_cT written as inv_r (no regularization)."""
    x, y, th = pose
    xt, yt, tht, vt, inv_r = target
    dx, dy = xt - x, yt - y
    d = math.sqrt(dx * dx + dy * dy)
    e_x = math.cos(th) * dx + math.sin(th) * dy
    e_y = -math.sin(th) * dx + math.cos(th) * dy
    e_th = tht - th
    e_rt = tht - math.atan2(dy, dx)
    s, c = math.sin(e_th), math.cos(e_th)
    c_c = (
        inv_r / c
        + d**2 * k.K_l * math.sin(e_rt) * math.cos(e_rt) * inv_r / (k.K_o * s * c)
        + k.K_theta * math.tan(e_th)
        + (k.K_d * e_y - k.K_l * d * math.sin(e_rt) * c) / (k.K_o * c)
        + k.K_RT * math.sin(e_rt) ** 2 / (s * c)
    )
    v_b = k.K_x * (k.K_d * e_x + k.K_l * d * math.sin(e_rt) * s + k.K_o * s * c_c)
    return vt * c + v_b, math.atan(wheelbase * c_c)


def literal_bounded(pose, target, k: Gains, wheelbase: float, L: float) -> tuple[float, float]:
    """Eq. 12-13 derived from V with the target-line term K_l L^2 log cosh(d_l / L): every
    K_l d_l of the printed law becomes K_l L tanh(d_l / L) (written out here again)."""
    x, y, th = pose
    xt, yt, tht, vt, inv_r = target
    dx, dy = xt - x, yt - y
    d = math.hypot(dx, dy)
    e_x = math.cos(th) * dx + math.sin(th) * dy
    e_y = -math.sin(th) * dx + math.cos(th) * dy
    e_th, e_rt = tht - th, tht - math.atan2(dy, dx)
    s, c = math.sin(e_th), math.cos(e_th)
    sig = L * math.tanh(d * math.sin(e_rt) / L)
    c_c = (
        inv_r / c
        + k.K_l * sig * d * math.cos(e_rt) * inv_r / (k.K_o * s * c)
        + k.K_theta * math.tan(e_th)
        + (k.K_d * e_y - k.K_l * sig * c) / (k.K_o * c)
        + k.K_RT * math.sin(e_rt) ** 2 / (s * c)
    )
    v_b = k.K_x * (k.K_d * e_x + k.K_l * sig * s + k.K_o * s * c_c)
    return vt * c + v_b, math.atan(wheelbase * c_c)


def in_neighbourhood(pose, target, reg: Regularization) -> bool:
    e = tracking_errors(pose, target)
    return (
        abs(math.sin(e.e_theta)) < reg.sin_eps
        or abs(math.cos(e.e_theta)) < reg.cos_eps
        or e.d < reg.d_fade
        or e.d > reg.d_max
    )


# --------------------------------------------------------------------------- errors and eq. 8


def test_tracking_errors_at_a_hand_point():
    # vehicle at (1, 1) heading +y, target at (4, 5) heading +x: (dx, dy) = (3, 4), d = 5
    e = tracking_errors((1.0, 1.0, math.pi / 2), (4.0, 5.0, 0.0))
    assert e.e_x == pytest.approx(4.0)  # forward (+y) component of (3, 4)
    assert e.e_y == pytest.approx(-3.0)  # left (-x) component
    assert e.d == pytest.approx(5.0)
    assert e.e_theta == pytest.approx(-math.pi / 2)
    assert e.e_RT == pytest.approx(-math.atan2(4.0, 3.0))
    assert e.d_l == pytest.approx(-4.0)  # 5 sin(-atan(4/3)) = -5 * 4/5


def test_tracking_errors_wrap_angles():
    e = tracking_errors((0.0, 0.0, -3.0), (-1.0, 0.0, 3.0))
    assert e.e_theta == pytest.approx(6.0 - 2 * math.pi)
    assert e.e_RT == pytest.approx(3.0 - math.pi)  # bearing pi
    assert -math.pi < e.e_theta <= math.pi


def test_lyapunov_eq8_at_a_hand_point():
    # d = 2, e_RT = pi/6, e_theta = pi/3: V = 1/2*4 + 1/2*4*(1/4) + (1 - 1/2) = 3
    pose, target = (0.0, 0.0, 0.0), (math.sqrt(3.0), 1.0, math.pi / 3)
    k = Gains(K_d=1.0, K_l=1.0, K_o=1.0)
    assert lyapunov(pose, target, k) == pytest.approx(3.0)
    assert lyapunov(pose, target, Gains(K_d=2.0, K_l=4.0, K_o=3.0)) == pytest.approx(4.0 + 2.0 + 1.5)


def test_condition_9_boundaries():
    inside = tracking_errors((0.0, 0.0, 0.0), (5.0, 0.0, 1.5))  # e_theta = e_RT = 1.5
    assert satisfies_condition_9(inside)
    on_edge = tracking_errors((0.0, 0.0, 0.0), (0.0, -5.0, 0.0))  # e_RT = pi/2 exactly
    assert not satisfies_condition_9(on_edge)
    behind = tracking_errors((0.0, 0.0, 0.0), (-5.0, 0.0, 0.0))  # e_RT = -pi
    assert not satisfies_condition_9(behind)
    heading = tracking_errors((0.0, 0.0, 0.0), (5.0, 0.0, -1.6))
    assert not satisfies_condition_9(heading)


# --------------------------------------------------------------------------- eq. 10-13


def test_eq_10_13_at_a_hand_point():
    # pose (0,0,0); target at (sqrt3, 1): d = 2, psi = pi/6; theta_T = pi/3 so e_theta = pi/3,
    # e_RT = pi/6, e_x = sqrt3, e_y = 1; v_T = 1, c_T = 1/r_cT = 0.5; K = (1, 1, 1, 0.5, 1, 1).
    # eq. 13: 0.5/(1/2) + 4*1*(1/2)(sqrt3/2)*0.5/((sqrt3/2)(1/2)) + tan(pi/3)
    #         + (1*1 - 1*2*(1/2)(1/2))/(1/2) + (1/4)/((sqrt3/2)(1/2))
    #       = 1 + 2 + sqrt3 + 1 + 1/sqrt3 = 4 + 4/sqrt3
    # eq. 12: 0.5 [sqrt3 + 2(1/2)(sqrt3/2) + (sqrt3/2)(4 + 4/sqrt3)] = 1.75 sqrt3 + 1
    # eq. 10: v = 1 * 1/2 + v_b = 1.5 + 1.75 sqrt3
    k = Gains(K_d=1.0, K_l=1.0, K_o=1.0, K_x=0.5, K_theta=1.0, K_RT=1.0)
    target = (math.sqrt(3.0), 1.0, math.pi / 3, 1.0, 0.5)
    v, gamma = target_reaching_control((0.0, 0.0, 0.0), target, k, L_B)
    c_c = 4.0 + 4.0 / math.sqrt(3.0)
    assert v == pytest.approx(1.5 + 1.75 * math.sqrt(3.0), rel=1e-12)
    assert gamma == pytest.approx(math.atan(L_B * c_c), rel=1e-12)


def _generic_points(rng: np.random.Generator, n: int, reg: Regularization):
    out = []
    while len(out) < n:
        pose = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-4, 4))
        target = (
            rng.uniform(-20, 20),
            rng.uniform(-20, 20),
            rng.uniform(-4, 4),
            rng.uniform(0, 3),
            rng.choice([0.0, rng.uniform(-0.5, 0.5)]),
        )
        if not in_neighbourhood(pose, target, reg):
            out.append((pose, target))
    return out


def test_equals_literal_eq_10_13_outside_the_neighbourhood():
    rng = np.random.default_rng(1)
    reg = Regularization()
    for k in (Gains(), Gains(0.7, 0.3, 2.0, 0.5, 3.0, 0.8)):
        for pose, target in _generic_points(rng, 400, reg):
            v, gamma = target_reaching_control(pose, target, k, L_B, reg)
            v_lit, gamma_lit = literal_eq_10_13(pose, target, k, L_B)
            assert v == pytest.approx(v_lit, rel=1e-9, abs=1e-9)
            assert gamma == pytest.approx(gamma_lit, rel=1e-9, abs=1e-12)


def test_bounded_line_term_equals_its_derivation_and_the_printed_law_near_the_line():
    rng = np.random.default_rng(12)
    reg, k = Regularization(), Gains()
    points = _generic_points(rng, 300, reg)
    for pose, target in points:
        v, gamma = target_reaching_control(pose, target, k, L_B, reg, line_scale=4.0)
        v_lit, gamma_lit = literal_bounded(pose, target, k, L_B, 4.0)
        assert v == pytest.approx(v_lit, rel=1e-9, abs=1e-9)
        assert gamma == pytest.approx(gamma_lit, rel=1e-9, abs=1e-12)
    far = [(p, t) for p, t in points if abs(tracking_errors(p, t).d_l) > 8.0]
    assert len(far) > 30
    changed = [
        abs(target_reaching_control(p, t, k, L_B, reg, 4.0)[1] - literal_eq_10_13(p, t, k, L_B)[1]) for p, t in far
    ]
    assert max(changed) > 0.1  # far from the target line the bound acts
    # within 0.05 m of the target line, L tanh(d_l / L) = d_l to 1e-5 m: the printed law
    pose, target = (0.0, 0.03, 0.4), (10.0, 0.0, 0.0, 1.5, 0.0)
    assert target_reaching_control(pose, target, k, L_B, reg, 4.0) == pytest.approx(
        literal_eq_10_13(pose, target, k, L_B), rel=1e-6
    )


def _cubic(s: float, eps: float) -> float:
    """The documented replacement of 1/s inside |s| < eps, written out again."""
    return 2.0 * s / eps**2 - s**3 / eps**4


def test_regularization_acts_only_inside_its_neighbourhood():
    reg = Regularization(sin_eps=0.2, d_fade=1.0)
    k = Gains()
    pose = (0.0, 0.0, 0.0)
    # target 5 m away at bearing 0.6, so e_RT = e_theta - 0.6 stays away from 0; static target
    for e_theta in (0.25, 0.21, 0.19, 0.05, -0.1, 0.0):
        target = (5.0 * math.cos(0.6), 5.0 * math.sin(0.6), e_theta, 1.0, 0.0)
        v, gamma = target_reaching_control(pose, target, k, L_B, reg)
        s, c, s_rt = math.sin(e_theta), math.cos(e_theta), math.sin(e_theta - 0.6)
        if abs(s) >= reg.sin_eps:
            assert (v, gamma) == pytest.approx(literal_eq_10_13(pose, target, k, L_B), rel=1e-12)
            continue
        # eq. 13 with 1/sin replaced by the cubic in the K_RT term, computed separately
        c_lit = (
            k.K_theta * math.tan(e_theta)
            + (k.K_d * 5.0 * math.sin(0.6) - k.K_l * 5.0 * s_rt * c) / (k.K_o * c)
            + k.K_RT * s_rt**2 * _cubic(s, reg.sin_eps) / c
        )
        assert math.tan(gamma) / L_B == pytest.approx(c_lit, rel=1e-12)
        if s != 0.0:
            assert abs(math.tan(gamma) - math.tan(literal_eq_10_13(pose, target, k, L_B)[1])) > 1e-4
    # the d-fade: below d_fade the K_RT term is scaled by smoothstep(d / d_fade)
    target_far = (1.5 * math.cos(0.9), 1.5 * math.sin(0.9), 0.5, 0.0, 0.0)
    assert target_reaching_control(pose, target_far, k, L_B, reg) == pytest.approx(
        literal_eq_10_13(pose, target_far, k, L_B), rel=1e-12
    )
    target_near = (0.5 * math.cos(0.9), 0.5 * math.sin(0.9), 0.5, 0.0, 0.0)
    _, g_reg = target_reaching_control(pose, target_near, k, L_B, reg)
    _, g_lit = literal_eq_10_13(pose, target_near, k, L_B)
    # eq. 13 with the K_RT term times fade(0.5) = 0.5
    c_expected = math.tan(g_lit) / L_B - 0.5 * k.K_RT * math.sin(-0.4) ** 2 / (math.sin(0.5) * math.cos(0.5))
    assert math.tan(g_reg) / L_B == pytest.approx(c_expected, rel=1e-12)


def test_regularized_inverse_is_1_over_s_outside_and_smooth_odd_bounded_inside():
    eps = 0.2
    for s in (0.2, -0.2, 0.5, -0.9, 1.0):
        assert regularized_inverse(s, eps) == 1.0 / s
    assert regularized_inverse(0.0, eps) == 0.0
    s = np.linspace(-eps, eps, 2001)[1:-1]
    f = np.array([regularized_inverse(x, eps) for x in s])
    assert np.allclose(f, -f[::-1])  # odd
    assert np.all(s * f >= 0.0) and np.all(s * f <= 1.0 + 1e-12)
    assert np.max(np.abs(f)) < 1.09 / eps  # max (4/3) sqrt(2/3) / eps = 1.0887 / eps
    h = 1e-7  # C^1 at |s| = eps: value 1/eps and slope -1/eps^2 from inside
    assert regularized_inverse(eps - h, eps) == pytest.approx(1.0 / eps, rel=1e-5)
    slope = (regularized_inverse(eps - h, eps) - regularized_inverse(eps - 2 * h, eps)) / h
    assert slope == pytest.approx(-1.0 / eps**2, rel=1e-4)


def test_fade_in_smoothstep():
    assert fade_in(0.0, 1.0) == 0.0
    assert fade_in(0.5, 1.0) == pytest.approx(0.5)
    assert fade_in(0.25, 2.0) == pytest.approx(3 * 0.125**2 - 2 * 0.125**3)
    assert fade_in(1.0, 1.0) == 1.0 and fade_in(7.0, 1.0) == 1.0
    values = [fade_in(x, 1.0) for x in np.linspace(0, 1, 101)]
    assert np.all(np.diff(values) >= 0.0)


def test_finite_for_100000_random_and_singular_inputs():
    rng = np.random.default_rng(7)
    n = 100_000
    pose = rng.uniform(-50, 50, (n, 3))
    tgt = np.column_stack(
        [rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), rng.uniform(-10, 10, n),
         rng.uniform(-3, 3, n), rng.uniform(-2, 2, n)]
    )
    # singular families: e_theta = 0 exactly; e_theta = +-pi/2 and pi; d = 0; target behind;
    # d = 1e9; mixed with huge angles
    m = n // 8
    tgt[:m, 2] = pose[:m, 2]
    tgt[m : 2 * m, 2] = pose[m : 2 * m, 2] + rng.choice([np.pi / 2, -np.pi / 2, np.pi], m)
    tgt[2 * m : 3 * m, :2] = pose[2 * m : 3 * m, :2]
    back = slice(3 * m, 4 * m)
    tgt[back, 0] = pose[back, 0] - 3.0 * np.cos(pose[back, 2])
    tgt[back, 1] = pose[back, 1] - 3.0 * np.sin(pose[back, 2])
    tgt[4 * m : 5 * m, :2] = pose[4 * m : 5 * m, :2] + 1e9
    tgt[5 * m : 6 * m, 2] = pose[5 * m : 6 * m, 2] + 1e-14
    pose[6 * m : 7 * m, 2] *= 1e6
    k = Gains()
    out = np.array([target_reaching_control(p, t, k, L_B) for p, t in zip(pose.tolist(), tgt.tolist())])
    assert np.all(np.isfinite(out))
    assert np.all(np.abs(out[:, 1]) <= math.pi / 2)


# --------------------------------------------------------------------------- Lyapunov decrease


def _v_along_closed_loop(
    start, vt: float, dt: float, duration: float, line_scale: float = math.inf,
    distance_scale: float = math.inf, k: Gains = Gains(),
):
    """V of eq. 8 along the unsaturated closed loop (eq. 6 integrated exactly per step), the
    target moving at v_T along theta_T = 0 from the origin (v_T = 0: static)."""
    reg = Regularization()
    x, y, th = start
    values, visited_reg = [], False
    for i in range(int(round(duration / dt))):
        target = (vt * i * dt, 0.0, 0.0, vt, 0.0)
        values.append(lyapunov((x, y, th), target, k, line_scale, distance_scale))
        e = tracking_errors((x, y, th), target)
        visited_reg |= abs(math.sin(e.e_theta)) < reg.sin_eps and abs(math.sin(e.e_RT)) > 1e-3
        v, gamma = target_reaching_control((x, y, th), target, k, L_B, reg, line_scale, distance_scale)
        x, y, th = integrate_arc(x, y, th, v, gamma, L_B, dt)
    return np.array(values), visited_reg


STARTS_9 = [(-4.0, 2.0, -0.3), (-2.0, -3.0, 0.9), (-5.0, 1.0, 0.6), (-1.0, 1.5, -1.2)]


@pytest.mark.parametrize("vt", [0.0, 1.0])
def test_lyapunov_non_increasing_along_target_reaching(vt):
    """dV/dt = -K_x P^2 - v_T K_o (K_theta s^2 + K_RT fade s_RT^2 s f(s)) <= 0 (module doc) is a
    continuous-time claim for the unsaturated law, so it is checked with T_s = 1 ms; at the
    real T_s = 0.1 s the zero-order hold lets V rise between samples (checked too)."""
    visited = []
    for start in STARTS_9:
        assert satisfies_condition_9(tracking_errors(start, (0.0, 0.0, 0.0)))
        values, visited_reg = _v_along_closed_loop(start, vt, 1e-3, 6.0)
        assert np.all(np.diff(values) <= 1e-12 * values[:-1])
        assert values[-1] < 0.2 * values[0]
        visited.append(visited_reg)
    assert sum(visited) >= 2  # the regularized branch of eq. 13 was used on the way
    rises = [np.max(np.diff(_v_along_closed_loop(s, vt, T_S, 6.0)[0])) for s in STARTS_9]
    assert max(rises) > 0.0


def test_bounded_lyapunov_by_hand_and_non_increasing_along_target_reaching():
    """V with the K_l L^2 log cosh(d_l / L) term (module doc) decreases along the bounded law's
    closed loop as the printed V along the printed law: here with L = 1 m, below the starts'
    offsets from the target line (up to 3 m), so the bounded part of the term is exercised."""
    # target at (0, -2), theta_T = 0, seen from the origin: d = 2, e_RT = pi/2, d_l = 2, e_theta = 0
    pose, target = (0.0, 0.0, 0.0), (0.0, -2.0, 0.0)
    k = Gains(K_d=1.0, K_l=1.0, K_o=1.0)
    assert lyapunov(pose, target, k, 1.0) == pytest.approx(0.5 * 4.0 + math.log(math.cosh(2.0)))
    assert lyapunov(pose, target, k, 1e6) == pytest.approx(lyapunov(pose, target, k), rel=1e-9)
    far = lyapunov(pose, (0.0, -1e6, 0.0), k, 1.0)  # no overflow: 1/2 d^2 + (|d_l| - log 2) L^2
    assert far == pytest.approx(0.5e12 + 1e6 - math.log(2.0), rel=1e-12)
    for vt in (0.0, 1.0):
        for start in STARTS_9:
            values, _ = _v_along_closed_loop(start, vt, 1e-3, 6.0, line_scale=1.0)
            assert np.all(np.diff(values) <= 1e-12 * values[:-1])
            assert values[-1] < 0.2 * values[0]


@pytest.mark.parametrize("vt", [0.0, 1.0])
def test_lyapunov_with_both_bounded_terms_non_increasing_for_the_waypoint_gains(vt):
    """The MCA's waypoint law (WAYPOINT_GAINS, L_d = 3 m, L = 4 m): V with both log cosh terms
    does not increase along the unsaturated closed loop (T_s = 1 ms), from starts 5-9 m out."""
    for start in [(-6.0, 2.0, -0.3), (-5.0, -3.0, 0.9), (-8.0, 1.0, 0.6), (-4.0, 3.0, -1.0)]:
        values, _ = _v_along_closed_loop(start, vt, 1e-3, 20.0, 4.0, 3.0, WAYPOINT_GAINS)
        assert np.all(np.diff(values) <= 1e-12 * values[:-1])
        assert values[-1] < 0.3 * values[0]


def _leg_with_a_turn(line_scale: float, length: float = 20.0, turn: float = -math.pi / 3):
    """Waypoint (length, 0) with theta_T turned by `turn` (toward the next leg), from the origin
    at 2 m/s along the leg; T_s = 0.1 s, saturation, rate limits and the recovery outside (9).
    Returns (largest |y|: distance from the straight way, d and e_theta at the Y_T crossing,
    whether the state left condition (9))."""
    k, reg = Gains(), Regularization()
    x = y = th = 0.0
    v, gamma = 2.0, 0.0
    target = (length, 0.0, turn, 1.5, 0.0)
    widest, left_9 = 0.0, False
    for _ in range(600):
        if math.cos(turn) * (x - length) + math.sin(turn) * y >= 0.0:
            break
        e = tracking_errors((x, y, th), target)
        v_c, g_c = target_reaching_control((x, y, th), target, k, L_B, reg, line_scale)
        if not satisfies_condition_9(e) or v_c <= 0.0:
            left_9 = True
            v_c, g_c = recovery_control((x, y, th), target, PARAMS)
        v = rate_limit(v, min(max(v_c, 0.0), PARAMS.v_max), PARAMS.accel_max, T_S)
        gamma = rate_limit(gamma, min(max(g_c, -0.5), 0.5), PARAMS.steer_rate_max, T_S)
        x, y, th = integrate_arc(x, y, th, v, gamma, L_B, T_S)
        widest = max(widest, abs(y))
    e = tracking_errors((x, y, th), target)
    return widest, e.d, e.e_theta, left_9


@pytest.mark.parametrize("turn", [-math.pi / 3, math.pi / 3])
def test_bounded_line_term_keeps_the_car_near_its_straight_way(turn):
    """The cause of the corridor wall collisions: 20 m before a waypoint where the route turns by
    60 deg, the printed law heads for the target line (the next leg's backward extension, 17 m
    off) nearly square to it, on the outside of the turn, until it leaves condition (9); the
    bounded term (L = 4 m, the MCAConfig default) keeps within 1 m of the straight way."""
    widest, _, _, left_9 = _leg_with_a_turn(math.inf, turn=turn)
    assert widest > 3.0 and left_9
    widest, d, e_theta, left_9 = _leg_with_a_turn(4.0, turn=turn)
    assert widest < 1.0 and not left_9
    assert d < 0.5 and abs(e_theta) < 0.4  # it still crosses the waypoint close to it


# --------------------------------------------------------------------------- closed loop


def _track(kind: str, start, reg: Regularization = Regularization(), duration: float = 60.0):
    """Closed loop at T_s = 0.1 s with saturation and actuator rate limits; the target moves
    at 1 m/s on the x axis ('line') or counter-clockwise on the circle of radius 10 m."""
    k = Gains()
    x, y, th = start
    v, gamma = 1.0, 0.0
    rows = []
    for i in range(int(round(duration / T_S))):
        t = i * T_S
        if kind == "line":
            target = (t, 0.0, 0.0, 1.0, 0.0)
        else:
            w = 1.0 / 10.0
            target = (10 * math.cos(w * t), 10 * math.sin(w * t), w * t + math.pi / 2, 1.0, 0.1)
        v_c, g_c = target_reaching_control((x, y, th), target, k, L_B, reg)
        v_c = min(max(v_c, PARAMS.v_min), PARAMS.v_max)
        g_c = min(max(g_c, -PARAMS.gamma_max), PARAMS.gamma_max)
        g_new = rate_limit(gamma, g_c, PARAMS.steer_rate_max, T_S)
        v = rate_limit(v, v_c, PARAMS.accel_max, T_S)
        e = tracking_errors((x, y, th), target)
        rows.append((t, e.d, e.e_theta, (g_new - gamma) / T_S))
        gamma = g_new
        x, y, th = integrate_arc(x, y, th, v, gamma, L_B, T_S)
    return np.array(rows)


TRACK_STARTS = {
    "line": [(-4.0, 1.5, 0.2), (-6.0, -3.0, 0.8), (-2.0, 4.0, -0.9), (-8.0, 0.5, 0.0), (-3.0, -1.0, -0.5)],
    "circle": [(10.0, -4.0, 1.8), (13.0, -3.0, 2.2), (7.0, -5.0, 1.0), (10.5, -8.0, 1.57), (12.0, -1.0, 1.2)],
}


@pytest.mark.parametrize("kind", ["line", "circle"])
def test_tracking_a_moving_target_converges_without_chatter(kind):
    for start in TRACK_STARTS[kind]:
        rows = _track(kind, start)
        settled = rows[rows[:, 0] >= 40.0]
        assert np.max(settled[:, 1]) < 0.02  # distance, m
        assert np.max(np.abs(settled[:, 2])) < 0.01  # heading error, rad
        assert np.sqrt(np.mean(settled[:, 3] ** 2)) < 0.01  # steering rate RMS, rad/s


def test_literal_law_chatters_where_the_regularized_one_settles():
    literal = Regularization(sin_eps=1e-9, d_fade=1e-9)
    for kind in ("line", "circle"):
        rows = _track(kind, TRACK_STARTS[kind][0], reg=literal)
        settled = rows[rows[:, 0] >= 40.0]
        assert np.sqrt(np.mean(settled[:, 3] ** 2)) > 0.5  # banging at the 1 rad/s rate limit


def _reach(start, v_t: float, duration: float = 40.0, k: Gains = Gains(), distance_scale: float = math.inf):
    x, y, th = start
    v, gamma = 0.0, 0.0
    for _ in range(int(round(duration / T_S))):
        if v_t > 0.0 and x >= 0.0:
            break  # crossed the waypoint's Y axis (Algorithm 1 would switch here)
        v_c, g_c = target_reaching_control(
            (x, y, th), (0.0, 0.0, 0.0, v_t, 0.0), k, L_B, Regularization(), math.inf, distance_scale
        )
        v = rate_limit(v, min(max(v_c, 0.0), PARAMS.v_max), PARAMS.accel_max, T_S)
        gamma = rate_limit(gamma, min(max(g_c, -0.5), 0.5), PARAMS.steer_rate_max, T_S)
        x, y, th = integrate_arc(x, y, th, v, gamma, L_B, T_S)
    return tracking_errors((x, y, th), (0.0, 0.0, 0.0)), v


WAYPOINT_STARTS = [(-10.0, 2.0, 0.0), (-8.0, -3.0, 0.4), (-12.0, 4.0, -0.5), (-9.0, 0.0, 0.6)]


def test_reaches_a_static_final_target_and_stops():
    for start in WAYPOINT_STARTS:
        e, v = _reach(start, 0.0)
        assert e.d < 0.1 and v < 0.05


def test_waypoint_gains_alone_can_stop_beside_a_static_final_target():
    """With the soft waypoint gains alone the car may reach e_x = 0 (and v = 0) before it has
    closed its lateral offset: it stops up to 0.27 m beside the target. This is why the MCA
    switches to the tracking gains within MCAConfig.final_approach_radius (tests/test_selection.py)."""
    misses = [_reach(start, 0.0, duration=60.0, k=WAYPOINT_GAINS, distance_scale=3.0)[0].d for start in WAYPOINT_STARTS]
    assert max(misses) > 0.2 and min(misses) < 0.1


def test_bounded_distance_term_by_hand():
    """K_d becomes K_d rho(d), rho = L tanh(d/L)/d; V's distance term is K_d L^2 log cosh(d/L)."""
    assert distance_weight(0.0, 3.0) == 1.0 and distance_weight(5.0, math.inf) == 1.0
    assert distance_weight(6.0, 3.0) == pytest.approx(3.0 * math.tanh(2.0) / 6.0, rel=1e-15)
    # pose (0,0,0), target (6, 0) static, theta_T = 0: e_x = 6, e_y = 0, e_theta = e_RT = 0;
    # eq. 12 with K_d rho: v_b = K_x K_d rho e_x = 1 * 1 * (3 tanh 2 / 6) * 6 = 3 tanh 2
    k = Gains(K_d=1.0, K_l=1.0, K_o=1.0, K_x=1.0, K_theta=1.0, K_RT=1.0)
    v, gamma = target_reaching_control((0.0, 0.0, 0.0), (6.0, 0.0, 0.0, 0.0, 0.0), k, L_B, Regularization(), math.inf, 3.0)
    assert v == pytest.approx(3.0 * math.tanh(2.0), rel=1e-12) and gamma == 0.0
    # V: K_d L^2 log cosh(d / L) + K_o (1 - cos e_theta) at (0, 0, 0.5) toward (6, 0, 0)
    expected = 9.0 * math.log(math.cosh(2.0)) + (1.0 - math.cos(0.5))
    pose = (0.0, 0.0, 0.5)
    # the target line is the x axis: d_l = 0
    assert lyapunov(pose, (6.0, 0.0, 0.0), k, distance_scale=3.0) == pytest.approx(expected, rel=1e-12)


def test_crosses_a_waypoint_close_to_it():
    for start in WAYPOINT_STARTS:
        e, _ = _reach(start, 1.5)
        assert e.d < 0.3 and abs(e.e_theta) < 0.3


# --------------------------------------------------------------------------- outside (9)


def test_eq_10_stops_a_car_outside_condition_9_and_recovery_does_not():
    pose, target = (0.0, 0.0, 0.0), (-6.0, 1.0, math.pi, 0.0, 0.0)  # target behind, e_theta = pi
    v, _ = target_reaching_control(pose, target, Gains(), L_B)
    assert v <= 0.0  # saturated at v_min = 0: the car would stand still for ever
    v_r, g_r = recovery_control(pose, target, PARAMS)
    assert v_r == RecoveryGains().speed and g_r == PARAMS.gamma_max  # full lock toward the bearing


def test_recovery_drives_straight_when_the_target_is_inside_the_turning_circle():
    r_min = PARAMS.min_turning_radius
    v, gamma = recovery_control((0.0, 0.0, 0.0), (0.0, 0.8 * r_min, 0.0), PARAMS)
    assert gamma == 0.0 and v > 0.0
    _, gamma_far = recovery_control((0.0, 0.0, 0.0), (0.0, 3.0 * r_min, 0.0), PARAMS)
    assert gamma_far == PARAMS.gamma_max
    _, gamma_moving = recovery_control((0.0, 0.0, 0.0), (0.0, 0.8 * r_min, 0.0), PARAMS, avoid_orbit=False)
    assert gamma_moving == PARAMS.gamma_max
    _, gamma_small = recovery_control((0.0, 0.0, 0.0), (10.0, 1.0, 0.0), PARAMS)
    assert gamma_small == pytest.approx(2.0 * math.atan2(1.0, 10.0))


def test_law_with_recovery_reaches_a_target_behind_the_car():
    k = Gains()
    x, y, th, v, gamma = 0.0, 0.0, 0.0, 0.0, 0.0
    target = (-6.0, 3.0, math.pi, 0.0, 0.0)
    used_recovery = False
    for _ in range(900):
        e = tracking_errors((x, y, th), target)
        if e.d < 0.5:
            break
        v_c, g_c = target_reaching_control((x, y, th), target, k, L_B)
        if not satisfies_condition_9(e) or v_c <= 0.0:
            v_c, g_c = recovery_control((x, y, th), target, PARAMS)
            used_recovery = True
        v = rate_limit(v, min(max(v_c, 0.0), PARAMS.v_max), PARAMS.accel_max, T_S)
        gamma = rate_limit(gamma, min(max(g_c, -0.5), 0.5), PARAMS.steer_rate_max, T_S)
        x, y, th = integrate_arc(x, y, th, v, gamma, L_B, T_S)
    assert used_recovery
    assert tracking_errors((x, y, th), target).d < 0.5


def test_dataclasses_reject_bad_values():
    with pytest.raises(ValueError):
        Gains(K_d=0.0)
    with pytest.raises(ValueError):
        Gains(K_RT=float("nan"))
    with pytest.raises(ValueError):
        Regularization(sin_eps=0.0)
    with pytest.raises(ValueError):
        Regularization(cos_eps=1.0)
    with pytest.raises(ValueError):
        RecoveryGains(speed=-1.0)
