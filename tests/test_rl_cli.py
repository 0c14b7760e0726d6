"""What the RL command lines say: the step count actually trained, and their --help texts."""

from __future__ import annotations

import re

import pytest

from baselines.rl import train_rllib

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

from baselines.rl import train as rl_train  # noqa: E402


def _train(tmp_path, algo: str, timesteps: int, n_envs: int, *hyper: str) -> dict:
    argv = [
        "--env", "MCAWaypoint-v0", "--algo", algo, "--seed", "3", "--timesteps", str(timesteps), "--n-envs", str(n_envs),
        "--out", str(tmp_path), "--eval-freq", "0", "--checkpoint-freq", "0", "--verbose", "0", "--no-progress-bar",
        "--torch-threads", "1", "--hyperparams", *hyper, "policy_kwargs.net_arch=[8]",
    ]  # fmt: skip
    assert rl_train.main(argv) == 0
    return rl_train.read_training_json(tmp_path / f"MCAWaypoint-v0__{algo}__s3")


def test_ppo_says_when_it_trains_more_steps_than_asked(tmp_path, capsys):
    # a rollout is n_steps 32 x n_envs 2 = 64 steps: 100 asked, 128 trained, and it says so
    record = _train(tmp_path, "ppo", 100, 2, "n_steps=32", "batch_size=32", "n_epochs=1")
    err = capsys.readouterr().err
    assert record["timesteps"] == 128
    assert "--timesteps 100 trains 128 steps" in err and "n_steps 32 x n_envs 2" in err


def test_sac_rounds_to_whole_collection_rounds_and_says_so(tmp_path, capsys):
    record = _train(tmp_path, "sac", 70, 1, "learning_starts=16", "batch_size=16", "buffer_size=500", "train_freq=8")
    assert record["timesteps"] == 72
    assert "--timesteps 70 trains 72 steps" in capsys.readouterr().err


def test_no_note_when_the_budget_is_a_whole_number_of_rollouts(tmp_path, capsys):
    record = _train(tmp_path, "ppo", 128, 2, "n_steps=32", "batch_size=32", "n_epochs=1")
    assert record["timesteps"] == 128
    assert "note:" not in capsys.readouterr().err


def _option_helps(parser) -> dict[str, str]:
    """Each option's help line as --help prints it, by its first flag."""
    return {a.option_strings[0]: parser._get_formatter()._expand_help(a) for a in parser._actions if a.option_strings and a.help}


def test_train_rllib_help_names_each_default_once_and_truly():
    parser = train_rllib.build_parser()
    text = parser.format_help()
    assert "(default: None)" not in text
    helps = _option_helps(parser)
    for flag, line in helps.items():
        assert len(re.findall(r"default", line)) <= 1, (flag, line)
    # a flag that switches something off has no "(default: True)" (that read as "on by default")
    assert "(default:" not in helps["--no-progress-bar"] and "(default:" not in helps["--resume"]
    assert helps["--checkpoint-every"].endswith("(default: 10)")
    assert helps["--timesteps"] == "env steps to reach (default: ppo.yml's n_timesteps)"
