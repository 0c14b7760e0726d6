"""The tricycle model (eq. 6-7), its exact arc integration, action mapping and actuator limits."""

import math

import numpy as np
import pytest

from mca_gym.simulator.vehicle import (
    VehicleParams,
    action_to_command,
    command_to_action,
    curvature,
    integrate_arc,
    rate_limit,
    validate_action,
)

L = 1.28


def closed_form_arc(x, y, theta, v, gamma, dt):
    """Position on the circle of radius r_c = l_b / tan(gamma) about the centre of curvature."""
    r = L / math.tan(gamma)
    cx, cy = x - r * math.sin(theta), y + r * math.cos(theta)
    th = theta + v * dt / r
    return cx + r * math.sin(th), cy - r * math.cos(th), th


@pytest.mark.parametrize("gamma", [0.5, -0.3, 0.05, -0.001])
@pytest.mark.parametrize("theta", [0.0, 2.0, -2.5])
def test_arc_matches_closed_form(gamma, theta):
    got = integrate_arc(1.0, -2.0, theta, 1.7, gamma, L, 0.37)
    want = closed_form_arc(1.0, -2.0, theta, 1.7, gamma, 0.37)
    assert got == pytest.approx(want, abs=1e-12)


def test_straight_line_when_steering_is_zero():
    x, y, th = integrate_arc(0.0, 0.0, math.pi / 6, 2.0, 0.0, L, 0.5)
    assert (x, y, th) == pytest.approx((math.cos(math.pi / 6), math.sin(math.pi / 6), math.pi / 6), abs=1e-15)


def test_full_circle_returns_to_start():
    gamma = 0.4
    period = 2 * math.pi * (L / math.tan(gamma)) / 1.5
    x, y, th = integrate_arc(3.0, 4.0, 0.2, 1.5, gamma, L, period)
    assert (x, y) == pytest.approx((3.0, 4.0), abs=1e-12)
    assert th == pytest.approx(0.2 + 2 * math.pi)


def test_exact_integration_composes_unlike_euler():
    one = integrate_arc(0.0, 0.0, 0.0, 2.0, 0.45, L, 1.0)
    state = (0.0, 0.0, 0.0)
    for _ in range(10):
        state = integrate_arc(*state, 2.0, 0.45, L, 0.1)
    assert state == pytest.approx(one, abs=1e-12)
    # one Euler step over the same second would be off by decimetres
    euler = (2.0, 0.0)
    assert math.hypot(euler[0] - one[0], euler[1] - one[1]) > 0.3


def test_small_steering_is_continuous():
    a = integrate_arc(0.0, 0.0, 0.3, 1.0, 1e-10, L, 1.0)
    b = integrate_arc(0.0, 0.0, 0.3, 1.0, 0.0, L, 1.0)
    assert a == pytest.approx(b, abs=1e-9)


def test_curvature_eq7():
    assert curvature(0.5, L) == pytest.approx(math.tan(0.5) / L)
    assert VehicleParams().min_turning_radius == pytest.approx(L / math.tan(0.5))


def test_rate_limit():
    assert rate_limit(0.0, 5.0, 1.0, 0.1) == pytest.approx(0.1)
    assert rate_limit(0.0, -5.0, 1.0, 0.1) == pytest.approx(-0.1)
    assert rate_limit(0.0, 0.05, 1.0, 0.1) == 0.05


def test_action_mapping_ends_and_inverse():
    p = VehicleParams()
    assert action_to_command(-1.0, -1.0, p) == pytest.approx((p.v_min, -p.gamma_max))
    assert action_to_command(1.0, 1.0, p) == pytest.approx((p.v_max, p.gamma_max))
    assert action_to_command(0.0, 0.5, p) == pytest.approx((0.5 * (p.v_min + p.v_max), 0.5 * p.gamma_max))
    for a in [(-0.3, 0.7), (0.9, -0.2)]:
        assert command_to_action(*action_to_command(*a, p), p) == pytest.approx(a)
    # physical values beyond the ranges saturate
    assert command_to_action(99.0, -9.0, p) == pytest.approx((1.0, -1.0))


@pytest.mark.parametrize(
    "bad, words",
    [
        ([1.0, 2.0, 3.0], "shape"),
        ([[1.0, 0.0]], "shape"),
        ([np.nan, 0.0], "finite"),
        ([0.0, np.inf], "finite"),
        ("ab", "numeric"),
    ],
)
def test_bad_actions_raise(bad, words):
    with pytest.raises(ValueError, match=words):
        validate_action(bad)


def test_out_of_range_action_is_clipped():
    assert validate_action([3.0, -7.0]).tolist() == [1.0, -1.0]


@pytest.mark.parametrize(
    "kwargs", [{"wheelbase": 0.0}, {"radius": -1.0}, {"v_min": 3.0}, {"gamma_max": 2.0}, {"accel_max": math.nan}]
)
def test_bad_vehicle_params(kwargs):
    with pytest.raises(ValueError, match="VehicleParams"):
        VehicleParams(**kwargs)
