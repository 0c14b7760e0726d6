"""Final-leg starts (mca_gym.scenarios.curriculum): the scenario by hand, both MCAWaypoint front
ends draw them alike, the analytic reference completes them, and bad values raise one clear error."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401
from mca_gym.batched import MCAWaypointVectorEnv
from mca_gym.scenarios.curriculum import final_leg_scenario
from mca_gym.scenarios.generator import generate_scenario
from mca_gym.scenarios.schema import Scenario

TURN = Scenario(
    start=(0.0, 0.0, 0.0),
    waypoints=((10.0, 0.0, 1.0), (10.0, 10.0, 1.0), (20.0, 10.0, 0.0)),
    time_limit=90.0,
    name="turn",
)


# ------------------------------------------------------------------ by hand
@pytest.mark.parametrize("blend, heading", [(0.0, math.pi / 2), (1.0, 0.0), (0.5, math.pi / 4), (0.25, 3 * math.pi / 8)])
def test_final_leg_of_a_right_turn_by_hand(blend, heading):
    # Arriving at (10, 10) northward (pi/2), the last leg heads east (0).
    leg = final_leg_scenario(TURN, blend)
    assert leg.start[:2] == (10.0, 10.0)
    assert leg.start[2] == pytest.approx(heading, abs=1e-12)
    assert leg.waypoints == ((20.0, 10.0, 0.0),)
    assert leg.time_limit == 40.0  # 10 m / 0.5 m/s + 20 s, the generator's rule for one leg
    assert leg.name == "turn-final-leg"
    assert (leg.obstacles, leg.walls, leg.e_dis, leg.e_angle) == (TURN.obstacles, TURN.walls, TURN.e_dis, TURN.e_angle)


def test_two_waypoints_arrive_from_the_start_and_one_waypoint_is_the_final_leg():
    two = Scenario(start=(0.0, 0.0, 0.0), waypoints=((0.0, -8.0, 1.0), (6.0, -8.0, 0.0)))
    leg = final_leg_scenario(two, 0.0)
    assert leg.start == pytest.approx((0.0, -8.0, -math.pi / 2))
    assert leg.time_limit == 32.0  # 6 / 0.5 + 20
    one = Scenario(start=(0.0, 0.0, 0.0), waypoints=((5.0, 0.0, 0.0),))
    assert final_leg_scenario(one, 0.7) is one


def test_the_heading_blend_takes_the_shorter_arc_across_pi():
    # Incoming at +170 degrees, outgoing at -170 degrees: halfway is pi, not 0.
    a, b = math.radians(170.0), math.radians(-170.0)
    p1 = (10.0 * math.cos(a), 10.0 * math.sin(a))
    p2 = (p1[0] + 10.0 * math.cos(b), p1[1] + 10.0 * math.sin(b))
    s = Scenario(start=(0.0, 0.0, a), waypoints=((*p1, 1.0), (*p2, 0.0)))
    assert abs(final_leg_scenario(s, 0.5).start[2]) == pytest.approx(math.pi, abs=1e-9)


@pytest.mark.parametrize("blend", [-0.1, 1.5, float("nan")])
def test_a_blend_outside_zero_one_raises(blend):
    with pytest.raises(ValueError, match="blend"):
        final_leg_scenario(TURN, blend)


# ------------------------------------------------------------- environments
def test_the_pymunk_env_starts_every_episode_on_the_final_leg_at_probability_one():
    env = gym.make("MCAWaypoint-v0", final_leg_starts=1.0)
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        scenario = env.unwrapped.scenario
        assert scenario.name.endswith("-final-leg") and len(scenario.waypoints) == 1
        layout = generate_scenario(int(scenario.name.split("-")[1]), "cluttered")
        np.testing.assert_allclose(info["pose"][:2], layout.waypoints[-2][:2])
        np.testing.assert_allclose(info["target"][:2], layout.waypoints[-1][:2])
        assert obs["is_final"][0] == 1.0
    env.close()


def test_the_mca_completes_final_leg_starts():
    # The starts are feasible: the analytic reference reaches the last waypoint from each of them.
    from baselines.mca_analytic import MCAPolicy

    env = gym.make("MCAWaypoint-v0", observation_format="flat", final_leg_starts=1.0)
    policy = MCAPolicy.from_env(env)
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.predict(obs, deterministic=True)[0])
            done = terminated or truncated
        assert info["is_success"] and not info["collision"], env.unwrapped.scenario.name
    env.close()


def test_the_native_env_draws_the_same_starts_as_the_pymunk_env():
    n, p = 8, 0.5
    native = gym.make_vec("MCAWaypoint-v0", num_envs=n, vectorization_mode="vector_entry_point", final_leg_starts=p)
    sync = gym.make_vec("MCAWaypoint-v0", num_envs=n, vectorization_mode="sync", observation_format="flat", final_leg_starts=p)
    kinds = []
    for seed in (3, 40):
        obs_a, info_a = native.reset(seed=seed)
        obs_b, info_b = sync.reset(seed=seed)
        np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
        np.testing.assert_allclose(info_a["pose"], info_b["pose"], atol=1e-12)
        kinds += [len(s.waypoints) == 1 for s in sync.get_attr("scenario")]
        rng = np.random.default_rng(seed)
        for _ in range(40):
            action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
            obs_a, rew_a, *_ = native.step(action)
            obs_b, rew_b, *_ = sync.step(action)
        np.testing.assert_allclose(obs_a, obs_b, atol=1e-5)
        np.testing.assert_allclose(rew_a, rew_b, atol=1e-6)
    assert 0 < sum(kinds) < len(kinds)  # both kinds of start were compared
    np.testing.assert_array_equal(native.unwrapped.state.n_wp == 1, kinds[n:])
    native.close()
    sync.close()


def test_the_fraction_of_final_leg_starts_is_the_probability():
    env = MCAWaypointVectorEnv(num_envs=400, final_leg_starts=0.3, layout_pool=50)
    env.reset(seed=0)
    fraction = float(np.mean(env.state.n_wp == 1))
    assert 0.22 < fraction < 0.38  # 0.3 +- 3.5 standard deviations of 400 draws
    off = MCAWaypointVectorEnv(num_envs=50)
    off.reset(seed=0)
    assert np.all(off.state.n_wp >= 4)  # the default never shortens a layout (they have 4-6 waypoints)


BAD_CURRICULUM = [("final_leg_starts", v, "final_leg_starts must be a probability") for v in (1.5, -0.1, True, "half", float("nan"), None)] + [
    ("e_dis", v, "e_dis must be") for v in (0.0, -1.0, 11.0, "1", True, float("inf"))
]


@pytest.mark.parametrize("key, value, message", BAD_CURRICULUM)
def test_bad_curriculum_values_raise_one_clear_error_in_both_envs(key, value, message):
    with pytest.raises(ValueError, match=message):
        gym.make("MCAWaypoint-v0", **{key: value})
    with pytest.raises(ValueError, match=message):
        MCAWaypointVectorEnv(num_envs=2, **{key: value})


def test_a_wider_e_dis_ends_final_legs_earlier_alike_in_both_envs():
    # The MCA drives final-leg starts with E_dis = 3 m: each episode succeeds as soon as d <= 3 m,
    # at the same step in both front ends, where the default 0.5 m would still be running.
    from baselines.mca_analytic import MCAPolicy

    n, kwargs = 4, {"final_leg_starts": 1.0, "e_dis": 3.0}
    native = gym.make_vec("MCAWaypoint-v0", num_envs=n, vectorization_mode="vector_entry_point",
                          autoreset_mode="Disabled", **kwargs)
    sync = gym.make_vec("MCAWaypoint-v0", num_envs=n, vectorization_mode="sync", observation_format="flat", **kwargs)
    policy = MCAPolicy.from_env(sync.envs[0])
    obs_a, _ = native.reset(seed=5)
    obs_b, _ = sync.reset(seed=5)
    assert all(s.e_dis == 3.0 for s in sync.get_attr("scenario"))
    ended = np.zeros(n, dtype=bool)
    for _ in range(700):
        action = policy.predict(obs_b)[0]
        obs_a, _, term_a, _, info_a = native.step(action)
        obs_b, _, term_b, _, info_b = sync.step(action)
        live = ~ended
        np.testing.assert_array_equal(term_a[live], term_b[live])
        for i in np.flatnonzero(live & term_b):
            assert info_a["is_success"][i] and info_b["is_success"][i]
            d = math.dist(info_b["pose"][i][:2], info_b["target"][i][:2])
            assert 2.5 < d <= 3.0  # reached on crossing the 3 m circle (at up to 2 m/s x 0.1 s a step)
        ended |= term_b
        if ended.all():
            break
    assert ended.all()
    native.close()
    sync.close()


# ---------------------------------------------------------------- training
def tiny_native_run(out, steps: int, *hyperparams: str) -> list[str]:
    """Arguments of a tiny PPO run on the native env (2 copies, rollouts of 128 steps), one evaluation at the end."""
    return [
        "--env", "MCAWaypoint-v0", "--algo", "ppo", "--seed", "3", "--timesteps", str(steps), "--n-envs", "2",
        "--vec", "native", "--out", str(out), "--eval-freq", str(steps), "--n-eval-episodes", "1", "--verbose", "0",
        "--no-progress-bar", "--hyperparams", "n_steps=64", "batch_size=64", "n_epochs=1", "policy_kwargs.net_arch=[16]",
        *hyperparams,
    ]  # fmt: skip


def spy_on_construction(monkeypatch, read) -> dict[str, list]:
    """``read(env)`` of every MCAWaypoint env built from now on, by front end ("native", "pymunk")."""
    from mca_gym.envs.waypoint import MCAWaypointEnv

    seen: dict[str, list] = {"native": [], "pymunk": []}
    for name, cls in (("native", MCAWaypointVectorEnv), ("pymunk", MCAWaypointEnv)):
        def spy(self, *args, _init=cls.__init__, _name=name, **kwargs):
            _init(self, *args, **kwargs)
            seen[_name].append(read(self))

        monkeypatch.setattr(cls, "__init__", spy)
    return seen


@pytest.mark.parametrize(
    "value, message",
    [
        ({"final_leg_starts": 2.0}, "train_env_kwargs.final_leg_starts must be a probability"),
        ({"e_dis": -1.0}, r"train_env_kwargs.e_dis must be in \(0, 10\]"),
        ({"reward_weights": {}}, "train_env_kwargs must be a mapping with keys among"),
        ("often", "train_env_kwargs must be a mapping"),
    ],
)
def test_bad_train_env_kwargs_in_the_yaml_name_the_key(value, message):
    from baselines.rl import config as cfg

    with pytest.raises(cfg.ConfigError, match=message):
        cfg.validate_hyperparams("ppo", {"policy": "MlpPolicy", "train_env_kwargs": value}, "test")


@pytest.mark.parametrize("key", ["final_leg_starts", "e_dis"])
def test_the_curriculum_reaches_the_training_env_only_and_only_mcawaypoint(key):
    from baselines.rl import config as cfg

    with pytest.raises(cfg.ConfigError, match=f"env_kwargs.{key} may not be set"):
        cfg.validate_hyperparams("ppo", {"policy": "MlpPolicy", "env_kwargs": {key: 0.5}}, "test")
    with pytest.raises(cfg.ConfigError, match="train_env_kwargs apply to the MCAWaypoint envs"):
        cfg.training_env_kwargs({"train_env_kwargs": {key: 0.5}}, "formation_v0")
    params = {"env_kwargs": {"reward_weights": {"time": -0.1}}, "train_env_kwargs": {key: 0.5}}
    assert cfg.training_env_kwargs(params, "MCAWaypoint-v0") == {"reward_weights": {"time": -0.1}, key: 0.5}
    assert cfg.training_env_kwargs({}, "formation_v0") == {}


@pytest.mark.usefixtures("one_torch_thread")
def test_train_builds_its_training_env_with_the_curriculum_and_validates_on_the_task(tmp_path, monkeypatch, capsys):
    from baselines.rl import train as rl_train

    seen = spy_on_construction(monkeypatch, lambda env: (env.final_leg_starts, env.e_dis))
    assert rl_train.main(tiny_native_run(tmp_path, 128, "train_env_kwargs={final_leg_starts: 0.5, e_dis: 1.0}")) == 0
    assert seen["native"] == [(0.5, 1.0)]  # the training env
    assert seen["pymunk"] and set(seen["pymunk"]) == {(0.0, None)}  # the validation env

    # Shipped under its own name, beside (not over) the plain algorithm's files; the curriculum is recorded.
    from baselines.rl import ship

    run, dest = tmp_path / "MCAWaypoint-v0__ppo__s3", tmp_path / "checkpoints"
    assert ship.main([str(run), "--dest", str(dest), "--name", "ppo-curriculum"]) == 0
    (info,) = json.loads((dest / "MCAWaypoint-v0__ppo-curriculum.training.json").read_text())
    assert info["method"] == "ppo-curriculum" and info["algorithm"] == "ppo"
    assert info["hyperparameters"]["train_env_kwargs"] == {"final_leg_starts": 0.5, "e_dis": 1.0}
    assert not (dest / "MCAWaypoint-v0__ppo.training.json").exists()
    assert json.loads((dest / run.name / "training.json").read_text())["method"] == "ppo-curriculum"  # its curves' label
    assert "--name ppo-curriculum" in capsys.readouterr().out
    assert ship.main([str(run), "--dest", str(dest), "--name", "a/b"]) == 2


# ------------------------------------------------------------- E_dis schedule
def test_e_dis_schedule_by_hand():
    from baselines.rl.curriculum import EDisSchedule

    s = EDisSchedule.from_mapping({"start": 1.0, "end": 0.4, "until": 0.5})
    assert [s.value(p) for p in (0.0, 0.25, 0.5, 0.9, 1.0)] == pytest.approx([1.0, 0.7, 0.4, 0.4, 0.4])
    assert EDisSchedule.from_mapping({"start": 2.0, "end": 1.0}).value(0.5) == pytest.approx(1.5)  # until 1 by default


@pytest.mark.parametrize(
    "params, message",
    [
        ({"e_dis_schedule": {"start": 1.0}}, "e_dis_schedule must be a mapping"),
        ({"e_dis_schedule": {"start": 1.0, "end": 0.5, "over": 1}}, "e_dis_schedule must be a mapping"),
        ({"e_dis_schedule": {"start": 0.0, "end": 0.5}}, r"e_dis_schedule.start must be in \(0, 10\]"),
        ({"e_dis_schedule": {"start": 1.0, "end": 0.5, "until": 0.0}}, r"e_dis_schedule.until must be in \(0, 1\]"),
        ({"e_dis_schedule": {"start": 1.0, "end": 0.5}, "train_env_kwargs": {"e_dis": 1.0}}, "not both"),
    ],
)
def test_bad_e_dis_schedules_name_the_key(params, message):
    from baselines.rl import config as cfg

    with pytest.raises(cfg.ConfigError, match=message):
        cfg.validate_hyperparams("ppo", {"policy": "MlpPolicy", **params}, "test")


def test_set_e_dis_applies_from_the_next_reset_in_both_envs_and_a_bad_value_changes_nothing():
    single = gym.make("MCAWaypoint-v0", observation_format="flat")
    native = MCAWaypointVectorEnv(num_envs=2)
    for env, e_dis_now in ((single, lambda: single.unwrapped.task.e_dis), (native, lambda: set(native.state.e_dis))):
        env.reset(seed=0)
        env.unwrapped.set_e_dis(1.5)
        assert e_dis_now() in (0.5, {0.5})  # the running episodes keep theirs
        env.reset(seed=1)
        assert e_dis_now() in (1.5, {1.5})
        with pytest.raises(ValueError, match="e_dis must be"):
            env.unwrapped.set_e_dis(-2.0)
        assert env.unwrapped.e_dis == 1.5
        env.unwrapped.set_e_dis(None)
        env.reset(seed=2)
        assert e_dis_now() in (0.5, {0.5})


@pytest.mark.usefixtures("one_torch_thread")
def test_train_lowers_the_training_envs_e_dis_on_schedule_and_validates_at_the_tasks(tmp_path, monkeypatch):
    from baselines.rl import train as rl_train

    set_values: list[float] = []
    original = MCAWaypointVectorEnv.set_e_dis
    monkeypatch.setattr(MCAWaypointVectorEnv, "set_e_dis", lambda self, v: (set_values.append(v), original(self, v))[1])
    built = spy_on_construction(monkeypatch, lambda env: env.e_dis)
    assert rl_train.main(tiny_native_run(tmp_path, 256, "e_dis_schedule={start: 2.0, end: 1.0}")) == 0
    assert set_values == pytest.approx([2.0, 1.5])  # rollouts of 128 steps start at 0 and 128 of 256
    assert built["native"] == [2.0]  # the first episodes already play the schedule's start
    assert set(built["pymunk"]) == {None}  # validation: the layouts' own 0.5 m


def test_a_study_refuses_an_e_dis_schedule():
    from baselines.rl import config as cfg
    from baselines.rl.tune import build_trial

    params = {"policy": "MlpPolicy", "n_envs": 1, "e_dis_schedule": {"start": 1.0, "end": 0.5}}
    with pytest.raises(cfg.ConfigError, match="e_dis_schedule is not supported in a study"):
        build_trial("ppo", "MCAWaypoint-v0", params, 0, 1, "native")
