"""Copying an environment: deepcopy, pickle and cloudpickle, before and after render().

Vector-env libraries and RLlib copy or pickle environments; the pygame renderer (a module and a
Surface) cannot be pickled, so it is left out of the copied state and rebuilt on the next
``render()``. The copy must then step exactly as the original does.
"""

from __future__ import annotations

import copy
import pickle

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401  (registers the environments)
from mca_gym.envs import formation_v0

COPIERS = {
    "deepcopy": copy.deepcopy,
    "pickle": lambda env: pickle.loads(pickle.dumps(env)),
    "cloudpickle": lambda env: cloudpickle.loads(cloudpickle.dumps(env)),
}


def _waypoint_env():
    env = gym.make("MCAWaypoint-v0", render_mode="rgb_array")
    env.reset(seed=3)
    return env


def _step_waypoint(env, n: int = 15):
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append((obs, reward, terminated, truncated, info["pose"]))
    return out


def _formation_env():
    env = formation_v0.parallel_env(render_mode="rgb_array")
    env.reset(seed=3)
    return env


def _step_formation(env, n: int = 15):
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        out.append((obs, rewards, terms, truncs, {a: infos[a]["pose"] for a in infos}))
    return out


def _assert_same(a, b) -> None:
    """Exact (bitwise) equality of nested tuples / dicts / arrays / numbers."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


CASES = {"waypoint": (_waypoint_env, _step_waypoint), "formation": (_formation_env, _step_formation)}


@pytest.mark.parametrize("kind", sorted(CASES))
@pytest.mark.parametrize("how", sorted(COPIERS))
@pytest.mark.parametrize("rendered", [False, True], ids=["before_render", "after_render"])
def test_copy_steps_like_the_original(kind: str, how: str, rendered: bool) -> None:
    make, run = CASES[kind]
    env = make()
    run(env, 5)
    if rendered:
        frame = env.render()
        assert frame.shape[2] == 3
    twin = COPIERS[how](env)
    _assert_same(run(env), run(twin))
    # the copy renders again (its renderer is rebuilt lazily) and draws what the original draws
    np.testing.assert_array_equal(twin.render(), env.render())
    env.close()
    twin.close()


def test_aec_formation_env_pickles_after_render() -> None:
    env = formation_v0.env(render_mode="rgb_array")
    env.reset(seed=1)
    env.render()
    twin = pickle.loads(pickle.dumps(env))
    for agent in env.agent_iter(6):
        action = np.array([0.5, 0.1], dtype=np.float32)
        env.step(action)
        twin.step(action)
        _assert_same(env.last()[:4], twin.last()[:4])
    env.close()
