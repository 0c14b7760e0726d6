"""Parallel elliptic limit cycles (PELC), the orbits of the paper's cognitive navigation ([22]).

The ELC of eq. 1-5 (:mod:`~baselines.mca_analytic.limit_cycle`) orbits an ellipse grown by
R_R + margin: near the ends of an elongated obstacle it passes closer to it than beside its
flanks. The PELC orbits the curve *parallel* to the obstacle's ellipse, at a constant distance
``offset`` from its border (sec. II-B.2: "always parallel to the ellipse", which "leads to
equations of 8th order"): the clearance is the same all round.

Form used here: the ELC construction applied to the exact signed distance. Let d(p) be the
signed distance from p to the ellipse (h, k, a, b, Omega) (negative inside) and n(p) = grad d
the outward unit normal at the nearest border point (:func:`ellipse_signed_distance`). With the
scale s = sqrt(a b) and R = offset + s, put

    Phi = ((d + s) / R)^2,
    (dx, dy) = (d + s) [ (r / R^2) J n + mu (1 - Phi) n ],   J (n_x, n_y) = (n_y, -n_x),

the analogue of eq. 1-2 (r J grad F / 2 + mu p (1 - F)) with F replaced by Phi and the radial
vector p by (d + s) n. For a circle (a = b) d + s = |p| and n = p / |p|, so Phi = |p|^2 / R^2
and the field *is* eq. 1-2 for the circle of radius a + offset (tests/test_pelc.py checks it
to rounding). For any ellipse:

* along the normal, d' = n . (dx, dy) = mu (d + s)(1 - Phi), positive for d < offset and
  negative beyond: the distance error d - offset goes to 0 from inside and from outside, and the
  parallel curve d = offset is the limit cycle;
* across the normal the rotation part turns clockwise round the obstacle for r = +1 and
  counter-clockwise for r = -1, as in eq. 1-2, at the rate (d + s) / R^2, which vanishes nowhere
  but at the centre of a circle (s >= b and d >= -b, the depth of the centre);
* on the cycle the field is tangent to it with the speed 1 / R, and the convergence per unit arc
  length near it is 2 mu R, the circle's value: mu keeps the meaning it has in eq. 1-2.

The choice of s only scales the field (any s >= b keeps d + s >= 0); sqrt(a b), the radius of the
circle of equal area, gives the circle's field for a circle.

Relation to the degree-8 form: the parallel curve of an ellipse at distance o is the zero set of
a polynomial of degree 8 in (x, y) (the offset curve of a conic: eliminating the foot point
between the ellipse and |p - q| = o). That polynomial also vanishes on the inner parallel curve
(d = -o) and its gradient has no constant length, so a field built on it needs the spurious
branch and the cusps of the inner curve handled. The distance d is the same level set without
either: d is found as in D. Eberly, "Distance from a point to an ellipse" (2013), the root of a
monotone function of one variable (the quartic of the foot point in disguise), by Newton's
method from a bound on the side where it converges monotonically.

The paper's set-point on the cycle (sec. II-C.3.b) is :func:`pelc_setpoint`: the trajectory of
the field from the vehicle, integrated in arc length until it leaves the circle of radius R_S,
as :func:`~baselines.mca_analytic.limit_cycle.limit_cycle_setpoint` does for the ELC.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from baselines.mca_analytic.limit_cycle import _hermite_exit

#: Newton's iteration for the foot point stops when the step is below this (relative to 1 + |t|).
_NEWTON_TOL = 1e-14
_NEWTON_MAX = 60

Ellipse = Sequence[float]
"""An ellipse as the obstacle rows of the project: (h, k, a, b, Omega), centre, semi-axes, angle."""


def prepare_ellipse(ellipse: Ellipse) -> tuple:
    """The ellipse (h, k, a, b, Omega) with what every distance query needs computed once:
    (h, k, cos Omega, sin Omega, major, minor, swapped, (major / minor)^2, sqrt(a b),
    (major^2 - minor^2) / major); ``swapped`` when b > a (the major axis along the ellipse's y)."""
    h, k, a, b, om = (float(v) for v in ellipse[:5])
    if not (0.0 < a < math.inf and 0.0 < b < math.inf and math.isfinite(h) and math.isfinite(k) and math.isfinite(om)):
        raise ValueError(f"PELC ellipse must be finite (h, k, a, b, Omega) with positive semi-axes, got {tuple(ellipse)!r}")
    swap = a < b
    big, small = (b, a) if swap else (a, b)
    return (h, k, math.cos(om), math.sin(om), big, small, swap, (big / small) ** 2, math.sqrt(a * b),
            (big * big - small * small) / big)


def prepared_signed_distance(x: float, y: float, prep: tuple) -> tuple[float, float, float]:
    """:func:`ellipse_signed_distance` for an ellipse made by :func:`prepare_ellipse`."""
    h, k, c, s, a, b, swap, r0, _, evolute = prep
    dx, dy = x - h, y - k
    lx, ly = c * dx + s * dy, c * dy - s * dx
    if swap:
        lx, ly = ly, lx
    ax, ay = abs(lx), abs(ly)
    inside = (ax / a) ** 2 + (ay / b) ** 2 < 1.0
    # nearest border point (qx, qy) in the first quadrant, major axis along x (Eberly 2013)
    if ay > 0.0:
        if ax > 0.0:
            z0, z1 = ax / a, ay / b
            n0 = r0 * z0
            # g(t) = (n0 / (t + r0))^2 + (z1 / (t + 1))^2 - 1 is convex and decreasing on t > -1;
            # at this start g >= 0, so Newton's iterates rise monotonically to the root
            t = z1 - 1.0 if z1 - 1.0 > n0 - r0 else n0 - r0
            for _ in range(_NEWTON_MAX):
                tr, t1 = t + r0, t + 1.0
                u, w = n0 / tr, z1 / t1
                uu, ww = u * u, w * w
                dg = uu / tr + ww / t1
                if dg == 0.0:
                    break
                step = 0.5 * (uu + ww - 1.0) / dg  # g / -g'
                t += step
                if step <= _NEWTON_TOL * (1.0 + abs(t)):
                    break
            qx, qy = r0 * ax / (t + r0), ay / (t + 1.0)
        else:
            qx, qy = 0.0, b  # on the minor axis: the co-vertex
    elif ax < evolute:  # on the major axis inside, between the centres of curvature
        xde = ax / evolute
        qx, qy = a * xde, b * math.sqrt(max(1.0 - xde * xde, 0.0))
    else:
        qx, qy = a, 0.0
    nx, ny = qx / (a * a), qy / (b * b)
    norm = math.hypot(nx, ny)
    nx, ny = (nx / norm if lx >= 0.0 else -nx / norm), (ny / norm if ly >= 0.0 else -ny / norm)
    dist = math.hypot(ax - qx, ay - qy)
    if swap:
        nx, ny = ny, nx
    return (-dist if inside else dist), c * nx - s * ny, s * nx + c * ny


def ellipse_signed_distance(x: float, y: float, ellipse: Ellipse) -> tuple[float, float, float]:
    """(d, n_x, n_y): signed distance from (x, y) to the ellipse's border (negative inside), and
    the outward unit normal at the nearest border point, which is grad d.

    Exact to rounding (Newton on Eberly's monotone function of the foot point, see the module
    docstring). On the major axis inside, between the centres of curvature, two border points
    are nearest: the one on the side y >= 0 of the ellipse's frame is taken.
    """
    return prepared_signed_distance(float(x), float(y), prepare_ellipse(ellipse))


def _check(offset: float, r: int, mu: float) -> None:
    if not offset >= 0.0 or not math.isfinite(offset):
        raise ValueError(f"PELC offset must be a finite distance >= 0, got {offset!r}")
    if r not in (1, -1):
        raise ValueError(f"PELC direction r must be +1 or -1, got {r!r}")
    if not mu > 0.0 or not math.isfinite(mu):
        raise ValueError(f"PELC convergence mu must be positive and finite, got {mu!r}")


def _parts(x: float, y: float, prep: tuple, offset: float, mu: float) -> tuple[float, float, float, float, float]:
    """(d + s, 1 / R^2, mu (1 - Phi), n_x, n_y) of the module docstring at (x, y)."""
    d, nx, ny = prepared_signed_distance(x, y, prep)
    scale = prep[8]
    radius = offset + scale
    rho = d + scale
    return rho, 1.0 / (radius * radius), mu * (1.0 - (rho / radius) ** 2), nx, ny


def pelc_field(x: float, y: float, ellipse: Ellipse, offset: float, r: int, mu: float) -> tuple[float, float]:
    """(dx, dy) of the PELC at the world point (x, y): the field whose limit cycle is the curve at
    distance ``offset`` outside the ellipse (h, k, a, b, Omega), turning clockwise for r = +1 and
    counter-clockwise for r = -1, converging as mu (module docstring; eq. 1-2 for a circle)."""
    _check(offset, r, mu)
    rho, inv_r2, pull, nx, ny = _parts(float(x), float(y), prepare_ellipse(ellipse), offset, mu)
    return rho * (r * inv_r2 * ny + pull * nx), rho * (-r * inv_r2 * nx + pull * ny)


def _unit(x: float, y: float, prep: tuple, offset: float, r: int, mu: float) -> tuple[float, float]:
    """Unit direction of :func:`pelc_field` (defined everywhere: the bracket of the module
    docstring never vanishes, its two parts being orthogonal and the rotation part nonzero)."""
    _, inv_r2, pull, nx, ny = _parts(x, y, prep, offset, mu)
    fx, fy = r * inv_r2 * ny + pull * nx, -r * inv_r2 * nx + pull * ny
    n = math.hypot(fx, fy)
    return fx / n, fy / n


def pelc_direction(x: float, y: float, ellipse: Ellipse, offset: float, r: int, mu: float) -> float:
    """Heading (rad) of the PELC field at (x, y): the desired heading of heading-only control."""
    _check(offset, r, mu)
    ux, uy = _unit(float(x), float(y), prepare_ellipse(ellipse), offset, r, mu)
    return math.atan2(uy, ux)


def pelc_setpoint(
    vehicle_xy: Sequence[float],
    ellipse: Ellipse,
    offset: float,
    r: int,
    mu: float,
    R_S: float,
    steps_per_radius: int = 3,
    max_arc_factor: float = 10.0,
) -> tuple[float, float, float]:
    """Set-point (x_T, y_T, theta_T) on the PELC trajectory from the vehicle (sec. II-C.3.b).

    As :func:`~baselines.mca_analytic.limit_cycle.limit_cycle_setpoint`: RK4 in arc length on the
    unit field (step min(R_S, b) / steps_per_radius, b the smaller semi-axis), until the
    trajectory leaves the circle of radius R_S round the vehicle; the exit point on the cubic
    Hermite arc of the last step, theta_T the field's direction there. R_S = 0 gives the vehicle's
    position and the field's direction at it (heading-only control); after max_arc_factor * R_S
    of arc without leaving the circle, the point reached is returned.
    """
    _check(offset, r, mu)
    prep = prepare_ellipse(ellipse)
    vx, vy = float(vehicle_xy[0]), float(vehicle_xy[1])
    k1x, k1y = _unit(vx, vy, prep, offset, r, mu)
    if R_S <= 0.0:
        return vx, vy, math.atan2(k1y, k1x)
    h = min(R_S, prep[5]) / steps_per_radius
    hh, h6, r2 = 0.5 * h, h / 6.0, R_S * R_S
    x, y = vx, vy
    for _ in range(int(math.ceil(max_arc_factor * R_S / h))):
        k2x, k2y = _unit(x + hh * k1x, y + hh * k1y, prep, offset, r, mu)
        k3x, k3y = _unit(x + hh * k2x, y + hh * k2y, prep, offset, r, mu)
        k4x, k4y = _unit(x + h * k3x, y + h * k3y, prep, offset, r, mu)
        nx = x + h6 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        ny = y + h6 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
        m1x, m1y = _unit(nx, ny, prep, offset, r, mu)
        if (nx - vx) ** 2 + (ny - vy) ** 2 >= r2:
            ex, ey = _hermite_exit(x - vx, y - vy, nx - x, ny - y, h * k1x, h * k1y, h * m1x, h * m1y, r2)
            ux, uy = _unit(vx + ex, vy + ey, prep, offset, r, mu)
            return vx + ex, vy + ey, math.atan2(uy, ux)
        x, y, k1x, k1y = nx, ny, m1x, m1y
    return x, y, math.atan2(k1y, k1x)


def parallel_curve(ellipse: Ellipse, offset: float, n: int = 200) -> np.ndarray:
    """(n, 2) points of the curve at distance ``offset`` outside the ellipse: q + offset n(q) for
    n border points q, equally spaced in the ellipse's parameter (for pictures and tests)."""
    h, k, a, b, om = (float(v) for v in ellipse[:5])
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    qx, qy = a * np.cos(t), b * np.sin(t)
    nx, ny = qx / (a * a), qy / (b * b)
    norm = np.hypot(nx, ny)
    px, py = qx + offset * nx / norm, qy + offset * ny / norm
    c, s = math.cos(om), math.sin(om)
    return np.column_stack([h + c * px - s * py, k + s * px + c * py])
