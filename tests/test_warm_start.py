"""Tests of baselines/rl/warm_start.py: PPO started from a DAgger learner (dagger-ppo) or an RL learner, tiny budgets."""

from __future__ import annotations

import json
from pathlib import Path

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


def test_source_cost_of_an_rl_run_counts_its_whole_training(tmp_path):
    assert ws.source_cost(tmp_path) == {}  # no training.json
    (tmp_path / "training.json").write_text(json.dumps({"algorithm": "ppo"}))
    assert ws.source_cost(tmp_path) == {}  # a record that counts nothing
    (tmp_path / "training.json").write_text(json.dumps({"algorithm": "ppo", "timesteps": 10, "wall_time_s": 2.5}))
    assert ws.source_cost(tmp_path) == {
        "source_method": "ppo", "expert": None, "expert_queries": 0, "source_env_steps": 10, "source_wall_time_s": 2.5,
    }


SHIPPED_RL = Path(__file__).resolve().parents[1] / "baselines" / "rl" / "checkpoints" / f"{ENV}__ppo-navigation__s1"
FT_YAML = cfg.HYPERPARAMS_DIR / "ppo_navigation_ft.yml"


def test_warm_start_from_a_shipped_rl_learner_without_observation_statistics(tmp_path):
    """ppo-navigation ran with norm_obs: false, so its vecnormalize.pkl has no obs_rms to copy."""
    from stable_baselines3 import PPO

    params = cfg.load_hyperparams("ppo", ENV, FT_YAML, ["n_steps=64", "batch_size=64"])
    assert params["normalize"]["norm_obs"] is False
    venv = rl_envs.normalize(
        rl_envs.make_vec_env(ENV, 2, 9, rl_envs.TRAIN_SEED_SET, params.get("env_kwargs"), "dummy"), params["normalize"]
    )
    model = PPO(env=venv, seed=9, verbose=0, device="cpu", **cfg.algo_kwargs(params, venv.action_space))
    info = ws.warm_start(model, SHIPPED_RL, init_log_std=-1.2)
    source = PPO.load(SHIPPED_RL / "model.zip", device="cpu")
    mine, theirs = model.policy.state_dict(), source.policy.state_dict()
    assert all(bool((mine[k] == theirs[k]).all()) for k in theirs if k != "log_std")
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), -1.2, rtol=1e-6)
    record = json.loads((SHIPPED_RL / "training.json").read_text())
    assert info["obs_rms_count"] is None and info["expert"] is None and info["expert_queries"] == 0
    assert info["source_env_steps"] == record["timesteps"] > 1_000_000
    assert info["source_wall_time_s"] == record["wall_time_s"]


def test_an_rl_fine_tuning_records_the_source_steps_and_no_expert(tmp_path):
    argv = [
        "--env", ENV, "--algo", "ppo", "--seed", "2", "--timesteps", "128", "--n-envs", "2", "--out", str(tmp_path),
        "--eval-freq", "0", "--checkpoint-freq", "128", "--verbose", "0", "--no-progress-bar",
        "--hyperparams-file", str(FT_YAML), "--init-from", str(SHIPPED_RL), "--init-log-std", "-1.2",
        "--hyperparams", "n_steps=64", "batch_size=64", "n_epochs=1",
    ]  # fmt: skip
    assert rl_train.main(argv) == 0
    record = json.loads((tmp_path / f"{ENV}__ppo__s2" / "training.json").read_text())
    source = json.loads((SHIPPED_RL / "training.json").read_text())
    assert record["env_steps"] == source["timesteps"] + record["timesteps"]
    assert "method" not in record and "expert" not in record  # an RL learner trained on by RL: no expert anywhere
    from baselines.rl.ship import ship_run

    shipped = ship_run(tmp_path / f"{ENV}__ppo__s2", tmp_path / "shipped", which="final", method="ppo-navigation-ft")
    assert shipped["env_steps"] == record["env_steps"] and shipped["warm_start"]["source_env_steps"] == source["timesteps"]


def test_the_fine_tuning_yaml_differs_from_ppo_navigation_in_the_documented_keys():
    navigation = cfg.load_hyperparams("ppo", ENV, cfg.HYPERPARAMS_DIR / "ppo_navigation.yml")
    tuned = cfg.load_hyperparams("ppo", ENV, FT_YAML)
    assert (tuned.pop("learning_rate"), navigation.pop("learning_rate")) == (1.0e-4, 3.0e-4)
    assert (tuned.pop("ent_coef"), navigation.pop("ent_coef")) == (0.0, 0.01)
    assert (tuned.pop("n_timesteps"), navigation.pop("n_timesteps")) == (1_000_000, 2_000_000)
    weights = tuned["env_kwargs"]["reward_weights"], navigation["env_kwargs"]["reward_weights"]
    assert (weights[0].pop("collision"), weights[1].pop("collision")) == (-200.0, -50.0)
    assert tuned == navigation


def test_the_clearance_fine_tuning_yaml_adds_only_the_clearance_cost():
    tuned = cfg.load_hyperparams("ppo", ENV, FT_YAML)
    clearance = cfg.load_hyperparams("ppo", ENV, cfg.HYPERPARAMS_DIR / "ppo_navigation_ft_clearance.yml")
    assert clearance.pop("clearance_cost") == {"weight": 1.0, "margin": 0.5} and "clearance_cost" not in tuned
    assert clearance == tuned
