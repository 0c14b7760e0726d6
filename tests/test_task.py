"""Eq. 14 and Algorithm 1 (sequential target assignment)."""

import math

import numpy as np
import pytest

from mca_gym.tasks.waypoint import WaypointTask, waypoint_headings


def make_task():
    # start at the origin; T0 = (10, 0), T1 = (10, 10), T2 = (0, 10)
    return WaypointTask((0.0, 0.0), np.array([[10.0, 0.0, 1.5], [10.0, 10.0, 1.5], [0.0, 10.0, 0.0]]), 0.5, 0.35)


def test_eq14_headings_point_to_next_waypoint():
    h = waypoint_headings((0.0, 0.0), np.array([[10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]))
    # T0 looks at T1 (straight up), T1 at T2 (left), the last keeps its incoming leg's direction (left)
    assert h == pytest.approx([math.pi / 2, math.pi, math.pi])


def test_switch_inside_circle_with_small_heading_error():
    task = make_task()
    ev = task.update(9.8, 0.1, math.pi / 2 - 0.2)  # d ~ 0.22 <= 0.5, |e_theta| = 0.2 <= 0.35
    assert ev is not None and ev.inside and ev.index == 0
    assert ev.distance == pytest.approx(math.hypot(0.2, 0.1))
    assert ev.heading_error == pytest.approx(0.2)
    assert task.index == 1


def test_no_switch_inside_circle_with_large_heading_error():
    task = make_task()
    # T0's X axis points along +y; at (9.8, -0.1) the vehicle is still behind Y_T0 (x^T0 = -0.1)
    assert task.update(9.8, -0.1, 0.0) is None  # e_theta = pi/2 > E_angle
    assert task.index == 0


def test_switch_on_crossing_the_y_axis_far_from_waypoint():
    task = make_task()
    ev = task.update(4.0, 0.3, 0.0)  # 6 m away, but x^T0 = 0.3 >= 0
    assert ev is not None and not ev.inside
    assert ev.distance == pytest.approx(math.hypot(6.0, 0.3))
    assert task.index == 1


def test_no_switch_before_the_axis_and_outside_the_circle():
    task = make_task()
    for pose in [(0.0, 0.0, 0.0), (9.0, -0.6, math.pi / 2), (12.0, -3.0, 2.0)]:
        assert task.update(*pose) is None
    assert task.index == 0


def test_final_waypoint_success_only_inside_its_circle():
    task = make_task()
    task.update(10.0, 0.0, math.pi / 2)
    task.update(10.0, 10.0, math.pi)
    assert task.is_final
    assert task.update(-3.0, 12.0, math.pi) is None  # past its Y axis, not inside: no success
    assert not task.done
    ev = task.update(0.3, 10.2, 0.0)
    assert ev is not None and task.done
    assert task.update(0.0, 10.0, 0.0) is None


def test_one_switch_per_update():
    task = make_task()
    task.update(10.0, 11.0, math.pi)  # past Y_T0 and already past Y_T1
    assert task.index == 1
