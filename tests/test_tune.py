"""The Optuna search script (baselines/rl/tune.py) with a tiny budget; needs the ``tune`` extra."""

from __future__ import annotations

import csv

import numpy as np

import pytest
import yaml

optuna = pytest.importorskip("optuna", reason="the tune extra (optuna) is not installed")

from baselines.rl import config as cfg  # noqa: E402
from baselines.rl import tune  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = ["n_envs=1", "n_steps=64", "batch_size=64", "n_epochs=1", "policy_kwargs.net_arch=[16]"]


def test_one_tiny_trial_writes_the_study_the_table_and_a_loadable_yaml(tmp_path) -> None:
    best = tmp_path / "best.yml"
    argv = [
        "--algo", "ppo", "--trials", "1", "--budget", "128", "--eval-every", "64", "--n-eval-episodes", "1",
        "--vec-env", "dummy", "--study-dir", str(tmp_path / "study"), "--best-out", str(best), "--hyperparams", *TINY,
    ]  # fmt: skip
    assert tune.main(argv) == 0
    rows = list(csv.DictReader(open(tmp_path / "study" / "trials.csv", encoding="utf-8")))
    assert len(rows) == 1 and rows[0]["state"] == "COMPLETE" and int(rows[0]["env_steps"]) >= 128
    assert 0.0 <= float(rows[0]["value"]) <= 1.0
    assert (tmp_path / "best.trials.csv").read_text(encoding="utf-8") == (tmp_path / "study" / "trials.csv").read_text(encoding="utf-8")
    block = yaml.safe_load(best.read_text(encoding="utf-8"))["MCAWaypoint-v0"]
    assert set(block) >= {"learning_rate", "gamma", "approach_shaping", "final_leg_progress"}
    assert block["env_kwargs"]["reward_weights"]["success"] in (10.0, 50.0)  # sampled, merged into the YAML's weights
    assert block["env_kwargs"]["reward_weights"]["steering_rate"] == -0.02
    params = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", best)  # usable by train --hyperparams-file
    assert params["learning_rate"] == block["learning_rate"] and params["n_steps"] == 64  # sampled, then the fixed override
    assert params["normalize"] == cfg.load_hyperparams("ppo", "MCAWaypoint-v0")["normalize"]  # untouched keys kept
    # A rerun with the same study folder continues it: one trial is complete, nothing more to run.
    assert tune.main(argv) == 0
    assert len(list(csv.DictReader(open(tmp_path / "study" / "trials.csv", encoding="utf-8")))) == 1


def test_bad_budget_is_one_clear_error() -> None:
    with pytest.raises(SystemExit, match="--budget must be a positive integer"):
        tune.main(["--budget", "0"])


def test_waypoint_counts_are_those_the_env_plays() -> None:
    import gymnasium as gym

    layouts = [*tune.envs_mod.validation_layouts(3)]
    env = gym.make("MCAWaypointCorridor-v0", seed_set="validation")
    played = []
    for seed in layouts:
        env.reset(options={"layout_seed": seed})
        played.append(len(env.unwrapped.task.targets))
    assert tune.waypoint_counts("MCAWaypointCorridor-v0", layouts) == played


class _StopOnFinalLeg:
    """The MCA until the final waypoint is current, then a stop (speed command -1): a timeout after all but one waypoint."""

    def __init__(self, env) -> None:
        from baselines.mca_analytic.policy import MCAPolicy
        from baselines.rl.shaping import IS_FINAL

        self.mca, self.is_final = MCAPolicy.from_env(env), IS_FINAL

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        actions = []
        for o in obs:
            action = self.mca.predict(o, deterministic=True)[0] if o[self.is_final] < 0.5 else np.array([-1.0, 0.0])
            actions.append(action)
        return np.array(actions, dtype=np.float32), state


def test_validation_score_credits_a_failure_a_tenth_of_its_passed_fraction() -> None:
    from baselines.rl import envs as rl_envs

    layouts = rl_envs.validation_layouts(2)
    env = rl_envs.make_vec_env("MCAWaypoint-v0", 1, 0, rl_envs.EVAL_SEED_SET, {}, "dummy", layout_seeds=layouts)
    counts = tune.waypoint_counts("MCAWaypoint-v0", layouts)
    policy = _StopOnFinalLeg(env.envs[0])
    want = np.mean([tune.FAILURE_CREDIT * (n - 1) / n for n in counts])  # every waypoint but the last, then a timeout
    assert tune.validation_score(policy, env, counts) == pytest.approx(want)
    assert tune.FAILURE_CREDIT == 0.1


def test_a_trial_from_another_yaml_keeps_its_recipe_and_takes_its_name(tmp_path, monkeypatch) -> None:
    # sac_lookahead.yml: the look-ahead extractor and ppo-lookahead's recipe; the shaping is held at the
    # file's value by a fixed override, the rest of sample_sac's space is drawn.
    monkeypatch.chdir(tmp_path)
    best = tmp_path / "best.yml"
    shaping = "approach_shaping={weight: 10.0, scale: 1.0, final_heading_weight: 1.0}"
    argv = [
        "--algo", "sac", "--hyperparams-file", str(cfg.HYPERPARAMS_DIR / "sac_lookahead.yml"), "--trials", "1",
        "--budget", "64", "--eval-every", "64", "--n-eval-episodes", "1", "--best-out", str(best), "--hyperparams",
        "learning_starts=32", "batch_size=16", "buffer_size=500", "policy_kwargs.net_arch=[16]", shaping,
    ]  # fmt: skip
    assert tune.main(argv) == 0
    rows = list(csv.DictReader(open(tmp_path / "runs" / "tune" / "sac_lookahead_MCAWaypoint-v0" / "trials.csv", encoding="utf-8")))
    assert len(rows) == 1 and rows[0]["state"] == "COMPLETE"
    text = best.read_text(encoding="utf-8")
    assert "--hyperparams-file " in text and "sac_lookahead.yml's blocks with the tuned values" in text
    params = cfg.load_hyperparams("sac", "MCAWaypoint-v0", best)
    assert params["policy_kwargs"]["features_extractor_class"] == "navigation_lookahead"
    assert params["train_env_kwargs"] == {"final_leg_starts": 0.5, "e_dis": 1.0} and params["final_leg_progress"] == "best"
    assert params["approach_shaping"] == {"weight": 10.0, "scale": 1.0, "final_heading_weight": 1.0}  # the override replaces the draw
    assert params["train_freq"] == params["gradient_steps"] in (1, 4, 8)  # sampled


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--hyperparams-file", "no_such.yml"], "no_such.yml"),
        (["--lookahead-backend", "fortran"], "backend must be one of"),
    ],
)
def test_a_bad_base_file_or_backend_is_one_clear_error(tmp_path, extra, message) -> None:
    with pytest.raises(SystemExit, match=message):
        tune.main(["--study-dir", str(tmp_path / "study"), *extra])
    assert not (tmp_path / "study").exists()
