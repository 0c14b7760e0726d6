"""MCAWaypoint front end: official checkers, determinism, reward/info contract, bad inputs."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mca_gym
from mca_gym.registration import WAYPOINT_VARIANTS

IDS = sorted(WAYPOINT_VARIANTS)
SCENARIO = {
    "start": [0.0, 0.0, 0.0],
    "waypoints": [[12.0, 0.0], [24.0, 0.0]],
    "obstacles": [{"center": [12.0, 8.0], "axes": [1.0, 1.0]}],
    "time_limit": 3.0,
}


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("fmt", ["dict", "flat"])
def test_gymnasium_checker(env_id, fmt):
    env = gym.make(env_id, observation_format=fmt)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings count as failures
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("fmt", ["dict", "flat"])
def test_sb3_checker(env_id, fmt):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(gym.make(env_id, observation_format=fmt).unwrapped, warn=False)


def test_registration_is_idempotent():
    before = {k: v for k, v in gym.registry.items() if k.startswith("MCA")}
    mca_gym.register_envs()
    mca_gym.register_envs()
    assert {k: v for k, v in gym.registry.items() if k.startswith("MCA")} == before
    assert set(before) >= set(IDS)


def rollout(env_id, seed, n=300):
    env = gym.make(env_id)
    rng = np.random.default_rng(123)
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for _ in range(n):
        step = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


def assert_same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    else:
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("env_id", ["MCAWaypoint-v0", "MCAWaypointDynamic-v0"])
def test_whole_episode_determinism(env_id):
    a, b = rollout(env_id, 5), rollout(env_id, 5)
    assert_same(a, b)
    c = rollout(env_id, 6, n=5)
    assert not np.array_equal(a[0][0]["waypoint"], c[0][0]["waypoint"])


def test_reward_is_weighted_sum_of_terms_and_info_contract():
    env = gym.make("MCAWaypoint-v0")
    obs, info = env.reset(seed=3)
    w = env.unwrapped.reward_weights
    for key in ("pose", "speed", "steering", "waypoint_index", "clearance", "collision", "is_success", "target"):
        assert key in info
    rng = np.random.default_rng(0)
    for _ in range(50):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        total = sum(getattr(w, k) * v for k, v in info["reward_terms"].items())
        assert r == pytest.approx(total)
        assert info["cost"] == float(info["collision"] or info["clearance"] < env.unwrapped.safety_margin)
        assert env.observation_space.contains(obs)
        if term or trunc:
            break


def test_drive_to_goal_then_success_and_switch_error():
    env = gym.make("MCAWaypoint-v0", scenario=dict(SCENARIO, time_limit=60.0))
    env.reset(seed=0)
    infos = []
    for _ in range(400):
        obs, r, term, trunc, info = env.step(np.array([0.0, 0.0], np.float32))  # 1 m/s straight
        infos.append(info)
        if term or trunc:
            break
    assert term and info["is_success"] and not info["collision"]
    switches = [i for i in infos if "switch_error" in i]
    assert len(switches) == 2
    assert switches[0]["switch_error"][1] == pytest.approx(0.0, abs=1e-9)  # heading along the legs
    assert switches[0]["switch_error"][0] <= 0.5
    assert sum(i["reward_terms"]["waypoint"] for i in infos) == 1.0
    assert info["reward_terms"]["success"] == 1.0
    assert 23.4 <= info["pose"][0] <= 24.0


def test_collision_terminates():
    sc = {"start": [0.0, 0.0, 0.0], "waypoints": [[30.0, 0.0]], "obstacles": [{"center": [8.0, 0.0], "axes": [1.0, 2.0]}]}
    env = gym.make("MCAWaypoint-v0", scenario=sc)
    env.reset(seed=0)
    for k in range(200):
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term:
            break
    assert term and info["collision"] and not info["is_success"]
    assert info["reward_terms"]["collision"] == 1.0 and info["cost"] == 1.0
    assert info["pose"][0] == pytest.approx(8.0 - 1.0 - 1.2, abs=0.25)


def test_truncation_at_time_limit():
    env = gym.make("MCAWaypoint-v0", scenario=SCENARIO)
    env.reset(seed=0)
    n = 0
    while True:
        n += 1
        _, _, term, trunc, info = env.step(np.array([-1.0, 0.0], np.float32))
        if term or trunc:
            break
    assert trunc and not term and n == 30
    assert info["time"] == pytest.approx(3.0)


def test_flat_and_dict_observations_agree():
    a = gym.make("MCAWaypoint-v0")
    b = gym.make("MCAWaypoint-v0", observation_format="flat")
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    layout = a.unwrapped.observation_layout
    np.testing.assert_array_equal(layout.flatten(oa), ob)
    for k, v in layout.unflatten(ob).items():
        np.testing.assert_array_equal(v, oa[k])
    batched = layout.unflatten(np.stack([ob, ob]))
    assert batched["obstacles"].shape == (2, layout.n_obstacles, 8)


def test_observation_is_in_the_ego_frame():
    sc = {"start": [5.0, 5.0, math.pi / 2], "waypoints": [[5.0, 15.0], [0.0, 15.0]], "obstacles": [{"center": [8.0, 5.0], "axes": [1.0, 0.5], "angle": 0.0}]}
    obs, _ = gym.make("MCAWaypoint-v0", scenario=sc).reset(seed=0)
    assert obs["waypoint"][:2] == pytest.approx([10.0, 0.0], abs=1e-5)  # 10 m straight ahead
    assert obs["waypoint"][2:4] == pytest.approx([0.0, 1.0], abs=1e-6)  # eq. 14: T0 looks west, +pi/2 from the heading
    assert obs["next_waypoint"][:2] == pytest.approx([10.0, 5.0], abs=1e-5)  # ahead and to the left
    assert obs["obstacles"][0, :2] == pytest.approx([0.0, -3.0], abs=1e-5)  # to the right
    # Omega - theta = -pi/2: doubled angle -pi
    assert obs["obstacles"][0, 2:4] == pytest.approx([-1.0, 0.0], abs=1e-6)
    assert obs["obstacle_mask"].tolist() == [1, 0, 0, 0, 0]
    assert obs["is_final"][0] == 0.0


def test_bad_actions_raise_and_corrupt_nothing():
    a = gym.make("MCAWaypoint-v0")
    b = gym.make("MCAWaypoint-v0")
    a.reset(seed=2)
    b.reset(seed=2)
    for bad in ([np.nan, 0.0], [0.0, 0.0, 0.0], [[0.1, 0.2]], [np.inf, 1.0]):
        with pytest.raises(ValueError):
            a.unwrapped.step(np.array(bad, dtype=np.float64))
    act = np.array([0.3, -0.2], np.float32)
    assert_same(a.unwrapped.step(act), b.unwrapped.step(act))


def test_out_of_range_action_is_clipped():
    a = gym.make("MCAWaypoint-v0").unwrapped
    b = gym.make("MCAWaypoint-v0").unwrapped
    a.reset(seed=4)
    b.reset(seed=4)
    assert_same(a.step(np.array([5.0, -3.0])), b.step(np.array([1.0, -1.0])))


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"difficulty": "extreme"}, "difficulty"),
        ({"seed_set": "holdout"}, "seed_set"),
        ({"observation_format": "image"}, "observation_format"),
        ({"vehicle": {"wheel_base": 1.0}}, "unknown vehicle key"),
        ({"sensors": {"n_rays": 0}}, "n_rays"),
        ({"reward_weights": {"speed": 1.0}}, "unknown reward_weights key"),
        ({"safety_margin": -1.0}, "safety_margin"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_bad_constructor_arguments(kwargs, words):
    with pytest.raises(ValueError, match=words):
        gym.make("MCAWaypoint-v0", **kwargs)


def test_bad_reset_options():
    env = gym.make("MCAWaypoint-v0")
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"layout": 3})
    with pytest.raises(ValueError, match="layout_seed"):
        env.reset(options={"layout_seed": -4})
    with pytest.raises(RuntimeError, match="reset"):
        gym.make("MCAWaypoint-v0").unwrapped.step(np.zeros(2))


def test_train_env_never_draws_test_layouts():
    from mca_gym.scenarios.generator import SUITES

    env = gym.make("MCAWaypoint-v0").unwrapped
    drawn = set()
    for s in range(200):
        env.reset(seed=s)
        drawn.add(int(env.scenario.name.split("-")[1]))
    assert drawn <= set(SUITES["train"]) and len(drawn) > 190


def test_rgb_array_render():
    env = gym.make("MCAWaypointCorridor-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([1.0, 0.2], np.float32))
    img = env.render()
    assert img.shape == (720, 720, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 3  # something was drawn
    env.close()
