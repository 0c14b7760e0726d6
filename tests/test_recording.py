"""EpisodeTrace, trace_from_steps and the RecordEpisode wrapper on a tiny dummy env."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from mca_gym.evaluation.recording import EpisodeTrace, RecordEpisode, trace_from_steps

DT = 0.1


class DummyCarEnv(gym.Env):
    """Drives +x at the commanded speed a[0] m/s; a waypoint every 0.3 m; emits the env info keys."""

    metadata: dict = {"render_modes": []}

    def __init__(self, max_steps: int = 5, success_at: int | None = None, formation: bool = False):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
        self.max_steps = max_steps
        self.success_at = success_at
        self.formation = formation
        self._pose = np.zeros(3)  # mutated in place: the recorder must copy

    def _info(self) -> dict:
        x = self._pose[0]
        wp = self._waypoint()
        return {
            "time": self._k * DT,
            "pose": self._pose,
            "speed": self._v,
            "steering": 0.1 * self._k,
            "waypoint_index": wp,
            "target": np.array([0.3 * (wp + 1), 0.0, 0.0, 1.0]),
            "clearance": 5.0 - x,
        }

    def _waypoint(self) -> int:
        return int(np.floor(self._pose[0] / 0.3 + 1e-9))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._k, self._v = 0, 0.0
        self._pose[:] = 0.0
        return self._pose.copy(), self._info()

    def step(self, action):
        old_wp = self._waypoint()
        self._k += 1
        self._v = float(action[0])
        self._pose[0] += self._v * DT
        info = self._info()
        success = self.success_at is not None and self._k >= self.success_at
        info.update(
            collision=False,
            is_success=success,
            cost=0.5 if info["clearance"] < 4.9 else 0.0,
            reward_terms={"progress": 1.0, "time": -0.1},
        )
        if info["waypoint_index"] != old_wp:
            info["switch_error"] = (0.01 * self._k, -0.02)
        if self.formation:
            info["formation_error"] = 0.1 * self._k
        return self._pose.copy(), 1.0, success, self._k >= self.max_steps, info


def run_episode(env: RecordEpisode, actions) -> None:
    env.reset(seed=0)
    for a in actions:
        _, _, terminated, truncated, _ = env.step(np.asarray(a))
        if terminated or truncated:
            break


def test_wrapper_records_reset_row_steps_and_switches():
    env = RecordEpisode(DummyCarEnv(max_steps=5))
    assert env.trace is None
    actions = [[1.0, 0.0], [1.0, 0.5], [1.0, -0.5], [1.0, 0.0], [1.0, 0.25]]
    env.reset(seed=0)
    for a in actions[:-1]:
        env.step(np.asarray(a))
    assert env.last_trace is None  # not before the episode ends
    assert env.partial_trace().num_steps == 4
    env.step(np.asarray(actions[-1]))
    tr = env.trace
    assert tr is env.last_trace
    assert tr.num_steps == 5
    assert tr.time == pytest.approx(np.arange(6) * DT)
    assert tr.x == pytest.approx(np.arange(6) * 0.1)  # row 0 is the reset pose, not aliased
    assert tr.speed == pytest.approx([0.0, 1, 1, 1, 1, 1])
    assert tr.steering == pytest.approx(0.1 * np.arange(6))
    assert tr.action == pytest.approx(np.asarray(actions))
    assert tr.target[0] == pytest.approx([0.3, 0.0, 0.0, 1.0])
    assert tr.clearance == pytest.approx(5.0 - np.arange(6) * 0.1)
    # x reaches the waypoint spacing 0.3 m at step 3; x ends at 0.5: one switch
    assert tr.waypoint_index.tolist() == [0, 0, 0, 1, 1, 1]
    assert tr.switch_steps.tolist() == [3]
    np.testing.assert_allclose(tr.switch_errors, [[0.03, -0.02]])
    assert tr.cost == pytest.approx([0.0, 0.5, 0.5, 0.5, 0.5])  # clearance < 4.9 from step 2
    assert tr.reward_sum == pytest.approx(5.0)
    assert tr.reward_terms == pytest.approx({"progress": 5.0, "time": -0.5})
    assert tr.truncated and not tr.terminated and not tr.success
    assert tr.formation_error is None
    with pytest.raises(ValueError):
        tr.x[0] = 1.0  # read-only


def test_wrapper_success_new_episode_and_keep_traces():
    env = RecordEpisode(DummyCarEnv(max_steps=50, success_at=3, formation=True), keep_traces=True)
    run_episode(env, [[0.5, 0.0]] * 10)
    first = env.trace
    assert first.num_steps == 3 and first.terminated and first.success
    assert first.formation_error == pytest.approx([0.1, 0.2, 0.3])
    # an episode cut by reset() is dropped; the next finished one replaces last_trace
    env.reset()
    env.step(np.array([1.0, 0.0]))
    run_episode(env, [[1.0, 0.0]] * 10)
    assert env.trace is not first and env.trace.num_steps == 3
    assert len(env.traces) == 2
    with pytest.raises(RuntimeError):
        RecordEpisode(DummyCarEnv()).step(np.zeros(2))


def test_trace_json_round_trip_is_strict_json():
    env = RecordEpisode(DummyCarEnv(max_steps=4, formation=True))
    run_episode(env, [[1.0, 0.1]] * 4)
    tr = env.trace
    data = tr.to_dict()
    text = json.dumps(data, allow_nan=False)
    back = EpisodeTrace.from_dict(json.loads(text))
    for name in ("time", "x", "y", "theta", "speed", "steering", "target", "clearance", "action",
                 "reward", "cost", "switch_errors", "formation_error"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
    assert back.waypoint_index.tolist() == tr.waypoint_index.tolist()
    assert back.collision.tolist() == tr.collision.tolist()
    assert (back.success, back.terminated, back.truncated) == (tr.success, tr.terminated, tr.truncated)
    assert back.reward_terms == tr.reward_terms
    # non-finite values survive as strings
    odd = EpisodeTrace.from_dict({**data, "clearance": ["Infinity", 1.0, "NaN", -1.0, 0.0]})
    assert np.isinf(odd.clearance[0]) and np.isnan(odd.clearance[2])
    assert json.loads(json.dumps(odd.to_dict(), allow_nan=False))["clearance"][:3] == ["Infinity", 1.0, "NaN"]


def test_trace_from_steps_without_env_and_validation():
    reset = {"time": 0.0, "pose": [0, 0, 0], "speed": 0.0, "steering": 0.0,
             "target": [1, 0, 0, 1], "clearance": 2.0}
    step = {**reset, "time": 0.1, "pose": [0.1, 0, 0], "waypoint_index": 0, "cost": 0.0,
            "collision": True, "is_success": False, "formation_error": 0.2}
    tr = trace_from_steps(reset, [[0.0, 0.0]], [step], [2.0], truncated=True)
    assert tr.num_steps == 1 and tr.collision.tolist() == [True]
    assert tr.formation_error == pytest.approx([0.2]) and tr.reward_sum == 2.0
    assert tr.switch_errors.shape == (0, 2)
    with pytest.raises(KeyError, match="clearance"):
        trace_from_steps({k: v for k, v in reset.items() if k != "clearance"}, [], [])
    with pytest.raises(ValueError, match="formation_error"):
        no_fe = {k: v for k, v in step.items() if k != "formation_error"}
        trace_from_steps(reset, [[0, 0], [0, 0]], [step, no_fe])
    with pytest.raises(ValueError, match="rows"):
        EpisodeTrace(time=[0.0, 0.1], x=[0, 0], y=[0, 0], theta=[0, 0], speed=[0, 0], steering=[0],
                     target=np.zeros((2, 4)), clearance=[1, 1], waypoint_index=[0, 0],
                     action=np.zeros((1, 2)), reward=[0], cost=[0], collision=[False])
