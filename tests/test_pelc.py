"""Tests of the parallel elliptic limit cycle (baselines.mca_analytic.pelc)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from baselines.mca_analytic.limit_cycle import elc_velocity
from baselines.mca_analytic.pelc import (
    ellipse_signed_distance,
    parallel_curve,
    pelc_direction,
    pelc_field,
    pelc_setpoint,
)
from mca_gym.simulator.geometry import point_ellipse_distance

ELLIPSES = [(0.0, 0.0, 2.0, 1.0, 0.0), (1.0, -2.0, 3.0, 0.8, 0.7), (-1.0, 0.5, 0.9, 2.2, -2.0)]


def _border(ellipse, n=20000):
    h, k, a, b, om = ellipse
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x, y = a * np.cos(t), b * np.sin(t)
    return np.column_stack([h + math.cos(om) * x - math.sin(om) * y, k + math.sin(om) * x + math.cos(om) * y])


# --------------------------------------------------------------------------- signed distance


@pytest.mark.parametrize("ellipse", ELLIPSES)
def test_signed_distance_against_the_existing_exact_distance_and_a_dense_border(ellipse):
    rng = np.random.default_rng(1)
    border = _border(ellipse)
    for x, y in rng.uniform(-6, 6, (300, 2)):
        d, nx, ny = ellipse_signed_distance(x, y, ellipse)
        brute = float(np.min(np.hypot(border[:, 0] - x, border[:, 1] - y)))
        assert abs(d) == pytest.approx(brute, abs=1e-3)  # the dense border: within its spacing
        outside = point_ellipse_distance(x, y, ellipse[:2], ellipse[2:4], ellipse[4])
        if outside > 0.0:
            assert d == pytest.approx(outside, abs=1e-12)
        else:
            assert d <= 0.0
        assert math.hypot(nx, ny) == pytest.approx(1.0)


def test_signed_distance_by_hand():
    e = (0.0, 0.0, 2.0, 1.0, 0.0)
    assert ellipse_signed_distance(5.0, 0.0, e) == pytest.approx((3.0, 1.0, 0.0))
    assert ellipse_signed_distance(0.0, -3.0, e) == pytest.approx((2.0, 0.0, -1.0))
    assert ellipse_signed_distance(0.0, 0.5, e) == pytest.approx((-0.5, 0.0, 1.0))
    # the centre: depth b, the co-vertex on the side y >= 0
    assert ellipse_signed_distance(0.0, 0.0, e) == pytest.approx((-1.0, 0.0, 1.0))
    # on the major axis between the centres of curvature (x < (a^2 - b^2)/a = 1.5): the foot is
    # (a^2 x / (a^2 - b^2), b sqrt(1 - (a x / (a^2 - b^2))^2)) = (4/3, sqrt(5)/3) for x = 1
    d, _, _ = ellipse_signed_distance(1.0, 0.0, e)
    assert d == pytest.approx(-math.hypot(1.0 / 3.0, math.sqrt(5.0) / 3.0))
    # rotated by pi/2 and moved: the same distances
    e2 = (1.0, 2.0, 2.0, 1.0, math.pi / 2)
    assert ellipse_signed_distance(1.0, 7.0, e2)[0] == pytest.approx(3.0)


def test_normal_is_the_gradient_of_the_distance():
    e = ELLIPSES[1]
    eps = 1e-6
    for x, y in [(4.0, 1.0), (1.5, -1.8), (-3.0, -4.0), (1.2, -2.1)]:
        d, nx, ny = ellipse_signed_distance(x, y, e)
        gx = (ellipse_signed_distance(x + eps, y, e)[0] - ellipse_signed_distance(x - eps, y, e)[0]) / (2 * eps)
        gy = (ellipse_signed_distance(x, y + eps, e)[0] - ellipse_signed_distance(x, y - eps, e)[0]) / (2 * eps)
        assert (nx, ny) == pytest.approx((gx, gy), abs=1e-6)


# --------------------------------------------------------------------------- the field


@pytest.mark.parametrize("r", [1, -1])
@pytest.mark.parametrize("a, offset, mu", [(1.0, 1.8, 0.12), (2.5, 0.5, 1.0), (0.7, 0.0, 0.3)])
def test_circle_reduces_to_the_circular_limit_cycle(a, offset, mu, r):
    rng = np.random.default_rng(3)
    h, k = 1.5, -0.5
    R = a + offset
    for x, y in rng.uniform(-6, 6, (200, 2)):
        fx, fy = pelc_field(x, y, (h, k, a, a, 0.4), offset, r, mu)
        ex, ey = elc_velocity(x - h, y - k, R, R, 0.0, r, mu)  # eq. 1-5, equal axes, radius a + offset
        assert (fx, fy) == pytest.approx((float(ex), float(ey)), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("ellipse", ELLIPSES)
def test_distance_rate_has_the_sign_of_the_error_and_the_cycle_is_tangent(ellipse):
    offset, mu = 1.5, 0.4
    rng = np.random.default_rng(4)
    for x, y in rng.uniform(-7, 7, (200, 2)):
        d, nx, ny = ellipse_signed_distance(x, y, ellipse)
        fx, fy = pelc_field(x, y, ellipse, offset, 1, mu)
        rate = nx * fx + ny * fy  # d' along the field
        # mu (d + s)(1 - Phi), s = sqrt(a b), Phi = ((d + s)/(offset + s))^2
        s = math.sqrt(ellipse[2] * ellipse[3])
        assert rate == pytest.approx(mu * (d + s) * (1 - ((d + s) / (offset + s)) ** 2), abs=1e-12)
        if abs(d - offset) > 1e-9:
            assert math.copysign(1.0, rate) == math.copysign(1.0, offset - d)
    for x, y in parallel_curve(ellipse, offset, 50):
        d, nx, ny = ellipse_signed_distance(x, y, ellipse)
        fx, fy = pelc_field(x, y, ellipse, offset, 1, mu)
        assert d == pytest.approx(offset, abs=1e-9)
        assert nx * fx + ny * fy == pytest.approx(0.0, abs=1e-9)
        assert math.hypot(fx, fy) == pytest.approx(1.0 / (offset + math.sqrt(ellipse[2] * ellipse[3])))


def _trajectory(ellipse, offset, r, mu, start, arc):
    """The unit field's trajectory over ``arc`` metres (solve_ivp, tight tolerances)."""

    def rhs(_s, p):
        fx, fy = pelc_field(p[0], p[1], ellipse, offset, r, mu)
        n = math.hypot(fx, fy)
        return [fx / n, fy / n]

    return solve_ivp(rhs, (0.0, arc), list(start), rtol=1e-9, atol=1e-11, max_step=0.05).y


@pytest.mark.parametrize("r", [1, -1])
@pytest.mark.parametrize("start", [(2.3, 0.3), (0.0, 0.5), (7.0, -6.0), (-1.0, 5.5)])
def test_trajectories_converge_to_the_parallel_curve_in_direction_r(start, r):
    ellipse, offset, mu = (0.0, 0.0, 2.0, 1.0, 0.3), 1.5, 0.5
    path = _trajectory(ellipse, offset, r, mu, start, 80.0)
    errors = [abs(ellipse_signed_distance(x, y, ellipse)[0] - offset) for x, y in path.T]
    assert errors[-1] < 1e-4
    assert errors[0] > 0.3  # the start is well off the cycle, inside or outside
    # turning: the angle round the centre, unwrapped, falls for r = +1 (clockwise)
    winding = np.unwrap(np.arctan2(path[1], path[0]))
    assert np.sign(winding[-1] - winding[len(winding) // 2]) == -r
    assert abs(winding[-1] - winding[0]) > 2 * math.pi


def test_smaller_mu_converges_more_slowly():
    ellipse, offset = (0.0, 0.0, 2.0, 1.0, 0.0), 1.0
    ends = []
    for mu in (0.05, 0.5):
        path = _trajectory(ellipse, offset, 1, mu, (8.0, 0.0), 6.0)
        ends.append(abs(ellipse_signed_distance(path[0, -1], path[1, -1], ellipse)[0] - offset))
    assert ends[1] < ends[0]


@pytest.mark.parametrize("vehicle", [(5.0, 1.0), (3.3, -0.4), (0.5, 2.5)])
def test_setpoint_matches_the_exact_trajectory(vehicle):
    ellipse, offset, mu, R_S = (0.0, 0.0, 2.0, 1.0, 0.3), 1.5, 0.3, 1.0
    x_t, y_t, th_t = pelc_setpoint(vehicle, ellipse, offset, 1, mu, R_S)
    assert math.hypot(x_t - vehicle[0], y_t - vehicle[1]) == pytest.approx(R_S, abs=1e-3)
    path = _trajectory(ellipse, offset, 1, mu, vehicle, 3.0)
    dist = np.hypot(path[0] - vehicle[0], path[1] - vehicle[1])
    i = int(np.argmax(dist >= R_S))
    assert (x_t, y_t) == pytest.approx((path[0, i], path[1, i]), abs=0.05)  # max_step 0.05 apart
    assert th_t == pytest.approx(pelc_direction(x_t, y_t, ellipse, offset, 1, mu))
    # R_S = 0: heading-only control at the vehicle
    assert pelc_setpoint(vehicle, ellipse, offset, 1, mu, 0.0) == pytest.approx(
        (vehicle[0], vehicle[1], pelc_direction(vehicle[0], vehicle[1], ellipse, offset, 1, mu))
    )


def test_parallel_curve_keeps_its_distance():
    for ellipse in ELLIPSES:
        for x, y in parallel_curve(ellipse, 0.8, 64):
            assert ellipse_signed_distance(x, y, ellipse)[0] == pytest.approx(0.8, abs=1e-9)


@pytest.mark.parametrize(
    "kwargs, word",
    [({"offset": -0.1}, "offset"), ({"offset": math.nan}, "offset"), ({"r": 0}, "direction r"),
     ({"mu": 0.0}, "mu"), ({"mu": math.inf}, "mu")],
)
def test_bad_arguments_raise(kwargs, word):
    args = {"offset": 1.0, "r": 1, "mu": 0.2} | kwargs
    with pytest.raises(ValueError, match=word):
        pelc_field(1.0, 1.0, (0.0, 0.0, 2.0, 1.0, 0.0), **args)
    with pytest.raises(ValueError, match=word):
        pelc_setpoint((1.0, 1.0), (0.0, 0.0, 2.0, 1.0, 0.0), R_S=1.0, **args)


@pytest.mark.parametrize("ellipse", [(0.0, 0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 2.0, -1.0, 0.0), (math.nan, 0.0, 2.0, 1.0, 0.0), (0.0, 0.0, 2.0, 1.0, math.inf)])
def test_bad_ellipse_raises(ellipse):
    with pytest.raises(ValueError, match="PELC ellipse"):
        pelc_field(1.0, 1.0, ellipse, 1.0, 1, 0.2)
    with pytest.raises(ValueError, match="PELC ellipse"):
        ellipse_signed_distance(1.0, 1.0, ellipse)
