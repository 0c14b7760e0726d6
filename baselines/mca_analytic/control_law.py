"""The target reaching/tracking control law of the paper, eq. 8-13, regularized where singular.

With the vehicle at (x, y, theta) and the target at (x_T, y_T, theta_T) moving at v_T on a path
of curvature c_T = 1/r_cT, let psi be the bearing to the target, e_theta = theta_T - theta,
e_RT = theta_T - psi, d the distance and d_l = d sin(e_RT). The Lyapunov function of eq. 8 has,
under eq. 10-13 and for a target that really moves at v_T along theta_T,

    dV/dt = -K_x P^2 - v_T K_o (K_theta sin^2 e_theta + K_RT sin^2 e_RT)          (*)

with P = v_b / K_x (eq. 12). (For a *fixed* waypoint whose set-point speed v_T is not zero,
dV/dt has the extra term -v_T K_d d cos e_RT, which is <= 0 only under condition (9).)

Eq. 13 divides by sin(e_theta) (the K_RT term, and the c_T term of a curved target) and by
cos(e_theta) (every term). Inside a documented neighbourhood of those singular sets, and for
small d where e_RT is undefined, :class:`Regularization` replaces the divisions:

* ``1/s`` is replaced, for ``|s| < eps``, by the odd, bounded, C^1 cubic
  ``f(s) = (s / eps^2) (2 - s^2 / eps^2)`` (equal to 1/s with equal slope at |s| = eps, zero at
  s = 0, so the steering term passes smoothly through zero instead of flipping sign, and
  ``0 <= s f(s) <= 1``);
* the K_RT term, the only one that does not vanish as d -> 0, is multiplied by the smoothstep
  ``3 t^2 - 2 t^3`` of ``t = d / d_fade`` (1 for d >= d_fade).

Because ``0 <= s f(s) <= 1`` and the fade lies in [0, 1], the K_RT term's contribution to (*)
becomes ``-v_T K_o K_RT fade sin^2 e_RT s f(s) <= 0``: for a static target (v_T = 0) or one moving
on a straight line (c_T = 0), dV/dt <= 0 still holds inside the sin-neighbourhood and the
d-neighbourhood (not in the cos-neighbourhood, which lies outside condition (9)). Outside the
whole neighbourhood the law is eq. 10-13 exactly.

Condition (9) bounds the states the proof covers. Outside it eq. 10 can give v <= 0, and a car
that cannot reverse then stops for good; :func:`recovery_control` is the documented behaviour
for those states.

Bounded target-line term (an extension beyond the paper; ``line_scale`` L, math.inf for the law
as printed). Far from a waypoint the K_l d_l terms dominate eq. 13, and the law drives the car
onto the target line first: at a waypoint where the route turns, that line is the next leg's
backward extension, on the outside of the corner and up to d sin(turn) off the straight way
(17 m, 20 m before a turn of 60 deg). The car heads for it nearly square to it, leaves condition (9),
and only the recovery brings it back; it passes several metres off its straight way, on which
alone the hindering test of the obstacles is made. That was the cause of every collision of the
validation suites of MCAWaypointCorridor-v0 (6, all with the outer wall of a turn: the walls are
not in the map) and MCAWaypoint-v0 (1, with an obstacle beside the straight way). With L finite
the term 1/2 K_l d_l^2 of V is replaced by ``K_l L^2 log cosh(d_l / L)``: the same to fourth
order in d_l / L near the target line, growing only linearly (slope K_l L) far from it, and
still positive definite. Its time derivative is ``K_l L tanh(d_l / L) d(d_l)/dt``, so the
derivation of eq. 12-13 goes through with every K_l d_l replaced by K_l sigma(d_l),
``sigma(d_l) = L tanh(d_l / L)``, and (*) is unchanged (tests/test_control_law.py checks both).
The pull toward the target line is then at most K_l L, and the car converges to the line only
within a few L of it.

Bounded distance term (an extension beyond the paper; ``distance_scale`` L_d, math.inf for the
law as printed). The term 1/2 K_d d^2 of V is replaced by ``K_d L_d^2 log cosh(d / L_d)``, of
time derivative ``K_d rho(d) d d(d)/dt`` with ``rho(d) = L_d tanh(d / L_d) / d`` in (0, 1].
Every K_d of eq. 12-13 becomes K_d rho(d) (:func:`distance_weight`), (*) is unchanged, and the
extra term of a fixed waypoint becomes ``-v_T K_d rho(d) d cos e_RT``, <= 0 under (9) as before.
Far from the target the distance terms of eq. 12-13 then grow like K_d L_d instead of K_d d.

Heading-loop gain of the sampled, rate-limited loop (why the distance term is bounded, and how
the waypoint gains of :class:`~baselines.mca_analytic.selection.MCAConfig` were chosen).
For a static target (c_T = 0) outside the neighbourhoods, eq. 13 depends on the heading only
through e_theta (e_RT, d and d_l are functions of the position; e_y = d sin(e_theta - e_RT)),
and its sensitivity is

    k = -dc/dtheta = [K_theta + K_d rho(d) d cos(e_RT) / K_o] / cos^2(e_theta)  (+ a K_RT term)

(the K_l term, K_l sigma(d_l) cos e_theta / cos e_theta, does not depend on e_theta; the K_RT
term is small beside it for the gains chosen, and negative for |e_theta| < pi/4 outside the
sin-neighbourhood). A heading error phi then changes the commanded curvature by -k phi. The
environment applies a command over ``n_substeps`` = 2 substeps of T_s / 2, each rate limit
then an exact arc, so within the linear range the heading moves over one period by
v T_s (u_k / 4 + 3 u_{k+1} / 4), u the actual curvature, and u_{k+1} = -k phi_k. With the loop
gain g = v T_s k this gives the characteristic polynomial

    z^2 - (1 - 3 g / 4) z + g / 4 = 0,

whose roots are real (no oscillation) for g <= 4/9, complex with modulus sqrt(g)/2 above, and
unstable for g >= 4. Past the linear range the 1 rad/s steering actuator saturates in rate, which
adds phase lag and turns the under-damped loop into a limit cycle: a triangle wave of the
steering at the rate limit. With the paper's gains (K_theta 1.5, K_d 0.2, K_o 1) and
L_d = inf, k grows linearly with d and as 1/cos^2 e_theta: far from a waypoint whose route
turns, the car heads for the waypoint at |e_theta| ~ 0.9 rad, where g = 0.2 m (4.5 /m) / 0.39
> 2, and measured on 40 validation layouts of MCAWaypoint-v0 75-85% of those steps were at the
limit (27% of all steps, RMS steering rate 0.54 rad/s). Bounding d alone (L_d = 5 m) left
24%: the 1/cos^2 factor dominates.

The waypoint gains are therefore chosen for g <= 4/9 over the operating range: v up to
v_max = 2 m/s, every d, and |e_theta| up to 60 deg (the generator's largest turn at a
waypoint), i.e. ``K_theta + K_d L_d / K_o <= 4/9 cos^2(pi/3) / (v_max T_s) = 0.56 /m``:
K_theta = 0.3 /m, K_d = 0.15, L_d = 3 m, K_o = 2 give 0.525 /m at cos e_RT = 1 (g = 0.105 at
e_theta = 0, 0.42 at 60 deg). Measured on the same 40 layouts: 3% of the steps at the limit,
all in the transients after a waypoint switch or a change of controller, where the law asks for
a new turn and the actuator ramps to it.
K_x K_d = 0.45 1/s keeps the final approach's deceleration within the 1 m/s^2 actuator, and the
approach speed K_x K_d L_d tanh(d / L_d) reaches 1.35 m/s far from a final target. The lateral
loop (d_l, e_theta), linearized near the target line, is s^2 + v k s + v^2 (K_l + K_d rho)/K_o:
K_l = 0.3 keeps it damped (zeta = k / (2 sqrt((K_l + K_d rho) / K_o)) ~ 0.5 at e_theta = 0).
The limit-cycle set-point (avoidance) is tracked with the stiffer :class:`Gains` defaults:
there d = R_S = 1 m and e_theta is small, so g stays below 0.4, and softer gains there let the
car leave the cycle into the obstacle (validation collisions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

from mca_gym.simulator.geometry import wrap_angle
from mca_gym.validation import require_positive
from mca_gym.simulator.vehicle import VehicleParams

HALF_PI = 0.5 * math.pi

#: |v_T| (m/s) and |c_T| (1/m) are clipped to this before use: a guard against floating-point
#: overflow only (no vehicle or target comes near it), like Regularization.d_max for d.
INPUT_LIMIT = 1.0e6


@dataclass(frozen=True)
class Gains:
    """The positive constants K = (K_d, K_l, K_o, K_x, K_theta, K_RT) of eq. 8-13.

    Defaults tuned in closed loop on the default vehicle (T_s = 0.1 s, saturation and actuator
    rate limits applied) over waypoint reaching (v_T = 1.5 and 0 m/s) and tracking a target at
    1 m/s on a line and on a 10 m circle:

    * K_x K_d = 0.4 1/s: the speed loop v = K_x K_d e_x asks at most 0.8 m/s^2 at v_max = 2 m/s,
      within the 1 m/s^2 actuator limit, so a final target is not overrun;
    * K_l / K_theta = 2/3: the pull toward the target line against the alignment with theta_T;
      larger K_l crosses waypoints closer to them but makes curved tracking fail more often;
    * K_RT below ``0.82 (K_d + K_l) d_fade sin_eps / K_o`` (0.196 here): inside the
      sin-neighbourhood the regularized K_RT term is bounded by ``1.09 K_RT / sin_eps``, and this
      bound keeps it smaller than the lateral terms ``(K_d + K_l) d |sin e_RT| / K_o`` near
      e_theta = 0, so the vehicle cannot settle parallel to the target line at an offset (with
      K_RT = 0.3 and sin_eps = 0.1 it does, and the steering chatters).
    """

    K_d: float = 0.2
    """Weight of the distance term 1/2 d^2 of V (eq. 8), in 1/m^2 (V is dimensionless here)."""
    K_l: float = 1.0
    """Weight of the target-line term 1/2 d_l^2 of V (eq. 8), in 1/m^2."""
    K_o: float = 1.0
    """Weight of the orientation term 1 - cos(e_theta) of V (eq. 8)."""
    K_x: float = 2.0
    """Gain of the speed correction v_b (eq. 12), in m^2/s."""
    K_theta: float = 1.5
    """Gain on tan(e_theta) in the curvature (eq. 13), in 1/m."""
    K_RT: float = 0.1
    """Gain of the sin^2(e_RT) / (sin e_theta cos e_theta) term of eq. 13, in 1/m."""

    def __post_init__(self) -> None:
        require_positive("Gains", self, ("K_d", "K_l", "K_o", "K_x", "K_theta", "K_RT"))


@dataclass(frozen=True)
class Regularization:
    """Neighbourhoods of the singular set of eq. 13 and what replaces the law there.

    The law equals eq. 10-13 exactly when |sin e_theta| >= sin_eps, |cos e_theta| >= cos_eps,
    d_fade <= d <= d_max. Elsewhere see the module docstring.
    """

    sin_eps: float = 0.2
    """|sin e_theta| below which 1/sin(e_theta) becomes the smooth odd cubic f (|e_theta| within
    about 11.5 deg of 0 or pi). Its slope 2/sin_eps^2 is the loop gain near e_theta = 0: 0.1
    gave the same tracking, 0.05 made a quarter of the curved-tracking starts fail."""
    cos_eps: float = 0.05
    """|cos e_theta| below which 1/cos(e_theta) becomes the cubic f (|e_theta| within about
    2.9 deg of pi/2, outside condition (9))."""
    d_fade: float = 1.0
    """Distance in m below which the K_RT term is faded in by smoothstep(d / d_fade): at d -> 0
    the bearing psi, hence e_RT, is undefined, and the term would not vanish."""
    d_max: float = 1.0e6
    """Distance in m beyond which the target is pulled in along its bearing to d_max (only
    a guard against floating-point overflow of d^2 terms)."""

    def __post_init__(self) -> None:
        require_positive("Regularization", self, ("sin_eps", "cos_eps", "d_fade", "d_max"))
        if self.sin_eps >= 1.0 or self.cos_eps >= 1.0:
            raise ValueError("Regularization.sin_eps and cos_eps must be below 1")


@dataclass(frozen=True)
class RecoveryGains:
    """Behaviour outside condition (9) (or where eq. 10 gives v <= 0), see recovery_control."""

    speed: float = 0.5
    """Forward speed in m/s while recovering (slow, but never zero: the car cannot reverse)."""
    heading_gain: float = 2.0
    """gamma = clip(heading_gain * alpha, +-gamma_max), alpha the aim point's bearing in the
    vehicle frame (rad/rad); full lock for |alpha| > gamma_max / heading_gain."""
    circle_factor: float = 1.1
    """An aim point closer than circle_factor * r_min to the centre of the full-lock turning
    circle on its side is unreachable by turning toward it: the car drives straight instead."""

    def __post_init__(self) -> None:
        require_positive("RecoveryGains", self, ("speed", "heading_gain", "circle_factor"))


class TrackingErrors(NamedTuple):
    """Errors between vehicle and target (Fig. 8); angles in (-pi, pi]."""

    e_x: float
    """Target abscissa in the vehicle frame, m."""
    e_y: float
    """Target ordinate in the vehicle frame, m."""
    d: float
    """Distance vehicle-target, m."""
    e_theta: float
    """theta_T - theta, rad."""
    e_RT: float
    """theta_T - atan2(y_T - y, x_T - x), rad (atan2(0, 0) = 0 at d = 0)."""
    d_l: float
    """d sin(e_RT): the vehicle's signed distance to the target line, m."""


def _errors(pose: Sequence[float], target: Sequence[float]) -> tuple[float, float, float, float, float]:
    """(e_x, e_y, d, e_theta, e_RT) of :func:`tracking_errors`, as a plain tuple (hot path)."""
    x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
    dx, dy = float(target[0]) - x, float(target[1]) - y
    th_t = float(target[2])
    if theta == 0.0:
        e_x, e_y = dx, dy
    else:
        c, s = math.cos(theta), math.sin(theta)
        e_x, e_y = c * dx + s * dy, -s * dx + c * dy
    e_rt = th_t - math.atan2(dy, dx)
    if not -math.pi < e_rt <= math.pi:
        e_rt = wrap_angle(e_rt)
    e_th = th_t - theta
    if not -math.pi < e_th <= math.pi:
        e_th = wrap_angle(e_th)
    return e_x, e_y, math.hypot(dx, dy), e_th, e_rt


def tracking_errors(pose: Sequence[float], target: Sequence[float]) -> TrackingErrors:
    """Errors of Fig. 8 / eq. 8 for pose (x, y, theta) and target (x_T, y_T, theta_T, ...)."""
    e_x, e_y, d, e_th, e_rt = _errors(pose, target)
    return TrackingErrors(e_x=e_x, e_y=e_y, d=d, e_theta=e_th, e_RT=e_rt, d_l=d * math.sin(e_rt))


def _bounded_square(x: float, scale: float) -> float:
    """L^2 log cosh(x / L), the bounded stand-in for x^2 / 2 (x^2 / 2 itself for L = inf)."""
    if scale == math.inf:
        return 0.5 * x * x
    # log cosh(u) without cancellation (log1p(2 sinh^2(u/2)), u small) or overflow (u large)
    u = abs(x) / scale
    if u < 20.0:
        log_cosh = math.log1p(2.0 * math.sinh(0.5 * u) ** 2)
    else:
        log_cosh = u + math.log1p(math.exp(-2.0 * u)) - math.log(2.0)
    return scale**2 * log_cosh


def distance_weight(d: float, distance_scale: float) -> float:
    """rho(d) = L tanh(d / L) / d in (0, 1] (1 at d = 0 and for L = inf): K_d of eq. 12-13 becomes
    K_d rho(d) when the distance term of V is the bounded K_d L^2 log cosh(d / L)."""
    if distance_scale == math.inf or d < 1e-9 * distance_scale:
        return 1.0
    return distance_scale * math.tanh(d / distance_scale) / d


def lyapunov(
    pose: Sequence[float],
    target: Sequence[float],
    gains: Gains = Gains(),
    line_scale: float = math.inf,
    distance_scale: float = math.inf,
) -> float:
    """V of eq. 8: 1/2 K_d d^2 + 1/2 K_l d^2 sin^2(e_RT) + K_o (1 - cos e_theta).

    With a finite ``line_scale`` L the target-line term is the bounded K_l L^2 log cosh(d_l / L),
    with a finite ``distance_scale`` L_d the distance term is K_d L_d^2 log cosh(d / L_d), as in
    :func:`target_reaching_control` (see the module docstring).
    """
    e = tracking_errors(pose, target)
    return (
        gains.K_d * _bounded_square(e.d, distance_scale)
        + gains.K_l * _bounded_square(e.d_l, line_scale)
        + gains.K_o * (1.0 - math.cos(e.e_theta))
    )


def satisfies_condition_9(errors: TrackingErrors) -> bool:
    """Condition (9): e_RT and e_theta both in the open interval (-pi/2, pi/2)."""
    return -HALF_PI < errors.e_RT < HALF_PI and -HALF_PI < errors.e_theta < HALF_PI


def regularized_inverse(s: float, eps: float) -> float:
    """1/s for |s| >= eps, else the odd C^1 cubic (s/eps^2)(2 - s^2/eps^2), |value| < 1.09/eps.

    The guard is taken before dividing, so s = 0 gives 0 and never divides.
    """
    if abs(s) >= eps:
        return 1.0 / s
    t = s / eps
    return t * (2.0 - t * t) / eps


def fade_in(d: float, d_fade: float) -> float:
    """Smoothstep 3 t^2 - 2 t^3 of t = d / d_fade, clipped to [0, 1] (1 for d >= d_fade)."""
    if d >= d_fade:
        return 1.0
    t = max(d, 0.0) / d_fade
    return t * t * (3.0 - 2.0 * t)


def target_reaching_control(
    pose: Sequence[float],
    target: Sequence[float],
    gains: Gains = Gains(),
    wheelbase: float = 1.28,
    reg: Regularization = Regularization(),
    line_scale: float = math.inf,
    distance_scale: float = math.inf,
) -> tuple[float, float]:
    """(v, gamma) of eq. 10-13 (gamma = arctan(l_b c_c), eq. 11), before any saturation.

    target = (x_T, y_T, theta_T, v_T, c_T) with c_T = 1/r_cT (0 for a static or straight target).
    Equal to eq. 10-13 outside the neighbourhood of :class:`Regularization`; finite for every
    finite input. A finite ``line_scale`` L bounds the target-line term (module docstring):
    d_l is replaced by L tanh(d_l / L) in the K_l terms of eq. 12-13; a finite
    ``distance_scale`` L_d bounds the distance term: K_d becomes K_d rho(d),
    rho = L_d tanh(d / L_d) / d (:func:`distance_weight`). math.inf gives them as printed.
    """
    v, gamma, _ = control_with_errors(pose, target, gains, wheelbase, reg, line_scale, distance_scale)
    return v, gamma


def control_with_errors(
    pose: Sequence[float],
    target: Sequence[float],
    gains: Gains,
    wheelbase: float,
    reg: Regularization,
    line_scale: float = math.inf,
    distance_scale: float = math.inf,
) -> tuple[float, float, tuple[float, float, float, float, float]]:
    """(v, gamma, (e_x, e_y, d, e_theta, e_RT)): :func:`target_reaching_control` and the
    errors it used, so that a caller testing condition (9) does not compute them again."""
    errors = _errors(pose, target)
    e_x, e_y, d, e_th, e_rt = errors
    v_t = float(target[3]) if len(target) > 3 else 0.0
    c_t = float(target[4]) if len(target) > 4 else 0.0
    v_t = min(max(v_t, -INPUT_LIMIT), INPUT_LIMIT)
    c_t = min(max(c_t, -INPUT_LIMIT), INPUT_LIMIT)
    if d > reg.d_max:  # overflow guard: keep the bearing, clip the distance
        scale = reg.d_max / d
        d, e_x, e_y = reg.d_max, e_x * scale, e_y * scale
    s, co = math.sin(e_th), math.cos(e_th)
    s_rt, c_rt = math.sin(e_rt), math.cos(e_rt)
    inv_s = regularized_inverse(s, reg.sin_eps)
    inv_c = regularized_inverse(co, reg.cos_eps)
    k = gains
    d_l = d * s_rt
    if line_scale != math.inf:
        d_l = line_scale * math.tanh(d_l / line_scale)
    k_d = k.K_d * distance_weight(d, distance_scale)
    # eq. 13, term by term (1/r_cT = c_T; tan e_theta = sin e_theta / cos e_theta; d_l = d sin e_RT
    # as printed, or its bounded form)
    c_c = (
        c_t * inv_c
        + d * k.K_l * d_l * c_rt * c_t * inv_s * inv_c / k.K_o
        + k.K_theta * s * inv_c
        + (k_d * e_y - k.K_l * d_l * co) * inv_c / k.K_o
        + fade_in(d, reg.d_fade) * k.K_RT * s_rt * s_rt * inv_s * inv_c
    )
    v_b = k.K_x * (k_d * e_x + k.K_l * d_l * s + k.K_o * s * c_c)  # eq. 12
    v = v_t * co + v_b  # eq. 10
    gamma = math.atan(wheelbase * c_c)  # eq. 11
    return v, gamma, errors


def recovery_control(
    pose: Sequence[float],
    target: Sequence[float],
    params: VehicleParams = VehicleParams(),
    recovery: RecoveryGains = RecoveryGains(),
    avoid_orbit: bool = True,
) -> tuple[float, float]:
    """(v, gamma) for states outside condition (9), or where eq. 10 would stop the car.

    Drives forward slowly (``recovery.speed``: the car cannot reverse and must not stop for
    good) and steers toward the target's bearing, at full lock unless nearly aligned
    (gamma = clip(heading_gain * alpha), alpha the bearing in the vehicle frame). Behind the
    target's Y axis this turns the heading onto the bearing psi, so e_theta tends to e_RT, which
    is then inside (9); ahead of it (an overshoot) the car turns back and comes to the target.
    A fixed target inside the full-lock turning circle on its side would be orbited for ever:
    with avoid_orbit the car drives straight until the target is outside that circle (pass
    False for a set-point that moves with the vehicle, such as a limit-cycle set-point).
    """
    x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
    x_t, y_t = float(target[0]), float(target[1])
    alpha = wrap_angle(math.atan2(y_t - y, x_t - x) - theta)
    gamma = min(max(recovery.heading_gain * alpha, -params.gamma_max), params.gamma_max)
    side = 1.0 if alpha >= 0.0 else -1.0
    r_min = params.min_turning_radius
    centre_x = x - side * r_min * math.sin(theta)
    centre_y = y + side * r_min * math.cos(theta)
    if avoid_orbit and math.hypot(x_t - centre_x, y_t - centre_y) < recovery.circle_factor * r_min:
        gamma = 0.0
    v = min(max(recovery.speed, params.v_min), params.v_max)
    return v, gamma
