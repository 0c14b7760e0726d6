"""MCAFormation: a leader and N car-like followers in formation or in platoon (PettingZoo Parallel API).

This is the dynamic multi-vehicle navigation of the paper's section IV (leader-follower
formation with smooth reconfiguration, Fig. 13-15) and the platoon of section III-B
(Adouane, RoMoCo 2017). The task logic lives in :mod:`mca_gym.tasks.formation`; this class is a
thin front end over :class:`mca_gym.simulator.world.World` and :class:`mca_gym.tasks.formation.FormationTask`.

Description
    A leader drives through its waypoints; every follower tracks its own virtual dynamic
    target. In ``mode="formation"`` follower k's target is node k of the current shape in the
    leader's frame (eq. 15-19); the shape switches from the initial one (default ``triangle``)
    to ``narrow_formation`` (default ``line``) when the leader's map shows a passage ahead that
    the shape cannot pass, and back once the last follower has passed it, every node moving
    continuously (eq. 20-21). In ``mode="platoon"`` follower k tracks the leader's own path a
    curvilinear distance behind the vehicle ahead (sec. III-B, 5 m). All vehicles share one
    pymunk world stepped once per environment step (T_s = 0.1 s); vehicle-vehicle contacts and
    lidar returns come from it.

Agents
    ``follower_0 ... follower_{n-1}``; with ``leader="agent"`` also ``leader`` (listed first).
    Otherwise the leader is driven by the scripted pure pursuit of its reference path
    (``leader="scripted"``, the default) or by ``leader_policy``, any object with SB3's
    ``predict(observation, state, episode_start, deterministic) -> (action, state)``, which
    receives the leader's observation in MCAWaypoint's format (so an analytic single-vehicle
    policy can drive it). The speed commanded to a scripted or policy leader is capped at
    ``task["leader_speed_limit"]`` (default 1.25 ``leader_speed``): followers need speed to spare.

Action Space
    For every agent ``Box(-1, 1, (2,), float32)``: [speed, steering] mapped to [v_min, v_max] and
    [-gamma_max, gamma_max] as in MCAWaypoint (:func:`mca_gym.simulator.vehicle.action_to_command`), under
    the same actuator rate limits. Out-of-range values are clipped; a wrongly shaped or
    non-finite action, a missing or an unknown agent raise ValueError and change nothing.

Observation Space
    Followers: a Dict (``observation_format="dict"``) or the same values as one flat Box
    (``"flat"``), laid out by :class:`mca_gym.tasks.formation.FollowerObservationLayout` (ego
    speed and steering; the virtual target in the ego frame with v_T, omega_T, c_T; the target's
    velocity over the ground, the node's motion during a shape switch included; a one-hot of the
    follower's own label; the other vehicles' positions and velocities; the K nearest obstacle
    ellipses with mask; the lidar).
    A learning leader observes MCAWaypoint's :class:`mca_gym.tasks.observation.ObservationLayout`.

Rewards
    Each agent's reward is ``sum(weight * term)`` of its named terms
    (:class:`mca_gym.tasks.formation.FormationRewardWeights` for followers,
    :class:`mca_gym.config.RewardWeights` for a learning leader), in ``info["reward_terms"]``.
    ``info["cost"]`` is 1.0 when the agent's vehicle ends the step in contact or with a
    clearance below ``safety_margin``, else 0.0.

Info
    Per agent: ``time`` (s), ``pose`` (x, y, theta), ``speed``, ``steering``, ``collision``,
    ``clearance`` (m), ``formation_error`` (distance to the virtual target, m; 0 for the
    leader), ``target`` (x_T, y_T, theta_T, v_T in the world frame; the leader's current
    waypoint for the leader), ``node`` (h, l of the current node, m), ``formation`` (name of the
    shape being reached, ``"platoon"`` in platoon mode), ``leader_pose``, ``waypoint_index``
    (the leader's current waypoint, as in MCAWaypoint), ``is_success``,
    ``cost`` and, after a step, ``reward_terms``.

Starting State
    A layout from ``scenario`` (dict, JSON path or :class:`FormationScenario`), else
    ``options={"layout_seed": s}`` or ``options={"scenario": ...}``, else a layout seed drawn
    from the ``seed_set`` suite with the generator seeded by ``reset(seed=...)``. The world is
    rebuilt on every reset.

Episode End
    Every agent terminates when the leader reaches its final waypoint (``info["is_success"]``)
    or when any vehicle touches anything; every agent is truncated when the scenario's
    ``time_limit`` or ``max_cycles`` steps have elapsed.

Arguments
    ``n_followers`` (2), ``mode`` ("formation" | "platoon"), ``difficulty`` ("open" |
    "obstacles" | "narrow"), ``scenario``, ``seed_set``, ``observation_format``, ``leader``
    ("scripted" | "agent" | "policy"; default: "policy" when ``leader_policy`` is given),
    ``leader_policy``, ``vehicle``, ``sensors``, ``task``
    (:class:`mca_gym.tasks.formation.FormationTaskConfig` or dict), ``reward_weights``,
    ``leader_reward_weights``, ``safety_margin`` (m), ``n_substeps``, ``max_cycles``,
    ``render_mode``, ``render_config`` (:class:`mca_gym.envs.rendering.RenderConfig` or dict),
    ``disturbances`` (:class:`mca_gym.disturbances.Disturbances`, a dict or a YAML file path: as in
    MCAWaypoint, for every vehicle alike and each follower's own observation, plus the leader
    link's delay and loss in formation mode, the followers observing targets built from the
    leader's state as received while rewards, info and metrics keep the true targets). Unknown
    arguments raise ValueError.

Version History
    v0: initial release.
"""

from __future__ import annotations

import inspect
import math
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from mca_gym.config import RewardWeights, SensorConfig, from_mapping
from mca_gym.disturbances import DisturbanceModel, LeaderLink, load_disturbances
from mca_gym.scenarios.formation import (
    FORMATION_DIFFICULTIES,
    MAX_FOLLOWERS,
    FormationScenario,
    FormationScenarioSpec,
    check_starts_clear,
    default_follower_starts,
    generate_formation_scenario,
    load_formation_scenario,
)
from mca_gym.tasks.formation import (
    MODES,
    FollowerObservationLayout,
    FormationRewardWeights,
    FormationTask,
    FormationTaskConfig,
    follower_observations,
    formation_targets,
    weighted,
)
from mca_gym.scenarios.generator import SUITES
from mca_gym.tasks.observation import ObservationLayout, fill_waypoint_observation
from mca_gym.envs.rendering import RenderConfig, RenderingMixin
from mca_gym.simulator.sensors import Lidar
from mca_gym.simulator.vehicle import VehicleParams, action_to_command, validate_action
from mca_gym.validation import check_env_numbers, check_integer, check_reset_options
from mca_gym.simulator.world import World

CONTROL_PERIOD = 0.1
"""T_s, the control period, in s (as in the paper's experiments)."""

LEADER_MODES = ("scripted", "agent", "policy")
"""Who drives the leader."""

_RESET_OPTIONS = {"scenario", "layout_seed"}
_IGNORED_RESET_OPTIONS = {"options"}
"""PettingZoo's API checkers call ``reset(options={"options": 1})`` to probe the signature."""


class FormationParallelEnv(RenderingMixin, ParallelEnv):
    """Leader-follower formation / platoon navigation (see the module docstring)."""

    metadata = {
        "name": "mca_formation_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        n_followers: int = 2,
        mode: str = "formation",
        difficulty: str = "narrow",
        scenario: FormationScenarioSpec | None = None,
        seed_set: str = "train",
        observation_format: str = "dict",
        leader: str | None = None,
        leader_policy: Any = None,
        vehicle: VehicleParams | Mapping[str, Any] | None = None,
        sensors: SensorConfig | Mapping[str, Any] | None = None,
        task: FormationTaskConfig | Mapping[str, Any] | None = None,
        reward_weights: FormationRewardWeights | Mapping[str, Any] | None = None,
        leader_reward_weights: RewardWeights | Mapping[str, Any] | None = None,
        safety_margin: float = 0.5,
        n_substeps: int = 2,
        max_cycles: int | None = None,
        render_mode: str | None = None,
        render_config: RenderConfig | Mapping[str, Any] | None = None,
        disturbances: Any = None,
        **unknown: Any,
    ) -> None:
        if unknown:
            allowed = sorted(n for n in inspect.signature(FormationParallelEnv.__init__).parameters if n not in ("self", "unknown"))
            raise ValueError(f"unknown argument(s) {sorted(unknown)}; allowed: {allowed}")
        n_followers = check_integer(n_followers, "n_followers", 1, MAX_FOLLOWERS)
        if mode not in MODES:
            raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")
        if difficulty not in FORMATION_DIFFICULTIES:
            raise ValueError(f"unknown difficulty {difficulty!r}; known: {list(FORMATION_DIFFICULTIES)}")
        if seed_set not in SUITES:
            raise ValueError(f"unknown seed_set {seed_set!r}; known: {sorted(SUITES)}")
        if observation_format not in ("dict", "flat"):
            raise ValueError(f"observation_format must be 'dict' or 'flat', got {observation_format!r}")
        if leader is None:
            leader = "policy" if leader_policy is not None else "scripted"
        if leader not in LEADER_MODES:
            raise ValueError(f"leader must be one of {list(LEADER_MODES)}, got {leader!r}")
        if (leader == "policy") != (leader_policy is not None):
            raise ValueError("leader_policy is required with leader='policy' and allowed only then")
        if leader_policy is not None and not callable(getattr(leader_policy, "predict", None)):
            raise ValueError("leader_policy must have a predict(observation, state, episode_start, deterministic) method")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        safety_margin, n_substeps = check_env_numbers(safety_margin, n_substeps)
        self.n_followers = int(n_followers)
        self.mode = mode
        self.difficulty = difficulty
        self.seed_set = seed_set
        self.observation_format = observation_format
        self.leader_mode = leader
        self.leader_policy = leader_policy
        self.vehicle_params = from_mapping(VehicleParams, vehicle, "vehicle")
        self.sensor_config = from_mapping(SensorConfig, sensors, "sensors")
        self.task_config = from_mapping(FormationTaskConfig, task, "task")
        self.reward_weights = from_mapping(FormationRewardWeights, reward_weights, "reward_weights")
        self.leader_reward_weights = from_mapping(RewardWeights, leader_reward_weights, "leader_reward_weights")
        cfg = self.task_config
        self._leader_speed_limit = (
            1.25 * cfg.leader_speed if cfg.leader_speed_limit is None else cfg.leader_speed_limit
        )
        self.safety_margin = float(safety_margin)
        self.n_substeps = int(n_substeps)
        self.max_cycles = max_cycles
        self.control_period = CONTROL_PERIOD
        self.render_mode = render_mode
        self.render_config = from_mapping(RenderConfig, render_config, "render_config")
        self.disturbances = load_disturbances(disturbances)
        if self.disturbances.leader_link_active and mode != "formation":
            raise ValueError("disturbances.leader_state_delay_steps and leader_state_loss apply to mode='formation' only")
        self._disturbance = DisturbanceModel(self.disturbances, self.vehicle_params) if self.disturbances.active else None
        self._link: LeaderLink | None = None
        self._fixed_scenario = None if scenario is None else self._load(scenario)

        self.followers = [f"follower_{k}" for k in range(self.n_followers)]
        self.possible_agents = (["leader"] if leader == "agent" else []) + self.followers
        self.agents: list[str] = []
        self._vehicle_of = {name: k + 1 for k, name in enumerate(self.followers)}
        self._vehicle_of["leader"] = 0
        self.lidar = Lidar(self.sensor_config.n_rays, self.sensor_config.max_range)
        sc, vp = self.sensor_config, self.vehicle_params
        self.follower_layout = FollowerObservationLayout(
            n_rays=sc.n_rays, n_obstacles=sc.n_obstacles, v_max=vp.v_max, gamma_max=vp.gamma_max,
            max_range=sc.max_range, n_neighbours=self.n_followers, v_min=vp.v_min,
        )
        self.leader_layout = ObservationLayout(
            n_rays=sc.n_rays, n_obstacles=sc.n_obstacles, v_max=vp.v_max, gamma_max=vp.gamma_max, max_range=sc.max_range
        )
        self._follower_clip = self.follower_layout.clip_low_high()
        self._leader_clip = self.leader_layout.clip_low_high()
        flat = observation_format == "flat"
        f_space = self.follower_layout.flat_space() if flat else self.follower_layout.dict_space()
        self._observation_spaces: dict[str, spaces.Space] = {name: f_space for name in self.followers}
        self._action_spaces = {name: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for name in self.possible_agents}
        if leader == "agent":
            self._observation_spaces["leader"] = (
                self.leader_layout.flat_space() if flat else self.leader_layout.dict_space()
            )
        self.np_random: np.random.Generator | None = None
        self.np_random_seed: int | None = None
        self.scenario: FormationScenario | None = None
        self.world: World | None = None
        self.formation_task: FormationTask | None = None
        self.task = None  # the leader's WaypointTask (what the renderer draws as waypoints)
        self.last_lidar: np.ndarray | None = None
        self._renderer = None

    # ----------------------------------------------------------------------- spaces
    @property
    def max_cycles(self) -> int | None:
        """Steps after which every agent is truncated (None: the scenario's time limit alone)."""
        return self._max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int | None) -> None:
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1):
            raise ValueError(f"max_cycles must be a positive integer or None, got {value!r}")
        self._max_cycles = None if value is None else int(value)

    def observation_space(self, agent: str) -> spaces.Space:
        """The (fixed) observation space of an agent."""
        try:
            return self._observation_spaces[agent]
        except KeyError:
            raise ValueError(f"unknown agent {agent!r}; agents: {self.possible_agents}") from None

    def action_space(self, agent: str) -> spaces.Space:
        """The (fixed) action space of an agent: Box(-1, 1, (2,))."""
        try:
            return self._action_spaces[agent]
        except KeyError:
            raise ValueError(f"unknown agent {agent!r}; agents: {self.possible_agents}") from None

    @property
    def virtual_targets(self) -> np.ndarray | None:
        """Every follower's target (x_T, y_T, theta_T, v_T, omega_T, c_T), world frame (for drawing)."""
        return None if self.formation_task is None else self.formation_task.targets

    # ---------------------------------------------------------------------- episode
    def _load(self, spec: FormationScenarioSpec) -> FormationScenario:
        return load_formation_scenario(spec, self.n_followers, self.vehicle_params.radius, v_max=self.vehicle_params.v_max)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """Start an episode; see "Starting State" in the module docstring for ``options``."""
        options = check_reset_options(options, _RESET_OPTIONS, _IGNORED_RESET_OPTIONS)
        if seed is not None or self.np_random is None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        if "scenario" in options:
            scenario = self._load(options["scenario"])
        elif "layout_seed" in options:
            scenario = self._generate(options["layout_seed"])
        elif self._fixed_scenario is not None:
            scenario = self._fixed_scenario
        else:
            suite = SUITES[self.seed_set]
            scenario = self._generate(suite[int(self.np_random.integers(len(suite)))])
        starts = scenario.follower_starts
        if starts is None:
            if self.mode == "platoon":
                d = self.task_config.platoon_distance
                nodes = np.array([(-(k + 1) * d, 0.0) for k in range(self.n_followers)])
            else:
                nodes = scenario.nodes(scenario.formation)
            starts = default_follower_starts(scenario.leader.start, nodes)
            check_starts_clear(scenario.leader, starts, self.vehicle_params.radius, "follower_starts (default)")
        params, noise = self.vehicle_params, self._disturbance
        if noise is not None:  # the true vehicles; policies keep the nominal vehicle_params
            params = noise.reset(seed, self.np_random_seed, 1 + len(starts), len(scenario.leader.obstacles))
        world = World(
            scenario.leader.obstacles, scenario.leader.walls, [scenario.leader.start, *starts],
            params, CONTROL_PERIOD, self.n_substeps,
        )
        task = FormationTask(scenario, world, self.task_config, self.mode, CONTROL_PERIOD)
        self._link = None
        self._seen = (task.targets, task.target_velocities)  # what the followers' targets are built from
        if noise is not None and self.disturbances.leader_link_active:
            cfg = self.disturbances
            self._link = LeaderLink(cfg.leader_state_delay_steps, cfg.leader_state_loss, noise.rng, task.leader_record(world))
            self._seen = (task.targets.copy(), task.target_velocities.copy())
        self.scenario, self.world, self.formation_task, self.task = scenario, world, task, task.waypoints
        self.agents = self.possible_agents[:]
        self._steps = 0
        self._max_steps = int(math.ceil(scenario.leader.time_limit / CONTROL_PERIOD - 1e-9))
        self._leader_state = None
        self._leader_episode_start = True
        self.last_lidar = None
        if self._renderer is not None:
            self._renderer.reset()
        self._errors = [
            math.hypot(t[0] - v.x, t[1] - v.y) for t, v in zip(task.targets.tolist(), world.vehicles[1:])
        ]
        observations = self._observe()
        infos = {a: self._info(a, world.clearance(self._vehicle_of[a]), False, None) for a in self.agents}
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def _generate(self, layout_seed: int) -> FormationScenario:
        return generate_formation_scenario(layout_seed, self.difficulty, self.n_followers, self.vehicle_params)

    def _validate(self, actions: Any) -> dict[str, np.ndarray]:
        """Each live agent's action as a (2,) array clipped to [-1, 1] (the rule of validate_action)."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        agents = self.agents
        extra = [a for a in actions if a not in agents]
        if extra:
            raise ValueError(f"actions for unknown or finished agent(s) {extra}; live agents: {agents}")
        missing = [a for a in agents if a not in actions]
        if missing:
            raise ValueError(f"missing action(s) for agent(s) {missing}")
        try:  # one array for all agents; on any doubt, validate_action names the problem
            block = np.asarray([actions[a] for a in agents], dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            block = None
        if block is not None and block.shape == (len(agents), 2) and np.isfinite(block).all():
            np.clip(block, -1.0, 1.0, out=block)
            return dict(zip(agents, block))
        return {agent: self.check_action(agent, actions[agent]) for agent in agents}

    def check_action(self, agent: str, action: Any) -> np.ndarray:
        """A live agent's action as a (2,) array clipped to [-1, 1]; ValueError naming the agent otherwise.

        The AEC form (:mod:`mca_gym.envs.formation_v0`) checks every action with it as it is given.
        """
        if agent not in self.agents:
            raise ValueError(f"action for an unknown or finished agent {agent!r}; live agents: {self.agents}")
        try:
            return validate_action(action)
        except ValueError as exc:
            raise ValueError(f"{agent}: {exc}") from None

    def _leader_command(self, actions: dict[str, np.ndarray]) -> tuple[float, float]:
        p = self.vehicle_params
        if self.leader_mode == "agent":
            a = actions["leader"]
            return action_to_command(float(a[0]), float(a[1]), p)
        if self.leader_mode == "scripted":
            v, gamma = self.formation_task.scripted_leader_command(self.world)
        else:
            raw, state = self.leader_policy.predict(
                self._leader_obs, state=self._leader_state,
                episode_start=np.array([self._leader_episode_start]), deterministic=True,
            )
            try:
                arr = np.asarray(raw, dtype=np.float64)
                a = validate_action(arr.reshape(2) if arr.size == 2 else arr)
            except (TypeError, ValueError, OverflowError) as exc:
                raise ValueError(f"leader_policy returned a bad action: {exc}") from None
            self._leader_state = state
            self._leader_episode_start = False
            v, gamma = action_to_command(float(a[0]), float(a[1]), p)
        return min(v, self._leader_speed_limit), gamma

    def step(self, actions: Mapping[str, Any]) -> tuple[
        dict[str, Any], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]
    ]:
        """Advance one control period T_s for every vehicle; returns (obs, rewards, terminations, truncations, infos)."""
        if self.world is None or self.formation_task is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode has ended; call reset()")
        acts = self._validate(actions)
        world, ft, p = self.world, self.formation_task, self.vehicle_params
        vehicles = world.vehicles
        before = [(s.v, s.gamma) for s in vehicles]
        d_before = self._errors  # targets move only in ft.update: the last step's errors still hold
        errors = [0.0] * self.n_followers
        lead = vehicles[0]
        if self.leader_mode == "agent":  # progress toward the waypoint current at the start of the step
            lead_tx, lead_ty = ft.waypoints.target()[:2]
            lead_d_before = math.hypot(lead_tx - lead.x, lead_ty - lead.y)
        commands = [self._leader_command(acts)]
        for k, name in enumerate(self.followers):
            a = acts[name]
            commands.append(action_to_command(float(a[0]), float(a[1]), p))
        world.step(commands if self._disturbance is None else self._disturbance.actuate(commands))
        self._steps += 1
        ft.update(world)
        if self._link is not None:
            formation_targets(self._link.send(ft.leader_record(world)), *self._seen)
        contacts = [world.contact(i) for i in range(len(vehicles))]
        collisions = [collision for collision, _ in contacts]
        success = ft.waypoints.done
        terminated = success or any(collisions)
        limit = self._max_steps if self._max_cycles is None else min(self._max_steps, self._max_cycles)
        truncated = not terminated and self._steps >= limit
        rewards, infos = {}, {}
        for agent in self.agents:
            i = self._vehicle_of[agent]
            clearance = contacts[i][1]
            if i == 0:
                d_after = math.hypot(lead_tx - lead.x, lead_ty - lead.y)
                terms = ft.leader_terms(world, lead_d_before, d_after, before[0][0], before[0][1], collisions[0], success)
                reward, error = weighted(terms, self.leader_reward_weights), 0.0
            else:
                terms, error = ft.follower_terms(i - 1, world, d_before[i - 1], before[i][0], before[i][1], collisions[i], success)
                errors[i - 1] = error
                reward = weighted(terms, self.reward_weights)
            info = self._info(agent, clearance, collisions[i], error)
            info["is_success"] = success
            info["reward_terms"] = terms
            rewards[agent] = reward
            infos[agent] = info
        self._errors = errors
        observations = self._observe()
        terminations = dict.fromkeys(self.agents, terminated)
        truncations = dict.fromkeys(self.agents, truncated)
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _info(self, agent: str, clearance: float, collision: bool, error: float | None) -> dict[str, Any]:
        world, ft = self.world, self.formation_task
        i = self._vehicle_of[agent]
        s = world.vehicles[i]
        lead = world.vehicles[0]
        if i == 0:
            target = np.array(ft.waypoints.target())
            node = np.zeros(2)
            error = 0.0
        else:
            target = ft.targets[i - 1, :4].copy()
            node = ft.nodes[i - 1].copy()
            if error is None:  # at reset
                error = self._errors[i - 1]
        return {
            "time": world.time,
            "pose": np.array([s.x, s.y, s.theta]),
            "speed": s.v,
            "steering": s.gamma,
            "collision": bool(collision),
            "clearance": clearance,
            "formation_error": error,
            "target": target,
            "node": node,
            "formation": ft.shape,
            "leader_pose": np.array([lead.x, lead.y, lead.theta]),
            "waypoint_index": ft.waypoints.index,
            "is_success": False,
            "cost": 1.0 if (collision or clearance < self.safety_margin) else 0.0,
        }

    # ------------------------------------------------------------------ observation
    def _observe(self) -> dict[str, Any]:
        world, ft = self.world, self.formation_task
        k = self.sensor_config.n_obstacles if self.sensor_config.map else 0  # map off: zero rows and mask
        dict_format = self.observation_format == "dict"
        out: dict[str, Any] = {}
        noise = self._disturbance
        seen_map = None if noise is None else noise.obstacle_map(world)
        max_range = self.sensor_config.max_range
        if self.leader_mode != "scripted":
            layout = self.leader_layout
            flat = np.zeros(layout.size, dtype=np.float32)
            self.last_lidar = fill_waypoint_observation(flat, layout.slices, world, ft.waypoints, self.lidar, k, seen_map)
            if noise is not None:
                noise.perturb(flat, layout.slices, max_range)
                self.last_lidar = flat[layout.slices["lidar"]].astype(np.float64)
            flat.clip(*self._leader_clip, out=flat)
            obs = layout.unflatten(flat) if dict_format else flat
            self._leader_obs = obs
            if self.leader_mode == "agent" and self.agents:
                out["leader"] = obs
        layout = self.follower_layout
        block = np.zeros((self.n_followers, layout.size), dtype=np.float32)
        follower_observations(block, layout.slices, world, *self._seen, self.lidar, k, seen_map)
        if noise is not None:
            noise.perturb(block, layout.slices, max_range)
        block.clip(*self._follower_clip, out=block)
        for j, name in enumerate(self.followers):
            out[name] = layout.unflatten(block[j]) if dict_format else block[j]
        return out

