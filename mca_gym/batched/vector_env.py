"""MCAWaypointVectorEnv: N MCAWaypoint episodes in struct-of-arrays numpy, a Gymnasium VectorEnv.

Description
    The single-vehicle task of :class:`mca_gym.envs.waypoint.MCAWaypointEnv`, stepped for all N
    episodes at once with no Python loop over episodes in ``step``: the same vehicle (eq. 6-7,
    :mod:`mca_gym.batched.dynamics`), task (Algorithm 1, eq. 14, :mod:`mca_gym.batched.task`),
    layouts (:func:`mca_gym.scenarios.generator.generate_scenario`, same seed sets), flat observation,
    reward terms, cost, termination and truncation. It exists for training throughput; the
    pymunk env stays the canonical one (the leaderboard scores with it).

    ``gym.make_vec("MCAWaypoint-v0", num_envs=N, vectorization_mode="vector_entry_point")``
    builds it for every registered MCAWaypoint id (plain ``gym.make_vec`` picks it too).

What differs from the pymunk env
    Contacts and clearance are analytic, against the exact ellipses and segments
    (:mod:`mca_gym.batched.contacts`) instead of pymunk's 64-gons, so collision flags, the
    clearance and the cost may differ inside the polygons' ~2 mm tolerance band. Only the flat
    observation exists (``observation_format="flat"``). There is no rendering. Per-episode
    info values are arrays with Gymnasium's ``_key`` masks; ``switch_error`` is an (N, 2) float
    array where SyncVectorEnv would hold tuples.

Autoreset
    ``autoreset_mode`` (``metadata["autoreset_mode"]``) is Gymnasium's ``NEXT_STEP`` by default;
    ``SAME_STEP`` (``final_obs`` / ``final_info`` in the info) and ``DISABLED`` (reset with
    ``options={"reset_mask": mask}``) are supported too.

Starting state
    ``reset(seed=s)`` seeds episode i's generator with ``s + i``, as ``SyncVectorEnv`` seeds its
    copies, and every later layout of episode i is drawn from ``seed_set`` with it exactly as
    the single env draws. ``options={"layout_seed": seeds}`` (one int for all, or one per
    episode) replays given layouts. ``layout_pool=P`` draws P layout seeds once per seeded
    reset and samples episodes among them (layout generation costs 2-3 ms; a pool keeps
    resets to array copies). Generated layouts are cached (``layout_cache_size``).

Arguments
    ``num_envs``, ``difficulty``, ``seed_set``, ``observation_format`` (``"flat"`` only),
    ``vehicle``, ``sensors``, ``reward_weights``, ``safety_margin``, ``n_substeps``,
    ``scenario`` (one fixed layout for every episode), ``autoreset_mode``, ``layout_pool``,
    ``layout_cache_size``, ``final_leg_starts`` (a training curriculum: the probability that a
    reset starts on the layout's final leg, drawn with episode i's generator after its layout,
    as :class:`~mca_gym.envs.waypoint.MCAWaypointEnv` draws it), ``e_dis`` (Algorithm 1's E_dis for
    every layout, m; None: the layout's own), ``backend`` (``"numpy"``, the default, or ``"numba"``: the compiled
    loops of :mod:`mca_gym.batched.numba_kernels`, same results), ``render_mode`` (None only),
    ``disturbances`` (all off only: a non-default value raises ValueError; the pymunk env has them).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mca_gym.batched import contacts, dynamics, task
from mca_gym.batched.layout import LayoutArrays, LayoutCache, layout_arrays
from mca_gym.batched.observe import observe
from mca_gym.batched.reward import TERMS, reward_terms, weighted_sum
from mca_gym.batched.state import BatchState, ObstacleGeometry
from mca_gym.config import RewardWeights, SensorConfig, check_e_dis, waypoint_env_settings
from mca_gym.disturbances import load_disturbances
from mca_gym.envs.waypoint import CONTROL_PERIOD
from mca_gym.scenarios.curriculum import draw_final_leg_blend, final_leg_scenario
from mca_gym.scenarios.generator import SUITES, generate_scenario
from mca_gym.tasks.observation import ObservationLayout
from mca_gym.scenarios.schema import ScenarioSpec, load_scenario
from mca_gym.simulator.sensors import Lidar
from mca_gym.simulator.vehicle import VehicleParams, action_to_command
from mca_gym.simulator.world import CLEARANCE_CAP

_RESET_OPTIONS = {"layout_seed", "reset_mask"}
BACKENDS = ("numpy", "numba")
"""How a step is computed: numpy passes over the batch, or the compiled loops of
:mod:`mca_gym.batched.numba_kernels` (needs numba)."""
_BASE_KEYS = ("time", "pose", "speed", "steering", "waypoint_index", "target", "clearance", "collision", "is_success", "cost")


class MCAWaypointVectorEnv(VectorEnv):
    """N MCAWaypoint episodes in numpy arrays (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        difficulty: str = "cluttered",
        seed_set: str = "train",
        observation_format: str = "flat",
        vehicle: VehicleParams | Mapping[str, Any] | None = None,
        sensors: SensorConfig | Mapping[str, Any] | None = None,
        reward_weights: RewardWeights | Mapping[str, Any] | None = None,
        safety_margin: float = 0.5,
        n_substeps: int = 2,
        scenario: ScenarioSpec | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        layout_pool: int | None = None,
        layout_cache_size: int = 4096,
        backend: str = "numpy",
        render_mode: str | None = None,
        disturbances: Any = None,
        final_leg_starts: float = 0.0,
        e_dis: float | None = None,
    ) -> None:
        if load_disturbances(disturbances).active:
            raise ValueError(
                "disturbances are not supported by the native vector env; use vectorization_mode='sync' "
                "(a SyncVectorEnv of pymunk envs, which take disturbances=)"
            )
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        settings = waypoint_env_settings(
            difficulty, seed_set, vehicle, sensors, reward_weights, safety_margin, n_substeps, final_leg_starts, e_dis
        )
        if observation_format != "flat":
            raise ValueError(f"observation_format must be 'flat' for the native vector env, got {observation_format!r}")
        if render_mode is not None:
            raise ValueError(f"the native vector env does not render: render_mode must be None, got {render_mode!r}")
        if layout_pool is not None and (isinstance(layout_pool, bool) or int(layout_pool) != layout_pool or layout_pool < 1):
            raise ValueError(f"layout_pool must be a positive integer or None, got {layout_pool!r}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
        try:
            mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else AutoresetMode(autoreset_mode)
        except ValueError as exc:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, got {autoreset_mode!r}") from exc
        self.num_envs = int(num_envs)
        settings.apply(self)
        self.observation_format = observation_format
        self.control_period = CONTROL_PERIOD
        self.autoreset_mode = mode
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.render_mode = None
        self.layout_pool = None if layout_pool is None else int(layout_pool)
        self._cache = LayoutCache(difficulty, self.vehicle_params, CONTROL_PERIOD, layout_cache_size)
        self._fixed: LayoutArrays | None = None
        self._fixed_scenario = None
        if scenario is not None:
            self._fixed_scenario = load_scenario(scenario, self.vehicle_params.radius, self.vehicle_params.v_max)
            self._fixed = layout_arrays(self._fixed_scenario, CONTROL_PERIOD)
        self.relative_angles = Lidar(self.sensor_config.n_rays, self.sensor_config.max_range).relative_angles
        self.observation_layout = ObservationLayout(
            n_rays=self.sensor_config.n_rays,
            n_obstacles=self.sensor_config.n_obstacles,
            v_max=self.vehicle_params.v_max,
            gamma_max=self.vehicle_params.gamma_max,
            max_range=self.sensor_config.max_range,
        )
        self._obs_low, self._obs_high = self.observation_layout.clip_low_high()
        self.single_observation_space = self.observation_layout.flat_space()
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.backend = backend
        self._kernels = None
        if backend == "numba":
            try:
                from mca_gym.batched import numba_kernels
            except ImportError as exc:
                raise ValueError(f"backend 'numba' needs the numba package (pip install numba): {exc}") from exc
            self._kernels = numba_kernels
            sl = self.observation_layout.slices
            names = ("ego", "waypoint", "next_waypoint", "is_final", "obstacles", "obstacle_mask", "lidar")
            self._starts = np.array([sl[name].start for name in names], dtype=np.int64)
        self.state = BatchState(self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._pool: list[int] = []
        self._obs = np.zeros((self.num_envs, self.observation_layout.size), dtype=np.float32)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False
        self._any_moving = False

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Start episodes; ``options``: ``layout_seed`` (int or one per env), ``reset_mask`` (bool array)."""
        options = dict(options or {})
        unknown = set(options) - _RESET_OPTIONS
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: {sorted(_RESET_OPTIONS)}")
        seeds = self._per_env_seeds(seed)
        mask = self._reset_mask(options.get("reset_mask"))
        layout_seeds = self._layout_seeds(options.get("layout_seed"))
        if isinstance(seed, int):
            super().reset(seed=seed)
            if self.layout_pool:
                self._pool = []
        rows = np.flatnonzero(mask)
        for i in rows:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
        self._load(rows, None if layout_seeds is None else layout_seeds[rows])
        self._autoreset[rows] = False
        self._started = True
        clearance, self._obs[rows] = self._sense(rows)
        info = self._masked(self._base_info(rows, clearance), rows)
        return self._obs.copy(), info

    def _per_env_seeds(self, seed) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"reset seed must be an int, None or a list of num_envs={self.num_envs} seeds, got {len(seeds)}")
        return seeds

    def _reset_mask(self, mask) -> np.ndarray:
        if mask is None:
            return np.ones(self.num_envs, dtype=bool)
        mask = np.asarray(mask)
        if mask.dtype != np.bool_ or mask.shape != (self.num_envs,) or not mask.any():
            raise ValueError(f"reset option reset_mask must be a bool array of shape ({self.num_envs},) with a True, got {mask!r}")
        return mask

    def _layout_seeds(self, value) -> np.ndarray | None:
        if value is None:
            return None
        arr = np.asarray(value)
        if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.integer) or np.any(arr < 0) or arr.ndim > 1 or (
            arr.ndim == 1 and arr.shape != (self.num_envs,)
        ):
            raise ValueError(
                f"reset option layout_seed must be a non-negative integer or {self.num_envs} of them, got {value!r}"
            )
        return np.broadcast_to(arr, (self.num_envs,)).astype(np.int64)

    def _draw_layout_seed(self, i: int) -> int | None:
        """Episode ``i``'s next layout seed, drawn with its generator like MCAWaypointEnv.reset (None: the fixed scenario)."""
        if self._fixed is not None:
            return None
        suite = SUITES[self.seed_set]
        if self.layout_pool:
            if not self._pool:
                self._pool = [suite[int(self.np_random.integers(len(suite)))] for _ in range(self.layout_pool)]
            return self._pool[int(self._rngs[i].integers(len(self._pool)))]
        return suite[int(self._rngs[i].integers(len(suite)))]

    def _layout(self, i: int, layout_seed: int | None) -> LayoutArrays:
        """The arrays episode ``i`` starts from: the layout, or with probability ``final_leg_starts`` its final leg."""
        blend = draw_final_leg_blend(self._rngs[i], self.final_leg_starts)
        if blend is not None:
            scenario = (
                self._fixed_scenario if layout_seed is None
                else generate_scenario(layout_seed, self.difficulty, self.vehicle_params)
            )
            return layout_arrays(final_leg_scenario(scenario, blend), CONTROL_PERIOD)
        return self._fixed if layout_seed is None else self._cache.get(layout_seed)

    def _load(self, rows: np.ndarray, layout_seeds: np.ndarray | None) -> None:
        for k, i in enumerate(rows):
            seed = self._draw_layout_seed(i) if layout_seeds is None else int(layout_seeds[k])
            layout = self._layout(i, seed)
            if self.e_dis is not None:
                layout = dataclasses.replace(layout, e_dis=self.e_dis)
            self.state.load(i, layout)
            self._any_moving = self._any_moving or bool(np.any(layout.obstacles[:, 5:7] != 0.0))

    def set_e_dis(self, e_dis: float | None) -> None:
        """Set Algorithm 1's E_dis (m; None: each layout's own) from the next reset on; ValueError as the constructor's."""
        self.e_dis = check_e_dis(e_dis)

    # ------------------------------------------------------------------- step
    def step(self, actions):
        """Advance every episode one control period T_s (autoresetting as ``autoreset_mode`` says)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = self._validate_actions(actions)
        p, st, n = self.vehicle_params, self.state, self.num_envs
        resetting = self._autoreset if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(n, dtype=bool)
        v_before, gamma_before = st.v.copy(), st.gamma.copy()
        if self._kernels is not None:
            d_before, d_after, sw = self._advance_compiled(a)
        else:
            d_before = task.target_distance(st)
            v_cmd, gamma_cmd = action_to_command(a[:, 0], a[:, 1], p)
            dynamics.advance(st, v_cmd, gamma_cmd, p, CONTROL_PERIOD, self.n_substeps)
            if self._any_moving:
                st.cx += st.vx * CONTROL_PERIOD
                st.cy += st.vy * CONTROL_PERIOD
            st.elapsed += 1
            d_after = task.target_distance(st)
            sw = task.update(st)
        if resetting.any():
            self._load(np.flatnonzero(resetting), None)
        clearance, obs = self._sense(slice(None))
        collision = clearance < 0.0
        terms = reward_terms(d_before, d_after, sw.switched, sw.success, collision, st.v - v_before, st.gamma - gamma_before, p, CONTROL_PERIOD)
        stepped = ~resetting
        reward = np.where(stepped, weighted_sum(terms, self.reward_weights), 0.0)
        terminated = stepped & (sw.success | collision)
        truncated = stepped & ~terminated & (st.elapsed >= st.max_steps)
        cost = np.where(stepped & (collision | (clearance < self.safety_margin)), 1.0, 0.0)
        info = self._base_info(slice(None), clearance)
        info["collision"] = collision & stepped
        info["is_success"] = sw.success & stepped
        info["cost"] = cost
        info = self._masked(info, slice(None))
        if stepped.any():
            if resetting.any():  # masked-off entries hold zeros, as Gymnasium's vector envs do
                terms = {key: np.where(stepped, value, 0.0) for key, value in terms.items()}
            info["reward_terms"] = self._masked(terms, stepped)
            info["_reward_terms"] = stepped.copy()
        switched = sw.switched & stepped
        if switched.any():
            info["switch_error"] = np.where(switched[:, None], np.stack([sw.distance, sw.heading_error], axis=1), 0.0)
            info["_switch_error"] = switched.copy()
            info["switch_inside"] = sw.inside & switched
            info["_switch_inside"] = switched.copy()
        self._obs = obs
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            info = self._reset_same_step(info, np.flatnonzero(done))
        self._autoreset = done  # read by the next step in NEXT_STEP mode only
        return self._obs.copy(), reward, terminated, truncated, info

    def _validate_actions(self, actions) -> np.ndarray:
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be numeric with shape ({self.num_envs}, 2)") from exc
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2) = (num_envs, (speed, steering)), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite")
        return np.minimum(np.maximum(a, -1.0), 1.0)

    def _reset_same_step(self, info: dict[str, Any], rows: np.ndarray) -> dict[str, Any]:
        """SAME_STEP: keep the final observation and info of ``rows``, then reset them."""
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in rows:
            final_obs[i] = self._obs[i].copy()
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[rows] = True
        info["final_info"] = _restrict(info, mask)
        info["_final_info"] = mask
        info["final_obs"] = final_obs
        info["_final_obs"] = mask.copy()
        self._load(rows, None)
        clearance, self._obs[rows] = self._sense(rows)
        fresh = self._base_info(rows, clearance)
        for key in _BASE_KEYS:
            info[key] = info[key].copy()
            info[key][rows] = fresh[key]
        for key in ("reward_terms", "switch_error", "switch_inside"):
            if f"_{key}" in info:
                info[f"_{key}"] = info[f"_{key}"] & ~mask
        return info

    # -------------------------------------------------------------- builders
    def _advance_compiled(self, a: np.ndarray):
        """The numba backend's dynamics and Algorithm 1: (d_before, d_after, switches)."""
        st, p, n = self.state, self.vehicle_params, self.num_envs
        d_before, d_after, distance, heading_error = (np.empty(n) for _ in range(4))
        switched, success, inside = (np.empty(n, dtype=bool) for _ in range(3))
        self._kernels.advance_and_update(
            np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]), st.x, st.y, st.theta, st.v, st.gamma,
            st.time, st.elapsed, st.wp, st.n_wp, st.done, st.e_dis, st.e_angle,
            st.tx, st.ty, st.tth, st.tcos, st.tsin, st.cx, st.cy, st.vx, st.vy, self._any_moving,
            p.v_min, p.v_max, p.gamma_max, p.accel_max, p.steer_rate_max, p.wheelbase, CONTROL_PERIOD, self.n_substeps,
            d_before, d_after, switched, success, distance, heading_error, inside,
        )  # fmt: skip
        return d_before, d_after, task.Switches(switched, success, distance, heading_error, inside)

    def _sense(self, rows) -> tuple[np.ndarray, np.ndarray]:
        """(clearance, flat observation) of the episodes ``rows``, from one geometry pass."""
        if self._kernels is not None:
            st, layout = self.state, self.observation_layout
            idx = np.arange(self.num_envs) if isinstance(rows, slice) else np.asarray(rows, dtype=np.int64)
            obs = np.empty((len(idx), layout.size), dtype=np.float32)
            clearance = np.empty(len(idx))
            self._kernels.sense(
                idx, st.x, st.y, st.theta, st.v, st.gamma, st.wp, st.n_wp, st.tx, st.ty, st.tth, st.tv,
                st.cx, st.cy, st.a, st.b, st.om, st.vx, st.vy, st.ocos, st.osin, st.amax, st.amin, st.ob_valid,
                st.wx, st.wy, st.ex, st.ey, self.relative_angles, layout.max_range, layout.n_obstacles,
                self.vehicle_params.radius, CLEARANCE_CAP, contacts.EVOLUTE_ITERATIONS, self._starts,
                self._obs_low, self._obs_high, obs, clearance,
            )  # fmt: skip
        else:
            geo = ObstacleGeometry(self.state, rows)
            clearance = contacts.clearance(self.state, self.vehicle_params.radius, geo)
            obs = observe(self.state, geo, self.observation_layout, self.relative_angles, self._obs_low, self._obs_high)
        if not self.sensor_config.map:  # map off: zero obstacle rows and mask, the lidar stays
            sl = self.observation_layout.slices
            obs[:, sl["obstacles"]] = 0.0
            obs[:, sl["obstacle_mask"]] = 0.0
        return clearance, obs

    def _base_info(self, rows, clearance: np.ndarray) -> dict[str, np.ndarray]:
        st = self.state
        x, y, theta, wp = st.x[rows], st.y[rows], st.theta[rows], st.wp[rows]
        n = len(x)
        f = wp + np.arange(n) * st.tx.shape[1]
        target = np.empty((n, 4))
        for col, name in enumerate(("tx", "ty", "tth", "tv")):
            target[:, col] = getattr(st, name)[rows].reshape(-1).take(f)
        pose = np.empty((n, 3))
        pose[:, 0], pose[:, 1], pose[:, 2] = x, y, theta
        return {
            "time": st.time[rows].copy(),
            "pose": pose,
            "speed": st.v[rows].copy(),
            "steering": st.gamma[rows].copy(),
            "waypoint_index": wp.copy(),
            "target": target,
            "clearance": np.asarray(clearance, dtype=float),
            "collision": np.zeros(n, dtype=bool),
            "is_success": np.zeros(n, dtype=bool),
            "cost": np.zeros(n),
        }

    def _masked(self, values: dict[str, np.ndarray], rows) -> dict[str, Any]:
        """Full-size info arrays with their ``_key`` masks from the values of ``rows``
        (a slice or a bool mask: values of every env; an index array: values of those envs).

        The masks of one call are one read-only array.
        """
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[rows] = True
        mask.flags.writeable = False
        scatter = not isinstance(rows, slice) and rows.dtype != np.bool_ and len(rows) != self.num_envs
        out: dict[str, Any] = {}
        for key, value in values.items():
            if scatter:
                arr = np.zeros((self.num_envs,) + value.shape[1:], dtype=value.dtype)
                arr[rows] = value
                value = arr
            out[key] = value
            out[f"_{key}"] = mask
        return out


def _restrict(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """A copy of a vector info dict whose masks are and-ed with ``mask``."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out[key] = _restrict(value, mask)
        elif key.startswith("_"):
            out[key] = value & mask
        else:
            out[key] = value.copy() if isinstance(value, np.ndarray) else value
    return out
