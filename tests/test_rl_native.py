"""Training on the native vector env: the SB3 adapter (baselines/rl/sb3_vector.py) and
``python -m baselines.rl.train --vec native`` (tiny budgets, plumbing only)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

from baselines.rl import envs as rl_envs  # noqa: E402
from baselines.rl import train as rl_train  # noqa: E402
from baselines.rl.sb3_vector import GymnasiumVectorAdapter  # noqa: E402

SHORT = {"start": [0.0, 0.0, 0.0], "waypoints": [[12.0, 0.0], [24.0, 0.0]], "time_limit": 0.5}
TINY_PPO = ["n_steps=64", "batch_size=64", "n_epochs=1", "policy_kwargs.net_arch=[16]"]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def adapter(n=2, **kwargs):
    vec = gym.make_vec("MCAWaypoint-v0", num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode="SameStep", **kwargs)
    return GymnasiumVectorAdapter(vec)


def test_adapter_follows_sb3_autoreset_conventions():
    venv = adapter(scenario=SHORT)
    venv.seed(0)
    first = venv.reset()
    returns = np.zeros(2)
    for t in range(5):  # the 0.5 s limit: every episode is truncated at step 5
        obs, rewards, dones, infos = venv.step(np.ones((2, 2), dtype=np.float32))
        returns += rewards
        assert rewards.dtype == np.float32 and dones.dtype == np.bool_
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True and info["is_success"] is False
        assert info["episode"]["l"] == 5 and info["episode"]["r"] == pytest.approx(float(returns[i]))
        assert info["terminal_observation"].shape == first[i].shape
        assert not np.array_equal(info["terminal_observation"], first[i])
    np.testing.assert_array_equal(obs, first)  # already the next episode's first observation
    obs, _, dones, infos = venv.step(np.ones((2, 2), dtype=np.float32))
    assert not dones.any() and infos == [{}, {}]


def test_adapter_is_seeded_like_the_dummy_vec_env_of_the_pymunk_env():
    native = rl_envs.make_vec_env("MCAWaypoint-v0", 3, seed=4, vec_env="native")
    dummy = rl_envs.make_vec_env("MCAWaypoint-v0", 3, seed=4)
    np.testing.assert_allclose(native.reset(), dummy.reset(), atol=1e-6)
    assert native.num_envs == 3 and native.observation_space == dummy.observation_space
    assert native.get_attr("render_mode") == [None] * 3 and native.env_is_wrapped(gym.Wrapper) == [False] * 3


def test_vecnormalize_runs_on_top():
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(adapter(n=4, scenario=SHORT))
    venv.seed(1)
    venv.reset()
    for _ in range(7):
        obs, rewards, dones, infos = venv.step(np.random.default_rng(0).uniform(-1, 1, (4, 2)))
    assert np.all(np.isfinite(obs)) and venv.obs_rms.count > 4
    assert any("terminal_observation" in info for info in infos) or not dones.any()


def test_adapter_refuses_next_step_autoreset():
    vec = gym.make_vec("MCAWaypoint-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="SAME_STEP"):
        GymnasiumVectorAdapter(vec)


def test_tiny_ppo_run_with_vec_native(tmp_path):
    argv = [
        "--env", "MCAWaypoint-v0", "--algo", "ppo", "--seed", "3", "--timesteps", "256", "--n-envs", "4",
        "--vec", "native", "--out", str(tmp_path), "--eval-freq", "128", "--n-eval-episodes", "1",
        "--checkpoint-freq", "128", "--verbose", "0", "--no-progress-bar", "--hyperparams", *TINY_PPO,
    ]  # fmt: skip
    assert rl_train.main(argv) == 0
    run_dir = tmp_path / "MCAWaypoint-v0__ppo__s3"
    for name in ("model.zip", "vecnormalize.pkl", "training.json", "best/model.zip", "monitor/train_native.monitor.csv"):
        assert (run_dir / name).is_file(), name
    with open(run_dir / "training.json", encoding="utf-8") as f:
        record = json.load(f)
    assert record["vec_env"] == "native" and record["timesteps"] >= 256 and record["num_envs_vectorized"] == 4


def test_vec_native_refuses_an_env_without_a_native_core(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        rl_train.main(["--env", "formation_v0", "--algo", "ppo", "--vec", "native", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "native" in capsys.readouterr().err
