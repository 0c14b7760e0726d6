"""Residual RL on the analytic reference (baselines/rl/residual.py, the leaderboard's residual: spec)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

import mca_gym  # noqa: F401
from baselines.mca_analytic.policy import MCAPolicy
from baselines.rl import config as cfg
from baselines.rl.residual import ResidualConfig, ResidualVecEnv, reference_path, residual_spec
from baselines.rl.ship import shipped_spec
from mca_gym.leaderboard.errors import LeaderboardError
from mca_gym.leaderboard.specs import ResidualPolicy, parse_spec, policy_source, residual_action

REF = "baselines.mca_analytic:MCAPolicy"
ENV = "MCAWaypoint-v0"


def test_residual_action_hand_values() -> None:
    base = np.array([[0.5, -0.9], [0.0, 0.2]], dtype=np.float32)
    corr = np.array([[1.0, -1.0], [3.0, -0.4]], dtype=np.float32)  # 3.0 is clipped to 1 before scaling
    out = residual_action(base, corr, 0.25)
    # 0.5 + 0.25 = 0.75; -0.9 - 0.25 = -1.15 -> -1; 0 + 0.25 = 0.25; 0.2 - 0.1 = 0.1
    np.testing.assert_allclose(out, [[0.75, -1.0], [0.25, 0.1]], atol=1e-6)
    assert out.dtype == np.float32


@pytest.mark.parametrize("bound", ["0", "-0.1", "2.5", "nan", "inf", "x"])
def test_bad_bound_in_spec(tmp_path, bound: str) -> None:
    ckpt = _zero_learner(tmp_path)
    with pytest.raises(LeaderboardError, match="residual bound"):
        parse_spec(f"residual:ppo:{bound}:{ckpt}", REF, tmp_path)


@pytest.mark.parametrize("text", ["residual:ppo:0.25", "residual::0.25:x.zip", "residual:ppo::x.zip"])
def test_malformed_residual_spec(text: str) -> None:
    with pytest.raises(LeaderboardError, match="residual:ALGO:BOUND:PATH.zip"):
        parse_spec(text, REF)


def test_unknown_algorithm_and_missing_checkpoint(tmp_path) -> None:
    with pytest.raises(LeaderboardError, match="checkpoint not found"):
        parse_spec(f"residual:ppo:0.25:{tmp_path / 'none.zip'}", REF, tmp_path)
    ckpt = _zero_learner(tmp_path)
    with pytest.raises(LeaderboardError, match="nope"):
        parse_spec(f"residual:nope:0.25:{ckpt}", REF, tmp_path)


@pytest.mark.parametrize("value, field", [({"bound": 0.0}, "residual.bound"), ({"bound": 3.0}, "residual.bound"), ({"bond": 0.2}, "residual")])
def test_bad_residual_config(value, field) -> None:
    with pytest.raises(ValueError, match=field):
        ResidualConfig.from_mapping(value)
    with pytest.raises(cfg.ConfigError, match=field):
        cfg.load_hyperparams("ppo", ENV, overrides=[f"residual={json.dumps(value)}"])


def test_config_default_and_spec_text() -> None:
    assert ResidualConfig().bound == 0.25
    assert residual_spec("ppo", 0.25, "a/model.zip") == "residual:ppo:0.25:a/model.zip"
    info = {"algorithm": "ppo", "run_name": "r", "hyperparameters": {"residual": {"bound": 0.5}}}
    assert shipped_spec(info, Path("ck")) == "residual:ppo:0.5:ck/r/model.zip"
    assert shipped_spec(dict(info, hyperparameters={}), Path("ck")) == "sb3:ppo:ck/r/model.zip"
    assert reference_path(ENV) == REF


def _zero_learner(tmp_path, bias: tuple[float, float] = (0.0, 0.0)) -> str:
    """A PPO checkpoint on the flat MCAWaypoint observation whose deterministic action is ``bias``."""
    env = gym.make(ENV, observation_format="flat")
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, device="cpu", seed=0)
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.copy_(torch.tensor(bias))
    path = tmp_path / "learner.zip"
    model.save(path)
    env.close()
    return str(path)


def _drive(policy, seed: int, steps: int) -> list[np.ndarray]:
    env = gym.make(ENV, observation_format="flat")
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, term, trunc, _ = env.step(action)
        out.append(obs)
        if term or trunc:
            break
    env.close()
    return out


def test_zero_learner_is_the_reference(tmp_path) -> None:
    spec = parse_spec(f"residual:PPO:0.25:{_zero_learner(tmp_path)}", REF, tmp_path)
    assert spec.text.startswith("residual:PPO:0.25:") and spec.kind == "residual" and spec.expert == REF
    source = policy_source(spec)
    env = gym.make(ENV, observation_format="flat")
    policy = source.build(env)
    assert isinstance(policy, ResidualPolicy) and isinstance(policy.reference, MCAPolicy)
    details = source.details()
    assert details["import_path"] == REF and details["checkpoint"]["algorithm"] == "PPO"
    mca = MCAPolicy.from_env(env)
    env.close()
    for a, b in zip(_drive(policy, 5, 150), _drive(mca, 5, 150), strict=True):
        np.testing.assert_array_equal(a, b)


def test_constant_learner_moves_the_reference_by_the_bound(tmp_path) -> None:
    """A learner that always outputs (-1, +1): speed bound lower and steering bound higher than the MCA's."""
    spec = parse_spec(f"residual:ppo:0.3:{_zero_learner(tmp_path, (-5.0, 5.0))}", REF, tmp_path)
    env = gym.make(ENV, observation_format="flat")
    policy = policy_source(spec).build(env)
    mca = MCAPolicy.from_env(env)
    obs, _ = env.reset(seed=2)
    for _ in range(20):
        base, _ = mca.predict(obs)
        action, _ = policy.predict(obs, deterministic=True)
        np.testing.assert_allclose(action, np.clip(base + np.array([-0.3, 0.3]), -1, 1), atol=1e-6)
        obs, *_ = env.step(action)
    env.close()


def test_vec_wrapper_executes_the_composition() -> None:
    """ResidualVecEnv steps the wrapped env with clip(a_mca + bound * a); obs stay the env's."""
    def make():
        return gym.make(ENV, observation_format="flat")

    wrapped = ResidualVecEnv(DummyVecEnv([make, make]), MCAPolicy.from_env(make()), 0.5)
    plain = DummyVecEnv([make, make])
    wrapped.seed(11)
    plain.seed(11)
    obs_w, obs_p = wrapped.reset(), plain.reset()
    mca = MCAPolicy.from_env(make())
    corr = np.array([[0.4, -0.2], [-1.0, 1.0]], dtype=np.float32)
    for _ in range(30):
        np.testing.assert_array_equal(obs_w, obs_p)
        base, _ = mca.predict(obs_p)
        obs_w, r_w, d_w, infos = wrapped.step(corr)
        obs_p, r_p, d_p, _ = plain.step(np.clip(base + 0.5 * corr, -1, 1))
        np.testing.assert_array_equal(r_w, r_p)
        np.testing.assert_allclose(infos[0]["residual_correction"], np.clip(base[0] + 0.5 * corr[0], -1, 1) - base[0], atol=1e-6)
    with pytest.raises(ValueError, match="residual.bound"):
        ResidualVecEnv(plain, mca, 0.0)


def test_step_before_reset_is_an_error() -> None:
    venv = ResidualVecEnv(DummyVecEnv([lambda: gym.make(ENV, observation_format="flat")]), None, 0.2)
    with pytest.raises(RuntimeError, match="before reset"):
        venv.step_async(np.zeros((1, 2), np.float32))


def test_tiny_training_run_records_the_residual(tmp_path) -> None:
    from baselines.rl.train import main

    rc = main([
        "--env", ENV, "--algo", "ppo", "--seed", "1", "--timesteps", "256", "--n-envs", "2", "--out", str(tmp_path),
        "--run-name", "res", "--hyperparams", "residual={bound: 0.2}", "n_steps=64", "batch_size=64",
        "--eval-freq", "128", "--n-eval-episodes", "1",
    ])
    assert rc == 0
    record = json.loads((tmp_path / "res" / "training.json").read_text())
    assert record["method"] == "residual-ppo" and record["expert"] == REF
    assert record["expert_queries"] == record["timesteps"] == 256
    assert record["policy_spec"].startswith("residual:ppo:0.2:")
    assert not math.isnan(json.loads((tmp_path / "res" / "best" / "best.json").read_text())["mean_reward"])
    # One history row per evaluation (every 128 steps), in the layout baselines.rl.plot_curves reads.
    history = record["round_history"]
    assert [row["cumulative_env_steps"] for row in history] == [128, 256]
    assert all(len(row["validation"]["episode_success"]) == 1 for row in history)
    assert history[0]["wall_time_s"] <= history[1]["wall_time_s"] <= record["wall_time_s"]
    assert "history" not in record["eval"]
    # A resumed segment keeps the first segment's rows.
    rc = main(["--env", ENV, "--algo", "ppo", "--seed", "1", "--timesteps", "384", "--out", str(tmp_path), "--run-name", "res", "--resume", "--eval-freq", "128", "--n-eval-episodes", "1"])
    assert rc == 0
    record = json.loads((tmp_path / "res" / "training.json").read_text())
    assert [row["cumulative_env_steps"] for row in record["round_history"]] == [128, 256, 384]
    assert record["round_history"][:2] == history


def test_correction_stats_of_a_zero_and_a_saturated_learner(tmp_path) -> None:
    from baselines.rl.residual import correction_stats

    env = gym.make(ENV, observation_format="flat")
    zero = policy_source(parse_spec(f"residual:ppo:0.25:{_zero_learner(tmp_path)}", REF, tmp_path)).build(env)
    stats = correction_stats(zero, ENV, [0])
    assert stats["mean_abs_correction"] == [0.0, 0.0] and stats["share_above_threshold"] == [0.0, 0.0]
    assert stats["successes"] == 1 and stats["steps"] > 100  # the MCA on validation layout 0
    sat_dir = tmp_path / "sat"
    sat_dir.mkdir()
    sat = policy_source(parse_spec(f"residual:ppo:0.25:{_zero_learner(sat_dir, (9.0, 9.0))}", REF, tmp_path)).build(env)
    env.close()
    stats = correction_stats(sat, ENV, [0])
    # Independently: drive the MCA with +0.25 added to both components and clipped.
    env = gym.make(ENV, observation_format="flat", seed_set="validation")
    mca = MCAPolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    changes, done = [], False
    while not done:
        base, _ = mca.predict(obs)
        action = np.clip(base + 0.25, -1.0, 1.0)
        changes.append(action - base)
        obs, _, term, trunc, _ = env.step(action)
        done = term or trunc
    env.close()
    changes = np.abs(np.array(changes))
    assert stats["steps"] == len(changes)
    np.testing.assert_allclose(stats["mean_abs_correction"], changes.mean(0), atol=1e-4)
    np.testing.assert_allclose(stats["share_at_bound"], (changes >= 0.25 - 1e-6).mean(0), atol=1e-4)
