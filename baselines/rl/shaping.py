"""Potential-based shaping of the final approach, for training (Ng, Harada and Russell, 1999).

PPO's runs on MCAWaypoint-v0 pass every intermediate waypoint and then time out near the last
one (187 of 189 test timeouts): intermediate waypoints are left by crossing their Y axis
(Algorithm 1), the final one only inside its E_dis = 0.5 m circle, and the dense progress
reward says little about the last half metre. The shaping adds, on top of the env's reward,

    F(s, s') = w * (gamma * Phi(s') - Phi(s)),    Phi(s) = is_final(s) * exp(-d(s) / sigma),

where d is the distance to the current waypoint and ``is_final`` marks the last one (both read
from the flat observation), gamma is the algorithm's discount and Phi is 0 after a terminal
step (success or collision; a truncation keeps Phi of its last observation, where SB3
bootstraps). Over an episode the discounted shaping sums to gamma^T Phi(s_T) - Phi(s_0), so it
moves reward in time without changing which policy is optimal. With sigma = 1 m, Phi grows from
0.05 at 3 m to 0.61 at the 0.5 m circle, a slope the progress term (1 per m) lacks near the end.

The observation is the only input, so the wrapper works on any SB3 VecEnv of the MCAWaypoint
family (DummyVecEnv, SubprocVecEnv, the native batched core), below VecNormalize. It is a
training device only: evaluation envs and the leaderboard never see it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from mca_gym.tasks.observation import ObservationLayout
from mca_gym.validation import check_keys, check_number

_LAYOUT = ObservationLayout(n_rays=1, n_obstacles=1, v_max=1.0, gamma_max=1.0, max_range=1.0)
WAYPOINT_XY = slice(_LAYOUT.slices["waypoint"].start, _LAYOUT.slices["waypoint"].start + 2)
"""Columns of the current waypoint's ego-frame position in the flat observation (they precede
every sensor-sized field, so they are the same for every sensor configuration)."""
IS_FINAL = _LAYOUT.slices["is_final"].start
"""Column of the is-final flag in the flat observation."""


@dataclass(frozen=True)
class ApproachShapingConfig:
    """The shaping's weight w (reward units) and length scale sigma (m); gamma comes from the algorithm."""

    weight: float = 1.0
    scale: float = 1.0

    def __post_init__(self) -> None:
        check_number(self.weight, "approach_shaping.weight", 0.0, 1e3)
        check_number(self.scale, "approach_shaping.scale", 0.0, 100.0, low_open=True)

    @classmethod
    def from_mapping(cls, value: Mapping[str, Any]) -> "ApproachShapingConfig":
        """From the YAML's ``approach_shaping: {weight: W, scale: S}``; unknown keys raise ValueError."""
        if not isinstance(value, Mapping):
            raise ValueError(f"approach_shaping must be a mapping of weight and scale, got {value!r}")
        check_keys(value, "approach_shaping", ("weight", "scale"))
        return cls(**dict(value))


def approach_potential(obs: np.ndarray, scale: float) -> np.ndarray:
    """Phi of a batch of flat observations (n, size): is_final * exp(-d / sigma)."""
    obs = np.asarray(obs, dtype=np.float64)
    d = np.hypot(obs[:, WAYPOINT_XY.start], obs[:, WAYPOINT_XY.start + 1])
    return (obs[:, IS_FINAL] > 0.5) * np.exp(-d / scale)


class ApproachShaping(VecEnvWrapper):
    """Adds w * (gamma * Phi(s') - Phi(s)) to each env's reward (see the module docstring)."""

    def __init__(self, venv: VecEnv, config: ApproachShapingConfig, gamma: float) -> None:
        super().__init__(venv)
        check_number(gamma, "gamma", 0.0, 1.0)
        self.config = config
        self.gamma = float(gamma)
        self._phi = np.zeros(self.num_envs)

    def reset(self):
        obs = self.venv.reset()
        self._phi = approach_potential(obs, self.config.scale)
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        phi_next = approach_potential(obs, self.config.scale)
        phi_end = phi_next.copy()
        for i in np.flatnonzero(dones):
            info = infos[i]
            if info.get("TimeLimit.truncated", False) and "terminal_observation" in info:
                phi_end[i] = approach_potential(np.asarray(info["terminal_observation"])[None], self.config.scale)[0]
            else:
                phi_end[i] = 0.0
        shaping = self.config.weight * (self.gamma * phi_end - self._phi)
        self._phi = phi_next  # the next episode's first observation for the envs that were reset
        return obs, (np.asarray(rewards, dtype=np.float64) + shaping).astype(np.float32), dones, infos

