"""Bit-for-bit regression of whole rollouts: observations, rewards, flags and infos hashed.

The hashes were taken on the code before the hot paths were optimised (cached layouts, reused
static geometry, one geometry pass for the lidar and the obstacle rows); every change to those
paths must leave them as they are. Each rollout mixes random and waypoint-seeking actions,
draws layouts from the seed set, and comes back to layouts already played (the same layout
seed, the same scenario) so that anything kept between episodes is exercised too.

formation_v0 shares the world and the sensors; its rollouts are not pinned here (its
observation layout is still growing), :func:`formation_rollout_hash` serves to compare two
versions of the code by hand, and tests/test_hot_path_equivalence.py checks the shared parts
against their former implementations.
"""

from __future__ import annotations

import hashlib
import math
import struct

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401  (registers the environments)
from mca_gym.envs import formation_v0


def _feed(h: "hashlib._Hash", value) -> None:
    """Feed a value's exact bits (floats as IEEE doubles, arrays with dtype and shape) into ``h``."""
    if isinstance(value, dict):
        h.update(b"{")
        for key in sorted(value):
            h.update(str(key).encode())
            _feed(h, value[key])
        h.update(b"}")
    elif isinstance(value, (list, tuple)):
        h.update(b"[")
        for v in value:
            _feed(h, v)
        h.update(b"]")
    elif isinstance(value, np.ndarray):
        h.update(f"{value.dtype}{value.shape}".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (bool, np.bool_)):
        h.update(b"T" if value else b"F")
    elif isinstance(value, (int, np.integer)):
        h.update(f"i{int(value)}".encode())
    elif isinstance(value, (float, np.floating)):
        h.update(struct.pack("<d", float(value)))
    elif isinstance(value, str) or value is None:
        h.update(f"s{value}".encode())
    else:
        raise TypeError(f"cannot hash {type(value).__name__}")


def _seek(obs, rng: np.random.Generator) -> np.ndarray:
    """Steer toward the current waypoint (or virtual target) with some noise."""
    wp = obs["waypoint"] if "waypoint" in obs else obs["target"]
    steer = math.atan2(float(wp[1]), float(wp[0])) / 0.5
    return np.clip(np.array([0.6, steer]) + 0.3 * rng.normal(size=2), -1.0, 1.0).astype(np.float32)


def waypoint_rollout_hash(env_id: str, steps: int, **kwargs) -> str:
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(7)
    h = hashlib.sha256()
    resets = [dict(seed=3), dict(options={"layout_seed": 11}), {}, dict(options={"layout_seed": 11}), dict(seed=3), {}]
    obs, info = env.reset(**resets[0])
    _feed(h, (obs, info))
    n_reset = 1
    seeking = False
    for t in range(steps):
        if kwargs.get("observation_format") == "flat":
            action = rng.uniform(-1, 1, 2).astype(np.float32)
        else:
            action = _seek(obs, rng) if seeking else rng.uniform(-1, 1, 2).astype(np.float32)
        obs, reward, term, trunc, info = env.step(action)
        _feed(h, (obs, reward, term, trunc, info))
        if term or trunc or t % 150 == 149:  # episodes cut short too: many resets
            opts = resets[n_reset % len(resets)]
            if n_reset % 4 == 3:  # replay the layout just played, as a scenario
                opts = dict(options={"scenario": env.unwrapped.scenario})
            obs, info = env.reset(**opts)
            _feed(h, (obs, info))
            n_reset += 1
            seeking = not seeking
    env.close()
    return h.hexdigest()[:16]


def formation_rollout_hash(steps: int, **kwargs) -> str:
    env = formation_v0.parallel_env(**kwargs)
    rng = np.random.default_rng(5)
    h = hashlib.sha256()
    obs, infos = env.reset(seed=2)
    _feed(h, (obs, infos))
    n_reset = 0
    for t in range(steps):
        if not env.agents or t % 100 == 99:
            n_reset += 1
            obs, infos = env.reset(**([dict(options={"layout_seed": 4}), {}, dict(seed=2)][n_reset % 3]))
            _feed(h, (obs, infos))
        if kwargs.get("observation_format") == "flat":
            actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        else:
            actions = {a: _seek(obs[a], rng) for a in env.agents}
        _feed(h, env.step(actions))
    env.close()
    return h.hexdigest()[:16]


WAYPOINT_CASES = {
    "MCAWaypoint-v0": ("MCAWaypoint-v0", {}, "2fe2461c44fe8067"),
    "MCAWaypoint-v0-flat": ("MCAWaypoint-v0", {"observation_format": "flat"}, "4578bc185dd6e62f"),
    "MCAWaypointDynamic-v0": ("MCAWaypointDynamic-v0", {}, "faa47a322f23a8fa"),
    "MCAWaypointCorridor-v0": ("MCAWaypointCorridor-v0", {}, "aad5841c7d115b7a"),
    "MCAWaypointOpen-v0": ("MCAWaypointOpen-v0", {}, "fe70583c89b7ab38"),
    "MCAWaypoint-v0-sensors": ("MCAWaypoint-v0", {"sensors": {"n_rays": 7, "n_obstacles": 12}}, "a8ea5da8412462ef"),
}


@pytest.mark.parametrize("case", sorted(WAYPOINT_CASES))
def test_waypoint_rollouts_are_unchanged(case):
    env_id, kwargs, expected = WAYPOINT_CASES[case]
    assert waypoint_rollout_hash(env_id, 1200, **kwargs) == expected

