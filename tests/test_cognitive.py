"""Frenet set-points (sec. II-C.3.a) and the cognitive MCA policy."""

from __future__ import annotations

import math
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401  (registers the envs)
from baselines.mca_analytic import MCAPolicy
from baselines.mca_analytic.cognitive import (
    CognitiveConfig,
    CognitiveMCAPolicy,
    blocking_rows,
    compose,
    near_walls,
    obstacles_to_anchor,
    pose_from_landmark,
    scan_walls,
)
from baselines.mca_analytic.control_law import Gains
from baselines.mca_analytic.frenet import (
    FrenetFollower,
    check_path,
    lookahead_speed,
    point_at,
    project,
    steering_rate_speeds,
)


# ------------------------------------------------------------------------ stand-in paths
def sampled(x, y, theta, curvature, speed=1.0):
    x, y = np.asarray(x, float), np.asarray(y, float)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    n = len(x)
    return SimpleNamespace(
        x=x, y=y, theta=np.asarray(theta, float), speed=np.full(n, float(speed)),
        curvature=np.broadcast_to(np.asarray(curvature, float), (n,)).copy(), s=s,
    )


def circle(radius, n=2000, turns=1.0):
    """Counter-clockwise circle about the origin, starting at (R, 0)."""
    phi = np.linspace(0.0, 2.0 * math.pi * turns, n)
    return sampled(radius * np.cos(phi), radius * np.sin(phi), phi + math.pi / 2, 1.0 / radius)


def line(p0, p1, n=200):
    t = np.linspace(0.0, 1.0, n)
    heading = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
    return sampled(p0[0] + t * (p1[0] - p0[0]), p0[1] + t * (p1[1] - p0[1]), np.full(n, heading), 0.0)


def straight_planner(start, waypoints, obstacles, walls, params, config, step=0.1, speed=1.5):
    """Stand-in planner: straight segments from the start through the waypoints."""
    pts = [tuple(start[:2])] + [tuple(w[:2]) for w in waypoints]
    xs, ys = [], []
    for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:]):
        n = max(int(math.hypot(x1 - x0, y1 - y0) / step), 1)
        t = np.arange(n) / n
        xs.append(x0 + t * (x1 - x0))
        ys.append(y0 + t * (y1 - y0))
    x, y = np.append(np.concatenate(xs), pts[-1][0]), np.append(np.concatenate(ys), pts[-1][1])
    theta = np.arctan2(np.diff(y), np.diff(x))
    return sampled(x, y, np.append(theta, theta[-1]), 0.0, speed)


# ------------------------------------------------------------------------ Frenet closed forms
@pytest.mark.parametrize("radius,rho,phi", [(5.0, 7.0, 1.0), (5.0, 3.5, 2.5), (12.0, 11.0, 4.0)])
def test_projection_on_a_circle_is_the_radial_point(radius, rho, phi):
    # the polyline's closest point is off the radial one by up to |rho - R| dphi / 2 (3e-4 m here)
    path = circle(radius, n=20000)
    proj = project(path, (rho * math.cos(phi), rho * math.sin(phi)))
    p = proj.point
    assert p.x == pytest.approx(radius * math.cos(phi), abs=1e-3)
    assert p.y == pytest.approx(radius * math.sin(phi), abs=1e-3)
    assert math.remainder(p.theta - (phi + math.pi / 2), 2 * math.pi) == pytest.approx(0.0, abs=2e-3)
    assert p.curvature == pytest.approx(1.0 / radius)
    assert p.s == pytest.approx(radius * phi, abs=1e-2)
    # counter-clockwise: the centre is on the left, so outside is negative
    assert proj.lateral == pytest.approx(radius - rho, abs=1e-3)
    assert proj.distance == pytest.approx(abs(radius - rho), abs=1e-3)


def test_projection_on_a_line():
    path = line((1.0, 2.0), (9.0, 8.0))  # heading atan2(6, 8), length 10
    q = (4.0, 7.0)
    u = np.array([0.8, 0.6])
    along = float(np.dot(np.subtract(q, (1.0, 2.0)), u))  # 2.4 + 3.0 = 5.4
    proj = project(path, q)
    assert proj.point.s == pytest.approx(along)
    assert (proj.point.x, proj.point.y) == pytest.approx((1.0 + 0.8 * along, 2.0 + 0.6 * along))
    assert proj.point.theta == pytest.approx(math.atan2(6.0, 8.0))
    assert proj.point.curvature == 0.0
    # left normal (-0.6, 0.8): (3, 5) . (-0.6, 0.8) = 2.2
    assert proj.lateral == pytest.approx(2.2)
    # beyond the end: the end point
    assert project(path, (20.0, 20.0)).point.s == pytest.approx(10.0)


def test_point_at_interpolates_in_arc_length():
    path = circle(4.0)
    p = point_at(path, 2.0 * math.pi)  # a quarter of the way round (s = R pi / 2)
    assert (p.x, p.y) == pytest.approx((0.0, 4.0), abs=1e-4)
    assert math.remainder(p.theta - math.pi, 2 * math.pi) == pytest.approx(0.0, abs=1e-3)
    assert point_at(path, -5.0).s == 0.0 and point_at(path, 1e3).s == pytest.approx(path.s[-1])


def test_search_window_keeps_the_closest_point_from_jumping_back_or_ahead():
    # a hairpin: out along y = 0, back along y = 2.5 (a half circle of radius 1.25 between)
    out = line((0.0, 0.0), (10.0, 0.0), 101)
    phi = np.linspace(-math.pi / 2, math.pi / 2, 60)[1:-1]
    turn_x, turn_y = 10.0 + 1.25 * np.cos(phi), 1.25 + 1.25 * np.sin(phi)
    back = line((10.0, 2.5), (0.0, 2.5), 101)
    x = np.concatenate([out.x, turn_x, back.x])
    y = np.concatenate([out.y, turn_y, back.y])
    theta = np.concatenate([out.theta, phi + math.pi / 2, back.theta])
    path = sampled(x, y, theta, 0.0)
    q = (2.0, 1.5)  # nearer the way back (1.0 m) than the way out (1.5 m)
    assert project(path, q).point.y == pytest.approx(2.5)  # unbounded search: the way back
    follower = FrenetFollower(path, search_length=3.0)
    assert follower.project(q).point.y == pytest.approx(0.0)  # from the start: the way out
    follower.project((2.8, 0.0))
    before = follower.segment
    assert follower.project((0.5, 0.0)).point.s >= path.s[before]  # never back
    assert follower.segment == before


def test_lookahead_speed_cancels_the_steady_speed_surplus():
    g = Gains()
    assert lookahead_speed(1.5, 1.0, g) == pytest.approx(1.5 - g.K_x * g.K_d * 1.0)
    assert lookahead_speed(0.1, 1.0, g) == 0.0


@pytest.mark.parametrize("offset", [0.4, -0.7, 1.5])
def test_closest_point_setpoint_gives_the_frenet_law(offset):
    # on a circle of radius 8, the vehicle `offset` m left of the path, heading along its tangent:
    # eq. 13 at e_theta = 0 is c = c_T - (K_d + K_l) d_l / K_o with d_l = offset
    from baselines.mca_analytic.control_law import Regularization, control_with_errors
    from baselines.mca_analytic.selection import TRACKING_GAINS

    radius, phi = 8.0, 0.9
    follower = FrenetFollower(circle(radius, n=20000), search_length=math.inf)
    rho = radius - offset  # counter-clockwise: left is inward
    pose = (rho * math.cos(phi), rho * math.sin(phi), phi + math.pi / 2)
    proj, target = follower.setpoint(pose[:2])
    assert target == proj.point and proj.lateral == pytest.approx(offset, abs=1e-3)
    set_point = (target.x, target.y, pose[2], target.speed, target.curvature)  # theta_T as the tangent
    _, gamma, errors = control_with_errors(pose, set_point, TRACKING_GAINS, 1.28, Regularization())
    g = TRACKING_GAINS
    expected = 1.0 / radius - (g.K_d + g.K_l) * offset / g.K_o
    assert math.tan(gamma) / 1.28 == pytest.approx(expected, abs=1e-3)
    assert abs(errors[4]) == pytest.approx(math.pi / 2, abs=2e-3)  # e_RT = +-pi/2 at the closest point


def test_steering_rate_speeds_closed_form():
    # curvature ramp c = k s: gamma = atan(l_b k s), dgamma/ds = l_b k / (1 + (l_b k s)^2)
    lb, k, cap = 1.28, 0.05, 0.5
    s = np.linspace(0.0, 10.0, 1001)
    path = SimpleNamespace(s=s, speed=np.full_like(s, 2.0), curvature=k * s)
    v = steering_rate_speeds(path, lb, cap, accel=1e9, v_floor=0.1)
    expected = np.minimum(cap * (1.0 + (lb * k * s) ** 2) / (lb * k), 2.0)
    assert v == pytest.approx(expected, rel=2e-3)
    # a straight path keeps its speeds; a cap ahead is braked to at `accel`
    flat = SimpleNamespace(s=s, speed=np.full_like(s, 2.0), curvature=np.zeros_like(s))
    assert steering_rate_speeds(flat, lb, cap, 1.0, 0.1).tolist() == flat.speed.tolist()
    curvature = np.zeros_like(s)
    curvature[-2:] = 0.1  # a jump on the segment (s[-3], s[-2]): far too steep, its ends at the floor
    v = steering_rate_speeds(SimpleNamespace(s=s, speed=np.full_like(s, 2.0), curvature=curvature), lb, cap, 0.5, 0.3)
    assert v[-3] == v[-2] == pytest.approx(0.3) and v[-1] == 2.0  # constant curvature after it
    i = 500
    assert v[i] == pytest.approx(min(2.0, math.sqrt(0.3**2 + 2 * 0.5 * (s[-3] - s[i]))), rel=1e-6)


def test_scan_walls_takes_a_straight_wall_and_leaves_an_ellipse():
    n, max_range = 36, 10.0
    angles = -math.pi + 2 * math.pi * np.arange(n) / n
    # a wall along y = 3 in the ego frame
    with np.errstate(divide="ignore"):
        ranges = np.where(np.sin(angles) > 0.0, 3.0 / np.sin(angles), max_range)
    ranges = np.minimum(ranges, max_range)
    pose = (2.0, 1.0, math.pi / 2)  # anchored: the wall is x = 2 - 3 = -1
    walls = scan_walls(ranges, max_range, pose)
    assert len(walls) >= 5
    assert walls[..., 0] == pytest.approx(np.full(walls.shape[:2], -1.0), abs=1e-9)
    # a circle of radius 1.5 at (5, 0): curved, not a wall
    d = 5.0 * np.cos(angles)
    disc = d**2 - (25.0 - 1.5**2)
    ranges = np.where((disc > 0) & (d > 0), d - np.sqrt(np.maximum(disc, 0.0)), max_range)
    assert len(scan_walls(ranges, max_range, (0.0, 0.0, 0.0))) == 0
    assert len(scan_walls(np.full(n, max_range), max_range, (0.0, 0.0, 0.0))) == 0


def test_near_walls():
    walls = np.array([[[0.0, 2.0], [10.0, 2.0]]])
    xs, ys = np.linspace(0.0, 10.0, 11), np.zeros(11)
    assert near_walls(xs, ys, walls, 2.01) and not near_walls(xs, ys, walls, 1.99)
    assert not near_walls(xs + 12.5, ys, walls, 3.2)  # past the segment's end: sqrt(2.5^2 + 2^2) = 3.20 m at best
    assert near_walls(xs + 12.5, ys, walls, 3.21)
    assert not near_walls(xs, ys, np.zeros((0, 2, 2)), 5.0)


def test_bad_paths_and_settings_name_the_field():
    path = line((0.0, 0.0), (1.0, 0.0), 5)
    with pytest.raises(ValueError, match="path.speed"):
        check_path(SimpleNamespace(**{**vars(path), "speed": np.ones(3)}))
    with pytest.raises(ValueError, match="path.s must be non-decreasing"):
        check_path(SimpleNamespace(**{**vars(path), "s": path.s[::-1].copy()}))
    with pytest.raises(ValueError, match="lookahead"):
        FrenetFollower(path, lookahead=-0.5)
    with pytest.raises(ValueError, match="check_period"):
        CognitiveConfig(check_period=2.5)
    with pytest.raises(ValueError, match="lookahead"):
        CognitiveConfig(lookahead=-1.0)


# ------------------------------------------------------------------------ frames and blocking
def test_pose_from_landmark_inverts_compose():
    pose = (3.0, -2.0, 2.6)
    local = (4.0, 1.5, -0.7)
    landmark = compose(pose, local)
    assert pose_from_landmark(landmark, local) == pytest.approx(pose)


def test_obstacles_to_anchor_turns_orientation_and_velocity():
    pose = (1.0, 2.0, math.pi / 2)
    # ego row: centre (2, 0) ahead, Omega - theta = 0.3, moving along ego x at 0.5 m/s
    row = np.array([[2.0, 0.0, math.cos(0.6), math.sin(0.6), 3.0, 1.0, 0.5, 0.0]])
    h, k, a, b, om, vx, vy = obstacles_to_anchor(pose, row)[0]
    assert (h, k, a, b) == pytest.approx((1.0, 4.0, 3.0, 1.0))
    assert om == pytest.approx(0.3 + math.pi / 2)
    assert (vx, vy) == pytest.approx((0.0, 0.5))


def test_blocking_rows_static_and_moving():
    xs, ys = np.linspace(0.0, 20.0, 201), np.zeros(201)
    times = xs / 1.0  # reached at 1 m/s
    on_path = [10.0, 2.0, 1.0, 1.0, 0.0, 0.0, 0.0]  # 1 m circle 2 m off: grown by 1.4 it covers y = 0
    off_path = [10.0, 3.0, 1.0, 1.0, 0.0, 0.0, 0.0]  # grown to 2.4: misses by 0.6
    # crosses y = 0 at x = 15 at t = 15 s, when the vehicle is there
    mover = [15.0, -7.5, 0.5, 0.5, 0.0, 0.0, 0.5]
    mover_gone = [15.0, -1.0, 0.5, 0.5, 0.0, 0.0, -0.5]  # moving away from the path
    obstacles = np.array([on_path, off_path, mover, mover_gone])
    assert blocking_rows(xs, ys, times, obstacles, 1.4, 0.0).tolist() == [0, 2]


# ------------------------------------------------------------------------ the policy
def run_episode(env, policy, seed, record=None):
    obs, _ = env.reset(seed=seed, options={"layout_seed": seed})
    first, info = True, {}
    while True:
        action, _ = policy.predict(obs, episode_start=np.array([first]))
        if record is not None:
            record(env, policy, action)
        obs, _, terminated, truncated, info = env.step(action)
        first = False
        if terminated or truncated:
            return info


def test_cognitive_policy_reaches_the_waypoints_and_knows_its_pose():
    env = gym.make("MCAWaypointOpen-v0")
    policy = CognitiveMCAPolicy.from_env(env, planner=straight_planner)
    errors, controllers = [], []

    def record(env, policy, action):
        s = env.unwrapped.world.vehicles[0]
        px, py, pth = policy.pose
        # the anchored frame is the start pose: compare in it
        sx, sy, sth = env.unwrapped.scenario.start
        c, si = math.cos(sth), math.sin(sth)
        tx, ty = c * (s.x - sx) + si * (s.y - sy), -si * (s.x - sx) + c * (s.y - sy)
        errors.append(max(abs(px - tx), abs(py - ty), abs(math.remainder(pth - (s.theta - sth), 2 * math.pi))))
        controllers.append(policy.last_info["controller"])

    info = run_episode(env, policy, seed=11, record=record)
    assert info["is_success"] and not info["collision"]
    assert max(errors) < 1e-3  # the pose from the waypoints, without drift (float32 observation)
    assert controllers.count("path") > 0.8 * len(controllers)
    n_waypoints = env.unwrapped.task.n_waypoints
    assert policy.last_info["plans"] == n_waypoints  # the first step, then one per switch
    assert len(policy.waypoints) == n_waypoints


def test_fallback_to_reactive_when_no_plan_exists():
    env = gym.make("MCAWaypoint-v0")
    reactive = MCAPolicy.from_env(env)
    cognitive = MCAPolicy.from_env(env, mode="cognitive")
    cognitive._planner = lambda *args: None
    seen = []

    def record(env, policy, action):
        seen.append((dict(policy.last_info), action.tolist()))

    run_episode(env, cognitive, seed=5, record=record)
    actions_reactive = []
    run_episode(env, reactive, seed=5, record=lambda e, p, a: actions_reactive.append(a.tolist()))
    assert [a for _, a in seen] == actions_reactive  # the reactive MCA drives, exactly
    away = [i for i, _ in seen if i["controller"] != "final"]
    assert away and all(i["controller"] == "reactive" and i["fallback"] and i["reason"] == "no valid plan" for i in away)
    assert seen[-1][0]["plan_failures"] == seen[-1][0]["plans"] >= 1


def test_blocked_path_is_replanned_with_the_obstacle():
    env = gym.make("MCAWaypoint-v0")
    calls = []

    def planner(start, waypoints, obstacles, walls, params, config):
        calls.append(np.array(obstacles))
        return straight_planner(start, waypoints, obstacles, walls, params, config)

    policy = CognitiveMCAPolicy.from_env(env, planner=planner)
    obs, _ = env.reset(seed=2, options={"layout_seed": 2})
    policy.predict(obs)
    # the premise: the straight way of layout 2 runs through an obstacle (the cluttered tier puts some on the legs)
    assert len(policy._blockers(policy._update_map(policy._fields(obs)), np.zeros((0, 2, 2)))[0]) == 1
    for _ in range(60):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert policy.last_info["replans"] >= 1
    assert len(calls[-1]) >= 1 and calls[-1].shape[1] == 5  # (h, k, a, b, Omega) of the static map


def test_reactive_mode_is_the_default_and_unknown_modes_are_refused():
    env = gym.make("MCAWaypoint-v0")
    assert type(MCAPolicy.from_env(env)) is MCAPolicy
    assert type(MCAPolicy.from_env(env, mode="reactive")) is MCAPolicy
    assert isinstance(MCAPolicy.from_env(env, mode="cognitive"), CognitiveMCAPolicy)
    with pytest.raises(ValueError, match="mode"):
        MCAPolicy.from_env(env, mode="planned")
    policy = MCAPolicy.from_env(env, mode="cognitive")
    obs, _ = env.reset(seed=1)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    with pytest.raises(ValueError, match="one observation at a time"):
        policy.predict(batch)


def test_mca_cognitive_spec():
    from mca_gym.leaderboard.evaluation import default_name
    from mca_gym.leaderboard.specs import parse_spec, policy_source

    spec = parse_spec("mca-cognitive", "baselines.mca_analytic:MCAPolicy")
    assert spec.kind == "factory" and not spec.is_reference
    assert default_name([spec]) == "mca-cognitive"
    env = gym.make("MCAWaypoint-v0")
    assert isinstance(policy_source(spec).build(env), CognitiveMCAPolicy)
