"""Metrics on synthetic traces with closed-form answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mca_gym.evaluation import metrics as M
from mca_gym.evaluation.recording import EpisodeTrace

DT = 0.1
LB = 1.28


def make_trace(n: int, dt: float = DT, **fields) -> EpisodeTrace:
    """Trace of n steps: zeros everywhere unless given (state arrays (n+1,), step arrays (n,))."""
    state = {k: fields.pop(k, np.zeros(n + 1)) for k in ("x", "y", "theta", "speed", "steering")}
    defaults = dict(
        time=np.arange(n + 1) * dt,
        target=np.tile([100.0, 0.0, 0.0, 1.0], (n + 1, 1)),
        clearance=np.full(n + 1, 50.0),
        waypoint_index=np.zeros(n + 1, dtype=int),
        action=np.zeros((n, 2)),
        reward=np.zeros(n),
        cost=np.zeros(n),
        collision=np.zeros(n, dtype=bool),
    )
    defaults.update(fields)
    return EpisodeTrace(**state, **defaults)


def arc_trace(n: int, v: float, gamma: float) -> EpisodeTrace:
    """Exact constant-input arc from the origin (circle of radius l_b / tan(gamma))."""
    t = np.arange(n + 1) * DT
    omega = v * math.tan(gamma) / LB
    r = v / omega
    theta = omega * t
    return make_trace(
        n,
        x=r * np.sin(theta),
        y=r * (1.0 - np.cos(theta)),
        theta=theta,
        speed=np.full(n + 1, v),
        steering=np.full(n + 1, gamma),
        action=np.tile([0.3, gamma / 0.5], (n, 1)),
    )


# ----------------------------------------------------------------------------- smoothness


def test_constant_arc_has_zero_rates_jerks_and_path_length_of_chords():
    n, v, gamma = 50, 1.5, 0.3
    trace = arc_trace(n, v, gamma)
    out = M.episode_metrics(trace, DT, LB, safety_margin=0.5)
    for name in (
        "steering_rate_rms_rad_s",
        "longitudinal_jerk_rms_m_s3",
        "lateral_jerk_rms_m_s3",
        "curvature_rate_rms_1_m_s",
    ):
        assert out[name] == 0.0, name
    assert out["action_smoothness"] == pytest.approx(0.0, abs=1e-12)
    # n chords of a circle of radius r, each subtending omega*dt: 2 r sin(omega dt / 2)
    omega = v * math.tan(gamma) / LB
    assert out["path_length_m"] == pytest.approx(n * 2 * (v / omega) * math.sin(omega * DT / 2), rel=1e-12)
    assert M.lateral_acceleration(trace.speed, trace.steering, LB) == pytest.approx(
        np.full(n + 1, v * v * math.tan(gamma) / LB)
    )


def test_sinusoidal_steering_rms_rate():
    amp, f = 0.2, 0.5
    n = 40  # 4 s: two whole periods, so the mean of cos^2 over the samples is exactly 1/2
    t = np.arange(n + 1) * DT
    steering = amp * np.sin(2 * math.pi * f * t)
    rate = M.rms(M.steering_rate(steering, DT))
    # forward differences of a sinusoid: amplitude A (2/dt) sin(pi f dt), RMS over whole periods /sqrt(2)
    discrete = amp * (2.0 / DT) * math.sin(math.pi * f * DT) / math.sqrt(2.0)
    continuous = amp * 2 * math.pi * f / math.sqrt(2.0)
    assert rate == pytest.approx(discrete, rel=1e-12)
    # the discretization factor sinc(f dt) = 0.9959 bounds the gap to the continuous value
    assert rate == pytest.approx(continuous, rel=0.005)
    assert rate < continuous


def test_jerk_and_curvature_rate_closed_forms():
    n, j, alpha, v = 30, 0.4, 0.05, 1.2
    t = np.arange(n + 1) * DT
    # v = j t^2 / 2: the second difference of a quadratic is exact, jerk = j everywhere
    assert M.longitudinal_jerk(0.5 * j * t**2, DT) == pytest.approx(np.full(n - 1, j), rel=1e-9)
    # curvature c = alpha t at constant speed: curvature rate alpha, lateral jerk v^2 alpha
    steering = np.arctan(alpha * t * LB)
    assert M.curvature_rate(steering, LB, DT) == pytest.approx(np.full(n, alpha), rel=1e-9)
    speed = np.full(n + 1, v)
    assert M.lateral_jerk(speed, steering, LB, DT) == pytest.approx(np.full(n, v * v * alpha), rel=1e-9)
    trace = make_trace(n, speed=0.5 * j * t**2, steering=steering)
    out = M.episode_metrics(trace, DT, LB, 0.5)
    assert out["longitudinal_jerk_rms_m_s3"] == pytest.approx(j, rel=1e-9)
    assert out["curvature_rate_rms_1_m_s"] == pytest.approx(alpha, rel=1e-9)


def test_fft_smoothness_hand_values():
    n = 20
    fs = 1.0 / DT
    n_bands = n // 2 + 1  # rfft bands 0..10
    k = np.arange(n)
    # a sinusoid of amplitude 0.5 with 2 cycles in 20 samples: band f = 2 fs / 20 = 1 Hz
    sine = 0.5 * np.sin(2 * math.pi * 2 * k / n)
    assert M.fft_smoothness_per_dim(sine, DT)[0] == pytest.approx(2 / (n_bands * fs) * 0.5 * 1.0, rel=1e-12)
    # alternating +-1: all in the Nyquist band (5 Hz, amplitude 1): Sm = 2/(n fs) * 1 * fs/2 = 1/n
    alternating = (-1.0) ** k
    assert M.fft_smoothness_per_dim(alternating, DT)[0] == pytest.approx(1.0 / n_bands, rel=1e-12)
    # a constant (any level) has only the DC band, f = 0
    assert M.fft_smoothness_per_dim(np.full(n, 0.7), DT)[0] == pytest.approx(0.0, abs=1e-15)
    # per dimension, then averaged
    both = np.column_stack([sine, alternating])
    assert M.fft_smoothness(both, DT) == pytest.approx(0.5 * (0.1 / n_bands + 1.0 / n_bands), rel=1e-12)


def test_fft_smoothness_noisy_beats_smooth():
    rng = np.random.default_rng(3)
    n = 200
    t = np.arange(n) * DT
    smooth = np.column_stack([np.full(n, 0.2), 0.5 * np.sin(2 * math.pi * 0.1 * t)])
    noisy = smooth + rng.uniform(-0.3, 0.3, size=smooth.shape)
    assert M.fft_smoothness(noisy, DT) > 5 * M.fft_smoothness(smooth, DT)


# ----------------------------------------------------------------------------- tracking


def test_target_line_distance_hand_case():
    # target at the origin heading +x: the line is the x axis; (-3, 1) lies 1 m to its left
    assert M.target_line_distance(-3.0, 1.0, 0.0, 0.0, 0.0) == pytest.approx(1.0)
    assert M.target_line_distance(-3.0, -2.0, 0.0, 0.0, 0.0) == pytest.approx(-2.0)
    # target heading +y through (5, 5): the vehicle at (2, -7) is 3 m left of it
    assert M.target_line_distance(2.0, -7.0, 5.0, 5.0, math.pi / 2) == pytest.approx(3.0)
    assert M.target_line_distance(0.0, 0.0, 0.0, 0.0, 1.0) == 0.0
    n = 4
    y = np.array([0.0, 1.0, -1.0, 2.0, -2.0])
    trace = make_trace(n, x=np.full(n + 1, -5.0), y=y, target=np.tile([0.0, 0.0, 0.0, 1.0], (n + 1, 1)))
    # rows 1..N only: RMS of (1, -1, 2, -2) = sqrt(10/4)
    assert M.episode_metrics(trace, DT, LB, 0.5)["target_line_distance_rms_m"] == pytest.approx(math.sqrt(2.5))


def test_switch_errors_mean_max_and_no_switch_convention():
    trace = make_trace(5, switch_errors=[[0.2, -0.3], [0.4, 0.1]], switch_steps=[2, 4])
    out = M.switch_error_metrics(trace)
    assert out == pytest.approx(
        {
            "num_switches": 2.0,
            "switch_distance_mean_m": 0.3,
            "switch_distance_max_m": 0.4,
            "switch_heading_error_mean_rad": 0.2,
            "switch_heading_error_max_rad": 0.3,
        }
    )
    # no switch: the error at the last row against the current waypoint (3, 4, pi/2) from (0, 0, 0)
    none = make_trace(3, target=np.tile([3.0, 4.0, math.pi / 2, 1.0], (4, 1)))
    out = M.switch_error_metrics(none)
    assert out["num_switches"] == 0.0
    assert out["switch_distance_mean_m"] == pytest.approx(5.0)
    assert out["switch_heading_error_max_rad"] == pytest.approx(math.pi / 2)


def test_formation_error_rms_and_worst_half():
    errors = np.array([1.0, 3.0, 2.0, 4.0])
    trace = make_trace(4, formation_error=errors)
    out = M.episode_metrics(trace, DT, LB, 0.5)
    assert out["formation_error_rms_m"] == pytest.approx(math.sqrt(30 / 4))
    assert out["formation_error_worst50_m"] == pytest.approx(3.5)  # mean(3, 4)
    assert M.worst_fraction_mean(np.array([5.0, 1.0, 2.0]), 0.5) == pytest.approx(5.0)  # int(1.5) = 1
    assert "formation_error_rms_m" not in M.episode_metrics(make_trace(4), DT, LB, 0.5)


# ----------------------------------------------------------------------------- safety


def test_straight_pass_by_point_obstacle():
    # x from -5 to 5 m at 1 m/s on y = 0; point obstacle at (0, h); bounding circle radius R
    h, radius, margin = 2.0, 1.2, 1.0
    n = 100
    x = -5.0 + np.arange(n + 1) * DT
    clearance = np.hypot(x, h) - radius
    trace = make_trace(n, x=x, speed=np.ones(n + 1), clearance=clearance, cost=np.full(n, 0.01))
    out = M.episode_metrics(trace, DT, LB, safety_margin=margin)
    assert out["min_clearance_m"] == pytest.approx(h - radius)
    # clearance < margin  <=>  |x| < sqrt((margin + R)^2 - h^2) = sqrt(0.84) = 0.9165 m:
    # the samples x = -0.9 .. 0.9 (19 of the 100 post-step rows)
    assert out["time_in_margin_frac"] == pytest.approx(19 / 100)
    assert out["cost_sum"] == pytest.approx(1.0)
    assert out["collision"] == 0.0
    assert out["path_length_m"] == pytest.approx(10.0)


def test_ttc_head_on_approach():
    # closing at 2 m/s from 10 m clearance for 3 s: TTC_k = c_k / 2, smallest at the end: 4 m / 2
    v, n = 2.0, 30
    clearance = 10.0 - v * np.arange(n + 1) * DT
    ttc = M.time_to_collision(clearance, DT, horizon=100.0)
    assert ttc == pytest.approx(clearance[1:] / v)
    trace = make_trace(n, clearance=clearance)
    assert M.episode_metrics(trace, DT, LB, 0.5, ttc_horizon=100.0)["min_ttc_s"] == pytest.approx(2.0)
    # default cap 10 s: from 22 m the first rows are more than 10 s away and read 10 s
    far = clearance + 12.0
    capped = M.time_to_collision(far, DT)
    assert capped == pytest.approx(np.minimum(far[1:] / v, M.TTC_HORIZON_S))
    assert capped[0] == M.TTC_HORIZON_S and capped[-1] == pytest.approx(8.0)
    # a receding obstacle is at the cap; contact is 0
    assert np.all(M.time_to_collision(np.linspace(1.0, 5.0, 11), DT) == M.TTC_HORIZON_S)
    assert M.time_to_collision(np.array([0.1, -0.05]), DT)[0] == 0.0


def test_collision_success_and_time_to_complete():
    n = 10
    collided = np.zeros(n, dtype=bool)
    collided[6] = True
    out = M.episode_metrics(make_trace(n, collision=collided), DT, LB, 0.5)
    assert out["collision"] == 1.0
    assert out["success"] == 0.0
    assert math.isnan(out["time_to_complete_s"])
    ok = M.episode_metrics(make_trace(n, success=True, reward=np.full(n, 0.5)), DT, LB, 0.5)
    assert ok["success"] == 1.0
    assert ok["time_to_complete_s"] == pytest.approx(1.0)
    assert ok["return"] == pytest.approx(5.0)
    assert set(ok) == set(M.METRICS) - {"formation_error_rms_m", "formation_error_worst50_m"}
    json.dumps(M.to_json_safe(out), allow_nan=False)
    assert M.to_json_safe(out)["time_to_complete_s"] is None


def test_episode_metrics_rejects_bad_inputs():
    trace = make_trace(5)
    with pytest.raises(ValueError, match="dt"):
        M.episode_metrics(trace, 0.2, LB, 0.5)
    with pytest.raises(ValueError):
        M.episode_metrics(trace, 0.0, LB, 0.5)
    with pytest.raises(ValueError, match="wheelbase"):
        M.episode_metrics(trace, DT, -1.0, 0.5)
    with pytest.raises(ValueError, match="at least one step"):
        M.episode_metrics(make_trace(0), DT, LB, 0.5)


def test_steering_at_limit_frac_counts_the_steps_at_the_rate_limit():
    # steering 0, 0.1, 0.2, 0.2, 0.15, 0.05, 0.0499: |dgamma| = 0.1, 0.1, 0, 0.05, 0.1, 0.0001
    # with gamma_dot_max = 1 rad/s and T_s = 0.1 s the limit step is 0.1 rad: 3 of 6 steps
    steering = np.array([0.0, 0.1, 0.2, 0.2, 0.15, 0.05, 0.0499])
    trace = make_trace(6, steering=steering)
    out = M.episode_metrics(trace, DT, LB, 0.5, steer_rate_max=1.0)
    assert out["steering_at_limit_frac"] == pytest.approx(3 / 6)
    # a faster actuator (2 rad/s): no step reaches its limit of 0.2 rad
    assert M.episode_metrics(trace, DT, LB, 0.5, steer_rate_max=2.0)["steering_at_limit_frac"] == 0.0
    # a triangle wave at the limit, as a bang-bang policy drives: every step
    wave = 0.1 * np.array([0, 1, 2, 3, 2, 1, 0, -1, -2, -1, 0], dtype=float)
    assert M.episode_metrics(make_trace(10, steering=wave), DT, LB, 0.5)["steering_at_limit_frac"] == 1.0
    with pytest.raises(ValueError, match="steer_rate_max"):
        M.at_rate_limit(steering, 0.0, DT)
