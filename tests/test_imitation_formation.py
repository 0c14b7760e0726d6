"""Tests of baselines/rl/imitation_formation.py: the formation followers' BC/DAgger on the shared round loop.

Budgets are a few hundred follower steps and 16-unit networks: they check the plumbing, the
expert and the supervised fit, not the quality of the learned policy.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("supersuit")

from baselines.rl import config as cfg  # noqa: E402
from baselines.rl import envs as rl_envs  # noqa: E402
from baselines.rl import imitation as im  # noqa: E402
from baselines.rl import imitation_formation as imf  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")

ENV = imf.ENV
TINY = ["policy_kwargs.net_arch=[16]"]


def _setup(n_copies: int = 1, seed: int = 3, net: list[str] = TINY):
    params = cfg.load_hyperparams("ppo", ENV, None, net)
    venv = rl_envs.make_parallel_vec_env(ENV, n_copies, seed, rl_envs.TRAIN_SEED_SET, params.get("env_kwargs"))
    expert = imf._expert(imf.FormationImitationArgs(), params.get("env_kwargs") or {})
    return venv, expert, im.make_learner(venv, params, seed)


def _tiny(tmp_path, rounds, **kw):
    base = dict(method="dagger", seed=4, demos=1, round_episodes=1, max_steps=120, epochs=2, n_envs=1, n_eval_episodes=1)
    return imf.FormationImitationArgs(rounds=rounds, hyperparams=TINY, out=str(tmp_path), verbose=0, **{**base, **kw})


# ------------------------------------------------------------------- the expert
def test_the_expert_acts_on_the_observation_alone_and_the_default_policy_does_not():
    # Memory is the leader-curvature filter (item 1): with it off, the state passed back changes nothing.
    from baselines.mca_analytic import MCAFormationPolicy

    env = rl_envs.make_parallel_env(ENV, rl_envs.TRAIN_SEED_SET)
    memoryless, default = imf.memoryless_expert(env), MCAFormationPolicy.from_env(env)
    obs, _ = env.reset(seed=1)
    for _ in range(60):
        obs, *_ = env.step({a: memoryless.predict(obs[a])[0] for a in env.agents})
    o = obs["follower_0"]
    stale = np.array([1.0, 0.3])  # a previous step's filtered curvature of 0.3 1/m
    np.testing.assert_array_equal(memoryless.predict(o, state=stale)[0], memoryless.predict(o)[0])
    assert not np.allclose(default.predict(o, state=stale)[0], default.predict(o)[0])
    assert memoryless.config.curvature_time_constant == 0.0 and default.config.curvature_time_constant > 0.0
    env.close()


# ------------------------------------------------------------------ collection and fit
def test_demonstrations_label_every_follower_step_with_the_expert():
    venv, expert, _ = _setup()
    got = im.collect(venv, expert, None, episodes=2, max_steps=200)
    # two followers per formation step: every entry is one expert query
    assert got.env_steps == got.expert_queries == got.expert_executed == len(got.data) >= 200
    labels = got.data.obs[:, 11:13]  # the one-hot label (after ego 2, target 7, target_velocity 2)
    np.testing.assert_array_equal(labels[0::2], np.tile([1.0, 0.0], (len(got.data) // 2, 1)))
    np.testing.assert_array_equal(labels[1::2], np.tile([0.0, 1.0], (len(got.data) // 2, 1)))
    fresh = imf.memoryless_expert(rl_envs.make_parallel_env(ENV, rl_envs.TRAIN_SEED_SET))
    np.testing.assert_array_equal(got.data.actions, fresh.predict(got.data.obs)[0])
    assert len(np.unique(got.data.actions, axis=0)) > 10  # not a constant action
    venv.close()


def test_bc_brings_the_learner_close_to_the_expert_on_its_demonstrations():
    venv, expert, model = _setup(net=["policy_kwargs.net_arch=[64, 64]"])
    data = im.collect(venv, expert, None, episodes=2, max_steps=400).data
    im.set_obs_statistics(model.get_vec_normalize_env(), data.obs)
    before = np.abs(im.learner_actions(model, data.obs) - data.actions).mean()
    im.fit(model, data, epochs=60, batch_size=64, learning_rate=3e-3, loss="mse", rng=np.random.default_rng(0))
    after = np.abs(im.learner_actions(model, data.obs) - data.actions).mean()
    assert after < 0.05 and after < 0.2 * before, (before, after)
    venv.close()


# ------------------------------------------------------------------ validation
def test_validation_scores_the_expert_as_the_leaderboard_does():
    from mca_gym.leaderboard.runners import FORMATION
    from mca_gym.leaderboard.specs import parse_spec, policy_source

    layouts = rl_envs.validation_layouts(1)
    got = imf.expert_validation(layouts)
    source = policy_source(parse_spec("baselines.rl.imitation_formation:memoryless_expert", reference=FORMATION.reference))
    metrics = FORMATION.play(ENV, source, layouts[0], False).metrics
    assert got["episode_success"] == [True] and got["success_rate"] == 1.0 and got["collision_rate"] == 0.0
    assert got["formation_error_rms_m"] == metrics["formation_error_rms_m"] < 0.5
    assert got["steering_rate_rms_rad_s"] == metrics["steering_rate_rms_rad_s"] > 0.0
    assert got["env_steps"] == 2 * metrics["num_steps"] > 100  # follower steps


# ------------------------------------------------------------------ a run
def test_a_dagger_round_writes_a_model_the_leaderboard_drives_formation_v0_with(tmp_path):
    from mca_gym.leaderboard.runners import FORMATION
    from mca_gym.leaderboard.specs import parse_spec, policy_source

    run = imf.train(_tiny(tmp_path, rounds=1))
    assert run.name == "formation_v0__dagger__s4"
    record = json.loads((run / "training.json").read_text())
    assert record["status"] == "finished" and record["expert"] == imf.EXPERT
    assert record["expert_config"] == {"curvature_time_constant": 0.0}
    rows = record["round_history"]
    assert [r["round"] for r in rows] == [0, 1] and rows[1]["beta"] == 0.5
    assert record["expert_queries"] == record["env_steps"] == sum(r["env_steps"] for r in rows) == record["dataset_size"]
    assert all(r["env_steps"] >= 120 for r in rows)
    assert set(rows[1]["validation"]) >= {"success_rate", "collision_rate", "formation_error_rms_m", "episode_formation_error_rms_m"}
    curves = im.read_curves(run / "curves.csv")
    np.testing.assert_array_equal(curves["val_formation_error_rms_m"], [r["validation"]["formation_error_rms_m"] for r in rows])

    source = policy_source(parse_spec(f"sb3:ppo:{run / 'model.zip'}", reference=FORMATION.reference, root=tmp_path))
    assert source.observation_format == "flat" and source._vecnormalize is not None
    FORMATION.check(ENV, source, rl_envs.validation_layouts(1)[0])  # one step of formation_v0, both followers
    env = rl_envs.make_parallel_env(ENV, rl_envs.EVAL_SEED_SET)
    obs, _ = env.reset(options={"layout_seed": rl_envs.validation_layouts(1)[0]})
    action, _ = source.build(env).predict(obs["follower_1"], deterministic=True)
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    model = PPO.load(run / "model.zip", device="cpu")
    with open(run / "vecnormalize.pkl", "rb") as f:
        vn = __import__("pickle").load(f)
    assert isinstance(vn, VecNormalize) and not np.allclose(vn.obs_rms.mean, 0.0)
    np.testing.assert_array_equal(action, im.learner_actions(_with_vn(model, vn), obs["follower_1"][None])[0])
    env.close()


def _with_vn(model, vn):
    model.get_vec_normalize_env = lambda: vn
    return model


def _weights(run):
    from stable_baselines3 import PPO

    return {k: v.clone() for k, v in PPO.load(run / "model.zip", device="cpu").policy.state_dict().items()}


def test_a_rerun_continues_at_the_next_round_with_the_same_weights(tmp_path):
    whole = imf.train(_tiny(tmp_path / "a", rounds=2, n_eval_episodes=0))
    imf.train(_tiny(tmp_path / "b", rounds=1, n_eval_episodes=0))
    resumed = imf.train(_tiny(tmp_path / "b", rounds=2, n_eval_episodes=0))
    a, b = _weights(whole), _weights(resumed)
    assert a.keys() == b.keys() and all(bool((a[k] == b[k]).all()) for k in a)
    rec = json.loads((resumed / "training.json").read_text())
    assert rec["resumed_from_round"] == [2] and [r["round"] for r in rec["round_history"]] == [0, 1, 2]
    assert rec["expert_queries"] == sum(r["env_steps"] for r in rec["round_history"])


@pytest.mark.parametrize("field, value", [("env", "MCAWaypoint-v0"), ("vec_env", "native"), ("demos", 0), ("beta", 2.0)])
def test_bad_arguments_raise_value_error_naming_the_field(tmp_path, field, value):
    with pytest.raises(ValueError, match=field.replace("_", "-")):
        imf.train(_tiny(tmp_path, rounds=1, **{field: value}))
    assert not any(tmp_path.iterdir())  # nothing written


def test_cli_defaults_are_the_formation_ones_and_flags_keep_their_help(capsys):
    parser = im.build_parser(imf.FormationImitationArgs, "prog", "d")
    args = parser.parse_args(["--seed", "2"])
    assert (args.env, args.demos, args.n_envs, args.seed) == (ENV, 40, 4, 2)
    text = parser.format_help()
    assert "formation episodes" in text and "Adam learning rate" in text  # own and inherited help
    with pytest.raises(SystemExit) as exc:
        imf.main(["--round-episodes", "0"])
    assert exc.value.code == 2 and "--round-episodes" in capsys.readouterr().err


def test_ship_names_the_formation_method_file(tmp_path, capsys):
    from baselines.rl import ship

    run = imf.train(_tiny(tmp_path / "runs", rounds=1))
    dest = tmp_path / "checkpoints"
    assert ship.main([str(run), "--dest", str(dest)]) == 0
    (info,) = json.loads((dest / "formation_v0__dagger.training.json").read_text())
    assert (info["method"], info["expert"], info["env_id"]) == ("dagger", imf.EXPERT, ENV)
    assert info["expert_queries"] == json.loads((run / "training.json").read_text())["expert_queries"] > 0
    assert "--env formation_v0" in capsys.readouterr().out
