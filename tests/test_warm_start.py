"""Tests of baselines/rl/warm_start.py: PPO started from a DAgger learner (dagger-ppo), with tiny budgets."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

from baselines.rl import config as cfg  # noqa: E402
from baselines.rl import envs as rl_envs  # noqa: E402
from baselines.rl import imitation as im  # noqa: E402
from baselines.rl import train as rl_train  # noqa: E402
from baselines.rl import warm_start as ws  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")

ENV = "MCAWaypoint-v0"
NET = ["policy_kwargs.net_arch=[16]"]
PPO_TINY = ["n_steps=64", "batch_size=64", "n_epochs=1", *NET]


@pytest.fixture(scope="module")
def dagger_run(tmp_path_factory):
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    args = im.ImitationArgs(
        method="dagger", seed=4, demos=1, rounds=1, round_episodes=1, max_steps=150, epochs=3, n_envs=2,
        n_eval_episodes=0, hyperparams=NET, out=str(tmp_path_factory.mktemp("imitation")), verbose=0,
    )
    run = im.train(args)
    torch.set_num_threads(threads)
    return run


def _fresh_ppo(net=NET):
    params = cfg.load_hyperparams("ppo", ENV, None, ["n_steps=64", "batch_size=64", *net])
    venv = rl_envs.make_vec_env(ENV, 2, 9, rl_envs.TRAIN_SEED_SET, params.get("env_kwargs"), "dummy")
    return im.make_learner(venv, params, 9)


def test_warm_start_copies_the_policy_and_its_observation_statistics(dagger_run):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    model = _fresh_ppo()
    info = ws.warm_start(model, dagger_run, init_log_std=float(np.log(0.05)))
    source = PPO.load(dagger_run / "model.zip", device="cpu")
    mine, theirs = model.policy.state_dict(), source.policy.state_dict()
    for key in theirs:
        if key != "log_std":
            assert bool((mine[key] == theirs[key]).all()), key
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), np.log(0.05), rtol=1e-6)
    saved = VecNormalize.load(str(dagger_run / "vecnormalize.pkl"), DummyVecEnv([lambda: model.get_env().envs[0]]))
    vn = model.get_vec_normalize_env()
    np.testing.assert_array_equal(vn.obs_rms.mean, saved.obs_rms.mean)
    np.testing.assert_array_equal(vn.obs_rms.var, saved.obs_rms.var)
    assert info["obs_rms_count"] == saved.obs_rms.count > 100
    # the warm-started model acts as the DAgger learner does on raw observations
    obs = np.random.default_rng(0).normal(size=(4, vn.observation_space.shape[0])).astype(np.float32)
    expected, _ = source.predict(saved.normalize_obs(obs), deterministic=True)
    np.testing.assert_array_equal(im.learner_actions(model, obs), expected)


def test_warm_start_keeps_the_source_std_without_init_log_std(dagger_run):
    from stable_baselines3 import PPO

    model = _fresh_ppo()
    ws.warm_start(model, dagger_run)
    source = PPO.load(dagger_run / "model.zip", device="cpu")
    assert bool((model.policy.log_std == source.policy.log_std).all())


def test_bad_warm_starts_raise_value_error_naming_the_flag(dagger_run, tmp_path):
    with pytest.raises(ValueError, match="--init-from"):
        ws.warm_start(_fresh_ppo(["policy_kwargs.net_arch=[8]"]), dagger_run)
    with pytest.raises(ValueError, match="--init-from"):
        ws.check_init(tmp_path, None)
    with pytest.raises(ValueError, match="--init-log-std"):
        ws.check_init(dagger_run, float("nan"))
    with pytest.raises(ValueError, match="--init-log-std"):
        rl_train.train(cfg.TrainArgs(out=str(tmp_path / "x"), init_log_std=-3.0))
    assert not (tmp_path / "x").exists()


def test_ppo_run_from_a_dagger_learner_records_the_warm_start(dagger_run, tmp_path):
    argv = [
        "--env", ENV, "--algo", "ppo", "--seed", "3", "--timesteps", "128", "--n-envs", "2", "--out", str(tmp_path),
        "--eval-freq", "0", "--checkpoint-freq", "128", "--verbose", "0", "--no-progress-bar",
        "--init-from", str(dagger_run), "--init-log-std", "-3.0", "--hyperparams", *PPO_TINY,
    ]  # fmt: skip
    assert rl_train.main(argv) == 0
    record = json.loads((tmp_path / f"{ENV}__ppo__s3" / "training.json").read_text())
    assert record["status"] == "finished" and record["warm_start"]["init_from"] == str(dagger_run)
    assert record["warm_start"]["init_log_std"] == -3.0 and record["args"]["init_from"] == str(dagger_run)
    source = json.loads((dagger_run / "training.json").read_text())
    assert source["method"] == "dagger" and source["expert_queries"] > 0
    # the fine-tuned learner reports its whole cost: the source's expert queries, the env steps of both
    assert record["method"] == "dagger-ppo" and record["expert"] == source["expert"]
    assert record["expert_queries"] == source["expert_queries"]
    assert record["env_steps"] == source["env_steps"] + record["timesteps"]
    from baselines.rl.ship import ship_run

    shipped = ship_run(tmp_path / f"{ENV}__ppo__s3", tmp_path / "shipped", which="final")
    assert shipped["method"] == "dagger-ppo" and shipped["expert_queries"] == source["expert_queries"]
    assert shipped["warm_start"]["init_from"] == str(dagger_run)
    assert shipped["warm_start"]["source_wall_time_s"] == source["wall_time_s"]


def test_source_cost_is_empty_for_a_plain_rl_run(tmp_path):
    assert ws.source_cost(tmp_path) == {}  # no training.json
    (tmp_path / "training.json").write_text(json.dumps({"algorithm": "ppo", "timesteps": 10}))
    assert ws.source_cost(tmp_path) == {}
