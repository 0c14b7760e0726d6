"""The native vector env (mca_gym.batched): registration, parity with the pymunk env, the
Gymnasium vector API (spaces, seeding, autoreset modes, info masks), bad inputs, and its
building blocks against independent values."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode

import mca_gym  # noqa: F401
from mca_gym.batched import MCAWaypointVectorEnv
from mca_gym.batched import contacts, dynamics, lidar
from mca_gym.batched.layout import LayoutCache, layout_arrays
from mca_gym.batched.state import BatchState, ObstacleGeometry
from mca_gym.batched.task import update
from mca_gym.scenarios.generator import generate_scenario, suite_seeds
from mca_gym.registration import WAYPOINT_VARIANTS
from mca_gym.scenarios.schema import Obstacle, Scenario
from mca_gym.simulator.sensors import Lidar
from mca_gym.tasks.waypoint import WaypointTask
from mca_gym.simulator.vehicle import VehicleParams, integrate_arc, rate_limit
from mca_gym.simulator.world import World

IDS = sorted(WAYPOINT_VARIANTS)
SHORT = {
    "start": [0.0, 0.0, 0.0],
    "waypoints": [[12.0, 0.0], [24.0, 0.0]],
    "obstacles": [{"center": [12.0, 8.0], "axes": [1.0, 1.0]}],
    "time_limit": 0.5,
}
OTHER_SIZES = {"sensors": {"n_rays": 12, "n_obstacles": 7, "max_range": 6.0}, "n_substeps": 3}


def native(env_id="MCAWaypoint-v0", n=4, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def pymunk_vec(env_id="MCAWaypoint-v0", n=4, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", observation_format="flat", **kwargs)


# -------------------------------------------------------------- registration
@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_builds_the_native_env_for_every_id(env_id):
    env = native(env_id, 3)
    assert isinstance(env.unwrapped, MCAWaypointVectorEnv)
    assert env.unwrapped.difficulty == WAYPOINT_VARIANTS[env_id]["difficulty"]
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.num_envs == 3 and env.single_observation_space == gym.make(env_id, observation_format="flat").observation_space
    env.close()


# --------------------------------------------------------------------- parity
def run_parity(env_id, steps, policy=None, n=4, seed=11, **kwargs):
    """Step the native env and N pymunk envs (SyncVectorEnv, same seeds) side by side.

    Returns the number of compared env-steps. Each env is compared until its first contact in
    either env (collision flags may disagree inside the polygons' band, after which the two
    episodes may diverge); autoresets draw the same next layouts in both.
    """
    a_env, b_env = native(env_id, n, **kwargs), pymunk_vec(env_id, n, **kwargs)
    obs_a, info_a = a_env.reset(seed=seed)
    obs_b, info_b = b_env.reset(seed=seed)
    np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
    rng = np.random.default_rng(seed)
    live = np.ones(n, dtype=bool)
    compared = 0
    for _ in range(steps):
        action = rng.uniform(-1, 1, (n, 2)).astype(np.float32) if policy is None else policy.predict(obs_b)[0]
        obs_a, rew_a, term_a, trunc_a, info_a = a_env.step(action)
        obs_b, rew_b, term_b, trunc_b, info_b = b_env.step(action)
        contact = info_a["collision"] | info_b["collision"]
        live &= ~contact
        if not live.any():
            break
        np.testing.assert_allclose(obs_a[live], obs_b[live], atol=1e-6, rtol=1e-6)
        np.testing.assert_allclose(info_a["pose"][live], info_b["pose"][live], atol=1e-9)
        np.testing.assert_array_equal(info_a["waypoint_index"][live], info_b["waypoint_index"][live])
        np.testing.assert_allclose(rew_a[live], rew_b[live], atol=1e-9)
        np.testing.assert_array_equal(term_a[live], term_b[live])
        np.testing.assert_array_equal(trunc_a[live], trunc_b[live])
        np.testing.assert_allclose(info_a["clearance"][live], info_b["clearance"][live], atol=3e-3)
        switched_b = info_b.get("_switch_error", np.zeros(n, dtype=bool))
        np.testing.assert_array_equal(info_a.get("_switch_error", np.zeros(n, dtype=bool))[live], switched_b[live])
        for i in np.flatnonzero(live & switched_b):
            np.testing.assert_allclose(info_a["switch_error"][i], info_b["switch_error"][i], atol=1e-9)
            assert info_a["switch_inside"][i] == info_b["switch_inside"][i]
        if "reward_terms" in info_b:
            for key, value in info_b["reward_terms"].items():
                if not key.startswith("_"):
                    np.testing.assert_allclose(info_a["reward_terms"][key][live], value[live], atol=1e-9)
        compared += int(live.sum())
    a_env.close()
    b_env.close()
    return compared


@pytest.mark.parametrize("env_id", IDS)
def test_parity_with_the_pymunk_env_under_random_actions(env_id):
    assert run_parity(env_id, 150) > 100


def test_parity_with_other_sensors_vehicle_and_weights():
    kwargs = dict(
        OTHER_SIZES,
        vehicle={"v_max": 3.0, "accel_max": 2.0, "radius": 1.0},
        reward_weights={"progress": 2.0, "time": -0.1},
        safety_margin=0.8,
    )
    assert run_parity("MCAWaypoint-v0", 120, **kwargs) > 100


def test_parity_through_autoresets():
    # A 0.5 s time limit: every env truncates after 5 steps and is reset (next step) to the same scenario.
    a_env = native(n=2, scenario=SHORT)
    b_env = pymunk_vec(n=2, scenario=SHORT)
    assert data_equivalence(a_env.reset(seed=0)[0], b_env.reset(seed=0)[0])
    no = np.zeros(2, dtype=bool)
    n_truncated = 0
    for t in range(13):
        if t == 2:  # restart env 0 alone: from then on the two envs end their episodes at different steps
            mask = {"reset_mask": np.array([True, False])}
            np.testing.assert_allclose(a_env.reset(options=dict(mask))[0], b_env.reset(options=dict(mask))[0], atol=1e-6)
        action = np.full((2, 2), 0.5 if t % 2 else -0.3, dtype=np.float32)
        obs_a, rew_a, term_a, trunc_a, info_a = a_env.step(action)
        obs_b, rew_b, term_b, trunc_b, info_b = b_env.step(action)
        np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
        np.testing.assert_allclose(rew_a, rew_b, atol=1e-12)
        np.testing.assert_array_equal(trunc_a, trunc_b)
        np.testing.assert_array_equal(info_a.get("_reward_terms", no), info_b.get("_reward_terms", no))
        if "reward_terms" in info_b:
            for key, value in info_b["reward_terms"].items():
                np.testing.assert_allclose(info_a["reward_terms"][key], value, atol=1e-12)  # zeros where masked off
        np.testing.assert_allclose(info_a["time"], info_b["time"], atol=1e-12)
        n_truncated += int(trunc_a.sum())
    assert n_truncated == 4  # env 1 at steps 5 and 11, env 0 at steps 7 and 13 (after the reset steps)


def test_mca_policy_same_successes_and_collisions_on_validation_layouts():
    from baselines.mca_analytic import MCAPolicy
    from benchmarks.native_parity import mca_suite

    policy = MCAPolicy.from_env(gym.make("MCAWaypoint-v0"))
    result = mca_suite("MCAWaypoint-v0", suite_seeds("validation")[:6], policy)
    assert result["native"] == result["pymunk"] and result["same_lengths"]


@pytest.mark.parametrize("env_id, mode, kwargs", [(i, m, {}) for i in IDS for m in ("NextStep", "SameStep")]
                         + [("MCAWaypoint-v0", "NextStep", OTHER_SIZES)])
def test_numba_backend_equals_the_numpy_backend(env_id, mode, kwargs):
    pytest.importorskip("numba")
    envs = [native(env_id, 6, backend=b, autoreset_mode=mode, **kwargs) for b in ("numpy", "numba")]
    first = [env.reset(seed=2) for env in envs]
    np.testing.assert_array_equal(first[0][0], first[1][0])
    rng = np.random.default_rng(2)
    for _ in range(200):
        action = rng.uniform(-1.2, 1.2, (6, 2))
        (oa, ra, ta, ua, ia), (ob, rb, tb, ub, ib) = (env.step(action) for env in envs)
        np.testing.assert_allclose(oa, ob, atol=1e-6, rtol=1e-6)
        np.testing.assert_allclose(ra, rb, atol=1e-9)
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(ua, ub)
        np.testing.assert_allclose(ia["clearance"], ib["clearance"], atol=1e-9)
        np.testing.assert_array_equal(ia["waypoint_index"], ib["waypoint_index"])
        if "final_obs" in ia:
            np.testing.assert_array_equal(ia["_final_obs"], ib["_final_obs"])


# --------------------------------------------------------- Gymnasium vector API
def test_spaces_seeding_and_determinism():
    env = native(n=3)
    obs, info = env.reset(seed=5)
    assert env.observation_space.contains(obs) and obs.dtype == np.float32
    assert env.action_space.shape == (3, 2)
    for key in ("pose", "target", "clearance", "waypoint_index", "time"):
        assert info[f"_{key}"].all() and len(info[key]) == 3
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 3, 2))
    first = [env.step(a) for a in actions]
    assert all(env.observation_space.contains(step[0]) for step in first)
    assert all(step[1].dtype == np.float64 and step[2].dtype == np.bool_ for step in first)
    again = native(n=3)
    assert data_equivalence(again.reset(seed=5), (obs, info))
    assert data_equivalence([again.step(a) for a in actions], first)
    other = native(n=3).reset(seed=6)[0]
    assert not np.array_equal(other, obs)


def test_layouts_are_those_of_the_single_env_seeding():
    # Env i seeded s + i draws its layout from the seed set exactly as MCAWaypointEnv.reset(seed=s + i).
    env = native(n=3, seed_set="validation")
    env.reset(seed=9)
    for i in range(3):
        single = gym.make("MCAWaypoint-v0", seed_set="validation", observation_format="flat")
        single.reset(seed=9 + i)
        np.testing.assert_array_equal(env.unwrapped.state.tx[i, : len(single.unwrapped.task.targets)], single.unwrapped.task.targets[:, 0])


def test_layout_seed_option_and_pool():
    env = native(n=3)
    env.reset(seed=0, options={"layout_seed": [7, 8, 7]})
    st = env.unwrapped.state
    expect = layout_arrays(generate_scenario(8, "cluttered"), 0.1)
    assert st.x[1] == expect.start[0] and st.n_wp[1] == expect.n_waypoints
    np.testing.assert_array_equal(st.tx[0], st.tx[2])
    pooled = native(n=8, layout_pool=2)
    pooled.reset(seed=1)
    starts = set()
    for _ in range(5):
        pooled.reset()
        starts |= {float(v) for v in pooled.unwrapped.state.theta}
    assert len(starts) <= 2


def test_same_step_autoreset_gives_final_obs_and_info():
    env = native(n=2, scenario=SHORT, autoreset_mode="SameStep")
    assert env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    start, _ = env.reset(seed=0)
    for _ in range(5):
        obs, reward, term, trunc, info = env.step(np.ones((2, 2), dtype=np.float32))
    assert trunc.all()
    assert info["_final_obs"].all() and info["final_info"]["_reward_terms"].all()
    assert not np.array_equal(info["final_obs"][0], start[0])
    np.testing.assert_array_equal(obs, start)  # already reset
    assert not info["_reward_terms"].any() and (info["time"] == 0.0).all()
    obs, _, _, trunc, _ = env.step(np.ones((2, 2), dtype=np.float32))
    assert not trunc.any()


def test_disabled_autoreset_and_reset_mask():
    env = native(n=3, scenario=SHORT, autoreset_mode="Disabled")
    start, _ = env.reset(seed=0)
    for _ in range(3):
        env.step(np.ones((3, 2), dtype=np.float32))
    moved = env.unwrapped.state.x.copy()
    obs, info = env.reset(options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(obs[1], start[1])
    assert env.unwrapped.state.x[0] == moved[0] and env.unwrapped.state.x[1] == 0.0
    assert info["_time"].tolist() == [False, True, False]


def test_next_step_autoreset_returns_the_reset_step():
    env = native(n=1, scenario=SHORT)
    start, _ = env.reset(seed=0)
    for _ in range(5):
        _, _, _, trunc, _ = env.step(np.ones((1, 2), dtype=np.float32))
    assert trunc.all()
    obs, reward, term, trunc, info = env.step(np.ones((1, 2), dtype=np.float32))
    np.testing.assert_array_equal(obs, start)
    assert reward[0] == 0.0 and not term[0] and not trunc[0]
    assert "reward_terms" not in info and info["time"][0] == 0.0


def test_gymnasium_vector_wrappers_run_on_it():
    from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

    env = NormalizeObservation(RecordEpisodeStatistics(native(n=2, scenario=SHORT)))
    env.reset(seed=0)
    for _ in range(5):  # the 0.5 s limit ends every episode at step 5
        obs, _, _, _, info = env.step(env.action_space.sample())
    assert "episode" in info and info["_episode"].all()
    assert np.all(np.isfinite(obs))


# ----------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"observation_format": "dict"}, "observation_format"),
        ({"render_mode": "rgb_array"}, "render_mode"),
        ({"layout_pool": 0}, "layout_pool"),
        ({"autoreset_mode": "Sometimes"}, "autoreset_mode"),
        ({"difficulty": "hard"}, "difficulty"),
        ({"seed_set": "all"}, "seed_set"),
        ({"sensors": {"rays": 3}}, "rays"),
        ({"layout_cache_size": -1}, "layout_cache_size"),
        ({"backend": "torch"}, "backend"),
    ],
)
def test_bad_constructor_arguments_raise_one_clear_error(kwargs, field):
    with pytest.raises(ValueError, match=field):
        MCAWaypointVectorEnv(num_envs=2, **kwargs)


def test_bad_actions_and_options_raise_and_change_nothing():
    env = native(n=2)
    env.reset(seed=0)
    before = env.unwrapped.state.x.copy()
    for bad in (np.zeros((3, 2)), np.zeros(2), np.array([[0.0, np.nan], [0.0, 0.0]]), "fast"):
        with pytest.raises(ValueError, match="actions"):
            env.step(bad)
    np.testing.assert_array_equal(env.unwrapped.state.x, before)
    with pytest.raises(ValueError, match="layout_seed"):
        env.reset(options={"layout_seed": [1, -2]})
    with pytest.raises(ValueError, match="layout_seed"):
        env.reset(options={"layout_seed": [1, 2, 3]})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"scenario": SHORT})
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    np.testing.assert_array_equal(env.unwrapped.state.x, before)


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        MCAWaypointVectorEnv(num_envs=2).step(np.zeros((2, 2)))


# ------------------------------------------------------------ building blocks
def test_batched_arc_and_rate_limit_equal_the_scalar_formulas():
    rng = np.random.default_rng(0)
    x, y, th = rng.uniform(-5, 5, (3, 200))
    v = rng.uniform(0, 2, 200)
    g = np.concatenate([rng.uniform(-0.5, 0.5, 190), np.zeros(5), np.full(5, 1e-9)])
    bx, by, bth = dynamics.integrate_arc(x, y, th, v, g, 1.28, 0.05)
    for i in range(200):
        assert (bx[i], by[i], bth[i]) == pytest.approx(integrate_arc(x[i], y[i], th[i], v[i], g[i], 1.28, 0.05), abs=1e-14)
    cmd = rng.uniform(-1, 1, 200)
    out = dynamics.rate_limit(v, cmd, 1.0, 0.05)
    assert out.tolist() == [rate_limit(a, b, 1.0, 0.05) for a, b in zip(v, cmd)]


def test_quarter_turn_arc_by_hand():
    # gamma with tan(gamma) = l_b / r: a circle of radius r; a quarter turn lands at (r, r).
    r, lb = 3.0, 1.28
    gamma = math.atan(lb / r)
    v = 0.5 * math.pi * r  # one second for a quarter circle
    x, y, th = dynamics.integrate_arc(np.zeros(1), np.zeros(1), np.zeros(1), np.array([v]), np.array([gamma]), lb, 1.0)
    assert (x[0], y[0], th[0]) == pytest.approx((r, r, 0.5 * math.pi), abs=1e-12)


def reference_ellipse_distance(px, py, a, b):
    """Independent method: dense boundary sampling, then golden-section refinement of the angle."""
    phis = np.linspace(0.0, 2.0 * math.pi, 4001)
    dist = np.hypot(a * np.cos(phis) - px, b * np.sin(phis) - py)
    k = int(np.argmin(dist))
    lo, hi = phis[k] - phis[1], phis[k] + phis[1]
    f = lambda p: math.hypot(a * math.cos(p) - px, b * math.sin(p) - py)  # noqa: E731
    g = (math.sqrt(5) - 1) / 2
    for _ in range(80):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        lo, hi = (lo, m2) if f(m1) < f(m2) else (m1, hi)
    d = f(0.5 * (lo + hi))
    return -d if (px / a) ** 2 + (py / b) ** 2 < 1.0 else d


def test_point_ellipse_distance_against_an_independent_method():
    rng = np.random.default_rng(1)
    a, b = rng.uniform(0.3, 2.5, (2, 300))
    ang, rad = rng.uniform(0, 2 * math.pi, 300), rng.uniform(0, 6, 300)
    px, py = rad * np.cos(ang), rad * np.sin(ang)
    got = contacts.point_ellipse_distance(px, py, a, b)
    want = np.array([reference_ellipse_distance(*args) for args in zip(px, py, a, b)])
    np.testing.assert_allclose(got, want, atol=1e-6)
    # By hand, (2, 1) ellipse: on the axes outside; the centre; and (0.5, 0), where
    # d^2 = (2c - 0.5)^2 + 1 - c^2 (c = cos phi) is least at c = 1/3: d^2 = 11/12.
    hand = contacts.point_ellipse_distance(np.array([5.0, 0.0, 0.0, 0.5]), np.array([0.0, 3.0, 0.0, 0.0]), np.full(4, 2.0), np.ones(4))
    np.testing.assert_allclose(hand, [3.0, 2.0, -1.0, -math.sqrt(11.0 / 12.0)], atol=1e-12)


def test_point_segment_distance_by_hand():
    d = contacts.point_segment_distance(np.array([0.0, 5.0, -3.0]), np.array([2.0, 0.0, 4.0]), 0.0, 0.0, 4.0, 0.0)
    np.testing.assert_allclose(d, [2.0, 1.0, 5.0])


def loaded_state(scenario, poses):
    state = BatchState(len(poses))
    for i, pose in enumerate(poses):
        state.load(i, layout_arrays(scenario, 0.1))
        state.x[i], state.y[i], state.theta[i] = pose
    return state


OBSTACLES = (Obstacle((5.0, 1.0), (2.0, 1.0), 0.4), Obstacle((-4.0, -3.0), (1.5, 0.7), -1.1), Obstacle((0.5, -6.0), (3.0, 2.0), 2.0))
WALLS = (((-9.0, -9.0), (9.0, -9.0)), ((9.0, -9.0), (9.0, 9.0)), ((-3.0, 6.0), (4.0, 7.5)))


def test_batched_lidar_equals_the_single_lidar_on_every_pose():
    scenario = Scenario(start=(0.0, 0.0, 0.0), waypoints=((20.0, 0.0, 0.0),), obstacles=OBSTACLES, walls=WALLS)
    rng = np.random.default_rng(2)
    poses = [(float(x), float(y), float(t)) for x, y, t in zip(rng.uniform(-8, 8, 40), rng.uniform(-8, 8, 40), rng.uniform(-3, 3, 40))]
    state = loaded_state(scenario, poses)
    single = Lidar(36, 10.0)
    ranges = lidar.scan(state, ObstacleGeometry(state), single.relative_angles, 10.0)
    for i, pose in enumerate(poses):
        world = World(OBSTACLES, WALLS, [pose], VehicleParams())
        np.testing.assert_allclose(ranges[i], single.scan(world), atol=1e-12)


def test_lidar_by_hand():
    # A unit circle 5 m ahead and a wall 3 m behind: the forward ray reads 4 m, the backward 3 m.
    scenario = Scenario(start=(0.0, 0.0, 0.0), waypoints=((20.0, 0.0, 0.0),),
                        obstacles=(Obstacle((5.0, 0.0), (1.0, 1.0)),), walls=(((-3.0, -5.0), (-3.0, 5.0)),))
    state = loaded_state(scenario, [(0.0, 0.0, 0.0)])
    ranges = lidar.scan(state, ObstacleGeometry(state), Lidar(4, 10.0).relative_angles, 10.0)[0]
    np.testing.assert_allclose(ranges, [3.0, 10.0, 4.0, 10.0], atol=1e-12)  # rays at -pi, -pi/2, 0, pi/2


def test_clearance_and_collision_against_the_exact_geometry():
    scenario = Scenario(start=(0.0, 0.0, 0.0), waypoints=((20.0, 0.0, 0.0),),
                        obstacles=(Obstacle((5.0, 0.0), (2.0, 1.0)),), walls=(((-3.0, -5.0), (-3.0, 5.0)),))
    state = loaded_state(scenario, [(0.0, 0.0, 0.0), (5.0, 2.1, 0.0), (5.0, 1.9, 0.0), (-1.5, 0.0, 0.0), (100.0, 300.0, 0.0)])
    got = contacts.clearance(state, 1.2, ObstacleGeometry(state))
    np.testing.assert_allclose(got, [3.0 - 1.2, 1.1 - 1.2, 0.9 - 1.2, 1.5 - 1.2, 100.0], atol=1e-12)


def test_algorithm_1_matches_the_waypoint_task():
    scenario = generate_scenario(3, "cluttered")
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-30, 30, 300), rng.uniform(-30, 30, 300), rng.uniform(-3, 3, 300)])
    state = loaded_state(scenario, poses)
    state.wp[:] = rng.integers(0, len(scenario.waypoints), 300)
    wp_before = state.wp.copy()
    sw = update(state)
    for i, (x, y, th) in enumerate(poses):
        t = WaypointTask(scenario.start[:2], np.array(scenario.waypoints), scenario.e_dis, scenario.e_angle)
        t.index = int(wp_before[i])
        event = t.update(x, y, th)
        assert state.wp[i] == t.index and bool(sw.switched[i]) == (event is not None) and bool(state.done[i]) == t.done
        if event is not None:
            assert sw.distance[i] == pytest.approx(event.distance) and bool(sw.inside[i]) == event.inside


def test_layout_cache_is_least_recently_used():
    cache = LayoutCache("open", VehicleParams(), 0.1, size=2)
    first = cache.get(1)
    cache.get(2)
    assert cache.get(1) is first
    cache.get(3)  # evicts 2, the least recently used
    assert len(cache) == 2 and cache.get(1) is first
