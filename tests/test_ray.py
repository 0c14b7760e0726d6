"""Ray: the leaderboard's Ray backend against the process backend, and RLlib training.

Skipped where Ray is not installed: it is the optional ``ray`` extra, outside ``.[dev]``.
``.ci/run`` installs it after the main test run and runs this file. One local Ray instance
(2 CPUs) serves the whole module.
"""

from __future__ import annotations

import json
import math

import pytest

RAY_ABSENT = "Ray/RLlib are the optional 'ray' extra (pip install -e '.[ray]'); .ci/run installs it and runs this file"
ray = pytest.importorskip("ray", reason=RAY_ABSENT)
pytest.importorskip("ray.rllib", reason=RAY_ABSENT)

from baselines.rl import train_rllib  # noqa: E402
from baselines.rl.config import ConfigError, load_hyperparams  # noqa: E402
from mca_gym.leaderboard import cli  # noqa: E402
from mca_gym.leaderboard.errors import LeaderboardError  # noqa: E402
from mca_gym.leaderboard.evaluation import evaluate  # noqa: E402
from mca_gym.leaderboard.parallel import check_backend  # noqa: E402

ENV = "MCAWaypoint-v0"
HERE = "tests.test_leaderboard"
SMALL = dict(train_batch_size=128, minibatch_size=64, num_epochs=1, progress_bar=False)


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


# ------------------------------------------------------------------ leaderboard backend
@pytest.mark.parametrize("env_id,policy", [(ENV, "mca"), (ENV, f"{HERE}:GoalSeeker"), ("formation_v0", "mca")])
def test_ray_backend_equals_process_backend(env_id, policy, tmp_path):
    kw = dict(episodes=2, out=tmp_path, progress=False)
    _, local = evaluate(env_id, policy, workers=2, name="proc", **kw)
    _, remote = evaluate(env_id, policy, backend="ray", name="ray", **kw)
    for key in ("episodes", "aggregates", "trajectories", "suite", "runs", "env"):
        assert local[key] == remote[key], key
    assert remote["evaluation"]["backend"] == "ray" and local["evaluation"]["backend"] == "process"


def test_error_in_a_ray_task_is_the_users_error_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "lb"
    code = cli.main(["evaluate", "--env", ENV, "--policy", f"{HERE}:late_bad_shape", "--episodes", "2",
                     "--backend", "ray", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "does not fit" in err and "step 5" in err, err
    assert not out.exists() or not any(out.rglob("*.json"))


def test_verify_on_ray(tmp_path, capsys):
    path, _ = evaluate(ENV, f"{HERE}:GoalSeeker", episodes=2, workers=1, out=tmp_path, progress=False)
    assert cli.main(["verify", str(path), "--backend", "ray", "--no-progress"]) == 0
    assert "reproduce exactly" in capsys.readouterr().out


def test_unknown_backend_is_refused(tmp_path):
    with pytest.raises(LeaderboardError, match="--backend must be one of"):
        check_backend("dask")
    with pytest.raises(LeaderboardError, match="--backend must be one of"):
        evaluate(ENV, "mca", episodes=1, out=tmp_path, backend="dask", progress=False)
    assert not any(tmp_path.rglob("*.json"))


# ------------------------------------------------------------------------------ RLlib
def test_ppo_settings_translate_the_sb3_hyperparameters():
    params = load_hyperparams("ppo", ENV)
    s = train_rllib.rllib_ppo_settings(params)
    t = s["training"]
    assert t["lr"] == params["learning_rate"] and t["lambda_"] == params["gae_lambda"]
    assert t["clip_param"] == params["clip_range"] and t["entropy_coeff"] == params["ent_coef"]
    assert t["num_epochs"] == params["n_epochs"] and t["minibatch_size"] == params["batch_size"]
    # one iteration = one SB3 rollout: n_steps per env x n_envs
    assert t["train_batch_size_per_learner"] == params["n_steps"] * params["n_envs"] == 4096
    assert s["model"]["fcnet_hiddens"] == params["policy_kwargs"]["net_arch"]["pi"]
    assert s["clip_obs"] == params["normalize"]["clip_obs"] and s["num_envs"] == params["n_envs"]
    assert s["env_kwargs"] == params["env_kwargs"]
    unnormalized = train_rllib.rllib_ppo_settings({"normalize": False, "policy_kwargs": {"net_arch": [32]}})
    assert unnormalized["clip_obs"] is None and unnormalized["model"]["fcnet_hiddens"] == [32]
    with pytest.raises(ConfigError, match="one size for policy and value"):
        train_rllib.rllib_ppo_settings({"policy_kwargs": {"net_arch": {"pi": [64], "vf": [32]}}})
    with pytest.raises(ConfigError, match="learning_rate: the RLlib runner takes a constant, got the schedule 'lin_3e-4'"):
        train_rllib.rllib_ppo_settings({"learning_rate": "lin_3e-4"})


@pytest.mark.parametrize(
    "overrides,message",
    [({"env": "NoSuchEnv-v0"}, "unknown --env"), ({"iterations": 0}, "--iterations"),
     ({"num_env_runners": -1}, "--num-env-runners"), ({"checkpoint_every": 0}, "--checkpoint-every")],
)
def test_bad_rllib_arguments_are_refused_before_anything_is_written(overrides, message, tmp_path):
    args = train_rllib.RLlibArgs(out=str(tmp_path), **{**SMALL, **overrides})
    with pytest.raises(ConfigError, match=message):
        train_rllib.train(args)
    assert list(tmp_path.iterdir()) == []


def test_rllib_main_reports_errors_in_one_line(tmp_path, capsys):
    assert train_rllib.main(["--env", "NoSuchEnv-v0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown --env") and err.count("\n") == 1


@pytest.mark.parametrize("env_id", ["formation_v0", ENV])
def test_one_rllib_iteration_then_resume(env_id, tmp_path):
    args = train_rllib.RLlibArgs(env=env_id, seed=3, iterations=1, envs_per_runner=1, out=str(tmp_path), **SMALL)
    run_dir = train_rllib.train(args)
    record = json.loads((run_dir / "training.json").read_text())
    assert run_dir.name == f"{env_id}__rllib_ppo__s3"
    assert record["framework"] == "rllib" and record["status"] == "stopped" and len(record["history"]) == 1
    assert record["timesteps"] >= 128 and record["training"]["train_batch_size_per_learner"] == 128
    assert record["training"]["num_epochs"] == 1 and record["training"]["lr"] == load_hyperparams("ppo", env_id)["learning_rate"]
    assert (run_dir / "checkpoint" / "rllib_checkpoint.json").is_file()
    if env_id == "formation_v0":  # every follower maps to the one shared module
        modules = sorted(p.name for p in (run_dir / "checkpoint" / "learner_group" / "learner" / "rl_module").iterdir() if p.is_dir())
        assert modules == [train_rllib.SHARED_MODULE_ID]
    with pytest.raises(ConfigError, match="exists; pass --resume"):
        train_rllib.train(args)
    resumed = train_rllib.train(train_rllib.RLlibArgs(**{**args.__dict__, "resume": True}))
    record2 = json.loads((resumed / "training.json").read_text())
    assert [h["iteration"] for h in record2["history"]] == [1, 2]
    assert record2["timesteps"] > record["timesteps"] and math.isfinite(record2["wall_time_s"])
