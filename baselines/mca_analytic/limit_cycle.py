"""Elliptic limit cycles (ELC) for obstacle avoidance, eq. 1-5, sec. II-B.2 and II-C.3.b.

The ellipse A x^2 + B y^2 + C x y = 1 (eq. 3-5) has semi-axes a_lc (along the direction Omega)
and b_lc. The field of eq. 1-2 is ``r J grad(F)/2 + mu p (1 - F)`` with F = A x^2 + B y^2 + C x y:
the rotation part is tangent to the level sets of F (clockwise for r = +1), the mu part pulls
every point, inside or outside, onto the ellipse, which is therefore a limit cycle.

For avoidance the limit cycle is the obstacle's ellipse grown by the vehicle's radius R_R and a
safety margin (:func:`influence_ellipse`). The per-obstacle frame R_OT has its X axis from the
obstacle's centre toward the current target; the vehicle's ordinate y_RO there chooses the
direction of avoidance, and the obstacle hinders while x_RO < 0 and the straight way to the
target crosses the ellipse of influence (:func:`is_hindering`).

The set-point integration (:func:`limit_cycle_setpoint`) takes 3 RK4 steps per R_S and finds
the exit point on the cubic Hermite interpolant of the last step: within 2 mm and 2e-3 rad of an
adaptive reference integration, at a third of the cost of the former 10 steps with a chord.

Moving obstacles (an extension beyond the paper, whose ELC avoids static obstacles):
:func:`closest_approach_time` and :func:`predicted_obstacle` give the centre where an obstacle
moving at constant velocity will be at the time of closest approach to the vehicle (capped), and
the growth of its ellipse of influence by its motion over a reaction time. The selection
(:mod:`baselines.mca_analytic.selection`) builds the limit cycle around that predicted ellipse.
For a zero velocity they return the static obstacle unchanged.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

#: Field magnitude below which its direction is taken as undefined (only near the centre).
_FIELD_TINY = 1e-300


def elc_coefficients(a: float, b: float, omega: float) -> tuple[float, float, float]:
    """(A, B, C) of eq. 3-5 for semi-axes a = a_lc, b = b_lc and orientation omega (rad).

    Works elementwise on numpy arrays too.
    """
    scalar = np.ndim(a) == 0 and np.ndim(b) == 0 and np.ndim(omega) == 0
    sin, cos = (math.sin, math.cos) if scalar else (np.sin, np.cos)
    s, c = sin(omega), cos(omega)
    A = (s / b) ** 2 + (c / a) ** 2  # eq. 3
    B = (c / b) ** 2 + (s / a) ** 2  # eq. 4
    C = (1.0 / a**2 - 1.0 / b**2) * sin(2.0 * omega)  # eq. 5
    return A, B, C


def ellipse_level(
    xs: np.ndarray | float, ys: np.ndarray | float, a: float, b: float, omega: float
) -> np.ndarray | float:
    """F = A x^2 + B y^2 + C x y at (xs, ys) relative to the centre (1 on the ellipse)."""
    A, B, C = elc_coefficients(a, b, omega)
    return A * xs * xs + B * ys * ys + C * xs * ys


def elc_velocity(
    xs: np.ndarray | float,
    ys: np.ndarray | float,
    a: float,
    b: float,
    omega: float,
    r: int,
    mu: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(dx_s, dy_s) of eq. 1-2 at (xs, ys) relative to the ellipse centre; arrays in, arrays out.

    r = +1 turns clockwise, r = -1 counter-clockwise; mu > 0 sets the convergence rate.
    """
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    A, B, C = elc_coefficients(a, b, omega)
    pull = mu * (1.0 - A * xs * xs - B * ys * ys - C * xs * ys)
    dxs = r * (B * ys + 0.5 * C * xs) + xs * pull  # eq. 1
    dys = -r * (A * xs + 0.5 * C * ys) + ys * pull  # eq. 2
    return dxs, dys


def influence_ellipse(a: float, b: float, vehicle_radius: float, margin: float) -> tuple[float, float]:
    """Semi-axes (a_lc, b_lc) of the ellipse of influence: the obstacle's grown by R_R + margin."""
    grow = vehicle_radius + margin
    return a + grow, b + grow


def to_obstacle_frame(
    point_xy: Sequence[float], center_xy: Sequence[float], target_xy: Sequence[float]
) -> tuple[float, float]:
    """(x_RO, y_RO) of a point in R_OT: origin at the obstacle centre, X_OT toward the target.

    Y_OT is X_OT turned by +90 deg. If the target sits on the centre, X_OT is the world X axis.
    """
    ux, uy = float(target_xy[0]) - float(center_xy[0]), float(target_xy[1]) - float(center_xy[1])
    norm = math.hypot(ux, uy)
    if norm > 0.0:
        ux, uy = ux / norm, uy / norm
    else:
        ux, uy = 1.0, 0.0
    px, py = float(point_xy[0]) - float(center_xy[0]), float(point_xy[1]) - float(center_xy[1])
    return ux * px + uy * py, -uy * px + ux * py


def avoidance_direction(y_RO: float) -> int:
    """The direction rule of [36]: y_RO >= 0 gives +1 (clockwise), otherwise -1."""
    return 1 if y_RO >= 0.0 else -1


def _segment_in_unit_axes(
    p0_xy: Sequence[float], p1_xy: Sequence[float], center_xy: Sequence[float], a: float, b: float, omega: float
) -> tuple[float, float, float, float]:
    """The segment p0 -> p1 as u0 + t du, t in [0, 1], in the ellipse's axes scaled by (1/a, 1/b)
    (the ellipse of eq. 3-5 is then the unit circle); returns (u0x, u0y, dux, duy)."""
    c, s = math.cos(omega), math.sin(omega)
    x0, y0 = float(p0_xy[0]) - float(center_xy[0]), float(p0_xy[1]) - float(center_xy[1])
    dx, dy = float(p1_xy[0]) - float(p0_xy[0]), float(p1_xy[1]) - float(p0_xy[1])
    return (c * x0 + s * y0) / a, (-s * x0 + c * y0) / b, (c * dx + s * dy) / a, (-s * dx + c * dy) / b


def segment_min_level(
    p0_xy: Sequence[float],
    p1_xy: Sequence[float],
    center_xy: Sequence[float],
    a: float,
    b: float,
    omega: float,
) -> float:
    """Smallest F (eq. 3-5 ellipse, 1 on its boundary) over the segment p0 -> p1, closed form.

    In the ellipse's axes scaled by (1/a, 1/b), F is |u0 + t du|^2, a convex quadratic in t whose
    minimum over [0, 1] is at t* = clip(-u0.du / |du|^2, 0, 1).
    """
    u0x, u0y, dux, duy = _segment_in_unit_axes(p0_xy, p1_xy, center_xy, a, b, omega)
    den = dux * dux + duy * duy
    t = 0.0 if den <= 0.0 else min(max(-(u0x * dux + u0y * duy) / den, 0.0), 1.0)
    ux, uy = u0x + t * dux, u0y + t * duy
    return ux * ux + uy * uy


def segment_entry_fraction(
    p0_xy: Sequence[float],
    p1_xy: Sequence[float],
    center_xy: Sequence[float],
    a: float,
    b: float,
    omega: float,
) -> float | None:
    """Fraction t in [0, 1] of the segment p0 -> p1 where it first meets the closed ellipse.

    0 when p0 is inside; None when the segment misses the ellipse. Closed form: the smaller root
    of |u0 + t du|^2 = 1 in the scaled axes of :func:`segment_min_level`.
    """
    u0x, u0y, dux, duy = _segment_in_unit_axes(p0_xy, p1_xy, center_xy, a, b, omega)
    qc = u0x * u0x + u0y * u0y - 1.0
    if qc <= 0.0:
        return 0.0
    qa = dux * dux + duy * duy
    qb = 2.0 * (u0x * dux + u0y * duy)
    disc = qb * qb - 4.0 * qa * qc
    if qa <= 0.0 or disc < 0.0:
        return None
    t = (-qb - math.sqrt(disc)) / (2.0 * qa)  # qc > 0: both roots have the sign of -qb
    return t if 0.0 <= t <= 1.0 else None


def is_hindering(
    vehicle_xy: Sequence[float],
    target_xy: Sequence[float],
    center_xy: Sequence[float],
    a_lc: float,
    b_lc: float,
    omega: float,
) -> bool:
    """Whether the obstacle hinders: x_RO < 0 and the segment vehicle -> target meets the
    (closed) ellipse of influence (sec. II-B.2)."""
    x_ro, _ = to_obstacle_frame(vehicle_xy, center_xy, target_xy)
    if x_ro >= 0.0:
        return False
    return segment_min_level(vehicle_xy, target_xy, center_xy, a_lc, b_lc, omega) <= 1.0


def _unit_field(x: float, y: float, A: float, B: float, C: float, r: int, mu: float) -> tuple[float, float]:
    """Unit direction of eq. 1-2 at (x, y) relative to the centre (scalar, for integration).

    The field vanishes only at the centre: the rotation part is orthogonal to grad F and zero
    nowhere else, and the radial mu part has the component 2 mu F (1 - F) along grad F, zero
    only on the ellipse, where the rotation part is not. At the centre, guarded before dividing,
    the direction at (1e-9, 0) is used, so the result is always a unit vector.
    """
    pull = mu * (1.0 - A * x * x - B * y * y - C * x * y)
    fx = r * (B * y + 0.5 * C * x) + x * pull
    fy = -r * (A * x + 0.5 * C * y) + y * pull
    n = math.hypot(fx, fy)
    if n > _FIELD_TINY:
        return fx / n, fy / n
    px, py = 1e-9, 0.0
    pull = mu * (1.0 - A * px * px)
    fx = r * 0.5 * C * px + px * pull
    fy = -r * A * px + py * pull
    n = math.hypot(fx, fy)
    if n > _FIELD_TINY:
        return fx / n, fy / n
    return 1.0, 0.0  # unreachable for positive semi-axes; keeps the function total


def _hermite_exit(
    px: float, py: float, qx: float, qy: float, tx0: float, ty0: float, tx1: float, ty1: float, r2: float
) -> tuple[float, float]:
    """Point where the cubic Hermite arc p(t) from p (inside the circle |.| = R_S) to p + q
    (outside), with end tangents (tx0, ty0) and (tx1, ty1) (already scaled by the step), crosses
    the circle: the chord's crossing, refined by one Newton step on |p(t)|^2 = R_S^2.

    The arc is the trajectory's third-order interpolant from the two RK4 nodes and the field
    there; the chord's crossing alone is off by O(h^2). More Newton steps do not make the
    set-point more accurate: the RK4 error of the nodes dominates then.
    """
    qa = qx * qx + qy * qy
    qb = 2.0 * (px * qx + py * qy)
    qc = px * px + py * py - r2
    disc = max(qb * qb - 4.0 * qa * qc, 0.0)
    t = 0.0 if qa <= 0.0 else min(max((-qb + math.sqrt(disc)) / (2.0 * qa), 0.0), 1.0)
    # p(t) = p + t q + (t^3 - 2 t^2 + t)(m0 - q) + (t^3 - t^2)(m1 - q): the Hermite basis
    # rewritten around the chord (m0, m1 the scaled tangents)
    ax, ay = tx0 - qx, ty0 - qy
    bx, by = tx1 - qx, ty1 - qy
    t2 = t * t
    u, w = t2 * t - 2.0 * t2 + t, t2 * t - t2
    ex = px + t * qx + u * ax + w * bx
    ey = py + t * qy + u * ay + w * by
    du, dw = 3.0 * t2 - 4.0 * t + 1.0, 3.0 * t2 - 2.0 * t
    dg = 2.0 * (ex * (qx + du * ax + dw * bx) + ey * (qy + du * ay + dw * by))
    if dg != 0.0:
        t = min(max(t - (ex * ex + ey * ey - r2) / dg, 0.0), 1.0)
        t2 = t * t
        u, w = t2 * t - 2.0 * t2 + t, t2 * t - t2
        ex = px + t * qx + u * ax + w * bx
        ey = py + t * qy + u * ay + w * by
    return ex, ey


def limit_cycle_setpoint(
    vehicle_xy: Sequence[float],
    center_xy: Sequence[float],
    a_lc: float,
    b_lc: float,
    omega: float,
    r: int,
    mu: float,
    R_S: float,
    steps_per_radius: int = 3,
    max_arc_factor: float = 10.0,
) -> tuple[float, float, float]:
    """Set-point (x_T, y_T, theta_T) on the ELC trajectory from the vehicle (sec. II-C.3.b).

    The trajectory of eq. 1-2 started at the vehicle is integrated in arc length (RK4, fixed
    step min(R_S, a_lc, b_lc) / steps_per_radius) until it leaves the circle of radius R_S around the vehicle; the
    exit point is found on the cubic Hermite interpolant of the last step (its end points and the
    field's directions there, :func:`_hermite_exit`) and theta_T is the field's direction there.
    With the default 3 steps per radius the set-point is within about 2e-3 m and 2e-3 rad of the
    exact trajectory's for the vehicle anywhere from 0.3 to 2.5 times the cycle's size
    (tests/test_limit_cycle.py): that moves the steering command by some 0.005 rad, a twentieth
    of what the actuator follows in one control period. (10 steps, the former default, cost
    three times as much for errors below 1e-5.) The integration stops after max_arc_factor * R_S of
    arc length (a trajectory that never leaves the circle, e.g. a cycle smaller than it): the
    point reached is returned then. R_S = 0 gives heading-only control: (vehicle position, field
    direction at the vehicle).
    """
    a, b, om = float(a_lc), float(b_lc), float(omega)
    so, co = math.sin(om), math.cos(om)
    A = (so / b) ** 2 + (co / a) ** 2  # eq. 3-5 (elc_coefficients, scalar)
    B = (co / b) ** 2 + (so / a) ** 2
    C = (1.0 / a**2 - 1.0 / b**2) * math.sin(2.0 * om)
    hC = 0.5 * C
    cx, cy = float(center_xy[0]), float(center_xy[1])
    vx, vy = float(vehicle_xy[0]), float(vehicle_xy[1])
    x, y = vx - cx, vy - cy
    hypot = math.hypot
    tiny = _FIELD_TINY
    # The field's unit direction (_unit_field, whose fallback at the centre is kept) is written
    # out at each RK4 stage: the function calls cost a third of the integration.
    pull = mu * (1.0 - A * x * x - B * y * y - C * x * y)
    fx, fy = r * (B * y + hC * x) + x * pull, -r * (A * x + hC * y) + y * pull
    n = hypot(fx, fy)
    k1x, k1y = (fx / n, fy / n) if n > tiny else _unit_field(x, y, A, B, C, r, mu)
    if R_S <= 0.0:
        return vx, vy, math.atan2(k1y, k1x)
    # the step is cut for a cycle smaller than R_S (it would step across the whole cycle)
    h = min(R_S, a, b) / steps_per_radius
    hh, h6 = 0.5 * h, h / 6.0
    r2 = R_S * R_S
    x0, y0 = x, y
    for _ in range(int(math.ceil(max_arc_factor * R_S / h))):
        px, py = x + hh * k1x, y + hh * k1y
        pull = mu * (1.0 - A * px * px - B * py * py - C * px * py)
        fx, fy = r * (B * py + hC * px) + px * pull, -r * (A * px + hC * py) + py * pull
        n = hypot(fx, fy)
        k2x, k2y = (fx / n, fy / n) if n > tiny else _unit_field(px, py, A, B, C, r, mu)
        px, py = x + hh * k2x, y + hh * k2y
        pull = mu * (1.0 - A * px * px - B * py * py - C * px * py)
        fx, fy = r * (B * py + hC * px) + px * pull, -r * (A * px + hC * py) + py * pull
        n = hypot(fx, fy)
        k3x, k3y = (fx / n, fy / n) if n > tiny else _unit_field(px, py, A, B, C, r, mu)
        px, py = x + h * k3x, y + h * k3y
        pull = mu * (1.0 - A * px * px - B * py * py - C * px * py)
        fx, fy = r * (B * py + hC * px) + px * pull, -r * (A * px + hC * py) + py * pull
        n = hypot(fx, fy)
        k4x, k4y = (fx / n, fy / n) if n > tiny else _unit_field(px, py, A, B, C, r, mu)
        nx = x + h6 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        ny = y + h6 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
        pull = mu * (1.0 - A * nx * nx - B * ny * ny - C * nx * ny)
        fx, fy = r * (B * ny + hC * nx) + nx * pull, -r * (A * nx + hC * ny) + ny * pull
        n = hypot(fx, fy)
        m1x, m1y = (fx / n, fy / n) if n > tiny else _unit_field(nx, ny, A, B, C, r, mu)
        if (nx - x0) ** 2 + (ny - y0) ** 2 >= r2:
            ex, ey = _hermite_exit(x - x0, y - y0, nx - x, ny - y, h * k1x, h * k1y, h * m1x, h * m1y, r2)
            x, y = x0 + ex, y0 + ey
            ux, uy = _unit_field(x, y, A, B, C, r, mu)
            return x + cx, y + cy, math.atan2(uy, ux)
        x, y, k1x, k1y = nx, ny, m1x, m1y
    return x + cx, y + cy, math.atan2(k1y, k1x)


# --------------------------------------------------------------------------- moving obstacles
# Extension beyond the paper, whose ELC avoids static obstacles: an obstacle moving at a
# constant velocity is avoided where it will be when the vehicle passes it, with its ellipse of
# influence grown by what it moves during the vehicle's reaction. With a zero velocity every
# function below returns the static obstacle unchanged.


def closest_approach_time(
    rel_xy: Sequence[float], rel_velocity: Sequence[float], horizon: float
) -> float:
    """Time t* in [0, horizon] of the closest approach of two points moving at constant velocity.

    rel_xy is the obstacle's position relative to the vehicle, rel_velocity the obstacle's
    velocity minus the vehicle's: their distance |p + w t| is least at t = -p.w / |w|^2, clipped
    to [0, horizon] (0 when they move apart or |w| = 0, i.e. the distance never changes).
    """
    px, py = float(rel_xy[0]), float(rel_xy[1])
    wx, wy = float(rel_velocity[0]), float(rel_velocity[1])
    w2 = wx * wx + wy * wy
    if not w2 > 0.0:
        return 0.0
    return min(max(-(px * wx + py * wy) / w2, 0.0), horizon)


def predicted_obstacle(
    center_xy: Sequence[float],
    velocity: Sequence[float],
    vehicle_velocity: Sequence[float],
    horizon: float,
    reaction_time: float,
) -> tuple[float, float, float]:
    """(x, y, growth) of a moving obstacle for the hindering test and its limit cycle.

    All in the vehicle's frame (the vehicle at the origin): the centre is advanced along the
    obstacle's velocity to the time of closest approach (:func:`closest_approach_time` of the
    relative motion, capped at ``horizon`` seconds: a constant velocity is not to be trusted for
    ever), and ``growth = |velocity| * reaction_time`` is what it moves while the vehicle, which
    tracks a set-point on the cycle with a lag, reacts; it is added to both semi-axes of the
    ellipse of influence. A zero velocity returns the centre itself and growth 0.
    """
    h, k = float(center_xy[0]), float(center_xy[1])
    ux, uy = float(velocity[0]), float(velocity[1])
    if ux == 0.0 and uy == 0.0:
        return h, k, 0.0
    t = closest_approach_time((h, k), (ux - float(vehicle_velocity[0]), uy - float(vehicle_velocity[1])), horizon)
    return h + ux * t, k + uy * t, math.hypot(ux, uy) * reaction_time
