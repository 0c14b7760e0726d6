"""The waypoint_geometry and navigation_geometry features extractors: layout inference, features by
hand, the obstacle geometry against Eberly's distance, the YAML key, a saved model."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

import mca_gym  # noqa: F401
from baselines.rl.features import (
    NavigationGeometryExtractor,
    WaypointGeometryExtractor,
    ellipse_geometry,
    unit_scales,
    waypoint_geometry,
)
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
    assert got.dtype == torch.float32
    at_origin = waypoint_geometry(torch.zeros(1, 2, dtype=torch.float64))
    assert at_origin.tolist() == [[1.0, 0.0, 0.0, 0.0]]  # the bearing of atan2(0, 0) = 0


_GEOMETRY_BITS = """
import sys, numpy as np, torch
from baselines.rl.features import waypoint_geometry
rng = np.random.default_rng(7)
xy = torch.from_numpy(np.concatenate([rng.normal(0, 20, (20000, 2)), rng.normal(0, 0.01, (20000, 2))]).astype(np.float32))
sys.stdout.write(torch.backends.cpu.get_cpu_capability() + " " + waypoint_geometry(xy).numpy().tobytes().hex())
"""


def test_waypoint_geometry_is_the_same_bit_for_bit_with_torchs_scalar_and_vector_kernels():
    """40,000 points through torch's scalar (ATEN_CPU_CAPABILITY=default), AVX2 and best kernels: the same bits.

    (The float32 torch.atan2 / cos / sin / log1p this replaced gave other bits with the scalar kernels.)
    """
    import os
    import subprocess
    import sys

    def run(**env):
        done = subprocess.run([sys.executable, "-c", _GEOMETRY_BITS], capture_output=True, text=True, check=True,
                              env={**{k: v for k, v in os.environ.items() if k != "ATEN_CPU_CAPABILITY"}, **env})
        return done.stdout.split(" ")

    results = dict([run(), run(ATEN_CPU_CAPABILITY="avx2"), run(ATEN_CPU_CAPABILITY="default")])
    assert "DEFAULT" in results
    assert len(set(results.values())) == 1, f"waypoint_geometry differs between torch's {sorted(results)} kernels"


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


@pytest.mark.parametrize(
    "entry, yaml_file, extractor",
    [
        ("ppo-bearing", "ppo_bearing.yml", "waypoint_geometry"),
        ("ppo-navigation", "ppo_navigation.yml", "navigation_geometry"),
        ("ppo-lookahead", "ppo_lookahead.yml", "navigation_lookahead"),
    ],
)
def test_the_shipped_runs_were_trained_with_their_yaml_file(entry, yaml_file, extractor):
    import json

    from baselines.rl import config as cfg

    params = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / yaml_file)
    assert params["policy_kwargs"]["features_extractor_class"] == extractor
    runs = sorted((cfg.HYPERPARAMS_DIR.parent / "checkpoints").glob(f"MCAWaypoint-v0__{entry}__s*/training.json"))
    assert len(runs) == 3
    for path in runs:
        record = json.loads(path.read_text())
        recorded = {k: v for k, v in record["hyperparameters"].items() if k != "n_timesteps"}
        assert recorded == {k: v for k, v in params.items() if k != "n_timesteps"}, path
        # the budget asked for, rounded up to whole rollouts (8 copies x 512 steps)
        assert 0 <= record["total_timesteps"] - params["n_timesteps"] < params["n_envs"] * params["n_steps"], path


def test_the_config_names_the_extractors_that_exist():
    from baselines.rl import config as cfg
    from baselines.rl.features import FEATURES_EXTRACTORS

    assert cfg.FEATURES_EXTRACTORS == tuple(FEATURES_EXTRACTORS)  # config keeps the names without importing torch


# ------------------------------------------------------------------ obstacle geometry (navigation_geometry)
def _row(x, y, axes, phi):
    """An observation row: centre x, y, cos 2 phi, sin 2 phi, semi-axes, zero velocity."""
    return [x, y, math.cos(2 * phi), math.sin(2 * phi), axes[0], axes[1], 0.0, 0.0]


@pytest.mark.parametrize(
    "row, distance, bearing",
    [
        (_row(3.0, 4.0, (1.0, 1.0), 0.3), 4.0, math.atan2(4.0, 3.0)),  # a unit circle 5 m away
        (_row(5.0, 0.0, (2.0, 1.0), 0.0), 3.0, 0.0),  # ahead, major axis towards the vehicle: its vertex
        (_row(0.0, 3.0, (2.0, 1.0), math.pi / 2), 1.0, math.pi / 2),  # on the left, turned to point at it
        (_row(0.0, -3.0, (2.0, 1.0), 0.0), 2.0, -math.pi / 2),  # on the right, lying across: its co-vertex
        (_row(-4.0, 0.0, (2.0, 1.0), 0.0), 2.0, math.pi),  # straight behind: the vertex at (-2, 0)
        (_row(0.0, -0.5, (2.0, 1.0), 0.0), -0.5, math.pi / 2),  # the origin inside: 0.5 m to the co-vertex
    ],
)  # fmt: skip
def test_ellipse_geometry_by_hand(row, distance, bearing):
    d, beta = ellipse_geometry(np.array([row]))
    assert d[0] == pytest.approx(distance, abs=1e-9)
    assert math.cos(beta[0] - bearing) == pytest.approx(1.0, abs=1e-9)


def test_ellipse_geometry_matches_eberlys_distance_and_its_point_is_on_the_boundary():
    from mca_gym.simulator.geometry import point_ellipse_distance

    rng = np.random.default_rng(7)
    rows, ref = [], []
    while len(rows) < 500:
        x, y = rng.uniform(-10.0, 10.0, 2)
        axes, om = rng.uniform(0.3, 3.0, 2), rng.uniform(-math.pi, math.pi)
        d = point_ellipse_distance(0.0, 0.0, (x, y), tuple(axes), om)
        if d > 0.0:  # the closed form is 0 inside
            rows.append(_row(x, y, axes, om))
            ref.append((d, om))
    distance, bearing = ellipse_geometry(np.array(rows))
    np.testing.assert_allclose(distance, [d for d, _ in ref], atol=1e-4)
    # The point `distance` away along `bearing` lies on the ellipse: (u / a)^2 + (w / b)^2 = 1.
    rows = np.array(rows)
    px, py = distance * np.cos(bearing) - rows[:, 0], distance * np.sin(bearing) - rows[:, 1]
    om = np.array([o for _, o in ref])
    u, w = np.cos(om) * px + np.sin(om) * py, -np.sin(om) * px + np.cos(om) * py
    np.testing.assert_allclose((u / rows[:, 4]) ** 2 + (w / rows[:, 5]) ** 2, 1.0, atol=1e-4)


def test_navigation_features_of_an_observation_by_hand(flat_env):
    extractor = NavigationGeometryExtractor(flat_env.observation_space, length_scale=5.0, clip=4.0)
    assert extractor.features_dim == 94 + 8 + 5 * 4
    obs, _ = flat_env.reset(seed=0)
    obs = obs.copy()
    obs[13:21] = _row(5.0, 0.0, (2.0, 1.0), 0.0)  # row 0: 3 m ahead
    obs[21:29] = _row(0.0, 40.0, (1.0, 1.0), 0.0)  # row 1: 39 m away, beyond 4 units of 5 m
    obs[29:37] = _row(0.0, -0.5, (2.0, 1.0), 0.0)  # row 2: the origin 0.5 m inside
    obs[37:53] = 0.0  # rows 3 and 4: padding
    obs[53:58] = (1.0, 1.0, 1.0, 0.0, 0.0)  # obstacle_mask
    out = extractor(torch.as_tensor(obs[None])).numpy()[0]
    base = WaypointGeometryExtractor(flat_env.observation_space, length_scale=5.0, clip=4.0)
    np.testing.assert_allclose(out[:102], base(torch.as_tensor(obs[None])).numpy()[0])  # the bearing extractor's
    expected = [
        [3.0 / 5.0, math.log(4.0), 1.0, 0.0],
        [4.0, math.log1p(20.0), 0.0, 1.0],  # distance clipped to 4 units, and log(1 + 4 x 5)
        [-0.5 / 5.0, 0.0, 0.0, 1.0],  # signed distance inside, log of 0
        [4.0, math.log1p(20.0), 0.0, 0.0],  # padding: far, no bearing
        [4.0, math.log1p(20.0), 0.0, 0.0],
    ]
    np.testing.assert_allclose(out[102:].reshape(5, 4), expected, atol=1e-6)


@pytest.mark.usefixtures("one_torch_thread")
def test_a_model_with_the_navigation_extractor_loads_with_its_obstacle_features(tmp_path, flat_env):
    from stable_baselines3 import PPO

    from baselines.rl import train as rl_train
    from tests.test_curriculum import tiny_native_run

    args = tiny_native_run(
        tmp_path, 128, "policy_kwargs.features_extractor_class=navigation_geometry",
        "normalize={norm_obs: false, norm_reward: true}",
    )  # fmt: skip
    assert rl_train.main(args) == 0
    model = PPO.load(tmp_path / "MCAWaypoint-v0__ppo__s3" / "model.zip", device="cpu")
    assert isinstance(model.policy.features_extractor, NavigationGeometryExtractor)
    assert model.policy.features_extractor.features_dim == 122
    obs, _ = flat_env.reset(seed=5)
    before = model.predict(obs, deterministic=True)[0]
    obs[15:17] = (-obs[15], -obs[16])  # turn the first ellipse's doubled angle by 90 degrees
    assert not np.allclose(model.predict(obs, deterministic=True)[0], before)


def test_the_ppo_navigation_yaml_differs_from_ppo_bearing_only_in_the_extractor():
    from baselines.rl import config as cfg

    bearing = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_bearing.yml")
    navigation = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_navigation.yml")
    assert navigation["policy_kwargs"].pop("features_extractor_class") == "navigation_geometry"
    assert bearing["policy_kwargs"].pop("features_extractor_class") == "waypoint_geometry"
    assert navigation == bearing
