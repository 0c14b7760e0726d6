"""baselines.rl.diagnose: the collision profile of a trace, worked by hand, and the played report."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import torch

from baselines.rl.diagnose import (
    _RecordingSource,
    below_full_share,
    collision_profile,
    contact_geometry,
    critic_speed_preference,
    diagnose,
    main,
    outcome,
    read_replay_buffer,
    replay_speed_risk,
    speed_profile,
)
from mca_gym.evaluation.recording import EpisodeTrace

SPEED_COMMANDS = [1.0] * 10 + [0.5, 1.0, 1.2, -0.5, 1.0, 1.0, 0.995, 0.2, 1.0, 1.0]


def _trace(commands=SPEED_COMMANDS, contact_steps=(17, 18), success=False, speed=None) -> EpisodeTrace:
    n = len(commands)
    rows = np.zeros(n + 1)
    speed = np.linspace(0.0, 2.0, n + 1) if speed is None else np.asarray(speed, dtype=float)
    collision = np.zeros(n, dtype=bool)
    collision[list(contact_steps)] = True
    return EpisodeTrace(
        time=0.1 * np.arange(n + 1), x=rows, y=rows, theta=rows, speed=speed, steering=rows,
        target=np.zeros((n + 1, 4)), clearance=np.ones(n + 1), waypoint_index=np.zeros(n + 1, dtype=int),
        action=np.column_stack([commands, np.zeros(n)]), reward=np.zeros(n), cost=np.zeros(n),
        collision=collision, success=success, terminated=bool(contact_steps or success),
    )


def test_collision_profile_by_hand():
    profile = collision_profile(_trace(), window=5)
    # steps 13..17: -0.5, 1.0, 1.0, 0.995, 0.2 -> mean 2.695 / 5; three at >= 0.99
    assert profile["step"] == 17
    assert profile["speed_mps"] == pytest.approx(17 * 2.0 / 20)
    assert profile["mean_command"] == pytest.approx(0.539)
    assert profile["full_share"] == pytest.approx(0.6)


def test_collision_profile_window_shortened_at_the_start_and_none_without_contact():
    profile = collision_profile(_trace(contact_steps=(2,)), window=15)
    assert profile["step"] == 2 and profile["mean_command"] == pytest.approx(1.0) and profile["full_share"] == 1.0
    assert collision_profile(_trace(contact_steps=())) is None


def test_below_full_share_and_outcome_by_hand():
    # below 0.99 after clipping: 0.5, -0.5, 0.2 (1.2 clips to 1.0) -> 3 of 20
    assert below_full_share([_trace()]) == pytest.approx(0.15)
    assert below_full_share([_trace(), _trace(commands=[0.0] * 20)]) == pytest.approx(23 / 40)
    assert outcome(_trace()) == "collision"
    assert outcome(_trace(contact_steps=(), success=True)) == "success"
    assert outcome(_trace(contact_steps=())) == "timeout"


@pytest.mark.parametrize("window", [0, -3, 2.5, True])
def test_bad_window_is_one_clear_error(window):
    with pytest.raises(ValueError, match="window must be a positive integer"):
        collision_profile(_trace(), window=window)


def test_formation_env_is_refused():
    with pytest.raises(ValueError, match="env must be an MCAWaypoint id"):
        diagnose("formation_v0", "mca", [1000000])


def test_reference_report_on_one_validation_layout():
    report = diagnose("MCAWaypoint-v0", "mca", [1000000], window=10)
    assert report["outcomes"] == {"success": 1, "collision": 0, "timeout": 0}
    assert report["collisions"] == [] and report["action_std"] is None
    assert 0.0 < report["below_full_share"] < 1.0  # the MCA brakes into each waypoint
    assert 1.0 < report["speed"]["mean_speed_mps"] < 2.0 and report["speed"]["stopped_share"] < 0.05
    assert list(report["speed"]["by_outcome"]) == ["success"] and report["critic_speed_preference"] is None


def test_speed_profile_by_hand():
    # the states acted in are speed[:-1]: 0.0, 0.05, 1.0, 2.0 (mean 0.7625, two below 0.1 m/s) and
    # 0.5, 0.5 (mean 0.5, none stopped); together 4.05 / 6 and 2 of 6 stopped
    crawl = _trace(commands=[0.0] * 4, contact_steps=(3,), speed=[0.0, 0.05, 1.0, 2.0, 9.0])
    done = _trace(commands=[1.0] * 2, contact_steps=(), success=True, speed=[0.5, 0.5, 9.0])
    profile = speed_profile([crawl, done])
    assert profile["mean_speed_mps"] == pytest.approx(4.05 / 6) and profile["stopped_share"] == pytest.approx(2 / 6)
    assert profile["by_outcome"]["collision"] == {"episodes": 1, "mean_speed_mps": pytest.approx(0.7625), "stopped_share": 0.5}
    assert profile["by_outcome"]["success"] == {"episodes": 1, "mean_speed_mps": pytest.approx(0.5), "stopped_share": 0.0}
    assert "timeout" not in profile["by_outcome"]


class _StubCritic(torch.nn.Module):
    """Two heads: Q = -(a_speed - s_0)^2 and Q + 1, so the minimum is Q."""

    def forward(self, obs, actions):
        q = -((actions[:, :1] - obs[:, :1]) ** 2)
        return q + 1.0, q


class _StubModel:
    """An off-policy-shaped model whose actor always commands speed 0.5, steering 0.1."""

    def __init__(self):
        self.policy = SimpleNamespace(critic=_StubCritic(), actor=object(), scale_action=lambda a: a)

    def predict(self, obs, deterministic=False):
        return np.tile([0.5, 0.1], (len(obs), 1)), None


def test_critic_speed_preference_by_hand():
    # s_0 = -1: Q(a*) = -2.25; on the grid (-1, 0, 1): 0, -1, -4 -> gaps +2.25, +1.25, -1.75, best -1
    # s_0 = +1: Q(a*) = -0.25; on the grid: -4, -1, 0 -> gaps -3.75, -0.75, +0.25, best +1
    obs = np.array([[-1.0, 7.0], [1.0, 7.0]])
    for chunk in (4096, 1):
        probe = critic_speed_preference(_StubModel(), obs, grid=(-1.0, 0.0, 1.0), chunk=chunk)
        assert probe["states"] == 2 and probe["grid"] == [-1.0, 0.0, 1.0]
        assert probe["mean_gap"] == pytest.approx([-0.75, 0.25, -0.75])
        assert probe["argmax_share"] == pytest.approx([0.5, 0.0, 0.5])
        assert probe["actor_mean_command"] == pytest.approx(0.5) and probe["actor_braking_share"] == 0.0
        assert probe["median_q"] == pytest.approx(-1.25)


@pytest.mark.parametrize(
    "model, obs, grid, match",
    [
        (SimpleNamespace(policy=SimpleNamespace(actor=object())), np.zeros((2, 2)), (0.0,), "model must be an off-policy"),
        (_StubModel(), np.zeros((0, 2)), (0.0,), "observations must be a non-empty"),
        (_StubModel(), np.zeros(3), (0.0,), "observations must be a non-empty"),
        (_StubModel(), np.zeros((2, 2)), (0.0, 1.5), "grid must be speed commands"),
        (_StubModel(), np.zeros((2, 2)), (), "grid must be speed commands"),
    ],
)
def test_critic_speed_preference_bad_input_is_one_clear_error(model, obs, grid, match):
    with pytest.raises(ValueError, match=match):
        critic_speed_preference(model, obs, grid=grid)


def test_recording_source_keeps_the_observation_the_model_reads():
    calls = []

    class Policy:
        vecnormalize = SimpleNamespace(normalize_obs=lambda o: 2.0 * np.asarray(o))

        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            calls.append(np.asarray(observation))
            return np.zeros(2), None

    source = _RecordingSource(SimpleNamespace(build=lambda env: Policy(), observation_format="flat"))
    policy = source.build(env=None)
    policy.predict(np.array([1.0, 3.0]), deterministic=True)
    assert source.observation_format == "flat"  # everything else is the wrapped source's
    np.testing.assert_allclose(source.observations[0], [2.0, 6.0])  # normalized, as the model sees it
    np.testing.assert_allclose(calls[0], [1.0, 3.0])  # the policy still gets the raw one


def test_shipped_sac_report_probes_its_critic():
    """Every state of the episode is probed, as the model reads it (the run's VecNormalize applied)."""
    from mca_gym.leaderboard.runners import waypoint_episode
    from mca_gym.leaderboard.specs import parse_spec, policy_source

    spec = "sb3:sac:baselines/rl/checkpoints/MCAWaypoint-v0__sac__s1/model.zip"
    report = diagnose("MCAWaypoint-v0", spec, [1000000])
    with waypoint_episode("MCAWaypoint-v0", policy_source(parse_spec(spec, "baselines.mca_analytic:MCAPolicy")), 1000000) as env:
        steps = len(env.trace.action)
    probe = report["critic_speed_preference"]
    assert probe["states"] == steps and len(probe["mean_gap"]) == len(probe["grid"]) == 9
    assert sum(probe["argmax_share"]) == pytest.approx(1.0) and all(math.isfinite(g) for g in probe["mean_gap"])
    assert -1.0 <= probe["actor_mean_command"] <= 1.0


def test_shipped_ppo_navigation_seed_1_hits_at_full_speed(tmp_path):
    """The README's finding: the from-scratch PPO drives into the obstacle with the command at +1."""
    spec = "sb3:ppo:baselines/rl/checkpoints/MCAWaypoint-v0__ppo-navigation__s1/model.zip"
    report = diagnose("MCAWaypoint-v0", spec, [1000031])
    assert report["outcomes"]["collision"] == 1
    (hit,) = report["collisions"]
    assert hit["speed_mps"] == pytest.approx(2.0, abs=0.01) and hit["full_share"] == 1.0
    contact = hit["contact"]  # the ellipse it saw (the observation's nearest row), almost straight ahead (-6 deg)
    assert contact["kind"] == "ellipse" and contact["rank"] == 0 and -0.1 < contact["gap_m"] <= 0.0
    assert abs(contact["bearing_deg"]) < 20.0 and not contact["side"] and report["side_contacts"] == 0
    assert len(report["action_std"]) == 2 and min(report["action_std"]) > 1.0  # the unbounded std grew past 1
    out = tmp_path / "report.json"
    assert main(["--policy", "mca", "--episodes", "1", "--out", str(out)]) == 0
    assert '"success": 1' in out.read_text()


def test_shipped_ppo_navigation_seed_2_cuts_a_corner():
    """The README's finding: a side contact with the waypoint on the obstacle's side (validation layout 1000050)."""
    spec = "sb3:ppo:baselines/rl/checkpoints/MCAWaypoint-v0__ppo-navigation__s2/model.zip"
    report = diagnose("MCAWaypoint-v0", spec, [1000050])
    (hit,) = report["collisions"]
    contact = hit["contact"]
    assert contact["kind"] == "ellipse" and contact["rank"] == 0
    assert contact["side"] and contact["waypoint_same_side"] and report["cut_corners"] == 1
    assert -100.0 < contact["bearing_deg"] < -60.0 and 8.0 < contact["waypoint_distance_m"] < 12.0


def _stub_env(x, y, theta, obstacles, walls=(), target=(0.0, 20.0), n_obstacles=5, radius=1.2):
    """An env-shaped namespace: ``obstacles`` are (cx, cy, a, b, Omega) in the world frame."""
    rows = np.array([[0.0, 0.0, a, b] for (_, _, a, b, _) in obstacles]).reshape(-1, 4)
    world = SimpleNamespace(
        vehicles=[SimpleNamespace(x=x, y=y, theta=theta)],
        n_obstacles=len(obstacles),
        obstacle_centers=np.array([(cx, cy) for (cx, cy, *_) in obstacles]).reshape(-1, 2),
        obstacle_rows=rows,
        obstacle_angles=np.array([o[4] for o in obstacles]),
        obstacle_max_axis=rows[:, 2:4].max(axis=1) if len(obstacles) else np.empty(0),
        walls=np.array(walls, dtype=float).reshape(-1, 2, 2),
    )
    u = SimpleNamespace(
        world=world, task=SimpleNamespace(target=lambda: (*target, 0.0, 0.0)),
        sensor_config=SimpleNamespace(n_obstacles=n_obstacles), vehicle_params=SimpleNamespace(radius=radius),
    )
    return SimpleNamespace(unwrapped=u)


def test_contact_geometry_of_a_cut_corner_by_hand():
    # heading +y (theta = pi/2); a 2 x 1 ellipse lying along x, centred 3 m to the left (-x):
    # its nearest point is the vertex (-1, 0), 1 m away, 90 deg to the left; the waypoint (-5, 10)
    # is left of the heading too: a cut corner, 0.2 m inside the 1.2 m bounding circle
    env = _stub_env(0.0, 0.0, math.pi / 2, [(-3.0, 0.0, 2.0, 1.0, 0.0)], target=(-5.0, 10.0))
    g = contact_geometry(env)
    assert g["kind"] == "ellipse" and g["rank"] == 0
    assert g["gap_m"] == pytest.approx(1.0 - 1.2)
    assert g["bearing_deg"] == pytest.approx(90.0)
    assert g["waypoint_bearing_deg"] == pytest.approx(math.degrees(math.atan2(5.0, 10.0)))
    assert g["waypoint_distance_m"] == pytest.approx(math.hypot(5.0, 10.0))
    assert g["side"] and g["waypoint_same_side"]


def test_contact_geometry_ranks_as_the_sensor_and_finds_walls_by_hand():
    # heading +x. H: a 0.4 m circle centred 1.4 m to the right, its boundary 1.0 m away (the
    # nearest), sensor score 1.4 - 0.4 = 1.0. B: a 5 x 0.5 ellipse lying along x centred 5.8 m to
    # the left, its co-vertex 5.3 m away, score 5.8 - 5 = 0.8. The sensor ranks by score, so with
    # two rows H is row 1 and with one row it is not observed.
    hidden, long = (0.0, -1.4, 0.4, 0.4, 0.0), (0.0, 5.8, 5.0, 0.5, 0.0)
    g = contact_geometry(_stub_env(0.0, 0.0, 0.0, [hidden, long], n_obstacles=2))
    assert g["kind"] == "ellipse" and g["rank"] == 1
    assert g["gap_m"] == pytest.approx(1.0 - 1.2) and g["bearing_deg"] == pytest.approx(-90.0)
    assert g["side"] and not g["waypoint_same_side"]  # the waypoint (0, 20) lies to the left
    assert contact_geometry(_stub_env(0.0, 0.0, 0.0, [hidden, long], n_obstacles=1))["rank"] is None
    # a wall segment 0.9 m ahead, nearer than the ellipse: a head-on contact
    g = contact_geometry(_stub_env(0.0, 0.0, 0.0, [hidden], walls=[((0.9, -5.0), (0.9, 5.0))]))
    assert g["kind"] == "wall" and g["rank"] is None
    assert g["gap_m"] == pytest.approx(0.9 - 1.2) and g["bearing_deg"] == pytest.approx(0.0) and not g["side"]


def test_replay_speed_risk_by_hand():
    # two episodes: t 0-3 ends in a collision at t 3 (done, no timeout, reward -50); t 4-6 ends in a
    # success at t 6 (reward +10); t 7-8 have no end yet. Horizon 3: t 1, 2, 3 are followed by the
    # collision (3 - t < 3), t 0 is not (3 steps before it).
    speeds = [0.05, 0.05, 2.0, 2.0, 0.05, 2.0, 2.0, 2.0, 0.05]
    rewards = [0, 0, 0, -50.0, 0, 0, 10.0, 0, 0]
    dones = [0, 0, 0, 1, 0, 0, 1, 0, 0]
    risk = replay_speed_risk(speeds, rewards, dones, np.zeros(9), horizon=3, bands=(0.0, 0.1, 5.0))
    assert risk["transitions"] == 9 and risk["collisions"] == 1 and risk["horizon"] == 3
    stopped, moving = risk["bands"]
    assert stopped == {"low": 0.0, "high": 0.1, "share": pytest.approx(4 / 9), "collision_soon": pytest.approx(1 / 4)}
    assert moving["share"] == pytest.approx(5 / 9) and moving["collision_soon"] == pytest.approx(2 / 5)
    # a truncation with a negative reward is not a collision
    assert replay_speed_risk(speeds, rewards, dones, [0, 0, 0, 1, 0, 0, 0, 0, 0], horizon=3)["collisions"] == 0
    empty = replay_speed_risk(speeds, rewards, dones, np.zeros(9), bands=(3.0, 4.0))["bands"][0]
    assert empty["share"] == 0.0 and math.isnan(empty["collision_soon"])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"speeds": [1.0, 2.0]}, "must be non-empty and of one length"),
        ({"speeds": [], "rewards": [], "dones": [], "timeouts": []}, "must be non-empty and of one length"),
        ({"horizon": 0}, "horizon must be a positive integer"),
        ({"horizon": 2.5}, "horizon must be a positive integer"),
        ({"bands": (1.0,)}, "bands must be at least two increasing"),
        ({"bands": (0.0, 1.0, 1.0)}, "bands must be at least two increasing"),
    ],
)
def test_replay_speed_risk_bad_input_is_one_clear_error(kwargs, match):
    args = {"speeds": [1.0], "rewards": [0.0], "dones": [0.0], "timeouts": [0.0], **kwargs}
    with pytest.raises(ValueError, match=match):
        replay_speed_risk(**args)


def test_read_replay_buffer_puts_a_wrapped_ring_oldest_first(tmp_path):
    import pickle

    from gymnasium import spaces
    from stable_baselines3.common.buffers import ReplayBuffer

    obs_space = spaces.Box(-10.0, 10.0, (3,), np.float32)
    buffer = ReplayBuffer(4, obs_space, spaces.Box(-1.0, 1.0, (2,), np.float32), device="cpu", n_envs=1)
    for k in range(6):  # 6 adds into 4 slots: the buffer keeps k = 2..5, and pos wraps to 2
        obs = np.array([[float(k), 0.0, 0.0]], dtype=np.float32)
        buffer.add(obs, obs, np.zeros((1, 2)), np.array([-k]), np.array([k == 5]), [{"TimeLimit.truncated": False}])
    path = tmp_path / "replay_buffer.pkl"
    path.write_bytes(pickle.dumps(buffer))
    data = read_replay_buffer(path)
    np.testing.assert_array_equal(data["speeds"], [2.0, 3.0, 4.0, 5.0])
    np.testing.assert_array_equal(data["rewards"], [-2.0, -3.0, -4.0, -5.0])
    np.testing.assert_array_equal(data["dones"], [0.0, 0.0, 0.0, 1.0])
    two = ReplayBuffer(4, obs_space, spaces.Box(-1.0, 1.0, (2,), np.float32), device="cpu", n_envs=2)
    path.write_bytes(pickle.dumps(two))
    with pytest.raises(ValueError, match="must be of one env"):
        read_replay_buffer(path)
    out = tmp_path / "risk.json"
    one = tmp_path / "one.pkl"
    one.write_bytes(pickle.dumps(buffer))
    assert main(["--replay-buffer", str(one), "--out", str(out)]) == 0  # no --policy needed
    assert '"collisions": 1' in out.read_text()


def test_cli_needs_a_policy_or_a_replay_buffer(capsys):
    with pytest.raises(SystemExit):
        main([])
    assert "give at least one --policy or --replay-buffer" in capsys.readouterr().err
