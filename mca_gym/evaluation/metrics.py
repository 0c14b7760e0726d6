"""Per-episode metrics of tracking, smoothness, safety and efficiency, from an EpisodeTrace.

Conventions shared by every metric (see :mod:`mca_gym.evaluation.recording` for the row layout):

* Statistics of the state ("over the episode") use the post-step state rows 1..N; the reset
  row 0 serves only as the initial condition of finite differences and of the path length.
  With a constant control period these sample means are time averages.
* Derivatives are forward finite differences with the control period ``dt`` (s) over the
  N + 1 state rows: a first derivative has N samples, a second derivative N - 1.
* ``rms`` of an empty set is 0.0 (e.g. the jerk of a one-step episode).
* Metric dictionaries are ``dict[str, float]``; the only non-finite value is NaN for
  ``time_to_complete_s`` of an unsuccessful episode ("undefined", not "zero"). Use
  :func:`to_json_safe` to write NaN as JSON ``null``; :mod:`mca_gym.evaluation.aggregate` skips NaN.

:func:`episode_metrics` computes the lot; :data:`METRICS` lists every name with its unit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mca_gym.evaluation.recording import EpisodeTrace

#: Cap of the time to collision, s: a TTC above it (or an obstacle not approached at all)
#: is reported as this value, which keeps ``min_ttc_s`` finite and JSON-safe.
TTC_HORIZON_S = 10.0

#: Share of the worst steps averaged by the worst-case formation error.
WORST_CASE_FRACTION = 0.5

_CLOSING_EPS = 1e-9  # m/s below which clearance is treated as not decreasing


@dataclass(frozen=True)
class MetricInfo:
    """Unit, meaning and direction of one metric of :func:`episode_metrics`."""

    unit: str
    description: str
    lower_is_better: bool | None
    """True / False, or None where neither direction is better (counts, durations)."""


#: Every metric name of :func:`episode_metrics` (formation ones only for formation traces).
METRICS: dict[str, MetricInfo] = {
    # tracking
    "num_switches": MetricInfo("-", "number of waypoint switches M", None),
    "switch_distance_mean_m": MetricInfo("m", "mean distance d to the waypoint at a switch", True),
    "switch_distance_max_m": MetricInfo("m", "largest distance d to the waypoint at a switch", True),
    "switch_heading_error_mean_rad": MetricInfo("rad", "mean |e_theta| at a switch", True),
    "switch_heading_error_max_rad": MetricInfo("rad", "largest |e_theta| at a switch", True),
    "target_line_distance_rms_m": MetricInfo("m", "RMS distance d_l to the target line", True),
    "formation_error_rms_m": MetricInfo("m", "RMS distance to the formation's virtual target", True),
    "formation_error_worst50_m": MetricInfo("m", "mean of the worst 50% of step formation errors", True),
    # smoothness
    "steering_rate_rms_rad_s": MetricInfo("rad/s", "RMS steering rate d(gamma)/dt", True),
    "steering_at_limit_frac": MetricInfo("-", "share of steps whose steering change is at the rate limit", True),
    "longitudinal_jerk_rms_m_s3": MetricInfo("m/s^3", "RMS longitudinal jerk d2v/dt2", True),
    "lateral_jerk_rms_m_s3": MetricInfo("m/s^3", "RMS lateral jerk d(v^2 tan(gamma)/l_b)/dt", True),
    "curvature_rate_rms_1_m_s": MetricInfo("1/(m s)", "RMS curvature rate d(tan(gamma)/l_b)/dt", True),
    "action_smoothness": MetricInfo("action units", "CAPS FFT smoothness Sm, mean over action dims", True),
    "action_smoothness_speed": MetricInfo("action units", "CAPS FFT smoothness of the speed action", True),
    "action_smoothness_steering": MetricInfo("action units", "CAPS FFT smoothness of the steering action", True),
    # safety
    "collision": MetricInfo("0/1", "1 if any step collided (mean over episodes: collision rate)", True),
    "min_clearance_m": MetricInfo("m", "smallest clearance (<= 0: contact)", False),
    "time_in_margin_frac": MetricInfo("-", "share of steps with clearance < safety margin", True),
    "cost_sum": MetricInfo("cost", "sum of the step safety costs", True),
    "min_ttc_s": MetricInfo("s", f"smallest time to collision, capped at {TTC_HORIZON_S} s", False),
    # efficiency
    "success": MetricInfo("0/1", "1 if the episode ended in success (mean: success rate)", False),
    "time_to_complete_s": MetricInfo("s", "duration of a successful episode; NaN otherwise", True),
    "path_length_m": MetricInfo("m", "length of the polyline through the positions", None),
    "duration_s": MetricInfo("s", "time of the last row minus time of the reset row", None),
    "num_steps": MetricInfo("-", "number of steps N", None),
    "return": MetricInfo("reward", "undiscounted sum of rewards", False),
}


# --------------------------------------------------------------------------- helpers


def rms(values: np.ndarray) -> float:
    """Root mean square sqrt(mean(v^2)), in the unit of ``values``; 0.0 for no values."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    return float(np.sqrt(np.mean(v * v))) if v.size else 0.0


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    return dt


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * np.asarray(angle, dtype=np.float64)))


def worst_fraction_mean(values: np.ndarray, fraction: float = WORST_CASE_FRACTION) -> float:
    """Mean of the largest ``max(1, int(fraction * n))`` of n values; 0.0 for no values.

    This is safe-control-gym's ``compute_cvar(data, alpha, lower_range=False)`` (upper tail,
    ``int`` rounding); there it is applied to episode RMSEs across episodes
    (``worst_case_rmse_at_0.5``), here to the step errors of one episode.
    """
    v = np.sort(np.asarray(values, dtype=np.float64).reshape(-1))
    if v.size == 0:
        return 0.0
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must be in (0, 1], got {fraction!r}")
    k = max(1, int(fraction * v.size))
    return float(np.mean(v[-k:]))


# --------------------------------------------------------------------------- tracking


def target_line_distance(
    x: np.ndarray, y: np.ndarray, x_t: np.ndarray, y_t: np.ndarray, theta_t: np.ndarray
) -> np.ndarray:
    """Signed distance to the target line, d_l = d sin(e_RT), in m.

    d = ||(x_T - x, y_T - y)|| and e_RT = theta_T - atan2(y_T - y, x_T - x): the line goes
    through the target with the target heading theta_T, and d_l > 0 when the vehicle is on
    its left. At the target itself (d = 0) d_l = 0.
    """
    dx = np.asarray(x_t, dtype=np.float64) - np.asarray(x, dtype=np.float64)
    dy = np.asarray(y_t, dtype=np.float64) - np.asarray(y, dtype=np.float64)
    e_rt = np.asarray(theta_t, dtype=np.float64) - np.arctan2(dy, dx)
    return np.hypot(dx, dy) * np.sin(e_rt)


def switch_error_metrics(trace: EpisodeTrace) -> dict[str, float]:
    """Distance d (m) and heading error |e_theta| (rad) at the waypoint switches.

    Returns ``num_switches`` M and the mean and max of d and of |wrap(e_theta)| over the M
    switches reported by the env. NaN-free convention for M = 0 (no waypoint reached): the
    errors are taken at the last state row against the waypoint then current, d =
    ||(x_T - x_N, y_T - y_N)|| and e_theta = |wrap(theta_T - theta_N)|, i.e. as if the
    waypoint had been handed over at the end; an episode that reaches nothing is thus not
    credited with a perfect score. ``num_switches`` tells the two cases apart.
    """
    if trace.switch_errors.shape[0]:
        d = np.abs(trace.switch_errors[:, 0])
        e = np.abs(_wrap(trace.switch_errors[:, 1]))
    else:
        x_t, y_t, th_t, _ = trace.target[-1]
        d = np.array([math.hypot(x_t - trace.x[-1], y_t - trace.y[-1])])
        e = np.abs(_wrap(np.array([th_t - trace.theta[-1]])))
    return {
        "num_switches": float(trace.switch_errors.shape[0]),
        "switch_distance_mean_m": float(np.mean(d)),
        "switch_distance_max_m": float(np.max(d)),
        "switch_heading_error_mean_rad": float(np.mean(e)),
        "switch_heading_error_max_rad": float(np.max(e)),
    }


# --------------------------------------------------------------------------- smoothness


def steering_rate(steering: np.ndarray, dt: float) -> np.ndarray:
    """Steering rate (gamma_{k+1} - gamma_k) / dt, in rad/s (N samples from N + 1)."""
    return np.diff(np.asarray(steering, dtype=np.float64)) / _check_dt(dt)


#: Relative tolerance of "at the rate limit": |dgamma| >= (1 - AT_LIMIT_RTOL) steer_rate_max dt.
AT_LIMIT_RTOL = 1e-3


def at_rate_limit(steering: np.ndarray, steer_rate_max: float, dt: float) -> np.ndarray:
    """Whether each step's steering change is at the actuator's rate limit (N booleans).

    A step is at the limit when |gamma_{k+1} - gamma_k| >= (1 - AT_LIMIT_RTOL) steer_rate_max dt:
    the actuator moved as fast as it can, so the command asked for at least that much. A bang-bang
    or weaving controller spends a large share of its steps there.
    """
    if not (math.isfinite(steer_rate_max) and steer_rate_max > 0.0):
        raise ValueError(f"steer_rate_max must be a positive finite number of rad/s, got {steer_rate_max!r}")
    step = np.abs(np.diff(np.asarray(steering, dtype=np.float64)))
    return step >= (1.0 - AT_LIMIT_RTOL) * steer_rate_max * _check_dt(dt)


def longitudinal_jerk(speed: np.ndarray, dt: float) -> np.ndarray:
    """Longitudinal jerk (v_{k+1} - 2 v_k + v_{k-1}) / dt^2, in m/s^3 (N - 1 samples)."""
    dt = _check_dt(dt)
    return np.diff(np.asarray(speed, dtype=np.float64), n=2) / (dt * dt)


def lateral_acceleration(speed: np.ndarray, steering: np.ndarray, wheelbase: float) -> np.ndarray:
    """Lateral (centripetal) acceleration a_lat = v^2 tan(gamma) / l_b, in m/s^2."""
    v = np.asarray(speed, dtype=np.float64)
    return v * v * np.tan(np.asarray(steering, dtype=np.float64)) / float(wheelbase)


def lateral_jerk(speed: np.ndarray, steering: np.ndarray, wheelbase: float, dt: float) -> np.ndarray:
    """Lateral jerk (a_lat,{k+1} - a_lat,k) / dt with a_lat = v^2 tan(gamma)/l_b, in m/s^3."""
    return np.diff(lateral_acceleration(speed, steering, wheelbase)) / _check_dt(dt)


def curvature_rate(steering: np.ndarray, wheelbase: float, dt: float) -> np.ndarray:
    """Curvature rate (c_{k+1} - c_k) / dt with c = tan(gamma) / l_b, in 1/(m s)."""
    c = np.tan(np.asarray(steering, dtype=np.float64)) / float(wheelbase)
    return np.diff(c) / _check_dt(dt)


def fft_smoothness_per_dim(actions: np.ndarray, dt: float) -> np.ndarray:
    """CAPS frequency-domain smoothness Sm of each column of an (N, D) action sequence.

    Mysore, Mabsout, Mancuso, Saenko, "Regularizing action policies for smooth control with
    reinforcement learning", ICRA 2021 (arXiv:2012.06644), Sec. V:

        Sm = 2 / (n f_s) * sum_{i} M_i f_i

    with f_s = 1 / dt the sampling frequency (Hz), f_i and M_i the frequency (Hz) and
    amplitude of the i-th of the n frequency bands. Here the bands are those of the
    one-sided spectrum, ``np.fft.rfft`` of the N samples: f_i = i f_s / N for
    i = 0..floor(N/2), n = floor(N/2) + 1, M_i = 2 |X_i| / N except M_0 = |X_0| / N and, for
    even N, the Nyquist band M_{N/2} = |X_{N/2}| / N (true sinusoid amplitudes). A constant
    signal gives 0; a sinusoid of amplitude A at the band f_m gives 2 A f_m / (n f_s); the
    alternating sequence +-A (even N) gives A / n. Sm is in the unit of the actions
    (normalized, so dimensionless) since f_i / f_s is. The CAPS code uses the bands
    i < N/2 (dropping the Nyquist band, where the jitter of a bang-bang policy lives) and
    ``linspace(0, 1)`` as f_i / (f_s / 2), i.e. a factor n / (n - 1) on the frequencies; the
    ranking of policies is the same. Returns zeros for N < 2.
    """
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    n_samples = a.shape[0]
    if n_samples < 2:
        return np.zeros(a.shape[1])
    fs = 1.0 / _check_dt(dt)
    spectrum = np.abs(np.fft.rfft(a, axis=0)) / n_samples
    spectrum[1:] *= 2.0
    if n_samples % 2 == 0:
        spectrum[-1] /= 2.0
    freqs = np.fft.rfftfreq(n_samples, d=1.0 / fs)
    n_bands = freqs.shape[0]
    return 2.0 / (n_bands * fs) * (freqs @ spectrum)


def fft_smoothness(actions: np.ndarray, dt: float) -> float:
    """CAPS smoothness Sm (see :func:`fft_smoothness_per_dim`) averaged over action dims."""
    return float(np.mean(fft_smoothness_per_dim(actions, dt)))


# --------------------------------------------------------------------------- safety


def time_to_collision(clearance: np.ndarray, dt: float, horizon: float = TTC_HORIZON_S) -> np.ndarray:
    """Time to collision of rows 1..N, TTC_k = c_k / s_k, in s, capped at ``horizon``.

    s_k = (c_{k-1} - c_k) / dt is the closing speed (m/s) estimated from the clearance c (m)
    over the last step. Rows where the clearance does not decrease (s_k <= 1e-9 m/s) get
    ``horizon``; rows in contact (c_k <= 0) get 0.
    """
    c = np.asarray(clearance, dtype=np.float64)
    closing = -np.diff(c) / _check_dt(dt)
    c_now = c[1:]
    ttc = np.full(c_now.shape, float(horizon))
    approaching = closing > _CLOSING_EPS
    ttc[approaching] = np.maximum(c_now[approaching], 0.0) / closing[approaching]
    ttc[c_now <= 0.0] = 0.0
    return np.minimum(ttc, float(horizon))


# --------------------------------------------------------------------------- efficiency


def path_length(x: np.ndarray, y: np.ndarray) -> float:
    """Length of the polyline through the positions, sum ||p_{k+1} - p_k||, in m."""
    return float(np.sum(np.hypot(np.diff(np.asarray(x, dtype=np.float64)), np.diff(np.asarray(y, dtype=np.float64)))))


def time_to_complete(trace: EpisodeTrace) -> float:
    """t_N - t_0 in s for a successful episode, NaN (JSON ``null``) otherwise."""
    return float(trace.time[-1] - trace.time[0]) if trace.success else math.nan


# --------------------------------------------------------------------------- all


def episode_metrics(
    trace: EpisodeTrace,
    dt: float,
    wheelbase: float,
    safety_margin: float,
    *,
    steer_rate_max: float = 1.0,
    ttc_horizon: float = TTC_HORIZON_S,
) -> dict[str, float]:
    """Every metric of :data:`METRICS` for one episode.

    Args:
        trace: the episode, with N >= 1 steps.
        dt: control period T_s in s (``env.unwrapped.control_period``); must match the
            spacing of ``trace.time``.
        wheelbase: l_b in m (``env.unwrapped.vehicle_params.wheelbase``).
        safety_margin: clearance in m below which a step counts as inside the margin.
        steer_rate_max: the steering actuator's rate limit in rad/s
            (``env.unwrapped.vehicle_params.steer_rate_max``), for ``steering_at_limit_frac``.
        ttc_horizon: cap of the time to collision in s.

    Raises:
        ValueError: for an empty trace, a non-positive dt or wheelbase, or a dt that does not
            match the trace's time stamps.
    """
    dt = _check_dt(dt)
    if not (math.isfinite(wheelbase) and wheelbase > 0.0):
        raise ValueError(f"wheelbase must be a positive finite number of m, got {wheelbase!r}")
    n = trace.num_steps
    if n < 1:
        raise ValueError("episode_metrics needs a trace with at least one step")
    if not np.allclose(np.diff(trace.time), dt, rtol=1e-6, atol=1e-9):
        raise ValueError(f"trace time stamps are not spaced by dt={dt} s")

    x_t, y_t, th_t = trace.target[1:, 0], trace.target[1:, 1], trace.target[1:, 2]
    out = switch_error_metrics(trace)
    out["target_line_distance_rms_m"] = rms(target_line_distance(trace.x[1:], trace.y[1:], x_t, y_t, th_t))
    if trace.formation_error is not None:
        out["formation_error_rms_m"] = rms(trace.formation_error)
        out["formation_error_worst50_m"] = worst_fraction_mean(trace.formation_error, WORST_CASE_FRACTION)

    per_dim = fft_smoothness_per_dim(trace.action, dt)
    out.update(
        {
            "steering_rate_rms_rad_s": rms(steering_rate(trace.steering, dt)),
            "steering_at_limit_frac": float(np.mean(at_rate_limit(trace.steering, steer_rate_max, dt))),
            "longitudinal_jerk_rms_m_s3": rms(longitudinal_jerk(trace.speed, dt)),
            "lateral_jerk_rms_m_s3": rms(lateral_jerk(trace.speed, trace.steering, wheelbase, dt)),
            "curvature_rate_rms_1_m_s": rms(curvature_rate(trace.steering, wheelbase, dt)),
            "action_smoothness": float(np.mean(per_dim)),
            "action_smoothness_speed": float(per_dim[0]),
            "action_smoothness_steering": float(per_dim[1]),
        }
    )

    clearance = trace.clearance[1:]
    out.update(
        {
            "collision": float(np.any(trace.collision)),
            "min_clearance_m": float(np.min(clearance)),
            "time_in_margin_frac": float(np.mean(clearance < safety_margin)),
            "cost_sum": float(np.sum(trace.cost)),
            "min_ttc_s": float(np.min(time_to_collision(trace.clearance, dt, ttc_horizon))),
            "success": float(trace.success),
            "time_to_complete_s": time_to_complete(trace),
            "path_length_m": path_length(trace.x, trace.y),
            "duration_s": float(trace.time[-1] - trace.time[0]),
            "num_steps": float(n),
            "return": trace.reward_sum,
        }
    )
    return out


def to_json_safe(metrics: Mapping[str, float]) -> dict[str, float | None]:
    """Copy of a metric dict with NaN and +-inf replaced by None (JSON ``null``)."""
    return {k: (float(v) if v is not None and math.isfinite(v) else None) for k, v in metrics.items()}
