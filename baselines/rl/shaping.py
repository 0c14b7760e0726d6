"""Potential-based shaping of the approach to a waypoint, for training (Ng, Harada and Russell, 1999).

PPO's runs on MCAWaypoint-v0 pass every intermediate waypoint and then time out on the last leg
(187 of 189 test timeouts). Traced on validation layouts, these episodes end with the vehicle
stopped (speed command -1, v = 0) 3-10 m from the final waypoint, which lies beside or behind
it: reaching it takes a forward loop (the vehicle cannot reverse; its turning radius is
L / tan(gamma_max) = 2.34 m), during which the distance first grows, so the progress term
(-1 per m) pays for stopping. Intermediate waypoints are left by crossing their Y axis
(Algorithm 1), so only the final one, which must be reached inside E_dis = 0.5 m, traps it.

The shaping adds, on top of the env's reward, F(s, s') = gamma * Phi(s') - Phi(s) with

    Phi(s) = -w_h * R * |alpha(s)| + is_final(s) * (w_f * exp(-d(s) / sigma) + w_fh * R * (pi - |alpha(s)|)),

where d and alpha are the distance and bearing (atan2(y, x) in the vehicle frame) of the current
waypoint, read from the flat observation, R the turning radius and ``is_final`` the last-waypoint
flag. R |alpha| is the arc the vehicle must drive to face the waypoint: with the progress term,
which rewards the decrease of d, the return then tracks the decrease of an estimate of the path
length still to go (d + R |alpha|), the potential Ng et al. recommend (an estimate of the value).
The exp term adds a slope inside the last metres, where the progress term's is small. The w_fh term
is the same arc on the final leg only, shifted to be non-negative: traced on validation, PPO's
learners hardly steer toward the final waypoint in the last 3 m (its bearing drifts from 40 to 90 degrees
off while the steering stays within 0.1 rad), and with Phi >= 0 standing still costs
(1 - gamma) Phi per step instead of earning it. gamma is the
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
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from mca_gym.config import SensorConfig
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
    final_heading_weight: float = 0.0
    """w_fh, reward per metre of arc on the final leg only, in the non-negative form R (pi - |alpha|)."""

    def __post_init__(self) -> None:
        check_number(self.weight, "approach_shaping.weight", 0.0, 1e3)
        check_number(self.scale, "approach_shaping.scale", 0.0, 100.0, low_open=True)
        check_number(self.heading_weight, "approach_shaping.heading_weight", 0.0, 1e3)
        check_number(self.turn_radius, "approach_shaping.turn_radius", 0.0, 100.0, low_open=True)
        check_number(self.final_heading_weight, "approach_shaping.final_heading_weight", 0.0, 1e3)

    @classmethod
    def from_mapping(cls, value: Mapping[str, Any]) -> "ApproachShapingConfig":
        """From the YAML's ``approach_shaping: {weight: W, scale: S, heading_weight: H, ...}``; unknown keys raise ValueError."""
        return _from_mapping(cls, value, "approach_shaping")


def _from_mapping(cls: type, value: Any, name: str) -> Any:
    """``cls(**value)`` for the YAML block ``name``; ValueError naming it for a non-mapping or an unknown key."""
    keys = tuple(f.name for f in fields(cls))
    if not isinstance(value, Mapping):
        raise ValueError(f"{name} must be a mapping of {', '.join(keys)}; got {value!r}")
    check_keys(value, name, keys)
    return cls(**dict(value))


def waypoint_distance(obs: np.ndarray) -> np.ndarray:
    """d, the distance from O_m to the current waypoint, of a batch of flat observations (n, size)."""
    obs = np.asarray(obs, dtype=np.float64)
    return np.hypot(obs[:, WAYPOINT_XY.start], obs[:, WAYPOINT_XY.start + 1])


def last_observations(obs: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
    """Each env's observation at the end of the step: SB3's ``terminal_observation`` where it was reset, else ``obs``."""
    last = np.array(obs, dtype=np.float64)
    for i in np.flatnonzero(dones):
        if "terminal_observation" in infos[i]:
            last[i] = infos[i]["terminal_observation"]
    return last


def approach_potential(obs: np.ndarray, config: ApproachShapingConfig) -> np.ndarray:
    """Phi of a batch of flat observations (n, size), see the module docstring."""
    obs = np.asarray(obs, dtype=np.float64)
    x, y = obs[:, WAYPOINT_XY.start], obs[:, WAYPOINT_XY.start + 1]
    is_final = obs[:, IS_FINAL] > 0.5
    alpha = np.abs(np.arctan2(y, x))
    final = is_final * (config.weight * np.exp(-waypoint_distance(obs) / config.scale) + config.final_heading_weight * config.turn_radius * (math.pi - alpha))
    return final - config.heading_weight * config.turn_radius * alpha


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
        phi_end = approach_potential(last_observations(obs, dones, infos), self.config)
        for i in np.flatnonzero(dones):  # Phi = 0 after a terminal step; a truncation keeps its last Phi
            if not (infos[i].get("TimeLimit.truncated", False) and "terminal_observation" in infos[i]):
                phi_end[i] = 0.0
        shaping = self.gamma * phi_end - self._phi
        self._phi = phi_next  # the next episode's first observation for the envs that were reset
        return obs, (np.asarray(rewards, dtype=np.float64) + shaping).astype(np.float32), dones, infos



NO_SHAPING = ApproachShapingConfig(weight=0.0, heading_weight=0.0)
"""Phi = 0: the evaluation env's wrapper (SB3 syncs VecNormalize only through identical stacks)."""


# ------------------------------------------------------------ best-distance progress, final leg
FINAL_LEG_PROGRESS = ("distance", "best")
"""Values of the YAML's ``final_leg_progress``: the env's own progress term, or the best-distance one."""


def check_final_leg_progress(value: Any) -> str:
    """The YAML's ``final_leg_progress`` (``distance`` or ``best``); anything else raises ValueError naming it."""
    if value not in FINAL_LEG_PROGRESS:
        raise ValueError(f"final_leg_progress must be one of {list(FINAL_LEG_PROGRESS)}, got {value!r}")
    return str(value)


class BestProgressOnFinalLeg(VecEnvWrapper):
    """On the final leg, pays the decrease of the best distance so far instead of the decrease of d.

    The env's progress term is w_p (d_t - d_t+1): after a miss of the final waypoint, the forward
    loop back to it (the vehicle cannot reverse) first costs reward, and stopping beside the
    waypoint is the trap PPO falls into (module docstring). This wrapper replaces it, on every
    step that starts and ends on the final leg, by

        w_p (b_t - b_t+1),   b_t+1 = min(b_t, d_t+1),   b = d at the first observation of the leg,

    so moving away costs nothing but time and coming back pays only where it gets closer than
    ever before. Over a leg that ends at the waypoint both sum to d_0 - d_end (undiscounted), and
    since b never rises, no loop can farm it. Unlike :class:`ApproachShaping` it is not a
    potential-based term, so it may change which policy is optimal: it drops the penalty of a
    detour on the last leg. Intermediate legs (and the step that switches to the final one) keep
    the env's term. ``progress_weight`` is w_p of the env's reward weights; 0 makes the wrapper a
    no-op (the evaluation env's copy).
    """

    def __init__(self, venv: VecEnv, progress_weight: float) -> None:
        super().__init__(venv)
        self.progress_weight = check_number(progress_weight, "progress_weight", -1e3, 1e3)
        self._d = np.zeros(self.num_envs)
        self._best = np.zeros(self.num_envs)
        self._final = np.zeros(self.num_envs, dtype=bool)

    def reset(self):
        obs = self.venv.reset()
        self._d = waypoint_distance(obs)
        self._best = self._d.copy()
        self._final = np.asarray(obs)[:, IS_FINAL] > 0.5
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        d_next = waypoint_distance(obs)
        final_next = np.asarray(obs)[:, IS_FINAL] > 0.5
        last = last_observations(obs, dones, infos)  # the step's own last observation
        d_end, final_end = waypoint_distance(last), last[:, IS_FINAL] > 0.5
        on_leg = self._final & final_end
        best_end = np.minimum(self._best, d_end)
        correction = np.where(on_leg, self.progress_weight * ((self._best - best_end) - (self._d - d_end)), 0.0)
        keep = on_leg & ~np.asarray(dones, dtype=bool)
        self._best = np.where(keep, best_end, d_next)
        self._d, self._final = d_next, final_next
        return obs, (np.asarray(rewards, dtype=np.float64) + correction).astype(np.float32), dones, infos


# ------------------------------------------------------------------------ clearance cost
@dataclass(frozen=True)
class ClearanceCostConfig:
    """Weight and margin of the clearance cost (:class:`ClearanceCost`)."""

    weight: float = 0.5
    """w_c, the cost per step at zero clearance (reward units)."""
    margin: float = 0.5
    """m, the clearance below which the cost applies, in m (the MCA keeps about 0.55 m on test)."""
    radius: float = VehicleParams().radius
    """R_R, radius of the vehicle's bounding circle around O_m, where the lidar sits, in m."""
    n_obstacles: int = SensorConfig().n_obstacles
    """Obstacle rows of the observation (the sensor's default), to locate the lidar columns."""

    def __post_init__(self) -> None:
        check_number(self.weight, "clearance_cost.weight", 0.0, 1e3)
        check_number(self.margin, "clearance_cost.margin", 0.0, 100.0, low_open=True)
        check_number(self.radius, "clearance_cost.radius", 0.0, 100.0)
        if isinstance(self.n_obstacles, bool) or not isinstance(self.n_obstacles, int) or self.n_obstacles < 0:
            raise ValueError(f"clearance_cost.n_obstacles must be an integer >= 0, got {self.n_obstacles!r}")

    @classmethod
    def from_mapping(cls, value: Mapping[str, Any]) -> "ClearanceCostConfig":
        """From the YAML's ``clearance_cost: {weight: W, margin: M, ...}``; unknown keys raise ValueError."""
        return _from_mapping(cls, value, "clearance_cost")


def clearance_cost(obs: np.ndarray, lidar: slice, config: ClearanceCostConfig) -> np.ndarray:
    """w_c * clip(1 - (min lidar range - R_R) / m, 0, 1) of a batch of flat observations (n, size)."""
    clearance = np.asarray(obs, dtype=np.float64)[:, lidar].min(axis=1) - config.radius
    return config.weight * np.clip(1.0 - clearance / config.margin, 0.0, 1.0)


class ClearanceCost(VecEnvWrapper):
    """Subtracts :func:`clearance_cost` of the state each step reaches from its reward.

    The task's reward pays nothing for clearance: a collision costs once, and a pass 0.1 m from an
    ellipse costs nothing. This cost, for training only, charges each step that ends closer than
    the margin to the nearest lidar return (ellipses, walls), linearly up to ``weight`` at contact.
    It is not potential-based: it changes which policy is optimal, towards wider passes.
    """

    def __init__(self, venv: VecEnv, config: ClearanceCostConfig) -> None:
        super().__init__(venv)
        self.config = config
        self.lidar = ObservationLayout.from_flat_space(venv.observation_space, config.n_obstacles).slices["lidar"]

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        cost = clearance_cost(last_observations(obs, dones, infos), self.lidar, self.config)
        return obs, (np.asarray(rewards, dtype=np.float64) - cost).astype(np.float32), dones, infos


def wrap_for_training(
    venv: VecEnv,
    eval_env: VecEnv | None,
    spec: Mapping[str, Any] | None,
    gamma: float,
    final_leg_progress: str = "distance",
    progress_weight: float = 1.0,
    clearance: Mapping[str, Any] | None = None,
):
    """(venv, eval_env) with the YAML's training-reward devices (defaults: all unchanged).

    ``spec`` is ``approach_shaping`` (None: no shaping); ``final_leg_progress`` ``"best"`` adds
    :class:`BestProgressOnFinalLeg` with the env's progress weight; ``clearance`` is
    ``clearance_cost`` (None: none). The training env gets them; the evaluation env the same
    wrappers as no-ops (weight 0), so its rewards stay the env's own.
    """
    if clearance is not None:
        cc = ClearanceCostConfig.from_mapping(clearance)
        venv = ClearanceCost(venv, cc)
        if eval_env is not None:
            eval_env = ClearanceCost(eval_env, replace(cc, weight=0.0))
    if check_final_leg_progress(final_leg_progress) == "best":
        venv = BestProgressOnFinalLeg(venv, progress_weight)
        if eval_env is not None:
            eval_env = BestProgressOnFinalLeg(eval_env, 0.0)
    if spec is None:
        return venv, eval_env
    config = ApproachShapingConfig.from_mapping(spec)
    venv = ApproachShaping(venv, config, gamma)
    if eval_env is not None:
        eval_env = ApproachShaping(eval_env, NO_SHAPING, gamma)
    return venv, eval_env
