"""Tests of baselines/rl/imitation.py: BC, one DAgger round, the saved model through the leaderboard's sb3 spec, bad arguments.

Budgets are a few hundred env steps and 16-unit networks: they check the plumbing and the
supervised loss, not the quality of the learned policy.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

import gymnasium as gym  # noqa: E402

from baselines.mca_analytic import MCAPolicy  # noqa: E402
from baselines.rl import config as cfg  # noqa: E402
from baselines.rl import envs as rl_envs  # noqa: E402
from baselines.rl import imitation as im  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")

ENV = "MCAWaypoint-v0"
TINY = ["policy_kwargs.net_arch=[16]"]


def _setup(n_envs: int = 2, seed: int = 3):
    params = cfg.load_hyperparams("ppo", ENV, None, TINY)
    venv = rl_envs.make_vec_env(ENV, n_envs, seed, rl_envs.TRAIN_SEED_SET, params.get("env_kwargs"), "dummy")
    expert = MCAPolicy.from_env(venv.envs[0])
    return venv, expert, im.make_learner(venv, params, seed)


def test_bc_reduces_the_imitation_loss_for_both_losses():
    venv, expert, model = _setup()
    got = im.collect(venv, expert, None, episodes=1, max_steps=300)
    assert got.env_steps == len(got.data) == got.expert_queries == got.expert_executed >= 300
    rng = np.random.default_rng(0)
    for loss in ("nll", "mse"):
        im.set_obs_statistics(model.get_vec_normalize_env(), got.data.obs)
        before = im.dataset_loss(model, got.data, loss)
        after = im.fit(model, got.data, epochs=20, batch_size=64, learning_rate=1e-3, loss=loss, rng=rng)
        # nll: the mean's squared error / (2 sigma^2) plus log sigma; log_std moves ~1e-3 a step
        assert after < (before - 0.3 if loss == "nll" else 0.5 * before), (loss, before, after)
    venv.close()


def test_mse_loss_is_the_squared_error_of_the_mean_and_nll_the_gaussian_likelihood():
    import torch

    venv, _, model = _setup()
    obs = torch.as_tensor(np.random.default_rng(1).normal(size=(5, venv.observation_space.shape[0])), dtype=torch.float32)
    target = torch.full((5, 2), 0.25)
    with torch.no_grad():
        mean = model.policy.get_distribution(obs).distribution.mean
        std = float(np.exp(-0.5))  # log_std_init of ppo.yml
        mse = float(im.imitation_loss(model.policy, obs, target, "mse"))
        nll = float(im.imitation_loss(model.policy, obs, target, "nll"))
    assert mse == pytest.approx(float(((mean - 0.25) ** 2).sum(1).mean()), rel=1e-6)
    by_hand = ((mean - 0.25) ** 2 / (2 * std**2)).sum(1) + 2 * (np.log(std) + 0.5 * np.log(2 * np.pi))
    assert nll == pytest.approx(float(by_hand.mean()), rel=1e-5)
    venv.close()


def test_one_dagger_round_relabels_every_visited_step_with_the_expert():
    venv, expert, model = _setup()
    data = im.collect(venv, expert, None, episodes=1, max_steps=100).data
    n0 = len(data)
    calls = []

    def learner(obs):
        calls.append(len(obs))
        return im.learner_actions(model, obs)

    got = im.collect(venv, expert, learner, episodes=1, beta=0.5, max_steps=120, rng=np.random.default_rng(0))
    data.extend(got.data)
    assert len(data) == n0 + got.env_steps and got.env_steps >= 120
    assert sum(calls) == got.env_steps  # the learner was asked on every step
    assert 0 < got.expert_executed < got.env_steps  # beta-mixed
    fresh = MCAPolicy.from_env(gym.make(ENV, observation_format="flat", seed_set="train"))
    labels, _ = fresh.predict(data.obs[n0:])
    np.testing.assert_array_equal(data.actions[n0:], labels)
    # the learner's own actions differ from the expert's: the labels are not what was executed
    assert not np.allclose(im.learner_actions(model, data.obs[n0:]), labels, atol=1e-3)
    venv.close()


def test_dagger_run_writes_a_model_the_leaderboard_loads(tmp_path):
    from mca_gym.leaderboard.specs import parse_spec, policy_source

    args = im.ImitationArgs(
        method="dagger", seed=2, demos=1, rounds=1, round_episodes=1, max_steps=150, epochs=2,
        n_envs=2, n_eval_episodes=1, hyperparams=TINY, out=str(tmp_path), verbose=0,
    )
    run = im.train(args)
    record = json.loads((run / "training.json").read_text())
    assert record["status"] == "finished" and record["expert"] == im.EXPERT and record["rounds"] == 1
    rows = record["round_history"]
    assert [r["round"] for r in rows] == [0, 1]
    assert record["expert_queries"] == record["env_steps"] == sum(r["env_steps"] for r in rows) == record["dataset_size"]
    assert record["eval_layouts"] == rl_envs.validation_layouts(1)
    assert set(rows[1]["validation"]) >= {"success_rate", "collision_rate"}

    spec = parse_spec(f"sb3:ppo:{run / 'model.zip'}", reference=im.EXPERT, root=tmp_path)
    source = policy_source(spec)
    assert source.observation_format == "flat" and source._vecnormalize is not None
    env = gym.make(ENV, observation_format="flat", seed_set="validation")
    obs, _ = env.reset(options={"layout_seed": rl_envs.validation_layouts(1)[0]})
    action, _ = source.build(env).predict(obs, deterministic=True)
    # the leaderboard's action equals the learner's, with the saved statistics
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    model = PPO.load(run / "model.zip", device="cpu")
    vn = VecNormalize.load(str(run / "vecnormalize.pkl"), DummyVecEnv([lambda: env]))
    expected, _ = model.predict(vn.normalize_obs(obs[None]), deterministic=True)
    np.testing.assert_array_equal(action, expected[0])
    assert not np.allclose(vn.obs_rms.mean, 0.0)  # statistics of the demonstrations, not defaults


@pytest.mark.parametrize(
    "field, value",
    [
        ("method", "ppo"), ("loss", "l1"), ("demos", 0), ("rounds", -1), ("round_episodes", 0),
        ("beta", 1.5), ("max_steps", 0), ("epochs", 0), ("batch_size", 0), ("learning_rate", 0.0),
        ("n_envs", 0), ("n_eval_episodes", -1), ("env", "formation_v0"), ("env", "NoSuchEnv-v9"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_field(tmp_path, field, value):
    args = im.ImitationArgs(out=str(tmp_path), **{field: value})
    with pytest.raises(ValueError, match=field.replace("_", "-")):
        im.train(args)
    assert not any(tmp_path.iterdir())  # nothing written


def test_cli_flags_and_usage_error(capsys):
    args = im.build_parser().parse_args(["--method", "bc", "--seed", "4", "--demos", "7", "--beta", "0.25", "--max-steps", "9"])
    assert (args.method, args.seed, args.demos, args.beta, args.max_steps) == ("bc", 4, 7, 0.25, 9)
    with pytest.raises(SystemExit) as exc:
        im.main(["--demos", "0"])
    assert exc.value.code == 2 and "--demos" in capsys.readouterr().err
