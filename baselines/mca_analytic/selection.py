"""Hierarchical action selection of the MCA (paper, Fig. 10), stateless, in the ego frame.

At every control step, with the vehicle at the origin heading along +x:

1. Obstacle avoidance (sec. II-B): an obstacle hinders when the vehicle is behind it in its
   frame R_OT (x_RO < 0) and the straight way to the waypoint crosses its ellipse of influence
   (the obstacle's ellipse grown by R_R + margin). Of the hindering obstacles, the one whose
   ellipse of influence that straight way meets first is avoided: its limit cycle (eq. 1-5),
   turning in the direction of the y_RO rule, gives the set-point of sec. II-C.3.b, tracked by
   the common control law (structure 2 of Fig. 6).
2. Otherwise the control law (eq. 10-13) reaches the waypoint (x_T, y_T, theta_T, v_T)
   ('target'), with the smooth ``waypoint_gains`` and the bounded distance term (the heading-loop
   analysis of :mod:`~baselines.mca_analytic.control_law`), and with the tracking ``gains``
   within ``final_approach_radius`` of a final target. Where the waypoint is outside condition (9), or eq. 10 would stop the car
   (v <= 0) away from a final target, :func:`recovery_control` takes over ('recover'); it does
   the same for a limit-cycle set-point outside (9) (then reported as 'avoid').
3. Cut guard (not in the paper): within ``guard_margin`` of an ellipse of influence (or inside
   it), a waypoint or recovery command that turns more toward the obstacle than its limit
   cycle is replaced by the cycle's ('avoid'); see :func:`_cut_guard`.

The output is saturated to the vehicle's ranges and rate-limited from the measured
(speed, steering) by what the actuators follow in one control period, so a switch between
controllers never commands a step the actuators cannot follow.

Moving obstacles (extensions beyond the paper, whose limit cycles are built around static
obstacles; given through ``obstacle_velocities``, ego-frame m/s):

4. Prediction. The vehicle is assumed to head straight for the waypoint at
   ``max(speed, prediction_speed)``; a moving obstacle's centre is advanced along its velocity to
   the time of closest approach of that relative motion, capped at ``prediction_horizon``
   (:func:`~baselines.mca_analytic.limit_cycle.predicted_obstacle`, inlined in
   :func:`_influences`), and its ellipse of influence grows by its speed times
   ``reaction_time``. The hindering test, the frame R_OT, the direction rule, the limit cycle
   and the cut guard then all use this predicted ellipse: the car goes round the place where
   the two would meet, not round where the obstacle is now, and an obstacle that will have
   crossed the way before the car gets there does not hinder at all. (Without it, obstacles
   moving at 0.2-0.5 m/s across a leg were avoided round their current position, mostly on the
   side they were heading for, and ran into the car from the side.) The car's own heading, which
   swings while it tracks a set-point, made a worse reference for the relative motion than the
   direction of the waypoint (98.5% success and 3 collisions against 100% and none on the
   validation suite).
5. Merging. A moving obstacle crosses whatever lies in its way, static obstacles included (the
   generator keeps a 4 m gap between static ones only), and avoiding one limit cycle at a time
   then steers the car into the other obstacle, or into the gap between the two, narrower than
   the car, or flips the direction of avoidance as the nearest one changes. Every cluster of
   ellipses of influence that overlap and include a moving one is replaced by one enclosing
   ellipse (:func:`enclosing_ellipse`), avoided as a single obstacle. Clusters of static
   obstacles only are left as they are.

With all velocities zero (or ``obstacle_velocities=None``) 4-5 do nothing and the selection is
exactly the static one (tests/test_selection.py, tests/test_mca_policy.py). On the 200 layouts
of the validation suite of MCAWaypointDynamic-v0: the static view 77.5% success, 45
collisions (76%, 48 before the other changes of this module and of the control law); with 4
alone 91%, 18; with 4 and 5 100%, 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from baselines.mca_analytic.control_law import (
    Gains,
    RecoveryGains,
    Regularization,
    control_with_errors,
    recovery_control,
)
from baselines.mca_analytic.limit_cycle import influence_ellipse, limit_cycle_setpoint
from mca_gym.validation import require_non_negative, require_positive
from mca_gym.simulator.vehicle import VehicleParams, rate_limit

#: The vehicle's pose in its own frame.
EGO_POSE = (0.0, 0.0, 0.0)

HALF_PI = 0.5 * math.pi

#: Gains of eq. 8-13 for tracking a set-point that moves with the vehicle or a moving target
#: (the limit-cycle set-point, the formation's virtual targets): the :class:`Gains` defaults.
TRACKING_GAINS = Gains()

#: Gains of eq. 8-13 for reaching a waypoint, with ``MCAConfig.distance_scale`` = 3 m: heading
#: sensitivity K_theta + K_d L_d / K_o = 0.525 /m, so the sampled loop gain v_max T_s k stays
#: <= 4/9 (no weave) for |e_theta| up to 60 deg (control_law module docstring). Tuned on the
#: validation suites only: RMS steering rate 0.54 -> 0.24 rad/s on MCAWaypoint-v0, steps at
#: the rate limit 27% -> 3%, with the same success and no collision.
WAYPOINT_GAINS = Gains(K_d=0.15, K_l=0.3, K_o=2.0, K_x=3.0, K_theta=0.3, K_RT=0.02)


@dataclass(frozen=True)
class MCAConfig:
    """Parameters of the analytic MCA controller."""

    gains: Gains = field(default_factory=lambda: TRACKING_GAINS)
    """K of eq. 8-13 for tracking the limit-cycle set-point (avoidance) and for the final
    approach (``final_approach_radius``)."""
    waypoint_gains: Gains = field(default_factory=lambda: WAYPOINT_GAINS)
    """K of eq. 8-13 for reaching the waypoint (the 'target' controller). Chosen from the
    heading-loop analysis of :mod:`~baselines.mca_analytic.control_law` (loop gain <= 4/9 at
    v_max for |e_theta| up to 60 deg, with ``distance_scale``); the formation followers, which
    track moving targets at short range, keep :data:`TRACKING_GAINS`."""
    regularization: Regularization = field(default_factory=Regularization)
    """Neighbourhoods where eq. 13 is regularized."""
    recovery: RecoveryGains = field(default_factory=RecoveryGains)
    """Behaviour outside condition (9)."""
    margin: float = 0.6
    """Safety margin in m added to R_R to grow an obstacle into its ellipse of influence. 0.6 m
    with the waypoint gains (validation suites: 0.5 m left one collision with a moving obstacle
    on MCAWaypointDynamic-v0; 0.6 m none, and a least clearance of 0.47 m on MCAWaypoint-v0);
    the formation followers keep 0.5 m (:func:`~baselines.mca_analytic.formation_policy.follower_mca_config`)."""
    mu: float = 0.12
    """mu of eq. 1-2 (1/m^2 times the field's speed unit): how sharply the field converges. Tuned
    on the 200 validation layouts of each MCAWaypoint suite with the waypoint gains: 0.2 gave
    an RMS steering rate of 0.251 rad/s and a least clearance of 0.02 m on MCAWaypointDynamic-v0
    (the set-point swings as the field pulls hard onto the cycle), 0.3 two collisions, and 0.10,
    0.12 and 0.15 gave 0.236-0.243 rad/s, no collision and a least clearance >= 0.46 m; 0.12
    also lowered the rate on the cluttered and corridor suites (0.241 -> 0.231, 0.242 -> 0.225).
    The formation followers keep 0.2."""
    R_S: float = 1.0
    """Radius in m of the circle around the vehicle where the ELC set-point is taken
    (sec. II-C.3.b); 0 for heading-only control."""
    avoid_speed: float = 1.0
    """v_T of the avoidance set-point, in m/s."""
    control_period: float = 0.1
    """T_s in s: the command is rate-limited to what the actuators follow in this time."""
    cut_guard: bool = True
    """Apply the cut guard (not in the paper, see _cut_guard); False gives the paper's
    selection alone (for ablations)."""
    guard_margin: float = 1.0
    """Distance in m, added to the semi-axes of an ellipse of influence, within which the cut
    guard acts (0: only inside the ellipse of influence). Tuned on the validation suites: with 0,
    the waypoint law, weaving toward its target line, cut into the ellipse of influence of an
    obstacle that did not hinder the straight way in 2 of the 200 MCAWaypoint-v0 layouts
    (clearance 0.13 and 0.17 m); with 1 m the least clearance of every layout is >= 0.35 m."""
    stop_radius: float = 0.5
    """Distance in m to a final target (v_T = 0) within which stopping is accepted and no
    recovery is started (the task's default E_dis)."""
    line_scale: float = 4.0
    """L in m of the bounded target-line term of the control law (``line_scale`` of
    :func:`~baselines.mca_analytic.control_law.target_reaching_control`, an extension beyond the
    paper); math.inf gives eq. 8-13 as printed. Tuned on the validation suites: L = 4 m made the
    6 wall collisions of MCAWaypointCorridor-v0 and the obstacle collision of MCAWaypoint-v0
    disappear with the least wall clearance >= 1.2 m in 99% of the corridor layouts (0.7 m for
    L = 6, 0.5 m for L = 8; 3 m and below cost more in the share of switches inside E_dis)."""
    distance_scale: float = 3.0
    """L_d in m of the bounded distance term of the waypoint law (``distance_scale`` of
    :func:`~baselines.mca_analytic.control_law.target_reaching_control`, an extension beyond the
    paper); math.inf gives eq. 8-13 as printed. It caps the distance term's share of the
    heading-loop gain at K_d L_d / K_o (module docstring of the control law)."""
    final_approach_radius: float = 3.0
    """Distance in m to a final target (v_T = 0) within which the waypoint law uses ``gains``
    (the stiff tracking gains, distance term as printed) instead of ``waypoint_gains``: near the
    target d is small, so the loop gain v T_s k stays low with them, and they bring the car to
    rest on the target (within 0.1 m) where the soft waypoint gains stop up to 0.27 m beside it
    (the lateral loop is slower than the longitudinal one). 0 for the waypoint gains throughout."""
    prediction_horizon: float = 6.0
    """Cap in s on the time of closest approach at which a moving obstacle is predicted (a
    constant velocity is not to be trusted for ever). Validation suite of MCAWaypointDynamic-v0:
    4 s gave 99.5% success, 6 s and 8 s 100%."""
    reaction_time: float = 1.0
    """A moving obstacle's ellipse of influence grows by its speed times this, in s (1.5 s: the
    same success, less clearance on the way round the grown ellipses)."""
    prediction_speed: float = 1.0
    """Least vehicle speed in m/s assumed in the prediction (a car at rest will move); the
    measured speed above it (2 m/s throughout: 99% success)."""
    merge_moving: bool = True
    """Replace overlapping ellipses of influence that include a moving obstacle by one enclosing
    ellipse (module docstring, item 5); False for ablations."""

    def __post_init__(self) -> None:
        require_positive("MCAConfig", self, ("margin", "mu", "avoid_speed", "control_period", "stop_radius", "prediction_speed"))
        require_non_negative(
            "MCAConfig", self, ("R_S", "guard_margin", "prediction_horizon", "reaction_time", "final_approach_radius")
        )
        if not self.line_scale > 0.0:  # math.inf allowed: the law as printed
            raise ValueError(f"MCAConfig.line_scale must be positive (math.inf allowed), got {self.line_scale!r}")
        if not self.distance_scale > 0.0:
            raise ValueError(f"MCAConfig.distance_scale must be positive (math.inf allowed), got {self.distance_scale!r}")


# ------------------------------------------------------------------------ obstacle geometry
# An obstacle as the selection sees it, all plain floats in the ego frame: its ellipse of
# influence (centre h, k, semi-axes a_lc, b_lc, orientation omega and its cosine and sine) and
# its velocity (ux, uy). Built once per call, so the tests below cost no trigonometry.
Influence = tuple  # (h, k, a_lc, b_lc, omega, cos omega, sin omega, ux, uy)

#: Unit circle sampled at 16 points (the boundary samples of _overlap and enclosing_ellipse).
_CIRCLE = tuple((math.cos(2.0 * math.pi * i / 16), math.sin(2.0 * math.pi * i / 16)) for i in range(16))

#: A trigonometric polynomial of degree 2 (a quadratic form on an ellipse's boundary, in its
#: parameter t) exceeds its largest value at 16 equally spaced t by at most the factor
#: sec(2 pi / 16): the margin on the sampled maxima of enclosing_ellipse.
_SAMPLED_MAX_FACTOR = 1.0 / math.cos(math.pi / 8.0)


def _boundary_in(p: Influence, q: Influence) -> tuple[float, float, float, float, float, float]:
    """(u0, u1, u2, w0, w1, w2): the boundary of q, c_q + a_q cos t e1_q + b_q sin t e2_q, in the
    axes of p scaled to its unit circle, as (u0 + u1 cos t + u2 sin t, w0 + w1 cos t + w2 sin t);
    F_p on it is the sum of their squares (< 1 inside p)."""
    hp, kp, ap, bp, _, cp, sp = p[:7]
    hq, kq, aq, bq, _, cq, sq = q[:7]
    dx, dy = hq - hp, kq - kp
    cc, ss, cs, sc = cp * cq, sp * sq, cp * sq, sp * cq
    return (
        (cp * dx + sp * dy) / ap, aq * (cc + ss) / ap, bq * (sc - cs) / ap,
        (cp * dy - sp * dx) / bp, aq * (cs - sc) / bp, bq * (cc + ss) / bp,
    )


def _dips_into(p: Influence, q: Influence) -> bool:
    """Whether q's centre or one of 16 points of its boundary lies inside p."""
    u0, u1, u2, w0, w1, w2 = _boundary_in(p, q)
    if u0 * u0 + w0 * w0 < 1.0:
        return True
    for c, s in _CIRCLE:
        u, w = u0 + u1 * c + u2 * s, w0 + w1 * c + w2 * s
        if u * u + w * w < 1.0:
            return True
    return False


def _overlap(p: Influence, q: Influence) -> bool:
    """Whether two ellipses of influence overlap (bounding-circle test first, then each centre
    and 16 boundary points of each tested against the other)."""
    if math.hypot(p[0] - q[0], p[1] - q[1]) > max(p[2], p[3]) + max(q[2], q[3]):
        return False
    return _dips_into(p, q) or _dips_into(q, p)


def enclosing_ellipse(members: Sequence[Influence]) -> Influence:
    """An ellipse (with zero velocity) that encloses the given ellipses of influence.

    Its axes are the principal axes of the members' boundaries (sampled uniformly in their
    parameter: the mean of the centres, and the centres' scatter plus a^2/2 and b^2/2 along each
    member's axes); its centre and aspect ratio those of the members' exact bounding box in
    those axes. It is scaled to the largest value of its quadratic form at 16 boundary points of
    each member, times the bound sec(pi/8) on what lies between the samples, so every member is
    inside it.
    """
    n = len(members)
    mx = sum(inf[0] for inf in members) / n
    my = sum(inf[1] for inf in members) / n
    sxx = syy = sxy = 0.0
    for h, k, a, b, _, c, s in (inf[:7] for inf in members):
        dx, dy, a2, b2 = h - mx, k - my, a * a, b * b
        sxx += dx * dx + 0.5 * (a2 * c * c + b2 * s * s)
        syy += dy * dy + 0.5 * (a2 * s * s + b2 * c * c)
        sxy += dx * dy + 0.5 * (a2 - b2) * c * s
    om = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    C, S = math.cos(om), math.sin(om)
    x0 = y0 = math.inf
    x1 = y1 = -math.inf
    local = []
    for h, k, a, b, _, c, s in (inf[:7] for inf in members):
        xc, yc = C * (h - mx) + S * (k - my), C * (k - my) - S * (h - mx)
        # the member's boundary in the new axes: (xc + ax cos t + bx sin t, yc + ay cos t + by sin t)
        ax, bx = a * (C * c + S * s), b * (S * c - C * s)
        ay, by = a * (C * s - S * c), b * (S * s + C * c)
        rx, ry = math.hypot(ax, bx), math.hypot(ay, by)  # support half-widths, exact
        x0, x1 = min(x0, xc - rx), max(x1, xc + rx)
        y0, y1 = min(y0, yc - ry), max(y1, yc + ry)  # (a few members: min/max are cheap here)
        local.append((xc, yc, ax, bx, ay, by))
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    hx, hy = max(0.5 * (x1 - x0), 1e-6), max(0.5 * (y1 - y0), 1e-6)
    level = 0.0
    for xc, yc, ax, bx, ay, by in local:
        u0, u1, u2 = (xc - cx) / hx, ax / hx, bx / hx
        w0, w1, w2 = (yc - cy) / hy, ay / hy, by / hy
        for c, s in _CIRCLE:
            u, w = u0 + u1 * c + u2 * s, w0 + w1 * c + w2 * s
            f = u * u + w * w
            if f > level:
                level = f
    scale = math.sqrt(level * _SAMPLED_MAX_FACTOR)
    return (mx + C * cx - S * cy, my + S * cx + C * cy, hx * scale, hy * scale, om, C, S, 0.0, 0.0)


def _merge_clusters(infs: list[Influence], pairs: list[tuple[int, int]]) -> list[Influence] | None:
    """The ellipses of influence with every cluster of overlapping ones (among the candidate
    pairs) replaced by its :func:`enclosing_ellipse`; None if no pair overlaps."""
    n = len(infs)
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    merged = False
    for i, j in pairs:
        ri, rj = root(i), root(j)
        if ri != rj and _overlap(infs[i], infs[j]):
            parent[rj] = ri
            merged = True
    if not merged:
        return None
    groups: dict[int, list[Influence]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(infs[i])
    return [g[0] if len(g) == 1 else enclosing_ellipse(g) for g in groups.values()]


def _frame_axis(inf: Influence, gx: float, gy: float) -> tuple[float, float]:
    """Unit X_OT: from the (predicted) centre toward the target (world X if they coincide)."""
    ex, ey = gx - inf[0], gy - inf[1]
    n = math.hypot(ex, ey)
    if n > 0.0:
        return ex / n, ey / n
    return 1.0, 0.0


def _hinder_key(inf: Influence, gx: float, gy: float) -> tuple[float, float] | None:
    """(entry fraction, centre distance) when the obstacle hinders the way to (gx, gy), else None.

    Hindering as :func:`~baselines.mca_analytic.limit_cycle.is_hindering` (x_RO < 0 and the
    segment origin -> goal meets the closed ellipse of influence, closed form of
    :func:`segment_min_level`); the fraction as :func:`segment_entry_fraction` (1 if none).
    """
    h, k, a, b, _, c, s = inf[:7]
    # the segment's least level first (most obstacles are off the way: no square root then)
    u0x, u0y = (-c * h - s * k) / a, (s * h - c * k) / b
    dux, duy = (c * gx + s * gy) / a, (-s * gx + c * gy) / b
    qa = dux * dux + duy * duy
    qb = u0x * dux + u0y * duy
    t = 0.0 if qa <= 0.0 else min(max(-qb / qa, 0.0), 1.0)
    mx, my = u0x + t * dux, u0y + t * duy
    if mx * mx + my * my > 1.0:
        return None
    ex, ey = _frame_axis(inf, gx, gy)
    if -(ex * h + ey * k) >= 0.0:  # x_RO of the vehicle (at the origin)
        return None
    qc = u0x * u0x + u0y * u0y - 1.0
    entry = 1.0
    if qc <= 0.0:
        entry = 0.0
    elif qa > 0.0 and qb * qb - qa * qc >= 0.0:
        t = (-qb - math.sqrt(qb * qb - qa * qc)) / qa
        if 0.0 <= t <= 1.0:
            entry = t
    return entry, math.hypot(h, k)


def _closest(infs: Sequence[Influence], gx: float, gy: float) -> int | None:
    best = None
    best_row = None
    for row, inf in enumerate(infs):
        key = _hinder_key(inf, gx, gy)
        if key is not None and (best is None or key < best):
            best, best_row = key, row
    return best_row


def closest_hindering(
    obstacles: np.ndarray, goal_xy: Sequence[float], vehicle_radius: float, margin: float
) -> int | None:
    """Row of the hindering obstacle (:func:`is_hindering`, ellipse of influence R_R + margin)
    whose ellipse of influence the straight way to goal_xy meets first.

    Ties (e.g. the vehicle inside several ellipses of influence) go to the nearest centre.
    """
    infs = []
    for h, k, a, b, omega in np.asarray(obstacles, dtype=float).reshape(-1, 5).tolist():
        a_lc, b_lc = influence_ellipse(a, b, vehicle_radius, margin)
        infs.append((h, k, a_lc, b_lc, omega, math.cos(omega), math.sin(omega), 0.0, 0.0))
    return _closest(infs, float(goal_xy[0]), float(goal_xy[1]))


# ------------------------------------------------------------------------ controllers
def _needs_recovery(errors: tuple, v: float) -> bool:
    """Outside condition (9), or eq. 10 gives v <= 0 (a car that cannot reverse would stop)."""
    e_th, e_rt = errors[3], errors[4]
    return not (-HALF_PI < e_rt < HALF_PI and -HALF_PI < e_th < HALF_PI) or v <= 0.0


def _direction(inf: Influence, gx: float, gy: float) -> int:
    """r of the y_RO rule of [36]: +1 (clockwise) when y_RO >= 0, else -1."""
    ex, ey = _frame_axis(inf, gx, gy)
    y_ro = ey * inf[0] - ex * inf[1]  # Y_OT = (-ey, ex), the vehicle at -(h, k) from the centre
    return 1 if y_ro >= 0.0 else -1


def _avoidance(
    inf: Influence, gx: float, gy: float, params: VehicleParams, config: MCAConfig
) -> tuple[float, float, int]:
    """(v, gamma, r) following the obstacle's limit cycle (set-point of sec. II-C.3.b) in the
    direction r of the y_RO rule; the recovery steers toward the set-point outside (9)."""
    r = _direction(inf, gx, gy)
    sx, sy, sth = limit_cycle_setpoint((0.0, 0.0), inf[:2], inf[2], inf[3], inf[4], r, config.mu, config.R_S)
    target = (sx, sy, sth, config.avoid_speed, 0.0)
    v, gamma, errors = control_with_errors(
        EGO_POSE, target, config.gains, params.wheelbase, config.regularization, config.line_scale
    )
    if _needs_recovery(errors, v):
        v, gamma = recovery_control(EGO_POSE, target, params, config.recovery, avoid_orbit=False)
    return v, gamma, r


def saturate_and_rate_limit(
    v: float, gamma: float, speed: float, steering: float, params: VehicleParams, dt: float
) -> tuple[float, float]:
    """Clip (v, gamma) to the vehicle's ranges, then to what the actuators reach in dt."""
    v = min(max(v, params.v_min), params.v_max)
    gamma = min(max(gamma, -params.gamma_max), params.gamma_max)
    return (
        rate_limit(speed, v, params.accel_max, dt),
        rate_limit(steering, gamma, params.steer_rate_max, dt),
    )


def _reach(
    x_t: float, y_t: float, th_t: float, v_t: float, params: VehicleParams, config: MCAConfig, c_t: float = 0.0
) -> tuple[float, float, str]:
    """(v, gamma, mode) of the control law toward the target, or of the recovery."""
    target = (x_t, y_t, th_t, v_t, c_t)
    if v_t == 0.0 and x_t * x_t + y_t * y_t <= config.final_approach_radius**2:
        gains, distance_scale = config.gains, math.inf  # final approach (MCAConfig.final_approach_radius)
    else:
        gains, distance_scale = config.waypoint_gains, config.distance_scale
    v, gamma, errors = control_with_errors(
        EGO_POSE, target, gains, params.wheelbase, config.regularization, config.line_scale, distance_scale
    )
    arrived = v_t == 0.0 and errors[2] <= config.stop_radius
    if not arrived and _needs_recovery(errors, v):
        v, gamma = recovery_control(EGO_POSE, target, params, config.recovery)
        return v, gamma, "recover"
    return v, gamma, "target"


def _cut_guard(
    infs: Sequence[Influence], gx: float, gy: float, gamma: float, params: VehicleParams, config: MCAConfig
) -> tuple[float, float] | None:
    """The limit cycle's (v, gamma) where the waypoint command would cut into an ellipse of
    influence that the vehicle is in or within ``guard_margin`` of, else None.

    Not in the paper, which lets the target law take over once x_RO >= 0: past that axis the
    rear half of an (elongated) obstacle still lies ahead, and the law, converging to the target
    line at full lock, cuts into it; and an obstacle beside the straight way does not hinder,
    while the law's actual path toward the target line may bend into it. Near an ellipse of
    influence, the command that turns more toward the obstacle (the side r of the direction
    rule) than its limit cycle does is replaced by the cycle's. The vehicle thus leaves the
    cycle when the waypoint needs less turning than the cycle, so it never orbits.
    """
    grow = config.guard_margin
    for inf in infs:
        h, k, a, b, _, c, s = inf[:7]
        u, w = (-c * h - s * k) / (a + grow), (s * h - c * k) / (b + grow)
        if u * u + w * w >= 1.0:
            continue
        v_a, gamma_a, r = _avoidance(inf, gx, gy, params, config)
        # r = +1 (clockwise): the obstacle is on the right, toward it is a smaller gamma
        if r * (gamma_a - gamma) > 0.0:
            return v_a, gamma_a
    return None


def _as_rows(array: object, width: int) -> list:
    """Rows of plain floats from an (n, width) array, a flat one, or a list of rows."""
    if isinstance(array, list) and (not array or (isinstance(array[0], tuple) and len(array[0]) == width)):
        return array
    return np.asarray(array, dtype=float).reshape(-1, width).tolist()


def _influences(
    rows: list, velocities: list | None, x_t: float, y_t: float, speed: float, params: VehicleParams, config: MCAConfig
) -> list[Influence]:
    """The ellipses of influence that can matter, moving ones predicted and merged (items 4-5).

    An ellipse of influence whose nearest point is farther than the waypoint cannot hinder (the
    straight way does not reach it), nor trigger the cut guard if it is farther than
    guard_margin: it is left out, which changes nothing but the cost.
    """
    grow = params.radius + config.margin
    d_goal = math.hypot(x_t, y_t)
    reach = max(d_goal, config.guard_margin if config.cut_guard else 0.0)
    moving = velocities is not None and any(ux != 0.0 or uy != 0.0 for ux, uy in velocities)
    if not moving:
        out = []
        for h, k, a, b, om in rows:
            a_lc, b_lc = a + grow, b + grow
            if math.hypot(h, k) - (a_lc if a_lc > b_lc else b_lc) <= reach:
                out.append((h, k, a_lc, b_lc, om, math.cos(om), math.sin(om), 0.0, 0.0))
        return out
    # item 4: the vehicle heads for the waypoint at max(speed, prediction_speed)
    v_ref = max(float(speed), config.prediction_speed)
    vel_x, vel_y = (v_ref * x_t / d_goal, v_ref * y_t / d_goal) if d_goal > 0.0 else (v_ref, 0.0)
    horizon, reaction = config.prediction_horizon, config.reaction_time
    pre = []  # (h, k, a_lc, b_lc, omega, ux, uy, bounding radius, near)
    for (h, k, a, b, om), (ux, uy) in zip(rows, velocities):
        a_lc, b_lc = a + grow, b + grow
        if ux != 0.0 or uy != 0.0:
            # predicted_obstacle, inlined: closest approach of the relative motion, capped
            wx, wy = ux - vel_x, uy - vel_y
            w2 = wx * wx + wy * wy
            t = min(max(-(h * wx + k * wy) / w2, 0.0), horizon) if w2 > 0.0 else 0.0
            h, k = h + ux * t, k + uy * t
            extra = math.hypot(ux, uy) * reaction
            a_lc, b_lc = a_lc + extra, b_lc + extra
        radius = a_lc if a_lc > b_lc else b_lc
        pre.append((h, k, a_lc, b_lc, om, ux, uy, radius, math.hypot(h, k) - radius <= reach))
    pairs = []
    if config.merge_moving:  # item 5: candidate pairs, a moving one and a near one, circles touching
        n = len(pre)
        for i in range(n):
            p = pre[i]
            for j in range(i + 1, n):
                q = pre[j]
                if (p[5] != 0.0 or p[6] != 0.0 or q[5] != 0.0 or q[6] != 0.0) and (p[8] or q[8]):
                    if math.hypot(p[0] - q[0], p[1] - q[1]) <= p[7] + q[7]:
                        pairs.append((i, j))
    if pairs:
        infs = [(h, k, a, b, om, math.cos(om), math.sin(om), ux, uy) for h, k, a, b, om, ux, uy, _, _ in pre]
        merged = _merge_clusters(infs, pairs)
        if merged is not None:
            return [q for q in merged if math.hypot(q[0], q[1]) - (q[2] if q[2] > q[3] else q[3]) <= reach]
        return [inf for inf, p in zip(infs, pre) if p[8]]
    return [(h, k, a, b, om, math.cos(om), math.sin(om), ux, uy) for h, k, a, b, om, ux, uy, _, near in pre if near]


def mca_command(
    speed: float,
    steering: float,
    waypoint: Sequence[float],
    obstacles: np.ndarray,
    params: VehicleParams = VehicleParams(),
    config: MCAConfig = MCAConfig(),
    obstacle_velocities: np.ndarray | None = None,
) -> tuple[float, float, str]:
    """(v_cmd, gamma_cmd, mode) of the MCA of Fig. 10 in the ego frame.

    waypoint = (x_T, y_T, theta_T, v_T) or (x_T, y_T, theta_T, v_T, c_T) in the ego frame
    (v_T = 0 for the final one; c_T, the target's path curvature in 1/m, defaults to 0 as for
    a waypoint or a straight-moving target); obstacles = (K, 5) array of (h, k, a, b, omega) in
    the ego frame (or a list of K 5-tuples of floats); speed and steering are the measured
    actuator states. obstacle_velocities = (K, 2) ego-frame velocities (vx, vy) in m/s of the
    obstacles (None: all static), used by items 4-5 of the module docstring. mode is 'avoid',
    'target' or 'recover'.
    """
    x_t, y_t, th_t, v_t = float(waypoint[0]), float(waypoint[1]), float(waypoint[2]), float(waypoint[3])
    c_t = float(waypoint[4]) if len(waypoint) > 4 else 0.0
    rows = _as_rows(obstacles, 5)
    velocities = None
    if obstacle_velocities is not None:
        velocities = _as_rows(obstacle_velocities, 2)
        if len(velocities) != len(rows):
            raise ValueError(
                f"obstacle_velocities needs one row per obstacle: {len(velocities)} rows for {len(rows)} obstacles"
            )
    infs = _influences(rows, velocities, x_t, y_t, speed, params, config) if rows else []
    row = _closest(infs, x_t, y_t)
    if row is not None:
        v, gamma, _ = _avoidance(infs[row], x_t, y_t, params, config)
        mode = "avoid"
    else:
        v, gamma, mode = _reach(x_t, y_t, th_t, v_t, params, config, c_t)
        guard = _cut_guard(infs, x_t, y_t, gamma, params, config) if config.cut_guard and infs else None
        if guard is not None:
            v, gamma = guard
            mode = "avoid"
    v_cmd, gamma_cmd = saturate_and_rate_limit(v, gamma, speed, steering, params, config.control_period)
    return v_cmd, gamma_cmd, mode
