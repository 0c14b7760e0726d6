"""Tests of mca_gym.tasks.platoon: the leader's path indexed by arc length (sec. III-B)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mca_gym.simulator.geometry import wrap_angle
from mca_gym.tasks.platoon import PLATOON_DISTANCE, PathHistory


def _drive_circle(history: PathHistory, radius: float, turn: int, step: float, n_steps: int,
                  speed: float = 1.0) -> float:
    """Record a leader on a circle about the origin (turn=+1 left, -1 right); return its angle."""
    phi = 0.0
    for i in range(n_steps + 1):
        phi = turn * i * step / radius
        history.record(radius * math.cos(phi), radius * math.sin(phi),
                       phi + turn * math.pi / 2, speed)
    return phi


def test_straight_line_point_behind_in_closed_form() -> None:
    history = PathHistory()
    heading, step = 0.3, 0.1
    direction = np.array([math.cos(heading), math.sin(heading)])
    start = np.array([2.0, -1.0])
    for i in range(101):  # 10 m
        x, y = start + i * step * direction
        history.record(x, y, heading, 1.0 + 0.01 * i)
    for s in (PLATOON_DISTANCE, 0.0, 3.27, 10.0):
        point = history.pose_behind(s)
        assert (point.x, point.y) == pytest.approx(tuple(start + (10.0 - s) * direction), abs=1e-9)
        assert point.theta == pytest.approx(heading, abs=1e-12)
        assert point.curvature == pytest.approx(0.0, abs=1e-9)
        # Recorded speed 1 + 0.1 * (distance from start in m), linear along the path.
        assert point.speed == pytest.approx(1.0 + 0.1 * (10.0 - s), abs=1e-9)
    assert history.travelled == pytest.approx(10.0, abs=1e-9)
    assert history.current_speed == pytest.approx(2.0)


@pytest.mark.parametrize("turn", [1, -1])
@pytest.mark.parametrize("s", [PLATOON_DISTANCE, 5.037, 0.0, 12.0])
def test_circle_point_behind_in_closed_form(turn: int, s: float) -> None:
    radius, step = 8.0, 0.1
    history = PathHistory()
    phi_now = _drive_circle(history, radius, turn, step, n_steps=1000)  # 100 m, about 2 laps
    point = history.pose_behind(s)
    phi = phi_now - turn * s / radius
    assert point.x == pytest.approx(radius * math.cos(phi), abs=1e-9)
    assert point.y == pytest.approx(radius * math.sin(phi), abs=1e-9)
    assert abs(wrap_angle(point.theta - (phi + turn * math.pi / 2))) < 1e-9
    assert -math.pi < point.theta <= math.pi
    assert point.curvature == pytest.approx(turn / radius, rel=1e-9)
    assert history.travelled == pytest.approx(100.0, rel=1e-12)


def test_extrapolates_straight_back_before_enough_history() -> None:
    history = PathHistory()
    history.record(1.0, 1.0, math.pi / 2, 0.5)  # one pose only
    point = history.pose_behind(PLATOON_DISTANCE)
    assert (point.x, point.y, point.theta) == pytest.approx((1.0, -4.0, math.pi / 2), abs=1e-12)
    assert point.speed == 0.5 and point.curvature == 0.0
    # Drive 2 m on a left arc of radius 4 m; 5 m behind lies 3 m behind the first pose.
    for i in range(1, 21):
        phi = i * 0.1 / 4.0
        history.record(1.0 - 4.0 + 4.0 * math.cos(phi), 1.0 + 4.0 * math.sin(phi),
                       math.pi / 2 + phi, 1.0)
    point = history.pose_behind(PLATOON_DISTANCE)
    assert (point.x, point.y, point.theta) == pytest.approx((1.0, -2.0, math.pi / 2), abs=1e-9)
    assert point.speed == 0.5 and point.curvature == 0.0
    # A point still within the history lies on the arc.
    inside = history.pose_behind(1.0)
    phi = 1.0 / 4.0
    assert (inside.x, inside.y) == pytest.approx((-3.0 + 4.0 * math.cos(phi), 1.0 + 4.0 * math.sin(phi)), abs=1e-9)
    assert inside.curvature == pytest.approx(0.25, rel=1e-9)


def test_varying_curvature_against_a_fine_reference_path() -> None:
    # Reference: exact arcs every 1 mm with curvature 0.2 sin(0.3 s); record every 10 cm.
    fine = 0.001
    n_fine = 30000
    s = np.arange(n_fine + 1) * fine
    kappa = 0.2 * np.sin(0.3 * (s[:-1] + 0.5 * fine))
    theta = np.concatenate([[0.0], np.cumsum(kappa * fine)])
    chord = fine * np.sinc(kappa * fine / (2 * np.pi))  # np.sinc(x) = sin(pi x) / (pi x)
    middle = theta[:-1] + 0.5 * kappa * fine
    x = np.concatenate([[0.0], np.cumsum(chord * np.cos(middle))])
    y = np.concatenate([[0.0], np.cumsum(chord * np.sin(middle))])
    history = PathHistory()
    for i in range(0, n_fine + 1, 100):
        history.record(x[i], y[i], theta[i], 1.0)
    for behind in (PLATOON_DISTANCE, 7.345, 0.05):
        j = n_fine - round(behind / fine)
        point = history.pose_behind(behind)
        assert math.hypot(point.x - x[j], point.y - y[j]) < 1e-5
        assert abs(wrap_angle(point.theta - theta[j])) < 1e-4
        # Piecewise-constant curvature: off by at most |dkappa/ds| * 0.1 m = 0.006 1/m.
        assert point.curvature == pytest.approx(0.2 * math.sin(0.3 * s[j]), abs=6.5e-3)


def test_memory_is_bounded_and_distant_queries_still_work() -> None:
    history = PathHistory(max_distance=10.0, min_spacing=0.05)
    assert history.capacity == 205
    radius = 6.0
    phi_now = _drive_circle(history, radius, 1, 0.1, n_steps=5000)  # 500 m
    assert len(history) <= history.capacity < 5001  # old samples were dropped
    point = history.pose_behind(10.0)
    phi = phi_now - 10.0 / radius
    assert (point.x, point.y) == pytest.approx((radius * math.cos(phi), radius * math.sin(phi)), abs=1e-8)
    # A creeping leader (0.1 mm per step) is held to min_spacing between kept samples.
    creeping = PathHistory(max_distance=1.0, min_spacing=0.05)
    for i in range(30000):  # 3 m
        creeping.record(i * 1e-4, 0.0, 0.0, 1e-3)
    assert len(creeping) <= creeping.capacity == 25
    assert creeping.pose_behind(1.0).x == pytest.approx(29999e-4 - 1.0, abs=1e-9)


def test_stopped_leader_adds_no_samples_and_keeps_its_curvature() -> None:
    history = PathHistory()
    _drive_circle(history, 5.0, 1, 0.1, n_steps=30)
    kept = len(history)
    last = history.pose_behind(0.0)
    for _ in range(1000):
        history.record(last.x, last.y, last.theta, 0.0)
    assert len(history) == kept + 1  # one zero-length newest segment, then replaced in place
    stopped = history.pose_behind(0.0)
    assert (stopped.x, stopped.y, stopped.theta) == pytest.approx(tuple(last[:3]), abs=1e-12)
    assert stopped.speed == 0.0
    assert stopped.curvature == pytest.approx(0.2, rel=1e-9)  # carried, not 0/0
    assert history.pose_behind(1.0).curvature == pytest.approx(0.2, rel=1e-9)


def test_invalid_use_is_rejected() -> None:
    history = PathHistory(max_distance=10.0)
    with pytest.raises(RuntimeError, match="no pose"):
        history.pose_behind(1.0)
    with pytest.raises(RuntimeError, match="no pose"):
        _ = history.current_speed
    with pytest.raises(ValueError, match="finite"):
        history.record(0.0, math.nan, 0.0, 1.0)
    history.record(0.0, 0.0, 0.0, 1.0)
    for s in (-0.1, 10.5, math.nan):
        with pytest.raises(ValueError, match="s must lie"):
            history.pose_behind(s)
    for kwargs in ({"max_distance": 0.0}, {"min_spacing": -1.0}, {"max_distance": math.inf}):
        with pytest.raises(ValueError):
            PathHistory(**kwargs)
    history.reset()
    assert len(history) == 0 and history.travelled == 0.0
