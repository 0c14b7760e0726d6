"""Potential-based shaping of the approach to a waypoint, for training (Ng, Harada and Russell, 1999).

PPO's runs on MCAWaypoint-v0 pass every intermediate waypoint and then time out on the last leg
(187 of 189 test timeouts). Traced on validation layouts, these episodes end with the vehicle
stopped (speed command -1, v = 0) 3-10 m from the final waypoint, which lies beside or behind
it: reaching it takes a forward loop (the vehicle cannot reverse; its turning radius is
L / tan(gamma_max) = 2.34 m), during which the distance first grows, so the progress term
(-1 per m) pays for stopping. Intermediate waypoints are left by crossing their Y axis
(Algorithm 1), so only the final one, which must be reached inside E_dis = 0.5 m, traps it.

The shaping adds, on top of the env's reward, F(s, s') = gamma * Phi(s') - Phi(s) with

    Phi(s) = -w_h * R * |alpha(s)| + w_f * is_final(s) * exp(-d(s) / sigma),

where d and alpha are the distance and bearing (atan2(y, x) in the vehicle frame) of the current
waypoint, read from the flat observation, R the turning radius and ``is_final`` the last-waypoint
flag. R |alpha| is the arc the vehicle must drive to face the waypoint: with the progress term,
which rewards the decrease of d, the return then tracks the decrease of an estimate of the path
length still to go (d + R |alpha|), the potential Ng et al. recommend (an estimate of the value).
The exp term adds a slope inside the last metres, where the progress term's is small. gamma is the
algorithm's discount and Phi is 0 after a terminal step (success or collision; a truncation keeps
Phi of its last observation, where SB3 bootstraps). Over an episode the discounted shaping sums
to gamma^T Phi(s_T) - Phi(s_0), so it moves reward in time without changing which policy is
optimal.

The observation is the only input, so the wrapper works on any SB3 VecEnv of the MCAWaypoint
family (DummyVecEnv, SubprocVecEnv, the native batched core), below VecNormalize. It is a
training device only: evaluation envs and the leaderboard never see it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from mca_gym.simulator.vehicle import VehicleParams
from mca_gym.tasks.observation import ObservationLayout
from mca_gym.validation import check_keys, check_number

_LAYOUT = ObservationLayout(n_rays=1, n_obstacles=1, v_max=1.0, gamma_max=1.0, max_range=1.0)
WAYPOINT_XY = slice(_LAYOUT.slices["waypoint"].start, _LAYOUT.slices["waypoint"].start + 2)
"""Columns of the current waypoint's ego-frame position in the flat observation (they precede
every sensor-sized field, so they are the same for every sensor configuration)."""
IS_FINAL = _LAYOUT.slices["is_final"].start
"""Column of the is-final flag in the flat observation."""


NOMINAL_TURN_RADIUS = VehicleParams().wheelbase / math.tan(VehicleParams().gamma_max)
"""R = L / tan(gamma_max) of the nominal vehicle, in m (2.34 m)."""


@dataclass(frozen=True)
class ApproachShapingConfig:
    """Weights and lengths of Phi (module docstring); gamma comes from the algorithm."""

    weight: float = 1.0
    """w_f, weight of the final-approach term exp(-d / sigma) (reward units)."""
    scale: float = 1.0
    """sigma, its length scale (m)."""
    heading_weight: float = 0.0
    """w_h, reward per metre of the turning arc R |alpha| (1 matches the progress term's 1 per m)."""
    turn_radius: float = NOMINAL_TURN_RADIUS
    """R, in m."""

    def __post_init__(self) -> None:
        check_number(self.weight, "approach_shaping.weight", 0.0, 1e3)
        check_number(self.scale, "approach_shaping.scale", 0.0, 100.0, low_open=True)
        check_number(self.heading_weight, "approach_shaping.heading_weight", 0.0, 1e3)
        check_number(self.turn_radius, "approach_shaping.turn_radius", 0.0, 100.0, low_open=True)

    @classmethod
    def from_mapping(cls, value: Mapping[str, Any]) -> "ApproachShapingConfig":
        """From the YAML's ``approach_shaping: {weight: W, scale: S, heading_weight: H}``; unknown keys raise ValueError."""
        if not isinstance(value, Mapping):
            raise ValueError(f"approach_shaping must be a mapping of weight, scale, heading_weight, turn_radius; got {value!r}")
        check_keys(value, "approach_shaping", ("weight", "scale", "heading_weight", "turn_radius"))
        return cls(**dict(value))


def approach_potential(obs: np.ndarray, config: ApproachShapingConfig) -> np.ndarray:
    """Phi of a batch of flat observations (n, size), see the module docstring."""
    obs = np.asarray(obs, dtype=np.float64)
    x, y = obs[:, WAYPOINT_XY.start], obs[:, WAYPOINT_XY.start + 1]
    final = config.weight * (obs[:, IS_FINAL] > 0.5) * np.exp(-np.hypot(x, y) / config.scale)
    return final - config.heading_weight * config.turn_radius * np.abs(np.arctan2(y, x))


class ApproachShaping(VecEnvWrapper):
    """Adds gamma * Phi(s') - Phi(s) to each env's reward (see the module docstring)."""

    def __init__(self, venv: VecEnv, config: ApproachShapingConfig, gamma: float) -> None:
        super().__init__(venv)
        check_number(gamma, "gamma", 0.0, 1.0)
        self.config = config
        self.gamma = float(gamma)
        self._phi = np.zeros(self.num_envs)

    def reset(self):
        obs = self.venv.reset()
        self._phi = approach_potential(obs, self.config)
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        phi_next = approach_potential(obs, self.config)
        phi_end = phi_next.copy()
        for i in np.flatnonzero(dones):
            info = infos[i]
            if info.get("TimeLimit.truncated", False) and "terminal_observation" in info:
                phi_end[i] = approach_potential(np.asarray(info["terminal_observation"])[None], self.config)[0]
            else:
                phi_end[i] = 0.0
        shaping = self.gamma * phi_end - self._phi
        self._phi = phi_next  # the next episode's first observation for the envs that were reset
        return obs, (np.asarray(rewards, dtype=np.float64) + shaping).astype(np.float32), dones, infos



NO_SHAPING = ApproachShapingConfig(weight=0.0, heading_weight=0.0)
"""Phi = 0: the evaluation env's wrapper (SB3 syncs VecNormalize only through identical stacks)."""


def wrap_for_training(venv: VecEnv, eval_env: VecEnv | None, spec: Mapping[str, Any] | None, gamma: float):
    """(venv, eval_env) with the shaping of the YAML's ``approach_shaping`` (None: both unchanged).

    The training env gets the shaping; the evaluation env the same wrapper at :data:`NO_SHAPING`,
    so its rewards stay the env's own.
    """
    if spec is None:
        return venv, eval_env
    config = ApproachShapingConfig.from_mapping(spec)
    venv = ApproachShaping(venv, config, gamma)
    if eval_env is not None:
        eval_env = ApproachShaping(eval_env, NO_SHAPING, gamma)
    return venv, eval_env
