"""Tests of baselines/rl/imitation.py: BC, one DAgger round, the saved model through the leaderboard's sb3 spec, bad arguments.

Budgets are a few hundred env steps and 16-unit networks: they check the plumbing and the
supervised loss, not the quality of the learned policy.
"""

from __future__ import annotations

import dataclasses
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
    # each step is marked avoiding exactly where the expert's controller was 'avoid' or 'recover'
    np.testing.assert_array_equal(data.avoiding[n0:], [m in ("avoid", "recover") for m in fresh.last_modes])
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
        ("beta_decay", 1.5), ("avoid_weight", 0.0), ("avoid_weight", float("nan")), ("vec_env", "subproc"),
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


# ------------------------------------------------- weighting, schedule, curves, resume
def test_avoid_weight_is_the_weighted_mean_of_the_per_step_losses():
    import torch

    venv, _, model = _setup()
    n, dim = 6, venv.observation_space.shape[0]
    obs = torch.as_tensor(np.random.default_rng(2).normal(size=(n, dim)), dtype=torch.float32)
    target = torch.as_tensor(np.random.default_rng(3).uniform(-1, 1, size=(n, 2)), dtype=torch.float32)
    data = im.Dataset(obs.numpy(), target.numpy(), np.array([True, False, False, True, False, False]))
    w = data.weights(4.0)
    np.testing.assert_array_equal(w, [4, 1, 1, 4, 1, 1])
    with torch.no_grad():
        mean = model.policy.get_distribution(obs).distribution.mean
        per_step = ((mean - target) ** 2).sum(1).numpy()
        weighted = float(im.imitation_loss(model.policy, obs, target, "mse", torch.as_tensor(w)))
    assert weighted == pytest.approx(float((4 * per_step[[0, 3]].sum() + per_step[[1, 2, 4, 5]].sum()) / 12), rel=1e-6)
    venv.close()


def test_beta_schedule_and_round_seeds():
    args = im.ImitationArgs(beta=0.5, beta_decay=0.5)
    assert [im.round_beta(args, k) for k in range(4)] == [1.0, 0.5, 0.25, 0.125]
    default = im.ImitationArgs(beta=0.5)  # decay 0: the expert is mixed in round 1 only
    assert [im.round_beta(default, k) for k in range(4)] == [1.0, 0.5, 0.0, 0.0]
    assert [im.round_seed(3, k) for k in range(3)] == [3, 1003, 2003]


def test_best_round_prefers_success_then_fewer_collisions_then_later():
    def row(k, s, c):
        return {"round": k, "validation": {"success_rate": s, "collision_rate": c}}

    assert im.best_round([row(0, 0.5, 0.5), row(1, 0.8, 0.2), row(2, 0.8, 0.1), row(3, 0.7, 0.0)])["round"] == 2
    assert im.best_round([row(0, 0.8, 0.1), row(1, 0.8, 0.1)])["round"] == 1
    assert im.best_round([{"round": 0}]) is None


def test_validation_reports_the_rms_steering_rate_of_the_steering_actually_played():
    # alternating full-left/full-right commands from gamma = 0: the actuator moves by
    # steer_rate_max * dt every step (0.1 rad in 0.1 s), so the RMS steering rate is steer_rate_max
    calls = []

    def zigzag(obs):
        calls.append(len(obs))
        steer = 1.0 if len(calls) % 2 else -1.0
        return np.tile(np.array([[-0.5, steer]], dtype=np.float32), (len(obs), 1))

    layout = rl_envs.validation_layouts(1)
    got = im.validate(zigzag, ENV, layout)
    params = gym.make(ENV).unwrapped.vehicle_params
    assert got["episodes"] == 1 and got["env_steps"] == len(calls) > 10
    assert got["steering_rate_rms_rad_s"] == pytest.approx(params.steer_rate_max, rel=1e-9)
    assert got["success_rate"] + got["collision_rate"] + got["timeout_rate"] == pytest.approx(1.0)


def _tiny_dagger(tmp_path, rounds, **kw):
    return im.ImitationArgs(
        method="dagger", seed=5, demos=1, rounds=rounds, round_episodes=1, max_steps=120, epochs=2, n_envs=2,
        n_eval_episodes=1, hyperparams=TINY, out=str(tmp_path), verbose=0, **kw,
    )


def _weights(run):
    from stable_baselines3 import PPO

    return {k: v.clone() for k, v in PPO.load(run / "model.zip", device="cpu").policy.state_dict().items()}


def test_a_rerun_continues_a_stopped_run_and_ends_with_the_same_weights(tmp_path):
    whole = im.train(_tiny_dagger(tmp_path / "a", rounds=2, avoid_weight=3.0, beta_decay=0.5))
    part = im.train(_tiny_dagger(tmp_path / "b", rounds=1, avoid_weight=3.0, beta_decay=0.5))
    first = json.loads((part / "training.json").read_text())
    assert first["status"] == "finished" and len(first["round_history"]) == 2
    resumed = im.train(_tiny_dagger(tmp_path / "b", rounds=2, avoid_weight=3.0, beta_decay=0.5))
    a, b = _weights(whole), _weights(resumed)
    assert a.keys() == b.keys() and all(bool((a[k] == b[k]).all()) for k in a)
    rec_a, rec_b = (json.loads((r / "training.json").read_text()) for r in (whole, resumed))
    assert rec_b["resumed_from_round"] == [2] and "resumed_from_round" not in rec_a
    drop = ("wall_time_s", "train_time_s")
    strip = [[{k: v for k, v in row.items() if k not in drop} for row in rec["round_history"]] for rec in (rec_a, rec_b)]
    assert strip[0] == strip[1] and [r["round"] for r in rec_b["round_history"]] == [0, 1, 2]
    assert [r["beta"] for r in rec_b["round_history"]] == [1.0, 0.5, 0.25]
    assert rec_b["expert_queries"] == rec_b["env_steps"] == sum(r["env_steps"] for r in rec_b["round_history"])
    # wall time accumulates over the two processes
    walls = [r["wall_time_s"] for r in rec_b["round_history"]]
    assert walls == sorted(walls) and rec_b["wall_time_s"] == walls[-1]
    for k in range(3):
        assert {p.name for p in (resumed / "rounds" / str(k)).iterdir()} == {"model.zip", "vecnormalize.pkl", "data.npz"}
    assert sum(len(im.Dataset.load(resumed / "rounds" / str(k) / "data.npz")) for k in range(3)) == rec_b["dataset_size"]


def test_curves_csv_has_one_row_per_round_with_cumulative_cost_and_validation(tmp_path):
    run = im.train(_tiny_dagger(tmp_path, rounds=2))
    record = json.loads((run / "training.json").read_text())
    curves = im.read_curves(run / "curves.csv")
    rows = record["round_history"]
    np.testing.assert_array_equal(curves["round"], [0, 1, 2])
    np.testing.assert_array_equal(curves["env_steps"], np.cumsum([r["env_steps"] for r in rows]))
    np.testing.assert_array_equal(curves["expert_queries"], curves["env_steps"])
    np.testing.assert_array_equal(curves["val_success_rate"], [r["validation"]["success_rate"] for r in rows])
    np.testing.assert_array_equal(curves["val_steering_rate_rms_rad_s"], [r["validation"]["steering_rate_rms_rad_s"] for r in rows])
    assert np.all(np.diff(curves["wall_time_s"]) > 0)
    best = json.loads((run / "best" / "best.json").read_text())
    assert best["round"] == record["best_round"] == im.best_round(rows)["round"]
    assert (run / "best" / "model.zip").read_bytes() == (run / "rounds" / str(best["round"]) / "model.zip").read_bytes()


def test_a_rerun_with_other_arguments_or_of_a_finished_run_is_refused(tmp_path):
    run = im.train(_tiny_dagger(tmp_path, rounds=1))
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    with pytest.raises(ValueError, match="--epochs"):
        im.train(dataclasses.replace(_tiny_dagger(tmp_path, rounds=2), epochs=3))
    with pytest.raises(ValueError, match="--rounds"):
        im.train(_tiny_dagger(tmp_path, rounds=1))
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before  # nothing changed


def test_ship_keeps_the_expert_the_cost_and_the_curves_under_the_method_name(tmp_path, capsys):
    from baselines.rl import ship

    run = im.train(_tiny_dagger(tmp_path / "runs", rounds=1))
    dest = tmp_path / "checkpoints"
    assert ship.main([str(run), "--dest", str(dest)]) == 0
    record = json.loads((run / "training.json").read_text())
    shipped = dest / run.name
    assert (shipped / "curves.csv").read_bytes() == (run / "curves.csv").read_bytes()
    assert (shipped / "model.zip").read_bytes() == (run / "best" / "model.zip").read_bytes()
    kept = json.loads((shipped / "training.json").read_text())
    assert kept["expert"] == im.EXPERT and kept["expert_queries"] == record["expert_queries"] > 0
    (info,) = json.loads((dest / f"{ENV}__dagger.training.json").read_text())
    assert (info["method"], info["expert"], info["run_name"]) == ("dagger", im.EXPERT, run.name)
    assert info["expert_queries"] == info["env_steps"] == info["total_timesteps"] == record["env_steps"]
    assert info["checkpoint"]["round"] == record["best_round"] and info["hardware"]["device"] == "cpu"
    out = capsys.readouterr().out
    assert f"--policy sb3:ppo:{shipped}/model.zip" in out and "--name dagger" in out


def test_native_collection_gives_the_expert_demonstrations_of_the_pymunk_envs():
    # the expert has no contact, so the batched core's observations equal the pymunk env's
    params = cfg.load_hyperparams("ppo", ENV, None, TINY)
    got = {}
    for vec in ("dummy", "native"):
        venv = rl_envs.make_vec_env(ENV, 2, 11, rl_envs.TRAIN_SEED_SET, params.get("env_kwargs"), vec)
        expert = MCAPolicy.from_env(gym.make(ENV, observation_format="flat", seed_set="train"))
        got[vec] = im.collect(venv, expert, None, episodes=1, max_steps=200).data
        venv.close()
    assert len(got["dummy"]) == len(got["native"]) >= 200
    np.testing.assert_allclose(got["native"].obs, got["dummy"].obs, atol=1e-5)
    np.testing.assert_allclose(got["native"].actions, got["dummy"].actions, atol=1e-4)
