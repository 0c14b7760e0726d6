"""The waypoint_geometry features extractor: layout inference, features by hand, the YAML key, a saved model."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

import mca_gym  # noqa: F401
from baselines.rl.features import WaypointGeometryExtractor, unit_scales, waypoint_geometry
from mca_gym.tasks.observation import ObservationLayout


@pytest.fixture(scope="module")
def flat_env():
    env = gym.make("MCAWaypoint-v0", observation_format="flat")
    yield env
    env.close()


def test_the_layout_is_read_back_from_the_flat_space(flat_env):
    layout = ObservationLayout.from_flat_space(flat_env.observation_space, 5)
    assert layout == flat_env.unwrapped.observation_layout  # 36 rays, 5 obstacles, v_max 2, gamma_max 0.5, 10 m
    scales = unit_scales(layout, 10.0)
    assert scales.shape == (94,)
    assert scales[:2].tolist() == [2.0, 0.5]  # v by v_max, gamma by gamma_max
    assert scales[2:7].tolist() == [10.0, 10.0, 1.0, 1.0, 2.0]  # waypoint x, y, cos, sin, v_T
    assert scales[13:21].tolist() == [10.0, 10.0, 1.0, 1.0, 10.0, 10.0, 2.0, 2.0]  # first obstacle row
    assert set(scales[-36:].tolist()) == {10.0}  # lidar by its range


@pytest.mark.parametrize(
    "space, n_obstacles, message",
    [
        ("dict", 5, "observation_space must be a flat Box"),
        ("flat", 4, "not MCAWaypoint's flat layout with n_obstacles=4"),
        ("flat", 11, "n_obstacles=11 leaves -18 lidar rays"),
        ("flat", -1, "n_obstacles must be an integer >= 0"),
        ("cartpole", 0, "not MCAWaypoint's flat layout"),
    ],
)
def test_a_space_that_is_not_the_layout_is_refused(flat_env, space, n_obstacles, message):
    spaces = {
        "flat": flat_env.observation_space,
        "dict": flat_env.unwrapped.observation_layout.dict_space(),
        "cartpole": gym.spaces.Box(-1.0, 1.0, (30,), np.float32),
    }
    with pytest.raises(ValueError, match=message):
        WaypointGeometryExtractor(spaces[space], n_obstacles=n_obstacles)


@pytest.mark.parametrize("key", ["length_scale", "clip"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan")])
def test_bad_scales_name_the_argument(flat_env, key, value):
    with pytest.raises(ValueError, match=f"{key} must be a finite number > 0"):
        WaypointGeometryExtractor(flat_env.observation_space, **{key: value})


def test_waypoint_geometry_by_hand():
    got = waypoint_geometry(torch.tensor([[3.0, 4.0], [-1.0, 0.0], [0.0, -2.0]]))
    alpha = math.atan2(4.0, 3.0)  # 0.9273 rad
    expected = [
        [0.6, 0.8, alpha / math.pi, math.log(6.0)],
        [-1.0, 0.0, 1.0, math.log(2.0)],  # straight behind: bearing pi
        [0.0, -1.0, -0.5, math.log(3.0)],  # on the right: -pi/2
    ]
    np.testing.assert_allclose(got.numpy(), expected, atol=1e-6)


def test_features_of_an_observation_by_hand(flat_env):
    extractor = WaypointGeometryExtractor(flat_env.observation_space)
    obs, _ = flat_env.reset(seed=0)
    obs = obs.copy()
    obs[0], obs[1] = 1.5, -0.25  # v, gamma
    obs[2:4] = (120.0, -8.0)  # a far current waypoint: x clipped to 5 units, its distance kept
    obs[7:9] = (0.0, 3.0)  # the next one on the left
    out = extractor(torch.as_tensor(obs[None])).numpy()[0]
    assert out.shape == (94 + 8,) == (extractor.features_dim,)
    np.testing.assert_allclose(out[:4], [0.75, -0.5, 5.0, -0.8], atol=1e-6)
    np.testing.assert_allclose(out[-36 - 8 : -8], obs[-36:] / 10.0, atol=1e-6)  # lidar in units of its range
    a = math.atan2(-8.0, 120.0)
    np.testing.assert_allclose(out[-8:-4], [math.cos(a), math.sin(a), a / math.pi, math.log1p(math.hypot(120, 8))], atol=1e-5)
    np.testing.assert_allclose(out[-4:], [0.0, 1.0, 0.5, math.log(4.0)], atol=1e-6)


# ------------------------------------------------------------------ the YAML key
@pytest.mark.parametrize(
    "params, message",
    [
        (
            {"policy_kwargs": {"features_extractor_class": "waypoint_geometry"}, "normalize": {"norm_reward": True}},
            "set normalize: {norm_obs: false}",
        ),
        ({"policy_kwargs": {"features_extractor_class": "waypoint_geometry"}, "normalize": True}, "set normalize"),
        ({"policy_kwargs": {"features_extractor_class": "cnn"}}, "features_extractor_class must be one of"),
        ({"policy_kwargs": {"features_extractor_kwargs": {"clip": 3.0}}}, "features_extractor_kwargs needs"),
        (
            {"policy_kwargs": {"features_extractor_class": "waypoint_geometry", "features_extractor_kwargs": {"scale": 3}},
             "normalize": {"norm_obs": False}},
            r"unknown policy_kwargs.features_extractor_kwargs key\(s\) \['scale'\]",
        ),
    ],
)  # fmt: skip
def test_bad_features_extractor_settings_name_the_key(params, message):
    from baselines.rl import config as cfg

    with pytest.raises(cfg.ConfigError, match=message):
        cfg.validate_hyperparams("ppo", {"policy": "MlpPolicy", **params}, "test")


@pytest.mark.usefixtures("one_torch_thread")
def test_a_trained_model_with_the_extractor_loads_and_acts_alike(tmp_path, flat_env):
    from stable_baselines3 import PPO

    from baselines.rl import config as cfg
    from baselines.rl import train as rl_train
    from tests.test_curriculum import tiny_native_run

    args = tiny_native_run(
        tmp_path, 128, "policy_kwargs.features_extractor_class=waypoint_geometry",
        "policy_kwargs.features_extractor_kwargs={length_scale: 5.0}", "normalize={norm_obs: false, norm_reward: true}",
    )  # fmt: skip
    assert rl_train.main(args) == 0
    model = PPO.load(tmp_path / "MCAWaypoint-v0__ppo__s3" / "model.zip", device="cpu")
    extractor = model.policy.features_extractor
    assert isinstance(extractor, WaypointGeometryExtractor) and extractor.features_dim == 102
    assert float(extractor.inv_scale[2]) == pytest.approx(0.2)  # the YAML's length_scale reached it
    obs, _ = flat_env.reset(seed=5)
    before = model.predict(obs, deterministic=True)[0]
    obs[2:4] = obs[2:4] + 3.0  # move the waypoint: the geometry features, and so the action, change
    assert not np.allclose(model.predict(obs, deterministic=True)[0], before)
    params = cfg.algo_kwargs({"policy_kwargs": {"features_extractor_class": "waypoint_geometry"}}, flat_env.action_space)
    assert params["policy_kwargs"]["features_extractor_class"] is WaypointGeometryExtractor


def test_the_shipped_ppo_bearing_runs_were_trained_with_the_yaml_file():
    import json

    from baselines.rl import config as cfg

    params = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_bearing.yml")
    assert params["policy_kwargs"]["features_extractor_class"] == "waypoint_geometry"
    runs = sorted((cfg.HYPERPARAMS_DIR.parent / "checkpoints").glob("MCAWaypoint-v0__ppo-bearing__s*/training.json"))
    assert len(runs) == 3
    for path in runs:
        record = json.loads(path.read_text())
        recorded = {k: v for k, v in record["hyperparameters"].items() if k != "n_timesteps"}
        assert recorded == {k: v for k, v in params.items() if k != "n_timesteps"}, path
        assert record["total_timesteps"] == params["n_timesteps"] == 2000000  # the budget asked for


def test_the_config_names_the_extractors_that_exist():
    from baselines.rl import config as cfg
    from baselines.rl.features import FEATURES_EXTRACTORS

    assert cfg.FEATURES_EXTRACTORS == tuple(FEATURES_EXTRACTORS)  # config keeps the names without importing torch
