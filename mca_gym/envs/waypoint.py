"""MCAWaypoint: one car-like vehicle reaches a sequence of waypoints among elliptic obstacles.

This is the sequential target-reaching task of the paper's section III (Adouane, RoMoCo 2017).

Description
    A tricycle vehicle (eq. 6-7) starts at ``scenario.start`` and must pass its waypoints in
    order; the current waypoint advances by Algorithm 1 (:mod:`mca_gym.tasks.waypoint`). Obstacles are
    ellipses (h, k, a, b, Omega), possibly moving; walls are segments. Physics and contacts
    are pymunk's (:mod:`mca_gym.simulator.world`); the control period is T_s = 0.1 s.

Action Space
    ``Box(-1, 1, (2,), float32)``: [speed command, steering command], mapped linearly to
    [v_min, v_max] and [-gamma_max, gamma_max] (:func:`mca_gym.simulator.vehicle.action_to_command`).
    The actual speed and steering follow the command under the actuator rate limits. An
    out-of-range action is clipped to [-1, 1]; a wrongly shaped or non-finite one raises
    ValueError and leaves the environment untouched.

Observation Space
    A Dict of ego-frame fields (``observation_format="dict"``, the default) or the same values
    as one flat Box (``observation_format="flat"``), laid out by
    :class:`mca_gym.tasks.observation.ObservationLayout` (see the README table).

Rewards
    ``sum(weight * term)`` over the named terms of :class:`mca_gym.config.RewardWeights`; the
    terms are in ``info["reward_terms"]``. ``info["cost"]`` is 1.0 for a step that ends with
    the vehicle inside the safety margin (clearance < ``safety_margin``) or in contact, else 0.

Starting State
    A layout from ``scenario`` (a dict, a JSON path or a :class:`Scenario`), else from
    ``options={"layout_seed": s}``, else a layout seed drawn from the ``seed_set`` suite with
    the generator seeded by ``reset(seed=...)``. With ``final_leg_starts=p`` > 0 (a training
    curriculum, :mod:`mca_gym.scenarios.curriculum`), each reset then starts, with probability
    p drawn from the same generator, at rest on the layout's second-to-last waypoint with the
    last as its only waypoint.

Episode End
    Terminated on reaching the final waypoint (``info["is_success"]``) or on a collision;
    truncated when the scenario's ``time_limit`` has elapsed.

Arguments
    ``difficulty``, ``scenario``, ``seed_set``, ``observation_format``, ``vehicle``
    (:class:`VehicleParams` or dict), ``sensors`` (:class:`SensorConfig` or dict),
    ``reward_weights`` (:class:`RewardWeights` or dict), ``safety_margin`` (m), ``n_substeps``,
    ``render_mode``, ``render_config`` (:class:`mca_gym.envs.rendering.RenderConfig` or dict: picture
    size, and a camera that frames the layout or follows the vehicle), ``disturbances``
    (:class:`mca_gym.disturbances.Disturbances`, a dict or a YAML file path: sensing noise,
    actuation errors and model mismatch, all off by default; drawn from their own generator,
    seeded by ``reset(seed=...)``; the policy-facing ``vehicle_params`` stay nominal),
    ``final_leg_starts`` (probability in [0, 1], default 0: see Starting State), ``e_dis``
    (E_dis of Algorithm 1 in m for every layout, in (0, 10]; default None: the layout's own,
    0.5 m for generated layouts; a training curriculum or a sweep, never a leaderboard entry).

Version History
    v0: initial release.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mca_gym.config import (
    RewardWeights,
    SensorConfig,
    check_e_dis,
    from_mapping,
    waypoint_env_settings,
    waypoint_reward_terms,
)
from mca_gym.disturbances import DisturbanceModel, Disturbances, load_disturbances
from mca_gym.scenarios.curriculum import draw_final_leg_blend, final_leg_scenario
from mca_gym.scenarios.generator import SUITES, generate_scenario
from mca_gym.tasks.observation import ObservationLayout, fill_waypoint_observation
from mca_gym.envs.rendering import RenderConfig, RenderingMixin
from mca_gym.scenarios.schema import Scenario, ScenarioSpec, load_scenario
from mca_gym.simulator.sensors import Lidar
from mca_gym.tasks.waypoint import WaypointTask
from mca_gym.validation import check_reset_options
from mca_gym.simulator.vehicle import VehicleParams, action_to_command, validate_action
from mca_gym.simulator.world import World

CONTROL_PERIOD = 0.1
"""T_s, the control period, in s (as in the paper's experiments)."""

_RESET_OPTIONS = {"scenario", "layout_seed"}


class MCAWaypointEnv(RenderingMixin, gym.Env):
    """Sequential waypoint reaching among elliptic obstacles (see the module docstring)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        difficulty: str = "cluttered",
        scenario: ScenarioSpec | None = None,
        seed_set: str = "train",
        observation_format: str = "dict",
        vehicle: VehicleParams | Mapping[str, Any] | None = None,
        sensors: SensorConfig | Mapping[str, Any] | None = None,
        reward_weights: RewardWeights | Mapping[str, Any] | None = None,
        safety_margin: float = 0.5,
        n_substeps: int = 2,
        render_mode: str | None = None,
        render_config: RenderConfig | Mapping[str, Any] | None = None,
        disturbances: Disturbances | Mapping[str, Any] | str | None = None,
        final_leg_starts: float = 0.0,
        e_dis: float | None = None,
    ) -> None:
        settings = waypoint_env_settings(
            difficulty, seed_set, vehicle, sensors, reward_weights, safety_margin, n_substeps, final_leg_starts, e_dis
        )
        if observation_format not in ("dict", "flat"):
            raise ValueError(f"observation_format must be 'dict' or 'flat', got {observation_format!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        settings.apply(self)
        self.observation_format = observation_format
        self.control_period = CONTROL_PERIOD
        self.render_mode = render_mode
        self.render_config = from_mapping(RenderConfig, render_config, "render_config")
        self.disturbances = load_disturbances(disturbances).check_for("waypoint")
        self._disturbance = DisturbanceModel(self.disturbances, self.vehicle_params) if self.disturbances.active else None
        self._fixed_scenario = (
            None if scenario is None else load_scenario(scenario, self.vehicle_params.radius, self.vehicle_params.v_max)
        )
        self.lidar = Lidar(self.sensor_config.n_rays, self.sensor_config.max_range)
        self.observation_layout = ObservationLayout(
            n_rays=self.sensor_config.n_rays,
            n_obstacles=self.sensor_config.n_obstacles,
            v_max=self.vehicle_params.v_max,
            gamma_max=self.vehicle_params.gamma_max,
            max_range=self.sensor_config.max_range,
        )
        self._obs_low, self._obs_high = self.observation_layout.clip_low_high()
        self._slices = self.observation_layout.slices
        self.observation_space = (
            self.observation_layout.dict_space() if observation_format == "dict" else self.observation_layout.flat_space()
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.scenario: Scenario | None = None
        self.world: World | None = None
        self.task: WaypointTask | None = None
        self.last_lidar = np.zeros(self.lidar.n_rays)
        self._renderer = None

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; see "Starting State" in the module docstring for ``options``."""
        options = check_reset_options(options, _RESET_OPTIONS)
        super().reset(seed=seed)
        if "scenario" in options:
            scenario = load_scenario(options["scenario"], self.vehicle_params.radius, self.vehicle_params.v_max)
        elif "layout_seed" in options:
            scenario = generate_scenario(options["layout_seed"], self.difficulty, self.vehicle_params)
        elif self._fixed_scenario is not None:
            scenario = self._fixed_scenario
        else:
            suite = SUITES[self.seed_set]
            layout_seed = suite[int(self.np_random.integers(len(suite)))]
            scenario = generate_scenario(layout_seed, self.difficulty, self.vehicle_params)
        blend = draw_final_leg_blend(self.np_random, self.final_leg_starts)
        if blend is not None:
            scenario = final_leg_scenario(scenario, blend)
        if self.e_dis is not None:
            scenario = dataclasses.replace(scenario, e_dis=self.e_dis)
        self.scenario = scenario
        params = self.vehicle_params
        if self._disturbance is not None:  # the true vehicle; policies keep the nominal vehicle_params
            params = self._disturbance.reset(seed, self.np_random_seed, 1, len(scenario.obstacles))
        self.world = World(scenario.obstacles, scenario.walls, [scenario.start], params, CONTROL_PERIOD, self.n_substeps)
        self.task = WaypointTask(scenario.start[:2], np.array(scenario.waypoints), scenario.e_dis, scenario.e_angle)
        self._elapsed_steps = 0
        self._max_steps = int(math.ceil(scenario.time_limit / CONTROL_PERIOD - 1e-9))
        if self._renderer is not None:
            self._renderer.reset()
        obs = self._observe()
        info = self._base_info(self.world.clearance(0))
        if self.render_mode == "human":
            self.render()
        return obs, info

    def set_e_dis(self, e_dis: float | None) -> None:
        """Set Algorithm 1's E_dis (m; None: each layout's own) from the next reset on; ValueError as the constructor's."""
        self.e_dis = check_e_dis(e_dis)

    def step(self, action):
        """Advance one control period T_s; returns (obs, reward, terminated, truncated, info)."""
        if self.world is None or self.task is None:
            raise RuntimeError("call reset() before step()")
        a = validate_action(action)
        p = self.vehicle_params
        world, task, state = self.world, self.task, self.world.vehicles[0]
        v_before, gamma_before = state.v, state.gamma
        tx, ty = task.target()[:2]
        d_before = math.hypot(tx - state.x, ty - state.y)  # d of task.errors, without its heading terms
        command = action_to_command(float(a[0]), float(a[1]), p)
        world.step([command] if self._disturbance is None else self._disturbance.actuate([command]))
        self._elapsed_steps += 1
        d_after = math.hypot(task.target()[0] - state.x, task.target()[1] - state.y)
        event = task.update(state.x, state.y, state.theta)
        collision, clearance = world.contact(0)
        success = task.done
        terms = waypoint_reward_terms(
            d_before, d_after, event is not None, success, collision,
            state.v - v_before, state.gamma - gamma_before, p, CONTROL_PERIOD,
        )
        w = self.reward_weights
        reward = (
            w.progress * terms["progress"]
            + w.waypoint * terms["waypoint"]
            + w.success * terms["success"]
            + w.collision * terms["collision"]
            + w.steering_rate * terms["steering_rate"]
            + w.acceleration * terms["acceleration"]
            + w.time * terms["time"]
        )
        terminated = success or collision
        truncated = not terminated and self._elapsed_steps >= self._max_steps
        info = self._base_info(clearance)
        info["collision"] = collision
        info["is_success"] = success
        info["cost"] = 1.0 if (collision or clearance < self.safety_margin) else 0.0
        info["reward_terms"] = terms
        if event is not None:
            info["switch_error"] = (event.distance, event.heading_error)
            info["switch_inside"] = event.inside
        obs = self._observe()
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), terminated, truncated, info

    def _base_info(self, clearance: float) -> dict[str, Any]:
        s = self.world.vehicles[0]
        return {
            "time": self.world.time,
            "pose": np.array([s.x, s.y, s.theta]),
            "speed": s.v,
            "steering": s.gamma,
            "waypoint_index": self.task.index,
            "target": np.array(self.task.target()),
            "clearance": clearance,
            "collision": False,
            "is_success": False,
            "cost": 0.0,
        }

    # ------------------------------------------------------------ observation
    def _observe(self):
        flat = np.zeros(self.observation_layout.size, dtype=np.float32)
        noise = self._disturbance
        self.last_lidar = fill_waypoint_observation(
            flat, self._slices, self.world, self.task, self.lidar,
            self.sensor_config.n_obstacles if self.sensor_config.map else 0,  # map off: zero rows and mask
            None if noise is None else noise.obstacle_map(self.world),
        )
        if noise is not None:
            noise.perturb(flat, self._slices, self.sensor_config.max_range)
            self.last_lidar = flat[self._slices["lidar"]].astype(np.float64)
        flat.clip(self._obs_low, self._obs_high, out=flat)
        if self.observation_format == "flat":
            return flat
        return self.observation_layout.unflatten(flat)
