"""The nonlinear MPC (baselines.classical.nmpc): model, constraint, reference and cost against
hand-worked values, the IPOPT fallback, waypoint reaching, finite actions on odd observations,
bad configurations, and the ``classical:mpc`` spec. Skipped without CasADi (``mca-gym[mpc]``)."""

from __future__ import annotations

import math
import sys

import gymnasium as gym
import numpy as np
import pytest

ca = pytest.importorskip("casadi", reason="the MPC needs CasADi: pip install 'mca-gym[mpc]'")

import mca_gym  # noqa: E402,F401  (registers the envs)
from baselines.classical.nmpc import (  # noqa: E402
    FAR, MPCConfig, MPCPolicy, MPCSolver, detour, ellipse_constraint, grown_axes, model_step, obstacle_rows,
    plan_cost, reference_path,
)
from baselines.classical.view import EgoView  # noqa: E402
from mca_gym.leaderboard import cli  # noqa: E402
from mca_gym.leaderboard.specs import parse_spec, policy_source  # noqa: E402
from mca_gym.simulator.vehicle import VehicleParams  # noqa: E402
from tests.test_classical import odd_observations  # noqa: E402
from tests.test_classical import test_each_reaches_a_waypoint_in_an_empty_scenario as reaches_a_waypoint  # noqa: E402

P = VehicleParams()
T_S = 0.1


def view(waypoint=(10.0, 0.0, 0.0, 1.5), next_waypoint=None, ellipses=(), lidar=(), speed=1.0, steering=0.0, final=False):
    return EgoView(speed, steering, waypoint, waypoint if next_waypoint is None else next_waypoint, final,
                   np.array(ellipses, float).reshape(-1, 5), np.array(lidar, float).reshape(-1, 2))


# ----------------------------------------------------------------------------- model


def test_model_step_is_the_arc_of_eq_6():
    v, gamma, dt = 1.5, 0.3, 0.8
    R = P.wheelbase / math.tan(gamma)  # eq. 7
    s = v * dt
    x, y, th = model_step(0.0, 0.0, 0.0, v, gamma, P.wheelbase, dt)
    assert (x, y, th) == pytest.approx((R * math.sin(s / R), R * (1 - math.cos(s / R)), s / R), rel=1e-9, abs=1e-12)
    # from another pose: the same arc, rotated and moved
    x, y, th = model_step(1.0, 2.0, math.pi / 2, v, gamma, P.wheelbase, dt)
    assert (x, y, th) == pytest.approx((1.0 - R * (1 - math.cos(s / R)), 2.0 + R * math.sin(s / R), math.pi / 2 + s / R), rel=1e-9)
    assert model_step(0.0, 0.0, 0.0, 2.0, 0.0, P.wheelbase, 0.2) == pytest.approx((0.4, 0.0, 0.0))
    # the same expression on CasADi symbols gives the same numbers
    sym = ca.SX.sym("u", 2)
    f = ca.Function("f", [sym], [ca.vertcat(*model_step(0.0, 0.0, 0.0, sym[0], sym[1], P.wheelbase, dt))])
    np.testing.assert_allclose(np.array(f([v, gamma])).ravel(), [R * math.sin(s / R), R * (1 - math.cos(s / R)), s / R], rtol=1e-9)


# ----------------------------------------------------------------------------- obstacles


def test_ellipse_constraint_hand_values():
    assert ellipse_constraint(5.0, 0.0, 1.0, 0.0, 2.0, 1.0, 1.0, 0.0) == pytest.approx(3.0)  # (4 / 2)^2 - 1
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    assert ellipse_constraint(5.0, 0.0, 1.0, 0.0, 2.0, 1.0, c, s) == pytest.approx(15.0)  # (4 / 1)^2 - 1
    assert ellipse_constraint(1.0, 1.0, 1.0, 0.0, 2.0, 1.0, c, s) == pytest.approx(-0.75)  # inside: (1 / 2)^2 - 1


def test_grown_axes_hand_values_and_they_contain_the_minkowski_sum():
    A, B = grown_axes(np.array([1.0, 2.0, 0.0]), np.array([1.0, 1.0, 0.0]), 1.2)
    assert A[0] == pytest.approx(2.2) and B[0] == pytest.approx(2.2)  # a circle grows by r exactly
    A, B = grown_axes(np.array([2.0]), np.array([1.0]), 1.0)  # p = 2: A^2 = 1.5 * 4 + 3 * 1, B^2 = 1.5 * 1 + 3 * 1
    assert (A[0], B[0]) == pytest.approx((3.0, math.sqrt(4.5)))
    A, B = grown_axes(np.array([0.0]), np.array([0.0]), 1.5)  # a point: a disc of radius r
    assert (A[0], B[0]) == pytest.approx((1.5, 1.5))
    # every point of the ellipse plus the disc lies inside the grown ellipse (the plain
    # (a + r, b + r) ellipse does not: it cuts the corners)
    rng = np.random.default_rng(0)
    for a, b, r in ((3.0, 0.5, 1.5), (2.0, 1.3, 1.5), (1.0, 1.0, 0.3)):
        (A,), (B,) = grown_axes(np.array([a]), np.array([b]), r)
        t, phi = rng.uniform(0, 2 * math.pi, 2000), rng.uniform(0, 2 * math.pi, 2000)
        px, py = a * np.cos(t) + r * np.cos(phi), b * np.sin(t) + r * np.sin(phi)
        assert (ellipse_constraint(px, py, 0.0, 0.0, A, B, 1.0, 0.0) <= 1e-12).all()
    assert ellipse_constraint(3.0, 1.5, 0.0, 0.0, 4.5, 2.0, 1.0, 0.0) > 0.0  # (3, 0.5) + (0, 1.5) escapes (a + r, b + r)


def test_obstacle_rows_ellipses_walls_and_padding():
    v = view(ellipses=[[5.0, 1.0, 2.0, 1.0, 0.3]], lidar=[[5.0, 2.5], [0.0, -3.0], [0.0, 6.0], [-2.0, 0.0]])
    cfg = MPCConfig(n_wall_points=2, margin=0.3)
    rows = obstacle_rows(v, P, cfg, slots=5)
    r = P.radius + 0.3
    (A,), (B,) = grown_axes(np.array([2.0]), np.array([1.0]), r)
    np.testing.assert_allclose(rows[0], [5.0, 1.0, 0.0, 0.0, A, B, math.cos(0.3), math.sin(0.3)])
    # (5, 2.5) lies on the ellipse (not a wall); the two nearest of the others are walls, nearest first
    np.testing.assert_allclose(rows[1], [-2.0, 0.0, 0.0, 0.0, r, r, 1.0, 0.0])
    np.testing.assert_allclose(rows[2], [0.0, -3.0, 0.0, 0.0, r, r, 1.0, 0.0])
    assert (rows[3:, 0] == FAR).all()


# ----------------------------------------------------------------------------- reference


def test_reference_path_hand_values():
    cfg = MPCConfig(horizon=5, step=0.2)
    ref, v_ref = reference_path(view(waypoint=(10.0, 0.0, 0.0, 1.5), speed=2.0), P, cfg)
    np.testing.assert_allclose(ref, [[0.4 * k, 0.0] for k in range(1, 6)], atol=1e-12)
    assert v_ref == pytest.approx([2.0] * 5)
    # from rest: at most a_max more each step (0.2, 0.4, ... m/s)
    ref, v_ref = reference_path(view(waypoint=(10.0, 0.0, 0.0, 1.5), speed=0.0), P, cfg)
    assert v_ref == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0])
    assert ref[:, 0] == pytest.approx(np.cumsum([0.04, 0.08, 0.12, 0.16, 0.2]))
    # a final waypoint 0.5 m ahead: the reference stops on it, never beyond
    ref, v_ref = reference_path(view(waypoint=(0.5, 0.0, 0.0, 0.0), speed=1.0, final=True), P, MPCConfig(horizon=10))
    assert ref[-1] == pytest.approx([0.5, 0.0]) and (ref[:, 0] <= 0.5 + 1e-12).all() and v_ref[-1] == pytest.approx(0.0)
    # past the current waypoint it turns toward the next one (v_T = v_max: no slowing down)
    ref, _ = reference_path(view(waypoint=(0.4, 0.0, math.pi / 2, 2.0), next_waypoint=(0.4, 10.0, 0.0, 2.0), speed=2.0), P, cfg)
    np.testing.assert_allclose(ref[:3], [[0.4, 0.0], [0.4, 0.4], [0.4, 0.8]], atol=1e-9)


def test_detour_moves_reference_points_sideways_out_of_the_grown_obstacles():
    ref = np.array([[1.0, 0.0], [2.0, 0.0], [9.0, 0.0]])
    rows = np.array([[3.0, -0.5, 0.0, 0.0, 2.0, 2.0, 1.0, 0.0]])  # a disc of radius 2 at (3, -0.5), right of the path
    out = detour(ref, rows, step=0.2, push=1.1)
    # moved to the left (+y, away from the centre) onto the circle of radius 2.2:
    # (x - 3)^2 + (y + 0.5)^2 = 2.2^2 at x = 1 and x = 2
    np.testing.assert_allclose(out[0], [1.0, math.sqrt(4.84 - 4.0) - 0.5])
    np.testing.assert_allclose(out[1], [2.0, math.sqrt(4.84 - 1.0) - 0.5])
    np.testing.assert_allclose(out[2], [9.0, 0.0])  # outside: unchanged
    moving = np.array([[3.0, -10.0, 0.0, 10.0, 2.0, 2.0, 1.0, 0.0]])  # at (3, 0) at t = 1 s (k = 4 at step 0.25)
    out = detour(np.array([[3.0, 0.5]] * 4), moving, step=0.25, push=1.0)
    np.testing.assert_allclose(out[:3], [[3.0, 0.5]] * 3)
    np.testing.assert_allclose(out[3], [3.0, 2.0])


# ----------------------------------------------------------------------------- cost


def test_plan_cost_hand_values():
    cfg = MPCConfig(horizon=2, step=0.2, w_position=1.0, w_terminal=2.0, w_speed=0.5, w_steering=0.1,
                    w_steering_rate=2.0, w_accel=0.2)
    cost = plan_cost([(1.0, 0.0), (2.0, 1.0)], [1.0, 1.2], [0.1, 0.0], [(1.0, 1.0), (2.0, 0.0)], [1.5, 1.5],
                     0.9, 0.0, cfg, T_S)
    # k = 0: 1 * 1 + 0.5 * 0.25 + 0.1 * 0.01 + 2 * (0.1 / 0.1)^2 + 0.2 * (0.1 / 0.1)^2 = 3.326
    # k = 1: 3 * 1 + 0.5 * 0.09 + 0 + 2 * (0.1 / 0.2)^2 + 0.2 * (0.2 / 0.2)^2 = 3.745
    assert cost == pytest.approx(3.326 + 3.745)


# ----------------------------------------------------------------------------- solver


def test_the_plan_turns_round_an_obstacle_ahead_within_the_limits():
    solver = MPCSolver(P, MPCConfig(), T_S, slots=5)
    v = view(waypoint=(15.0, 0.0, 0.0, 1.5), ellipses=[[6.0, 0.3, 1.0, 1.0, 0.0]], speed=2.0)
    v_cmd, g_cmd = solver.command(v)
    assert solver.last.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and not solver.last.fallback
    assert abs(g_cmd) <= P.steer_rate_max * T_S + 1e-6 and abs(v_cmd - 2.0) <= P.accel_max * T_S + 1e-6
    poses = solver.rollout(solver.plan)
    (A,), (B,) = grown_axes(np.array([1.0]), np.array([1.0]), P.radius + solver.config.margin)
    assert (ellipse_constraint(poses[:, 0], poses[:, 1], 6.0, 0.3, A, B, 1.0, 0.0) >= -1e-3).all()
    assert poses[-1, 1] < -0.2 and (np.diff(poses[:, 1]) < 0).all()  # to the right, the side away from the centre (y = 0.3)


class _Failing:
    """A stand-in for the CasADi function: every solve fails."""

    def __call__(self, *args):
        n = args[5].shape[1]
        return np.zeros((2, n)), np.zeros((3, n)), np.zeros(n), 0.0

    def stats(self):
        return {"return_status": "Infeasible_Problem_Detected", "iter_count": 3}


def test_a_failed_solve_keeps_the_previous_plan_shifted_then_brakes():
    cfg = MPCConfig(horizon=3, step=0.2)
    solver = MPCSolver(P, cfg, T_S, slots=5)
    first = solver.command(view(speed=1.0))
    plan = solver.plan.copy()
    assert first == pytest.approx(tuple(plan[0])) and not solver.last.fallback
    solver.function = _Failing()
    got = [solver.command(view(speed=1.0)) for _ in range(6)]
    assert solver.last.fallback and solver.last.status == "Infeasible_Problem_Detected" and solver.fallbacks == 6
    # ages 0.1 .. 0.6 s over steps of 0.2 s: plan[0], plan[1], plan[1], plan[2], plan[2], then none left
    want = [plan[0], plan[1], plan[1], plan[2], plan[2]]
    assert [tuple(g) for g in got[:5]] == [pytest.approx(tuple(w)) for w in want]
    assert got[5] == (P.v_min, 0.0)  # braking, steering held
    fresh = MPCSolver(P, cfg, T_S, slots=5)
    fresh.function = _Failing()
    assert fresh.command(view(speed=1.0, steering=0.2)) == (P.v_min, 0.2)  # no plan yet


# ----------------------------------------------------------------------------- policy


def test_reaches_a_waypoint_in_an_empty_scenario():
    reaches_a_waypoint(MPCPolicy)  # the check every classical controller passes (tests/test_classical.py)


def test_predict_is_finite_on_random_and_singular_observations():
    env = gym.make("MCAWaypoint-v0")
    flat_env = gym.make("MCAWaypoint-v0", observation_format="flat")
    layout = env.unwrapped.observation_layout
    cases = odd_observations(env, n_random=3)
    cases[-1] = {**cases[-1], "is_final": np.ones(1, np.float32)}  # the waypoint at the vehicle is the final one
    for obs in cases:  # a fresh policy each: the MPC warm-starts from its last plan
        action, state = MPCPolicy.from_env(env).predict(obs)
        assert action.shape == (2,) and np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0) and state is None
        flat_action, _ = MPCPolicy.from_env(flat_env).predict(layout.flatten(obs))
        assert np.array_equal(flat_action, action)  # the flat form reads the same
    policy = MPCPolicy.from_env(env)
    batch = {k: np.stack([c[k] for c in cases]) for k in cases[0]}
    actions, _ = policy.predict(batch)
    assert actions.shape == (len(cases), 2) and np.all(np.isfinite(actions)) and len(policy.solvers) == len(cases)
    with pytest.raises(ValueError, match="flat observation"):
        policy.predict(np.zeros(3, np.float32))


def test_each_batch_index_keeps_its_own_plan_and_episode_start_forgets_it():
    env = gym.make("MCAWaypoint-v0")
    obs, _ = env.reset(seed=0)
    policy = MPCPolicy.from_env(env)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    a1, _ = policy.predict(batch)
    assert np.array_equal(a1[0], a1[1]) and all(s.plan is not None for s in policy.solvers)
    policy.predict(batch, episode_start=np.array([True, False]))
    assert policy.solvers[0].age == 0.0 and policy.solvers[1].age == 0.0
    single = MPCPolicy.from_env(env)
    assert np.array_equal(single.predict(obs)[0], a1[0])  # index 0 of a batch is the single observation


@pytest.mark.parametrize(
    "field, value",
    [("horizon", 0), ("horizon", 2.5), ("step", 0.0), ("step", float("nan")), ("margin", -0.1), ("w_speed", -1.0),
     ("w_slack", float("inf")), ("max_iter", 0), ("n_wall_points", -1), ("tol", 0.0), ("detour_push", "x")],
)
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"MPCConfig.{field}"):
        MPCConfig(**{field: value})


def test_policy_needs_an_mpc_config():
    env = gym.make("MCAWaypoint-v0")
    with pytest.raises(ValueError, match="MPCConfig"):
        MPCPolicy.from_env(env, config={"horizon": 5})


# ----------------------------------------------------------------------------- leaderboard


def test_the_classical_mpc_spec_builds_the_policy():
    spec = parse_spec("classical:mpc", "baselines.mca_analytic:MCAPolicy")
    assert (spec.text, spec.kind, spec.target) == ("classical:mpc", "factory", "baselines.classical:mpc")
    assert isinstance(policy_source(spec).build(gym.make("MCAWaypoint-v0")), MPCPolicy)


def test_without_casadi_the_factory_names_the_extra(monkeypatch):
    import baselines.classical as classical

    monkeypatch.delitem(sys.modules, "baselines.classical.nmpc")
    monkeypatch.setitem(sys.modules, "casadi", None)
    with pytest.raises(ImportError, match=r"mca-gym\[mpc\]"):
        classical.mpc(gym.make("MCAWaypoint-v0"))


def test_an_mpc_entry_reproduces_bit_for_bit(tmp_path, capsys):
    argv = ["--env", "MCAWaypoint-v0", "--policy", "classical:mpc", "--suite", "validation", "--episodes", "1",
            "--workers", "1", "--out", str(tmp_path), "--no-progress"]
    assert cli.main(["evaluate", *argv]) == 0
    path = tmp_path / "MCAWaypoint-v0" / "mpc.json"
    capsys.readouterr()
    assert cli.main(["verify", str(path), "--workers", "1", "--no-progress"]) == 0
    assert "reproduce exactly" in capsys.readouterr().out
