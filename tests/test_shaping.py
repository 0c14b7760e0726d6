"""Potential-based shaping of the final approach (baselines/rl/shaping.py)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

import mca_gym  # noqa: F401
from baselines.mca_analytic.policy import MCAPolicy
from baselines.rl import config as cfg
from baselines.rl.shaping import (
    IS_FINAL,
    WAYPOINT_XY,
    ApproachShaping,
    ApproachShapingConfig,
    BestProgressOnFinalLeg,
    approach_potential,
    check_final_leg_progress,
)

SIZE = 16


def _obs(x: float, y: float, final: bool) -> np.ndarray:
    o = np.zeros(SIZE, dtype=np.float32)
    o[WAYPOINT_XY] = (x, y)
    o[IS_FINAL] = 1.0 if final else 0.0
    return o


def test_observation_columns_match_the_env_layout() -> None:
    env = gym.make("MCAWaypoint-v0", observation_format="flat")
    obs, _ = env.reset(seed=3)
    named = env.unwrapped.observation_layout.unflatten(obs)
    np.testing.assert_array_equal(obs[WAYPOINT_XY], named["waypoint"][:2])
    assert obs[IS_FINAL] == named["is_final"][0]


def test_potential_hand_values() -> None:
    obs = np.stack([_obs(3.0, 4.0, True), _obs(3.0, 4.0, False), _obs(0.5, 0.0, True)])
    final_only = ApproachShapingConfig(weight=2.0, scale=2.0)
    np.testing.assert_allclose(approach_potential(obs[[0, 2]], final_only), [2 * math.exp(-2.5), 2 * math.exp(-0.25)], rtol=1e-6)
    heading = ApproachShapingConfig(weight=0.0, heading_weight=1.5, turn_radius=2.0)
    behind, beside = _obs(-1.0, 0.0, False), _obs(0.0, -2.0, False)
    # -w_h R |alpha|: atan2(4, 3) = 0.9273 rad, pi (behind), pi / 2 (to the right)
    np.testing.assert_allclose(
        approach_potential(np.stack([obs[1], behind, beside]), heading), [-3.0 * 0.927295218, -3.0 * math.pi, -1.5 * math.pi], rtol=1e-6
    )


def test_final_heading_potential_hand_values() -> None:
    config = ApproachShapingConfig(weight=0.0, final_heading_weight=2.0, turn_radius=1.5)
    obs = np.stack([_obs(1.0, 1.0, True), _obs(-2.0, 0.0, True), _obs(1.0, 1.0, False)])
    # w_fh R (pi - |alpha|) on the final leg only: alpha = pi / 4, then pi (behind: 0)
    np.testing.assert_allclose(approach_potential(obs, config), [2.0 * 1.5 * 0.75 * math.pi, 0.0, 0.0], atol=1e-6)


def test_nominal_turn_radius() -> None:
    from baselines.rl.shaping import NOMINAL_TURN_RADIUS

    assert NOMINAL_TURN_RADIUS == pytest.approx(1.28 / math.tan(0.5))  # 2.34 m


class ScriptedVecEnv(VecEnv):
    """One env replaying (obs, reward, done, info) steps; its reset returns ``first``."""

    def __init__(self, first: np.ndarray, steps: list[tuple[np.ndarray, float, bool, dict]]) -> None:
        super().__init__(1, spaces.Box(-np.inf, np.inf, (SIZE,)), spaces.Box(-1, 1, (2,)))
        self.first, self.steps, self.t = first, steps, 0

    def reset(self):
        return self.first[None]

    def step_async(self, actions) -> None:
        pass

    def step_wait(self):
        obs, reward, done, info = self.steps[self.t]
        self.t += 1
        return obs[None], np.array([reward], dtype=np.float32), np.array([done]), [info]

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [None]

    def set_attr(self, attr_name, value, indices=None) -> None:
        pass

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False]


def test_shaping_hand_computed_on_termination_truncation_and_reset() -> None:
    w, sigma, gamma = 2.0, 1.0, 0.9
    phi = lambda d: w * math.exp(-d / sigma)  # noqa: E731  (waypoints straight ahead: no heading term)
    s0, s1, s2 = _obs(3.0, 0.0, True), _obs(1.0, 0.0, True), _obs(0.4, 0.0, True)
    next_first = _obs(5.0, 0.0, False)  # a new episode starts at a non-final waypoint
    truncated_last = _obs(2.0, 0.0, True)
    steps = [
        (s1, 0.5, False, {}),
        (next_first, 1.0, True, {"terminal_observation": s2}),  # success: Phi(s') = 0
        (s0, 0.0, False, {}),  # the waypoint switched to the final one
        (next_first, 0.0, True, {"terminal_observation": truncated_last, "TimeLimit.truncated": True}),
    ]
    venv = ApproachShaping(ScriptedVecEnv(s0, steps), ApproachShapingConfig(weight=w, scale=sigma), gamma)
    venv.reset()
    got = [float(venv.step(np.zeros((1, 2)))[1][0]) for _ in steps]
    want = [
        0.5 + gamma * phi(1.0) - phi(3.0),
        1.0 + 0.0 - phi(1.0),
        0.0 + gamma * phi(3.0) - 0.0,
        0.0 + gamma * phi(2.0) - phi(3.0),
    ]
    np.testing.assert_allclose(got, want, rtol=1e-6)


def test_discounted_shaping_telescopes_over_an_mca_episode() -> None:
    """Sum_t gamma^t F_t = gamma^T Phi(s_T) - Phi(s_0) = -Phi(s_0) for an episode that succeeds."""
    config, gamma = ApproachShapingConfig(weight=3.0, scale=1.0, heading_weight=1.0, final_heading_weight=0.5), 0.95
    raw = DummyVecEnv([lambda: gym.make("MCAWaypoint-v0", observation_format="flat", seed_set="validation")])
    raw.seed(7)
    shaped = DummyVecEnv([lambda: gym.make("MCAWaypoint-v0", observation_format="flat", seed_set="validation")])
    shaped.seed(7)
    shaped = ApproachShaping(shaped, config, gamma)
    policy = MCAPolicy.from_env(raw.envs[0])
    obs, obs_s = raw.reset(), shaped.reset()
    phi0 = float(approach_potential(obs_s, config)[0])
    total, biggest, t = 0.0, 0.0, 0
    while True:
        action, _ = policy.predict(obs[0], deterministic=True)
        obs, r, done, info = raw.step(action[None])
        obs_s, r_s, _, _ = shaped.step(action[None])
        f = float(r_s[0]) - float(r[0])
        total += gamma**t * f
        biggest = max(biggest, abs(f))
        t += 1
        if done[0]:
            break
    assert info[0]["is_success"]
    assert biggest > 0.05  # the shaping acted on the final leg
    assert phi0 != 0.0
    assert total == pytest.approx(-phi0, abs=1e-4)


@pytest.mark.parametrize(
    "value, field",
    [
        ({"weight": -1.0}, "approach_shaping.weight"), ({"scale": 0.0}, "approach_shaping.scale"),
        ({"heading_weight": "x"}, "approach_shaping.heading_weight"), ({"turn_radius": -2.0}, "approach_shaping.turn_radius"),
        ({"final_heading_weight": -1.0}, "approach_shaping.final_heading_weight"),
        ({"sigma": 1.0}, "sigma"), (3.0, "approach_shaping"),
    ],  # fmt: skip
)
def test_bad_shaping_config_names_the_field(value, field) -> None:
    with pytest.raises(ValueError, match=field):
        ApproachShapingConfig.from_mapping(value)
    with pytest.raises(cfg.ConfigError, match=field):
        cfg.validate_hyperparams("ppo", {"policy": "MlpPolicy", "approach_shaping": value}, "test")


def test_hyperparameters_accept_the_shaping_block() -> None:
    cfg.validate_hyperparams("ppo", {"policy": "MlpPolicy", "approach_shaping": {"weight": 5.0, "scale": 1.0}}, "test")


@pytest.mark.usefixtures("one_torch_thread")
@pytest.mark.parametrize("vec", ["dummy", "native"])
def test_training_with_shaping_wraps_the_train_env_only(tmp_path, monkeypatch, vec) -> None:
    from baselines.rl import train as rl_train

    seen: list[tuple[float, float]] = []
    original = ApproachShaping.__init__

    def spy(self, venv, config, gamma):
        seen.append((config.weight, config.heading_weight, gamma))
        original(self, venv, config, gamma)

    monkeypatch.setattr(ApproachShaping, "__init__", spy)
    argv = [
        "--env", "MCAWaypoint-v0", "--algo", "ppo", "--seed", "3", "--timesteps", "128", "--n-envs", "2",
        "--vec", vec, "--out", str(tmp_path), "--eval-freq", "128", "--n-eval-episodes", "1", "--verbose", "0",
        "--no-progress-bar", "--hyperparams", "n_steps=64", "batch_size=64", "n_epochs=1", "policy_kwargs.net_arch=[16]",
        "gamma=0.98", "approach_shaping={weight: 4.0, heading_weight: 0.5}",
    ]  # fmt: skip
    assert rl_train.main(argv) == 0
    assert seen == [(4.0, 0.5, 0.98), (0.0, 0.0, 0.98)]  # the training env; the evaluation env has the wrapper at weight 0


def test_shipped_tuned_yaml_files_load_as_complete_blocks() -> None:
    """Every hyperparams/tuned/<algo>_<env>.yml is a complete block that train --hyperparams-file accepts."""
    files = sorted((cfg.HYPERPARAMS_DIR / "tuned").glob("*.yml"))
    assert files
    for path in files:
        algo, env_id = path.stem.split("_", 1)
        params = cfg.load_hyperparams(algo, env_id, path)
        assert {"policy", "n_timesteps", "normalize", "learning_rate"} <= set(params)
        ApproachShapingConfig.from_mapping(params.get("approach_shaping", {}))


# ------------------------------------------------------------ best-distance progress, final leg
def test_best_progress_hand_computed_over_a_leg_a_success_and_a_reset() -> None:
    w = 2.0  # the env's progress weight: its reward pays w (d - d') per step
    steps = [
        (_obs(5.0, 0.0, True), 1.0, False, {}),  # the switch to the final leg: the env's term is kept
        (_obs(4.0, 0.0, True), w * 1.0, False, {}),  # closer than ever: b 5 -> 4, the same pay
        (_obs(0.0, 4.5, True), w * -0.5, False, {}),  # a detour: costs nothing (b stays 4)
        (_obs(3.8, 0.0, True), w * 0.7, False, {}),  # back, and 0.2 m closer than b: pays 0.2 only
        (_obs(9.0, 0.0, False), w * 3.5 + 10.0, True, {"terminal_observation": _obs(0.3, 0.0, True)}),  # success
        (_obs(8.5, 0.0, False), w * 0.5, False, {}),  # the next episode's first leg: unchanged
    ]
    venv = BestProgressOnFinalLeg(ScriptedVecEnv(_obs(6.0, 0.0, False), steps), progress_weight=w)
    venv.reset()
    got = [float(venv.step(np.zeros((1, 2)))[1][0]) for _ in steps]
    np.testing.assert_allclose(got, [1.0, w * 1.0, 0.0, w * 0.2, w * 3.5 + 10.0, w * 0.5], rtol=1e-6)


def test_best_progress_matches_the_envs_own_distances_on_a_detouring_episode() -> None:
    """The correction, from observations, against the best distance tracked from the env's pose and target."""
    make = lambda: gym.make("MCAWaypoint-v0", observation_format="flat", seed_set="validation")  # noqa: E731
    raw, wrapped = DummyVecEnv([make]), DummyVecEnv([make])
    raw.seed(5)
    wrapped.seed(5)
    wrapped = BestProgressOnFinalLeg(wrapped, progress_weight=1.0)
    policy = MCAPolicy.from_env(raw.envs[0])
    obs, _ = raw.reset(), wrapped.reset()
    best, final_before, t, on_final, corrections = None, bool(obs[0, IS_FINAL]), 0, 0, []
    while True:
        action, _ = policy.predict(obs[0], deterministic=True)
        if final_before and on_final < 40:  # a detour: 4 s at full left lock as the final leg begins
            action = np.array([0.0, 1.0])
        on_final += final_before
        obs, r, done, info = raw.step(action[None])
        _, r_w, _, _ = wrapped.step(action[None])
        last = info[0]["terminal_observation"] if done[0] else obs[0]
        pose, target = info[0]["pose"], info[0]["target"]
        d = math.hypot(target[0] - pose[0], target[1] - pose[1])
        want = 0.0
        if final_before and bool(last[IS_FINAL]):
            best_after = min(best, d)
            want = (best - best_after) - info[0]["reward_terms"]["progress"]
            best = best_after
        elif bool(last[IS_FINAL]):
            best = d
        corrections.append((float(r_w[0]) - float(r[0]), want))
        final_before = bool(obs[0, IS_FINAL])
        t += 1
        if done[0] or t > 3000:
            break
    got, want = np.array(corrections).T
    assert info[0]["is_success"]
    assert want.max() > 0.02  # the detour made the distance to the final waypoint rise: refunded
    assert abs(want.sum()) < 1e-6  # over a leg that reaches its waypoint both terms sum to d_0 - d_end
    np.testing.assert_allclose(got, want, atol=1e-4)


@pytest.mark.parametrize("value", ["max", 1, None, True])
def test_bad_final_leg_progress_names_the_field(value) -> None:
    with pytest.raises(ValueError, match="final_leg_progress"):
        check_final_leg_progress(value)
    with pytest.raises(cfg.ConfigError, match="final_leg_progress"):
        cfg.validate_hyperparams("ppo", {"policy": "MlpPolicy", "final_leg_progress": value}, "test")


@pytest.mark.usefixtures("one_torch_thread")
def test_training_with_best_progress_wraps_the_train_env_with_the_envs_weight(tmp_path, monkeypatch) -> None:
    from baselines.rl import train as rl_train

    seen: list[float] = []
    original = BestProgressOnFinalLeg.__init__

    def spy(self, venv, progress_weight):
        seen.append(progress_weight)
        original(self, venv, progress_weight)

    monkeypatch.setattr(BestProgressOnFinalLeg, "__init__", spy)
    argv = [
        "--env", "MCAWaypoint-v0", "--algo", "ppo", "--seed", "3", "--timesteps", "128", "--n-envs", "2",
        "--vec", "native", "--out", str(tmp_path), "--eval-freq", "128", "--n-eval-episodes", "1", "--verbose", "0",
        "--no-progress-bar", "--hyperparams", "n_steps=64", "batch_size=64", "n_epochs=1", "policy_kwargs.net_arch=[16]",
        "final_leg_progress=best", "env_kwargs={reward_weights: {progress: 1.5}}",
    ]  # fmt: skip
    assert rl_train.main(argv) == 0
    assert seen == [1.5, 0.0]  # the training env at the env's weight; the evaluation env a no-op


# ------------------------------------------------------------------------ clearance cost
FLAT = gym.make("MCAWaypoint-v0", observation_format="flat")
LIDAR = FLAT.unwrapped.observation_layout.slices["lidar"]


def _lidar_obs(nearest: float) -> np.ndarray:
    """A flat observation whose nearest lidar return is ``nearest`` m (the other rays at the 10 m range)."""
    o = np.zeros(FLAT.observation_space.shape, dtype=np.float32)
    o[LIDAR] = 10.0
    o[LIDAR.start + 7] = nearest
    return o


def test_clearance_cost_hand_values() -> None:
    from baselines.rl.shaping import ClearanceCostConfig, clearance_cost

    c = ClearanceCostConfig(weight=0.5, margin=0.5)  # R_R = 1.2 m: the lidar sits at O_m
    obs = np.stack([_lidar_obs(r) for r in (1.45, 2.0, 1.7, 1.2, 0.9)])
    np.testing.assert_allclose(clearance_cost(obs, LIDAR, c), [0.25, 0.0, 0.0, 0.5, 0.5], atol=1e-6)


def test_clearance_cost_wrapper_charges_the_state_each_step_reaches() -> None:
    from baselines.rl.shaping import ClearanceCost, ClearanceCostConfig

    class FlatScripted(ScriptedVecEnv):
        def __init__(self, first, steps) -> None:
            super().__init__(first, steps)
            self.observation_space = FLAT.observation_space

    far, near, contact = _lidar_obs(5.0), _lidar_obs(1.45), _lidar_obs(1.2)
    steps = [(near, 0.2, False, {}), (far, -50.0, True, {"terminal_observation": contact}), (far, 0.1, False, {})]
    venv = ClearanceCost(FlatScripted(far, steps), ClearanceCostConfig(weight=0.5, margin=0.5))
    venv.reset()
    got = [float(venv.step(np.zeros((1, 2)))[1][0]) for _ in steps]
    np.testing.assert_allclose(got, [0.2 - 0.25, -50.0 - 0.5, 0.1], atol=1e-6)  # the collision's own state, not the reset's


@pytest.mark.parametrize(
    "value, field",
    [
        ({"weight": -1.0}, "clearance_cost.weight"), ({"margin": 0.0}, "clearance_cost.margin"),
        ({"n_obstacles": 1.5}, "clearance_cost.n_obstacles"), ({"distance": 1.0}, "clearance_cost"),
        ("wide", "clearance_cost must be a mapping"),
    ],
)  # fmt: skip
def test_bad_clearance_cost_names_the_field(value, field) -> None:
    from baselines.rl.shaping import ClearanceCostConfig

    with pytest.raises(ValueError, match=field):
        ClearanceCostConfig.from_mapping(value)
    with pytest.raises(cfg.ConfigError, match=field):
        cfg.validate_hyperparams("ppo", {"policy": "MlpPolicy", "clearance_cost": value}, "test")


@pytest.mark.usefixtures("one_torch_thread")
def test_training_with_a_clearance_cost_wraps_the_train_env_only(tmp_path, monkeypatch) -> None:
    from baselines.rl import train as rl_train
    from baselines.rl.shaping import ClearanceCost
    from tests.test_curriculum import tiny_native_run

    seen: list[tuple[float, float]] = []
    original = ClearanceCost.__init__

    def spy(self, venv, config):
        seen.append((config.weight, config.margin))
        original(self, venv, config)

    monkeypatch.setattr(ClearanceCost, "__init__", spy)
    assert rl_train.main(tiny_native_run(tmp_path, 128, "clearance_cost={weight: 0.3, margin: 0.8}")) == 0
    assert seen == [(0.3, 0.8), (0.0, 0.8)]  # the training env; the evaluation env's copy at weight 0
