"""Tests of the global planner by PELC sequences (baselines.mca_analytic.planner)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.mca_analytic.planner import PlannerConfig, plan_path
from baselines.mca_analytic.selection import MCAConfig
from mca_gym.simulator.geometry import point_ellipse_distance, point_segment_distance
from mca_gym.simulator.vehicle import VehicleParams, integrate_arc

PARAMS = VehicleParams()

# Two circles on the way from (0, 0) to (45, 0). A, 0.3 m south of the line, has a wall 1.8 m
# north of its border (narrower than the car's 2.4 m): only the south side (r = -1,
# counter-clockwise round it) is free, though the y_RO rule would go north. B, 1 m north, has a
# wall 1.5 m south of it: only r = +1 (clockwise, the north side) is free.
TWO_START = (0.0, 0.0, 0.0)
TWO_WAYPOINTS = [(45.0, 0.0, 0.0)]
TWO_OBSTACLES = [(10.0, -0.3, 1.5, 1.5, 0.0), (30.0, 1.0, 1.5, 1.5, 0.0)]
TWO_WALLS = [((6.0, 3.0), (14.0, 3.0)), ((26.0, -3.0), (34.0, -3.0))]


#: The tests bound the search by depth, width and steps only: no outcome depends on the clock.
UNTIMED = PlannerConfig(time_budget=600.0)


def _two(config: PlannerConfig = UNTIMED, walls=TWO_WALLS):
    return plan_path(TWO_START, TWO_WAYPOINTS, TWO_OBSTACLES, walls, PARAMS, config)


def test_two_obstacles_with_one_side_blocked_take_the_only_valid_sequence():
    path = _two()
    assert path is not None
    assert [(c.obstacle, c.r) for c in path.sequence] == [(0, -1), (1, 1)]
    # the y_RO rule's side (A north, B south) was simulated and discarded on both obstacles
    bad = [(c.choice.obstacle, c.choice.r) for c in path.candidates if not c.valid]
    assert (0, 1) in bad and (1, -1) in bad
    assert all(c.outcome == "collision" for c in path.candidates if not c.valid)
    assert all((c.x[0], c.y[0]) == (0.0, 0.0) for c in path.candidates if c.depth == 1)  # from the branch point
    # the path goes south of A and north of B
    at_a = np.argmin(abs(path.x - 10.0))
    at_b = np.argmin(abs(path.x - 30.0))
    assert path.y[at_a] < -3.0 and path.y[at_b] > 3.0


def test_without_the_walls_the_global_optimum_beats_the_local_rule():
    # The y_RO rule passes A north (the shorter way round A alone) and then crosses over to pass
    # B south; passing both south is shorter overall (A's detour 0.6 m deeper, but no 5.3 m
    # crossing over the 14 m between them): the global planner's answer, which a greedy choice
    # at A (the cheaper first candidate) would miss.
    path = _two(walls=None)
    assert [(c.obstacle, c.r) for c in path.sequence] == [(0, -1), (1, -1)]
    complete = [c.cost for c in path.candidates if c.outcome == "complete"]
    assert len(complete) >= 3 and path.cost == pytest.approx(min(complete))
    forced = _two(walls=[((6.0, -3.0), (14.0, -3.0))])  # A's south blocked: the rule's sequence
    assert [(c.obstacle, c.r) for c in forced.sequence] == [(0, 1), (1, -1)]
    assert forced.cost > path.cost + 0.3
    first = {c.choice.r: c.cost for c in path.candidates if c.depth == 1}
    assert first[1] < first[-1]  # north is cheaper up to B


def test_both_sides_blocked_gives_none():
    walls = TWO_WALLS + [((6.0, -3.3), (14.0, -3.3))]
    assert _two(walls=walls) is None


def test_path_is_the_kinematic_model_under_the_actuator_limits_and_keeps_its_clearance():
    config = UNTIMED
    path = _two(config)
    dt = config.mca.control_period
    gamma = np.arctan(path.curvature * PARAMS.wheelbase)
    assert np.all(np.abs(np.diff(path.speed)) <= PARAMS.accel_max * dt + 1e-12)
    assert np.all(np.abs(np.diff(gamma)) <= PARAMS.steer_rate_max * dt + 1e-12)
    assert np.all((path.speed >= PARAMS.v_min) & (path.speed <= PARAMS.v_max))
    assert np.all(np.abs(gamma) <= PARAMS.gamma_max + 1e-12)
    for i in range(1, len(path.x)):  # each sample is the exact arc from the previous one
        x, y, th = integrate_arc(path.x[i - 1], path.y[i - 1], path.theta[i - 1], path.speed[i], gamma[i], PARAMS.wheelbase, dt)
        assert (x, y, th) == pytest.approx((path.x[i], path.y[i], path.theta[i]), abs=1e-9)
    for x, y in zip(path.x, path.y):
        for h, k, a, b, om in TWO_OBSTACLES:
            assert point_ellipse_distance(x, y, (h, k), (a, b), om) - PARAMS.radius >= config.clearance_margin
        for p, q in TWO_WALLS:
            assert point_segment_distance(x, y, p, q) - PARAMS.radius >= config.clearance_margin
    assert math.hypot(path.x[-1] - 45.0, path.y[-1]) <= config.e_dis
    assert path.s[0] == 0.0 and np.all(np.diff(path.s) >= 0.0)
    assert path.s[-1] == pytest.approx(np.sum(np.hypot(np.diff(path.x), np.diff(path.y))))


def test_waypoint_index_follows_algorithm_1():
    waypoints = [(15.0, 0.0, 1.5), (28.0, 6.0, 1.5), (40.0, 6.0, 0.0)]
    path = plan_path((0.0, 0.0, 0.0), waypoints, [], None, PARAMS)
    assert path.sequence == () and path.candidates == ()
    assert path.waypoint_index[0] == 0 and path.waypoint_index[-1] == 2
    assert np.all(np.diff(path.waypoint_index) >= 0)
    # the switch from waypoint 0 happens at the first pose that crosses its Y axis (x^T >= 0,
    # its X axis toward waypoint 1 by eq. 14) or is within E_dis with |e_theta| <= E_angle
    first = int(np.argmax(path.waypoint_index == 1))
    theta_t = math.atan2(6.0, 13.0)
    config = PlannerConfig()

    def switches(i):
        dx, dy = path.x[i] - 15.0, path.y[i]
        inside = math.hypot(dx, dy) <= config.e_dis and abs(theta_t - path.theta[i]) <= config.e_angle
        return inside or dx * math.cos(theta_t) + dy * math.sin(theta_t) >= 0.0

    assert switches(first - 1) and not any(switches(i) for i in range(first - 1))
    # two columns: the scenario's default speed, 0 at the last
    path2 = plan_path((0.0, 0.0, 0.0), [w[:2] for w in waypoints], [], None, PARAMS)
    assert np.array_equal(path2.x, path.x)


def test_a_gate_narrower_than_two_wide_pelcs_takes_the_tighter_margin():
    # a 3.1 m gate between two circles (walls close the way round them): with the PELC at
    # R_R + 0.6 m from one border the car's circle comes within 3.1 - 2.4 - 0.6 = 0.1 m of the
    # other, below the 0.3 m clearance margin; at R_R + 0.3 m it keeps 0.4 m
    obstacles = [(15.0, 2.55, 1.0, 1.0, 0.0), (15.0, -2.55, 1.0, 1.0, 0.0)]
    walls = [((10.0, 5.3), (20.0, 5.3)), ((10.0, -5.3), (20.0, -5.3))]
    args = ((0.0, 0.0, 0.0), [(30.0, 0.0, 0.0)], obstacles, walls, PARAMS)
    assert plan_path(*args, UNTIMED) is None
    path = plan_path(*args, PlannerConfig(margins=(0.6, 0.3), time_budget=600.0))
    assert path is not None and PARAMS.radius + 0.3 in [c.offset for c in path.sequence]
    tight = sum(c.offset != PARAMS.radius + 0.6 for c in path.sequence)
    # cost = length + curvature_weight * integral of c^2 ds + margin_penalty per tight decision
    ds = path.speed[1:] * UNTIMED.mca.control_period
    assert path.cost == pytest.approx(np.sum(ds) + 1.0 * np.sum(path.curvature[1:] ** 2 * ds) + 2.0 * tight)
    for x, y in zip(path.x, path.y):
        assert min(point_ellipse_distance(x, y, o[:2], o[2:4], o[4]) for o in obstacles) - PARAMS.radius >= 0.3


def test_search_bounds():
    assert _two(PlannerConfig(max_depth=1, time_budget=600.0)) is None  # two decisions needed
    assert _two(PlannerConfig(max_depth=2, time_budget=600.0)) is not None
    assert _two(PlannerConfig(max_steps=50, time_budget=600.0)) is None  # no candidate reaches the goal in 5 s
    assert _two(PlannerConfig(time_budget=1e-9)) is None  # nothing simulated after the root
    assert _two(PlannerConfig(max_candidates=3, time_budget=600.0)) is None  # the second decision needs 2 more
    assert len(_two(PlannerConfig(max_candidates=4, max_branching=1, time_budget=600.0)).candidates) == 4
    # beam width 1 and 2 offsets: each depth simulates 1 x 2 x 2 candidates
    path = _two(PlannerConfig(max_branching=1, margins=(0.6, 1.2), time_budget=600.0))
    depths = [c.depth for c in path.candidates]
    assert depths.count(1) == 4 and depths.count(2) <= 4 and max(depths) == 2
    assert {c.choice.offset for c in path.candidates} == {PARAMS.radius + 0.6, PARAMS.radius + 1.2}


def test_arena_box_is_respected():
    # the straight way is free, but the box's north side leaves no room to go round A's north
    path = plan_path(TWO_START, [(20.0, 0.0, 0.0)], TWO_OBSTACLES[:1], (-5.0, -20.0, 25.0, 3.0), PARAMS, UNTIMED)
    assert path is not None and [(c.obstacle, c.r) for c in path.sequence] == [(0, -1)]
    assert np.all(path.y < 3.0 - PARAMS.radius)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"margins": ()}, "margins"),
        ({"margins": [0.6]}, "margins"),
        ({"margins": (0.6, -1.0)}, r"margins\[1\]"),
        ({"clearance_margin": -0.1}, "clearance_margin"),
        ({"margin_penalty": -1.0}, "margin_penalty"),
        ({"curvature_weight": math.nan}, "curvature_weight"),
        ({"max_depth": -1}, "max_depth"),
        ({"max_depth": 2.0}, "max_depth"),
        ({"max_branching": 0}, "max_branching"),
        ({"max_candidates": 0}, "max_candidates"),
        ({"time_budget": 0.0}, "time_budget"),
        ({"max_steps": 0}, "max_steps"),
        ({"e_dis": 0.0}, "e_dis"),
        ({"mca": None}, "mca"),
    ],
)
def test_bad_config_raises_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"PlannerConfig.{field}"):
        PlannerConfig(**kwargs)


@pytest.mark.parametrize(
    "args, word",
    [
        ({"start_pose": (0.0, math.nan, 0.0)}, "start_pose"),
        ({"start_pose": (0.0, 0.0)}, "start_pose"),
        ({"waypoints": []}, "waypoints"),
        ({"waypoints": [(1.0, 2.0, 3.0, 4.0)]}, "waypoints"),
        ({"waypoints": [(10.0, 2.0, -1.0)]}, "waypoints"),
        ({"obstacles": [(1.0, 2.0, 3.0)]}, "obstacles"),
        ({"obstacles": [(10.0, 0.0, 0.0, 1.0, 0.0)]}, "obstacles"),
        ({"walls_or_arena": (1.0, 1.0, 0.0, 0.0)}, "walls_or_arena"),
        ({"walls_or_arena": [(0.0, 1.0, 2.0)]}, "walls_or_arena"),
    ],
)
def test_bad_inputs_raise(args, word):
    call = {"start_pose": TWO_START, "waypoints": TWO_WAYPOINTS, "obstacles": TWO_OBSTACLES, "walls_or_arena": None} | args
    with pytest.raises(ValueError, match=word):
        plan_path(**call)


def test_config_carries_the_mca_parameters():
    slow = plan_path(TWO_START, TWO_WAYPOINTS, TWO_OBSTACLES, TWO_WALLS, PARAMS, PlannerConfig(mca=MCAConfig(avoid_speed=0.6), time_budget=600.0))
    fast = _two()
    assert slow is not None and len(slow.x) > len(fast.x)
