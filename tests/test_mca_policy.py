"""Tests of MCAPolicy (baselines.mca_analytic.policy): observation forms, robustness, moving obstacles."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401  (registers the envs)
from baselines.mca_analytic import MCAPolicy
from baselines.mca_analytic.selection import mca_command


@pytest.fixture(scope="module")
def recorded():
    """Dict observations of two cluttered layouts (obstacles in view, 'avoid' steps included)."""
    env = gym.make("MCAWaypoint-v0")
    policy = MCAPolicy.from_env(env)
    observations, modes = [], set()
    for seed in (1000003, 1000004):
        obs, _ = env.reset(seed=seed, options={"layout_seed": seed})
        for _ in range(150):
            observations.append(obs)
            action, _ = policy.predict(obs)
            modes.add(policy.last_modes[-1])
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    assert {"target", "avoid"} <= modes
    return env.unwrapped.observation_layout, policy, observations


def test_predict_single_batched_dict_and_flat_agree(recorded):
    layout, policy, observations = recorded
    singles = []
    for obs in observations:
        action, state = policy.predict(obs, state="kept")
        assert state == "kept" and action.shape == (2,) and action.dtype == np.float32
        assert len(policy.last_modes) == 1
        np.testing.assert_array_equal(policy.predict(layout.flatten(obs))[0], action)
        singles.append(action)
    singles = np.array(singles)
    assert np.all(np.abs(singles) <= 1.0)
    batch = {k: np.stack([o[k] for o in observations]) for k in observations[0]}
    actions, _ = policy.predict(batch)
    assert actions.shape == (len(observations), 2) and actions.dtype == np.float32
    assert len(policy.last_modes) == len(observations)
    np.testing.assert_array_equal(actions, singles)
    np.testing.assert_array_equal(policy.predict(layout.flatten(batch))[0], singles)
    # a batch of one stays a batch
    assert policy.predict(layout.flatten(batch)[:1])[0].shape == (1, 2)
    with pytest.raises(ValueError):
        policy.predict(np.zeros(layout.size + 1, dtype=np.float32))


def _random_flat_observations(layout, rng: np.random.Generator, n: int) -> np.ndarray:
    """n flat observations drawn in the observation space (vectorized), with singular families:
    e_theta = 0, d = 0, the waypoint behind the vehicle, obstacle centres at the vehicle, zero
    semi-axes and doubled angles, the boundary values of the space; and moving obstacles."""
    sl, k = layout.slices, layout.n_obstacles
    low, high = layout.clip_low_high()
    obs = np.zeros((n, layout.size))
    obs[:, sl["ego"]] = rng.uniform(low[sl["ego"]], high[sl["ego"]], (n, 2))
    for key in ("waypoint", "next_waypoint"):
        angle = rng.uniform(-4.0, 4.0, n)
        dist = np.where(rng.random(n) < 0.8, rng.uniform(0.0, 25.0, n), rng.uniform(0.0, 500.0, n))
        bearing = rng.uniform(-np.pi, np.pi, n)
        obs[:, sl[key]] = np.column_stack(
            [dist * np.cos(bearing), dist * np.sin(bearing), np.cos(angle), np.sin(angle),
             rng.choice([0.0, 1.5, 2.0], n)]
        )
    obs[:, sl["is_final"]] = rng.integers(0, 2, (n, 1))
    doubled = rng.uniform(-4.0, 4.0, n * k)  # 2 (Omega - theta)
    rows = np.column_stack(
        [
            rng.uniform(-25.0, 25.0, (n * k, 2)),
            np.cos(doubled),
            np.sin(doubled),
            rng.uniform(0.0, 3.0, (n * k, 2)),
            np.where(rng.random((n * k, 1)) < 0.5, 0.0, rng.uniform(-1.0, 1.0, (n * k, 2))),
        ]
    ).reshape(n, k, 8)
    obs[:, sl["obstacles"]] = rows.reshape(n, 8 * k)
    obs[:, sl["obstacle_mask"]] = (rng.random((n, k)) < 0.7).astype(float)
    obs[:, sl["lidar"]] = rng.uniform(0.0, layout.max_range, (n, layout.n_rays))
    m = n // 10
    wp, ob = sl["waypoint"].start, sl["obstacles"].start
    obs[:m, wp + 2 : wp + 4] = (1.0, 0.0)  # e_theta = 0 (theta_T = theta)
    obs[:m, wp + 1] = 0.0  # ... and on the heading line: e_RT = 0 too
    obs[m : 2 * m, wp : wp + 2] = 0.0  # d = 0
    obs[2 * m : 3 * m, wp] = -np.abs(obs[2 * m : 3 * m, wp]) - 0.1  # waypoint behind
    obs[2 * m : 3 * m, wp + 2] = -1.0  # ... and pointing back
    obs[2 * m : 3 * m, wp + 3] = 0.0
    obs[3 * m : 4 * m, ob : ob + 2] = 0.0  # first obstacle centred on the vehicle
    obs[3 * m : 4 * m, layout.slices["obstacle_mask"].start] = 1.0
    obs[4 * m : 5 * m, ob + 2 : ob + 6] = 0.0  # zero doubled angle and semi-axes
    obs[5 * m : 6 * m] = np.where(rng.random((m, layout.size)) < 0.5, low, high)  # the space's corners
    obs[6 * m : 7 * m, sl["ego"]] = 0.0  # at rest, wheels straight
    return np.clip(obs, low, high).astype(np.float32)


def test_predict_is_finite_for_100000_random_and_singular_observations(recorded):
    layout, policy, _ = recorded
    rng = np.random.default_rng(2024)
    obs = _random_flat_observations(layout, rng, 100_000)
    assert layout.flat_space().contains(obs[0]) and layout.flat_space().contains(obs[-1])
    modes = set()
    for chunk in np.array_split(obs, 10):
        actions, _ = policy.predict(chunk)
        assert actions.shape == (len(chunk), 2)
        assert np.all(np.isfinite(actions)) and np.all(np.abs(actions) <= 1.0)
        modes |= set(policy.last_modes)
    assert modes == {"target", "avoid", "recover"}


CROSSING = {
    # the car starts for a final target 30 m ahead; an obstacle 5 m to the right of the way,
    # 15 m ahead, crosses it at 0.5 m/s and reaches it about when the car does
    "start": [0.0, 0.0, 0.0],
    "waypoints": [[30.0, 0.0]],
    "obstacles": [{"center": [15.0, -5.0], "axes": [0.8, 0.6], "angle": 0.3, "velocity": [0.0, 0.5]}],
    "time_limit": 60.0,
}


def _episode(env, policy, options=None):
    obs, info = env.reset(seed=0, options=options)
    actions, least = [], math.inf
    while True:
        action, _ = policy.predict(obs)
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        least = min(least, info["clearance"])
        if terminated or truncated:
            return info, least, np.array(actions)


def test_a_moving_obstacle_crossing_ahead_is_avoided_where_the_static_controller_collides():
    env = gym.make("MCAWaypoint-v0", scenario=CROSSING)
    info, _, _ = _episode(env, MCAPolicy.from_env(env, use_velocities=False))
    assert info["collision"] and not info["is_success"]  # the paper's static view: hit from the side
    info, least, _ = _episode(env, MCAPolicy.from_env(env))
    assert info["is_success"] and not info["collision"]
    assert least > 0.5


def test_static_behaviour_is_unchanged_when_velocities_are_zero():
    env = gym.make("MCAWaypoint-v0")
    with_velocities, without = MCAPolicy.from_env(env), MCAPolicy.from_env(env, use_velocities=False)
    for seed in (1000038, 1000057):  # the observations carry all-zero velocity columns
        info_a, _, actions_a = _episode(env, with_velocities, {"layout_seed": seed})
        info_b, _, actions_b = _episode(env, without, {"layout_seed": seed})
        np.testing.assert_array_equal(actions_a, actions_b)
        assert info_a["is_success"] and info_b["is_success"]


def test_policy_passes_the_velocity_columns_in_the_ego_frame():
    """The observation's obstacle row (x, y, cos 2 Omega, sin 2 Omega, a, b, vx, vy) reaches
    mca_command as (x, y, a, b, Omega) and (vx, vy)."""
    env = gym.make("MCAWaypoint-v0", scenario=CROSSING)
    layout, params = env.unwrapped.observation_layout, env.unwrapped.vehicle_params
    policy = MCAPolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    row = obs["obstacles"][0].astype(float)
    assert row[6:8] == pytest.approx([0.0, 0.5], abs=1e-6)  # the start heads along world x
    omega = 0.5 * math.atan2(row[3], row[2])
    assert omega == pytest.approx(0.3, abs=1e-6)
    expected = mca_command(
        float(obs["ego"][0]), float(obs["ego"][1]),
        (float(obs["waypoint"][0]), float(obs["waypoint"][1]), math.atan2(obs["waypoint"][3], obs["waypoint"][2]),
         float(obs["waypoint"][4])),
        [(row[0], row[1], row[4], row[5], omega)], params, policy.config, obstacle_velocities=[(row[6], row[7])],
    )
    action, _ = policy.predict(obs)
    v = min(max(expected[0], params.v_min), params.v_max)
    a_speed = 2.0 * (v - params.v_min) / (params.v_max - params.v_min) - 1.0
    assert action == pytest.approx([a_speed, expected[1] / params.gamma_max], abs=1e-6)
    assert layout.n_obstacles == len(obs["obstacle_mask"])


def test_reference_does_not_weave_on_validation_layouts():
    """Regression guard of the smooth reference (not the benchmark): on 4 validation layouts of
    MCAWaypoint-v0 the MCA succeeds, and at most 10% of its steps are at the steering-rate limit
    (27% with the paper's gains and the distance term as printed)."""
    from baselines.mca_analytic.quality import run_suite
    from mca_gym.scenarios.generator import suite_seeds

    result = run_suite("MCAWaypoint-v0", suite_seeds("validation")[:4])
    assert result["success_rate"] == 1.0 and result["collisions"] == 0
    assert result["steering_at_limit_frac"] <= 0.10
    assert result["steering_rate_rms_iqm"] < 0.4
