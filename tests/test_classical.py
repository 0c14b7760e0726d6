"""The classical controllers (baselines.classical): models and costs against hand-worked values,
waypoint reaching, finite actions on odd observations, and the ``classical:NAME`` specs."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401  (registers the envs)
from baselines.classical import APFPolicy, DWAPolicy, PurePursuitPolicy
from baselines.classical.apf import APFConfig, attractive_force, firas_magnitude, force_command, repulsive_force
from baselines.classical.clearance import ellipse_distances, obstacle_clearance
from baselines.classical.dwa import DWAConfig, admissible, arc, dynamic_window, dwa_command, free_distance, trajectory_cost
from baselines.classical.pure_pursuit import lookahead_point, pursuit_curvature, pursuit_steering
from baselines.classical.speed import reference_speed
from baselines.classical.view import EgoView
from mca_gym.simulator.geometry import point_ellipse_distance
from mca_gym.leaderboard import cli
from mca_gym.leaderboard.errors import LeaderboardError
from mca_gym.leaderboard.specs import parse_spec, policy_source
from mca_gym.simulator.vehicle import VehicleParams

P = VehicleParams()
POLICIES = (DWAPolicy, APFPolicy, PurePursuitPolicy)
REF = "baselines.mca_analytic:MCAPolicy"


def view(waypoint=(10.0, 0.0, 0.0, 1.5), ellipses=(), lidar=(), speed=1.0, steering=0.0, final=False):
    return EgoView(speed, steering, waypoint, waypoint, final, np.array(ellipses, float).reshape(-1, 5),
                   np.array(lidar, float).reshape(-1, 2))


# ----------------------------------------------------------------------------- clearance


def test_ellipse_distances_hand_values_and_the_scalar_reference():
    ell = np.array([[3.0, 0.0, 1.0, 1.0, 0.0], [0.0, 0.0, 2.0, 1.0, 0.0], [0.0, 0.0, 2.0, 1.0, math.pi / 2]])
    d = ellipse_distances(np.array([[0.0, 0.0], [0.0, 3.0], [5.0, 0.0], [0.0, 5.0]]), ell)
    assert d[0, 0] == pytest.approx(2.0) and d[0, 1] == 0.0  # circle at 3 m; inside the ellipse
    assert d[1, 1] == pytest.approx(2.0) and d[2, 1] == pytest.approx(3.0)  # co-vertex, vertex
    assert d[3, 2] == pytest.approx(3.0) and d[2, 2] == pytest.approx(4.0)  # rotated by 90 deg
    rng = np.random.default_rng(0)
    pts = rng.uniform(-8, 8, (50, 2))
    ell = np.column_stack([rng.uniform(-3, 3, (4, 2)), rng.uniform(0.2, 3, (4, 2)), rng.uniform(-3, 3, 4)])
    d = ellipse_distances(pts, ell)
    ref = [[point_ellipse_distance(x, y, e[:2], e[2:4], e[4]) for e in ell] for x, y in pts]
    np.testing.assert_allclose(d, ref, rtol=1e-9, atol=1e-9)


def test_obstacle_clearance_takes_the_nearer_of_ellipse_and_lidar_capped():
    out = obstacle_clearance(np.array([[0.0, 0.0], [10.0, 10.0]]), np.array([[3.0, 0.0, 1.0, 1.0, 0.0]]),
                             np.array([[0.0, -1.5]]), far=6.0)
    assert out.tolist() == pytest.approx([1.5, 6.0])


# ----------------------------------------------------------------------------- DWA


def test_dynamic_window_is_one_period_of_the_rate_limits_cut_to_the_ranges():
    speeds, steerings = dynamic_window(1.0, 0.45, P, DWAConfig(control_period=0.1))
    assert speeds[0] == pytest.approx(0.9) and speeds[-1] == pytest.approx(1.1) and len(speeds) == 5
    assert steerings[0] == pytest.approx(0.35) and steerings[-1] == pytest.approx(0.5)  # gamma_max
    speeds, _ = dynamic_window(0.0, 0.0, P, DWAConfig(control_period=0.1))
    assert speeds[0] == 0.0 and speeds[-1] == pytest.approx(0.1)  # v_min = 0


def test_arc_poses_lie_on_the_circle_of_the_steering():
    cfg = DWAConfig()
    straight = arc(0.0, P, cfg)
    assert straight[:, 0] == pytest.approx(0.3 * np.arange(1, 21)) and not straight[:, 1:].any()
    R = P.wheelbase / math.tan(0.4)
    s = 0.3 * np.arange(1, 21)
    turn = arc(0.4, P, cfg)
    np.testing.assert_allclose(turn[:, 0], R * np.sin(s / R), atol=1e-12)
    np.testing.assert_allclose(turn[:, 1], R * (1 - np.cos(s / R)), atol=1e-12)
    np.testing.assert_allclose(turn[:, 2], s / R, atol=1e-12)


def test_free_distance_and_fox_admissibility():
    cfg = DWAConfig()
    assert free_distance(np.array([1.0, 1.0, -0.1, 2.0]), cfg) == pytest.approx(0.6)
    assert free_distance(np.array([0.0, 1.0]), cfg) == 0.0
    assert free_distance(np.ones(20), cfg) == cfg.arc_length
    assert admissible(1.0, 0.5, P) and not admissible(1.0, 0.4, P)  # sqrt(2 * 1 * 0.5) = 1
    assert admissible(0.0, 0.0, P)


def test_trajectory_cost_hand_values():
    cfg = DWAConfig()  # w_heading 1, w_clearance 2, w_speed 0.3, arc_length 6
    straight = arc(0.0, P, cfg)
    assert trajectory_cost(straight, 2.0, 6.0, (10.0, 0.0, 0.0, 1.5), P, cfg) == pytest.approx(0.0)
    # Waypoint to the left: nearest pose (0.3, 0), bearing pi/2 + atan(0.3 / 10); half the arc free; v 1 of v_ref 2.
    cost = trajectory_cost(straight, 1.0, 3.0, (0.0, 10.0, 0.0, 1.5), P, cfg)
    assert cost == pytest.approx((math.pi / 2 + math.atan(0.03)) / math.pi + 2.0 * 0.5 + 0.3 * 0.5)
    assert reference_speed(0.5, 0.0, P) == pytest.approx(1.0) and reference_speed(100.0, 0.0, P) == 2.0


def test_dwa_turns_away_from_an_obstacle_ahead():
    # The straight arc meets the margin after 2.4 m; the arc at -0.1 rad stays clear for its 6 m.
    v = view(waypoint=(12.0, 0.0, 0.0, 1.5), ellipses=[(4.0, 2.0, 1.0, 1.0, 0.0)], speed=1.0, steering=0.0)
    _, gamma = dwa_command(v, P, DWAConfig())
    assert gamma == pytest.approx(-0.1)  # the obstacle is left of the line: turn right, the window's edge
    _, gamma = dwa_command(view(waypoint=(12.0, 0.0, 0.0, 1.5)), P, DWAConfig())
    assert gamma == pytest.approx(0.0)


# ----------------------------------------------------------------------------- pure pursuit


def test_pure_pursuit_hand_values():
    assert pursuit_curvature(2.0, 2.0) == pytest.approx(0.5)  # 2 y / L^2
    assert pursuit_steering(2.0, 2.0, P) == pytest.approx(math.atan(P.wheelbase * 0.5))
    assert pursuit_steering(-1.0, 0.5, P) == P.gamma_max and pursuit_steering(-1.0, -0.5, P) == -P.gamma_max
    assert lookahead_point((10.0, 0.0), (20.0, 0.0), 2.0) == pytest.approx((2.0, 0.0))
    assert lookahead_point((1.0, 0.0), (1.0, 5.0), 2.0) == pytest.approx((1.0, math.sqrt(3.0)))
    assert lookahead_point((1.0, 0.0), (1.0, 0.5), 2.0) == pytest.approx((1.0, 0.5))  # the leg's end
    assert lookahead_point((0.0, 0.0), (0.0, 0.0), 2.0) == (0.0, 0.0)


# ----------------------------------------------------------------------------- APF


def test_apf_forces_hand_values():
    cfg = APFConfig(k_rep=10.0, influence=5.0)
    assert attractive_force(3.0, 4.0, cfg) == pytest.approx((0.6, 0.8))
    assert attractive_force(0.0, 0.0, cfg) == (0.0, 0.0)
    assert firas_magnitude(1.0, cfg) == pytest.approx(10.0 * (1.0 - 0.2))
    assert firas_magnitude(5.0, cfg) == 0.0 and firas_magnitude(7.0, cfg) == 0.0
    fx, fy, rho = repulsive_force(view(ellipses=[(4.0, 0.0, 1.0, 1.0, 0.0)]), P, cfg)
    assert rho == pytest.approx(3.0 - P.radius)
    assert fx == pytest.approx(-10.0 * (1 / 1.8 - 1 / 5.0) / 1.8**2, rel=1e-6) and fy == pytest.approx(0.0, abs=1e-6)
    fx, fy, rho = repulsive_force(view(lidar=[(0.0, -3.0)]), P, cfg)  # a wall return, no ellipse
    assert fx == pytest.approx(0.0) and fy == pytest.approx(firas_magnitude(1.8, cfg)) and rho == pytest.approx(1.8)


def test_apf_force_to_command():
    cfg = APFConfig()
    assert force_command(1.0, 0.0, cfg.influence, 2.0, P, cfg) == pytest.approx((2.0, 0.0))
    v, gamma = force_command(0.0, 1.0, cfg.influence, 2.0, P, cfg)  # sideways: 2 l_b / L_d, no speed
    assert gamma == pytest.approx(math.atan(2 * P.wheelbase / cfg.lookahead)) and v == cfg.v_floor
    v, _ = force_command(1.0, 0.0, 0.5 * cfg.influence, 2.0, P, cfg)
    assert v == pytest.approx(1.0)  # halved at half the influence distance
    assert force_command(0.0, 0.0, 1.0, 2.0, P, cfg) == (cfg.v_floor, 0.0)


# ----------------------------------------------------------------------------- policies


@pytest.mark.parametrize("cls", POLICIES)
def test_each_reaches_a_waypoint_in_an_empty_scenario(cls):
    env = gym.make("MCAWaypoint-v0", scenario={"start": [0.0, 0.0, 0.3], "waypoints": [[8.0, 4.0], [16.0, 0.0]]})
    policy = cls.from_env(env)
    obs, _ = env.reset(seed=0)
    for _ in range(600):
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        if term or trunc:
            break
    assert info["is_success"] and not info["collision"]


def odd_observations(env, n_random: int = 5) -> list[dict]:
    """Random observations, then singular ones: all zero (no obstacle), an obstacle on the
    vehicle, the waypoint at the vehicle with every lidar ray at 0.5 m."""
    layout = env.unwrapped.observation_layout
    space = env.observation_space
    space.seed(3)
    zero = {k: np.zeros(s.shape, np.float32) for k, s in space.spaces.items()}
    on_top = {**zero, "obstacles": zero["obstacles"].copy(), "obstacle_mask": zero["obstacle_mask"].copy()}
    on_top["obstacles"][0] = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0]
    on_top["obstacle_mask"][0] = 1.0
    at_wp = {**zero, "waypoint": np.array([0, 0, 1, 0, 0], np.float32), "lidar": np.full(layout.n_rays, 0.5, np.float32)}
    return [space.sample() for _ in range(n_random)] + [zero, on_top, at_wp]


@pytest.mark.parametrize("cls", POLICIES)
def test_predict_is_finite_on_random_and_singular_observations(cls):
    env = gym.make("MCAWaypoint-v0")
    flat_env = gym.make("MCAWaypoint-v0", observation_format="flat")
    policy = cls.from_env(env)
    layout = env.unwrapped.observation_layout
    cases = odd_observations(env)
    for obs in cases:
        action, state = policy.predict(obs)
        assert action.shape == (2,) and np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0) and state is None
        flat_action, _ = cls.from_env(flat_env).predict(layout.flatten(obs))
        assert np.array_equal(flat_action, action)  # the flat form reads the same
    batch = {k: np.stack([c[k] for c in cases]) for k in cases[0]}
    actions, _ = policy.predict(batch)
    assert actions.shape == (len(cases), 2) and np.all(np.isfinite(actions))
    with pytest.raises(ValueError, match="flat observation"):
        policy.predict(np.zeros(3, np.float32))


def test_from_env_needs_a_waypoint_env():
    with pytest.raises(ValueError, match="observation_layout"):
        DWAPolicy.from_env(gym.make("CartPole-v1"))


# ----------------------------------------------------------------------------- leaderboard specs


def test_classical_specs_parse_and_build():
    for name, cls in (("dwa", DWAPolicy), ("apf", APFPolicy), ("pure_pursuit", PurePursuitPolicy)):
        spec = parse_spec(f"classical:{name}", REF)
        assert (spec.text, spec.kind, spec.target) == (f"classical:{name}", "factory", f"baselines.classical:{name}")
        assert not spec.is_reference
        assert isinstance(policy_source(spec).build(gym.make("MCAWaypoint-v0")), cls)
    with pytest.raises(LeaderboardError, match="'nope'"):
        parse_spec("classical:nope", REF)


def test_classical_entry_evaluates_and_verifies(tmp_path, capsys):
    argv = ["--env", "MCAWaypoint-v0", "--policy", "classical:pure_pursuit", "--episodes", "2", "--workers", "1",
            "--out", str(tmp_path), "--no-progress"]
    assert cli.main(["evaluate", *argv]) == 0
    path = tmp_path / "MCAWaypoint-v0" / "pure_pursuit.json"
    data = json.loads(path.read_text())
    assert data["policy"] == "classical:pure_pursuit" and data["runs"][0]["import_path"] == "baselines.classical:pure_pursuit"
    capsys.readouterr()
    assert cli.main(["verify", str(path), "--workers", "1", "--no-progress"]) == 0
    assert "reproduce exactly" in capsys.readouterr().out
