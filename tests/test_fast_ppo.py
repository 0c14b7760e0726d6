"""fast-ppo (baselines.rl.fast_ppo): it runs, writes what PPO.load and the leaderboard read, resumes
bit for bit, and refuses bad hyperparameters with one error naming the field. Learning is shown by
the benchmark and the training runs, not here."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch

from baselines.rl import fast_ppo
from baselines.rl.config import ConfigError
from baselines.rl.fast_ppo import FastPPO, FastPPOConfig, load_config

ENV = "MCAWaypoint-v0"
TINY = ["num_envs=8", "n_steps=4", "n_minibatches=2", "n_epochs=2", "net_arch=[16]"]


def _tiny() -> FastPPOConfig:
    return load_config(ENV, TINY)


def _run(trainer: FastPPO, updates: int, total: int) -> None:
    for _ in range(updates):
        trainer.collect()
        trainer.update(max(0.0, 1.0 - trainer.state.global_step / total))


def _weights(trainer: FastPPO) -> list[np.ndarray]:
    return [v.detach().cpu().numpy().copy() for v in trainer.policy.state_dict().values()]


def test_the_shipped_yaml_loads_and_overrides_apply():
    config = load_config(ENV, ["n_steps=16"])
    assert config.num_envs == 1024 and config.n_steps == 16 and config.batch_size == 16 * 1024
    assert config.env_kwargs == {"reward_weights": {"steering_rate": -0.02, "acceleration": -0.01}}


@pytest.mark.parametrize(
    "override, field",
    [
        ("num_envs=0", "num_envs"),
        ("n_steps=2.5", "n_steps"),
        ("n_minibatches=3", "n_minibatches"),  # 3 does not divide 8 x 4
        ("gamma=1.5", "gamma"),
        ("learning_rate=-1.0", "learning_rate"),
        ("ent_coef=.nan", "ent_coef"),
        ("net_arch=[0]", "net_arch"),
        ("norm_obs=1", "norm_obs"),
        ("batch_size=64", "unknown hyperparameter"),
    ],
)
def test_bad_hyperparameters_name_the_field(override, field):
    with pytest.raises(ConfigError, match=field):
        load_config(ENV, [*TINY, override])


def test_a_resumed_trainer_continues_bit_for_bit(tmp_path):
    total = 4 * 32
    straight = FastPPO(ENV, _tiny(), seed=3)
    _run(straight, 4, total)

    first = FastPPO(ENV, _tiny(), seed=3)
    _run(first, 2, total)
    first.save_state(tmp_path / "state.pt")
    resumed = FastPPO(ENV, _tiny(), seed=3)
    resumed.load_state(tmp_path / "state.pt")
    _run(resumed, 2, total)

    assert resumed.state.global_step == straight.state.global_step == total
    for a, b in zip(_weights(straight), _weights(resumed)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(straight.obs, resumed.obs)
    np.testing.assert_array_equal(straight.normalizer.obs_rms.mean, resumed.normalizer.obs_rms.mean)


def test_another_seed_trains_other_weights():
    a, b = FastPPO(ENV, _tiny(), seed=1), FastPPO(ENV, _tiny(), seed=2)
    _run(a, 1, 32)
    _run(b, 1, 32)
    assert any(not np.array_equal(x, y) for x, y in zip(_weights(a), _weights(b)))


def test_the_command_trains_resumes_and_its_policy_loads_for_the_leaderboard(tmp_path, capsys):
    from baselines.rl import train
    from mca_gym.leaderboard.evaluation import evaluate

    base = ["--env", ENV, "--algo", "fast-ppo", "--seed", "1", "--out", str(tmp_path), "--eval-freq", "32",
            "--n-eval-episodes", "2", "--no-progress-bar", "--checkpoint-freq", "32", "--hyperparams", *TINY]
    assert train.main([*base, "--timesteps", "64"]) == 0
    run = tmp_path / f"{ENV}__fast-ppo__s1"
    for name in ("model.zip", "vecnormalize.pkl", "training.json", "progress.csv", "checkpoints/state.pt", "best/model.zip", "best/best.json"):
        assert (run / name).is_file(), name
    record = json.loads((run / "training.json").read_text())
    assert record["status"] == "finished" and record["timesteps"] == 64 and record["algorithm"] == "fast-ppo"
    with pytest.raises(SystemExit):  # the same run again without --resume
        train.main([*base, "--timesteps", "64"])
    assert train.main([*base, "--timesteps", "128", "--resume"]) == 0
    rows = list(csv.DictReader((run / "progress.csv").open()))
    assert [int(r["timesteps"]) for r in rows] == [32, 64, 96, 128]
    assert rows[-1]["eval_success_rate"] != ""

    from stable_baselines3 import PPO

    model = PPO.load(run / "model.zip", device="cpu")
    assert model.num_timesteps == 128
    _, entry = evaluate(ENV, f"sb3:PPO:{run / 'model.zip'}", episodes=1, workers=1, out=tmp_path / "lb", progress=False)
    assert entry["runs"][0]["checkpoint"]["vecnormalize"] is not None  # its statistics were applied
    assert entry["episodes"][0]["metrics"]["num_steps"] > 0


def test_predict_of_the_saved_model_is_the_trainers_deterministic_action(tmp_path):
    trainer = FastPPO(ENV, _tiny(), seed=5)
    _run(trainer, 1, 32)
    trainer.save_policy(tmp_path)
    from stable_baselines3 import PPO

    from mca_gym.leaderboard.specs import SB3Policy
    import pickle

    with open(tmp_path / "vecnormalize.pkl", "rb") as f:
        vn = pickle.load(f)
    policy = SB3Policy(PPO.load(tmp_path / "model.zip", device="cpu"), vn)
    raw = np.random.default_rng(0).normal(0, 3, (5, trainer.env.single_observation_space.shape[0])).astype(np.float32)
    ours = trainer.policy._predict(torch.as_tensor(trainer.normalizer.observations(raw, update=False)), deterministic=True)
    theirs, _ = policy.predict(raw, deterministic=True)
    np.testing.assert_allclose(np.clip(ours.detach().numpy(), -1, 1), theirs, rtol=1e-6, atol=1e-6)


def test_an_env_without_a_native_batched_env_is_refused():
    with pytest.raises(ConfigError, match="native batched env"):
        fast_ppo.make_train_env("CartPole-v1", _tiny())


def test_the_training_benchmark_times_fast_ppo_and_refuses_fewer_than_3_repeats():
    from benchmarks import bench_training

    rate = bench_training.fast_ppo_rate(ENV, updates=1, threads=1)
    assert rate["steps_per_s"] > 0
    assert sum(rate[k] for k in ("env_share", "forward_share", "update_share")) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="repeats"):
        bench_training.measure_all(ENV, repeats=2, fast_updates=1)
