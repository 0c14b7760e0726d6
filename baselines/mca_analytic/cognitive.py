"""The cognitive MCA: plan once, follow the plan in a Frenet frame, replan when it is blocked.

The paper's second way to navigate (sec. II, "reactive versus cognitive"; set-points of
sec. II-C.3.a): a global path is planned by PELC sequences
(:func:`baselines.mca_analytic.planner.plan_path`) and followed with the set-points of
:mod:`baselines.mca_analytic.frenet`, tracked by the common control law (eq. 10-13). Where no
valid plan exists, the reactive MCA (:class:`~baselines.mca_analytic.policy.MCAPolicy`) drives,
and ``last_info`` says so.

Only the observation is read, as by the reactive policy:

* Pose. The observation is in the ego frame and has no pose, but a waypoint is fixed in the
  world while it is current: its ego-frame pose w (x, y and theta_T - theta) and its pose W in
  a frame anchored at the episode's first pose give the vehicle's pose there, P = W o w^-1,
  at every step and without drift. The first step anchors the frame (P = identity, W = w);
  ``next_waypoint`` gives the next waypoint's W; a switch of the current waypoint is seen as
  P jumping by more than ``switch_tolerance`` from the last pose, and the pose is then taken
  from the former next waypoint.
* Map. The obstacle rows (the K nearest ellipses) are taken to the anchored frame. Static ones
  are remembered (the map grows as new ones come into the K nearest); moving ones are kept only
  while observed. The map has no walls: the walls of the current lidar scan
  (:func:`scan_walls`) go to the planner and to the path check.
* Waypoints. Only the current and the next waypoint are observed: the plan runs through those
  two, and a new plan is made from the current pose at every waypoint switch (when the next
  one comes into view).

Following: the Frenet set-point of :mod:`~baselines.mca_analytic.frenet` (the closest point),
tracked with :class:`CognitiveConfig` ``gains``; the path curvature fed to the law is read
``preview`` seconds ahead, since the rate-limited steering lags the plan's.

Replanning. Every ``check_period`` steps the remaining path (``check_horizon`` m of it) is
tested against the map and the lidar's walls: a static ellipse grown by R_R + ``check_margin``
that covers a path sample, a wall within that distance, or a moving ellipse, predicted at the
time the vehicle reaches the sample (at the planned speed, capped by
MCAConfig.prediction_horizon) and grown also by its speed times MCAConfig.reaction_time,
blocks it. A static block is replanned at once. A moving one is replanned round the movers
where the reactive MCA's prediction puts them (:meth:`CognitiveMCAPolicy._predicted_movers`);
where that gives no plan, or one still blocked, the reactive MCA, whose prediction and merging
(selection items 4-5) are built for movers, drives until a plan round them is found (tried
every ``check_period`` steps). A vehicle more than ``max_lateral`` off its path replans too.
Where the planner finds no valid plan, the reactive MCA drives and planning is tried again
every ``retry_period`` steps; ``last_info`` says which (``fallback``, ``reason``).

Final approach: within MCAConfig.final_approach_radius of the final waypoint the reactive
MCA's final approach (stiff gains, stop on the target) drives.

Determinism: the planner runs without a wall-clock budget (:func:`default_planner_config`), so
an episode replays bit for bit (leaderboard ``verify``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from baselines.mca_analytic.control_law import Gains, control_with_errors, recovery_control
from baselines.mca_analytic.limit_cycle import predicted_obstacle
from baselines.mca_analytic.frenet import FrenetFollower, PathSamples, lookahead_speed, point_at, steering_rate_speeds
from baselines.mca_analytic.perception.clustering import scan_points, segment, split_walls
from baselines.mca_analytic.policy import MCAPolicy
from baselines.mca_analytic.selection import EGO_POSE, TRACKING_GAINS, MCAConfig, saturate_and_rate_limit
from mca_gym.simulator.geometry import portable_atan2, wrap_angle
from mca_gym.simulator.vehicle import VehicleParams, command_to_action
from mca_gym.tasks.observation import ObservationLayout
from mca_gym.validation import require_non_negative, require_positive

HALF_PI = 0.5 * math.pi

Pose = tuple[float, float, float]

#: Planner time budget in s that no search reaches (the planner takes only finite budgets).
NO_TIME_BUDGET = 1.0e6

#: plan_path(start_pose, waypoints, obstacles, walls_or_arena, vehicle_params, config) -> path | None
Planner = Callable[..., Any]


@dataclass(frozen=True)
class CognitiveConfig:
    """Parameters of the cognitive mode (the reactive parts keep :class:`MCAConfig`)."""

    lookahead: float = 0.0
    """Arc length in m between the closest point and the tracked set-point (frenet module
    docstring); 0, the paper's set-point, is the closest point itself. Validation layouts of
    MCAWaypoint-v0: 1 m cut the inside of the turns round obstacles by up to 0.4 m (two
    collisions in four layouts), 0.5 m and 0 none."""
    search_length: float = 3.0
    """Arc length in m ahead of the last closest point over which the next one is searched."""
    check_period: int = 5
    """Steps between two tests of the remaining path against the map."""
    check_horizon: float = 20.0
    """Arc length in m of the remaining path that is tested."""
    check_margin: float = 0.2
    """Clearance in m (beyond R_R) below which an obstacle blocks the path."""
    max_lateral: float = 1.5
    """Distance in m from the path beyond which a new plan is made."""
    switch_tolerance: float = 1.0
    """Jump in m of the pose, as computed from the current waypoint, that reveals a switch."""
    retry_period: int = 10
    """Steps between two planning attempts while the reactive MCA drives."""
    gains: Gains = field(default_factory=lambda: TRACKING_GAINS)
    """K of eq. 8-13 for tracking the Frenet set-point."""
    steering_rate_cap: float = math.inf
    """rad/s: the plan's speeds are lowered where following its steering profile would turn the
    wheel faster (:func:`~baselines.mca_analytic.frenet.steering_rate_speeds`); inf keeps them."""
    min_speed: float = 0.8
    """m/s: the lowest speed that cap may ask (never above the planned speed)."""
    brake: float = 0.5
    """m/s^2: deceleration allowed when braking to the cap ahead."""
    preview: float = 0.3
    """s: the path curvature c_T fed to the law is read this far ahead (at the measured speed),
    for the lag of the rate-limited steering. Tuned on 20 validation layouts of MCAWaypoint-v0
    (RMS steering rate, mean; reactive MCA 0.245 rad/s): 0 gave 0.271, 0.2 0.220 (softer gains),
    0.3 0.211, 0.4 0.214, 0.5 0.224, with the same time and least clearance as the reactive MCA."""

    def __post_init__(self) -> None:
        require_non_negative("CognitiveConfig", self, ("lookahead", "preview"))
        require_positive(
            "CognitiveConfig", self,
            ("search_length", "min_speed", "brake", "check_period", "check_horizon", "check_margin", "max_lateral",
             "switch_tolerance", "retry_period"),
        )
        if not self.steering_rate_cap > 0.0:  # math.inf allowed: the planned speeds
            raise ValueError(f"CognitiveConfig.steering_rate_cap must be positive (math.inf allowed), got {self.steering_rate_cap!r}")
        for name in ("check_period", "retry_period"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f"CognitiveConfig.{name} must be an integer number of steps, got {getattr(self, name)!r}")


def default_planner_config(config: MCAConfig) -> Any:
    """The planner's defaults with this MCA's parameters and, in effect, no wall-clock budget
    (:data:`NO_TIME_BUDGET`): the search is bounded by depth and branching alone, so an episode
    replays bit for bit on any machine (a leaderboard entry must verify)."""
    from baselines.mca_analytic.planner import PlannerConfig

    return PlannerConfig(time_budget=NO_TIME_BUDGET, mca=config)


# ------------------------------------------------------------------------ frames
def compose(pose: Pose, local: Sequence[float]) -> Pose:
    """pose o local: the pose ``local`` (x, y, theta) given in the frame ``pose``, in pose's parent frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (pose[0] + c * local[0] - s * local[1], pose[1] + s * local[0] + c * local[1], wrap_angle(pose[2] + local[2]))


def pose_from_landmark(landmark: Pose, seen: Sequence[float]) -> Pose:
    """The vehicle's pose P with landmark = P o seen (seen: the landmark in the ego frame)."""
    theta = wrap_angle(landmark[2] - seen[2])
    c, s = math.cos(theta), math.sin(theta)
    return (landmark[0] - c * seen[0] + s * seen[1], landmark[1] - s * seen[0] - c * seen[1], theta)


def to_ego(pose: Pose, x: float, y: float, theta: float) -> Pose:
    """A pose of the anchored frame in the ego frame of the vehicle at ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = x - pose[0], y - pose[1]
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(theta - pose[2]))


def obstacles_to_anchor(pose: Pose, rows: np.ndarray) -> np.ndarray:
    """Observation rows (x, y, cos 2(Omega-theta), sin 2(Omega-theta), a, b, vx, vy) in the ego
    frame of ``pose`` -> (n, 7) rows (h, k, a, b, Omega, vx, vy) in the anchored frame."""
    rows = np.asarray(rows, dtype=float).reshape(-1, 8)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = np.empty((len(rows), 7))
    out[:, 0] = pose[0] + c * rows[:, 0] - s * rows[:, 1]
    out[:, 1] = pose[1] + s * rows[:, 0] + c * rows[:, 1]
    out[:, 2], out[:, 3] = rows[:, 4], rows[:, 5]
    out[:, 4] = 0.5 * portable_atan2(rows[:, 3], rows[:, 2]) + pose[2]
    out[:, 5] = c * rows[:, 6] - s * rows[:, 7]
    out[:, 6] = s * rows[:, 6] + c * rows[:, 7]
    return out


def blocking_rows(
    xs: np.ndarray, ys: np.ndarray, times: np.ndarray, obstacles: np.ndarray, grow: float, reaction_time: float
) -> np.ndarray:
    """Indices of the obstacles (rows h, k, a, b, Omega, vx, vy) that cover a path sample.

    Sample i is reached at ``times[i]`` (s from now); a moving obstacle is taken where it is then,
    its semi-axes grown by ``grow`` + its speed times ``reaction_time``, a static one by ``grow``.
    The ellipse test is the level F < 1 of eq. 3-5 on the grown ellipse.
    """
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 7)
    if len(obstacles) == 0 or len(xs) == 0:
        return np.zeros(0, dtype=int)
    h, k, a, b, om, vx, vy = (obstacles[:, j : j + 1] for j in range(7))
    speed = np.hypot(vx, vy)
    ga, gb = a + grow + speed * reaction_time, b + grow + speed * reaction_time
    dx = xs[None, :] - (h + vx * times[None, :])
    dy = ys[None, :] - (k + vy * times[None, :])
    c, s = np.cos(om), np.sin(om)
    u, w = (c * dx + s * dy) / ga, (-s * dx + c * dy) / gb
    return np.nonzero(np.any(u * u + w * w < 1.0, axis=1))[0]


def scan_walls(ranges: Sequence[float], max_range: float, pose: Pose) -> np.ndarray:
    """(m, 2, 2) wall segments of one lidar scan, in the anchored frame of ``pose``.

    The obstacle map has no walls; the lidar sees them. The scan's points are clustered and
    their collinear runs taken as wall points as by the lidar perception
    (:func:`~baselines.mca_analytic.perception.clustering.segment`, ``split_walls``); two wall
    points of neighbouring rays in one cluster make a segment.
    """
    n = len(ranges)
    angles = -math.pi + 2.0 * math.pi * np.arange(n) / n  # ray k at heading -pi + 2 pi k / n
    points, rays = scan_points(np.asarray(ranges, dtype=float), angles, max_range)
    segments = []
    for cluster in segment(points, rays, n):
        _, wall = split_walls(points, cluster)
        on_wall = set(wall.tolist())
        order = cluster.tolist()
        for i, j in zip(order[:-1], order[1:]):
            if i in on_wall and j in on_wall:
                segments.append((points[i], points[j]))
    if not segments:
        return np.zeros((0, 2, 2))
    ego = np.asarray(segments, dtype=float)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = np.empty_like(ego)
    out[..., 0] = pose[0] + c * ego[..., 0] - s * ego[..., 1]
    out[..., 1] = pose[1] + s * ego[..., 0] + c * ego[..., 1]
    return out


def near_walls(xs: np.ndarray, ys: np.ndarray, walls: np.ndarray, reach: float) -> bool:
    """Whether a path sample comes within ``reach`` of a wall segment (closed form per segment)."""
    if len(walls) == 0 or len(xs) == 0:
        return False
    p, q = walls[:, 0, :], walls[:, 1, :]
    u = q - p
    den = np.maximum(np.sum(u * u, axis=1), 1e-12)
    dx = xs[:, None] - p[None, :, 0]
    dy = ys[:, None] - p[None, :, 1]
    t = np.clip((dx * u[None, :, 0] + dy * u[None, :, 1]) / den[None, :], 0.0, 1.0)
    ex, ey = dx - t * u[None, :, 0], dy - t * u[None, :, 1]
    return bool(np.any(ex * ex + ey * ey < reach * reach))


# ------------------------------------------------------------------------ the policy
class CognitiveMCAPolicy(MCAPolicy):
    """The cognitive MCA for MCAWaypoint: one observation at a time, state kept per episode.

    ``last_info`` (a dict, after each ``predict``) says what drove the step: ``controller`` is
    'path' (Frenet set-point on the plan), 'final' (the reactive final approach), or 'reactive'
    (no valid plan, or a moving obstacle on the plan); ``fallback`` is True when the reactive
    MCA drove for want of a plan, with ``reason``; ``plans`` counts the plans made this episode
    (``plan_failures`` those that returned None), ``replans`` the ones caused by a blocked path.
    ``last_modes`` holds the reactive controller's mode ('target', 'avoid', 'recover') when it
    drove, else 'path' or 'path-recover'.
    """

    def __init__(
        self,
        layout: ObservationLayout,
        params: VehicleParams,
        config: MCAConfig | None = None,
        use_velocities: bool = True,
        cognitive: CognitiveConfig | None = None,
        planner: Planner | None = None,
        planner_config: Any = None,
    ) -> None:
        super().__init__(layout, params, config, use_velocities)
        self.cognitive = cognitive or CognitiveConfig()
        self._planner = planner
        self.planner_config = planner_config
        self.last_info: dict[str, Any] = {}
        self.reset()

    @classmethod
    def from_env(  # type: ignore[override]
        cls,
        env: Any,
        config: MCAConfig | None = None,
        use_velocities: bool = True,
        cognitive: CognitiveConfig | None = None,
        planner: Planner | None = None,
        planner_config: Any = None,
    ) -> "CognitiveMCAPolicy":
        """Build from an MCAWaypoint env (wrapped or not), like :meth:`MCAPolicy.from_env`."""
        base = MCAPolicy.from_env(env, config, use_velocities)
        return cls(base.layout, base.params, base.config, use_velocities, cognitive, planner, planner_config)

    @property
    def planner(self) -> Planner:
        """The planning function (default :func:`baselines.mca_analytic.planner.plan_path`)."""
        if self._planner is None:
            from baselines.mca_analytic.planner import plan_path

            self._planner = plan_path
            if self.planner_config is None:
                self.planner_config = default_planner_config(self.config)
        return self._planner

    def reset(self) -> None:
        """Forget the episode: the next observation anchors a new frame and is planned from."""
        self.pose: Pose | None = None
        """The vehicle's pose in the frame anchored at the episode's first pose."""
        self.waypoints: list[tuple[float, float, float, float]] = []
        """Waypoints seen so far, (x, y, theta_T, v_T) in the anchored frame; the last two are the
        current and the next one (one at the final waypoint)."""
        self.current = 0
        """Index in ``waypoints`` of the current waypoint."""
        self.static_map: list[np.ndarray] = []
        self.follower: FrenetFollower | None = None
        self.path: Any = None
        self.plan: Any = None
        self._step = 0
        self._blocked_by_mover = False
        self._next_try = 0
        self._stats = {"plans": 0, "plan_failures": 0, "replans": 0}

    # --------------------------------------------------------------- observation bookkeeping
    def _fields(self, observation: Any) -> dict[str, list]:
        if isinstance(observation, Mapping):
            fields = {k: np.asarray(v, dtype=float) for k, v in observation.items()}
        else:
            flat = np.asarray(observation, dtype=float)
            if flat.shape != (self.layout.size,):
                raise ValueError(
                    f"CognitiveMCAPolicy takes one observation at a time: flat shape ({self.layout.size},), got {flat.shape}"
                )
            fields = self.layout.unflatten(flat)
        if np.asarray(fields["ego"]).ndim != 1:
            raise ValueError("CognitiveMCAPolicy takes one observation at a time (it keeps per-episode state), got a batch")
        return {k: np.asarray(v, dtype=float).ravel().tolist() for k, v in fields.items()}

    @staticmethod
    def _seen(waypoint: list) -> tuple[float, float, float]:
        return (waypoint[0], waypoint[1], math.atan2(waypoint[3], waypoint[2]))

    def _track_pose(self, f: dict[str, list]) -> bool:
        """Update pose and waypoints from the observation; True when the waypoints changed."""
        seen_cur, seen_next = self._seen(f["waypoint"]), self._seen(f["next_waypoint"])
        final = f["is_final"][0] > 0.5
        if self.pose is None:
            self.pose = (0.0, 0.0, 0.0)
            self.waypoints = [compose(self.pose, seen_cur) + (f["waypoint"][4],)]
            if not final:
                self.waypoints.append(compose(self.pose, seen_next) + (f["next_waypoint"][4],))
            self.current = 0
            return True
        tol = self.cognitive.switch_tolerance
        pose = pose_from_landmark(self.waypoints[self.current][:3], seen_cur)
        if math.hypot(pose[0] - self.pose[0], pose[1] - self.pose[1]) <= tol:
            self.pose = pose
            return False
        if self.current + 1 < len(self.waypoints):  # the waypoint switched: the former next is current
            pose = pose_from_landmark(self.waypoints[self.current + 1][:3], seen_cur)
            if math.hypot(pose[0] - self.pose[0], pose[1] - self.pose[1]) <= tol:
                self.pose = pose
                self.current += 1
                if not final:
                    self.waypoints.append(compose(pose, seen_next) + (f["next_waypoint"][4],))
                return True
        # neither waypoint fits: a new episode without episode_start
        self.reset()
        return self._track_pose(f)

    def _update_map(self, f: dict[str, list]) -> np.ndarray:
        """Remember the static obstacles seen; (n, 7) anchored rows of the map (moving ones current)."""
        mask = f["obstacle_mask"]
        rows = np.asarray(f["obstacles"], dtype=float).reshape(len(mask), 8)[np.asarray(mask) > 0.5]
        current = obstacles_to_anchor(self.pose, rows)
        static = current[(current[:, 5] == 0.0) & (current[:, 6] == 0.0)]
        for row in static:
            if not any(abs(row[0] - m[0]) < 0.05 and abs(row[1] - m[1]) < 0.05 for m in self.static_map):
                self.static_map.append(row)
        moving = current[(current[:, 5] != 0.0) | (current[:, 6] != 0.0)]
        known = np.array(self.static_map).reshape(-1, 7)
        return np.vstack([known, moving]) if len(moving) else known

    # --------------------------------------------------------------- planning
    def _predicted_movers(self, obstacles: np.ndarray) -> np.ndarray:
        """(n, 5) rows (h, k, a, b, Omega) of the moving obstacles where the reactive MCA's
        prediction puts them (selection item 4: closest approach to a vehicle heading for the
        waypoint, semi-axes grown by their motion over the reaction time)."""
        moving = obstacles[(obstacles[:, 5] != 0.0) | (obstacles[:, 6] != 0.0)]
        px, py = self.pose[0], self.pose[1]
        wx, wy = self.waypoints[self.current][0] - px, self.waypoints[self.current][1] - py
        d = math.hypot(wx, wy)
        v_ref = max(self._speed, self.config.prediction_speed)
        vel = (v_ref * wx / d, v_ref * wy / d) if d > 0.0 else (0.0, 0.0)
        rows = []
        for h, k, a, b, om, ux, uy in moving.tolist():
            x, y, grow = predicted_obstacle(
                (h - px, k - py), (ux, uy), vel, self.config.prediction_horizon, self.config.reaction_time
            )
            rows.append((x + px, y + py, a + grow, b + grow, om))
        return np.array(rows, dtype=float).reshape(-1, 5)

    def _plan(self, obstacles: np.ndarray, walls: np.ndarray, replan: bool, movers: bool = False) -> bool:
        """Plan from the current pose through the current (and next) waypoint; True on success.

        The static map is planned round; with ``movers``, the moving obstacles too, where they
        are predicted (:meth:`_predicted_movers`).
        """
        self._stats["plans"] += 1
        self._stats["replans"] += int(replan)
        targets = np.array(self.waypoints[self.current :], dtype=float)[:, (0, 1, 3)]  # (x, y, v_T)
        static = obstacles[(obstacles[:, 5] == 0.0) & (obstacles[:, 6] == 0.0), :5]
        if movers:
            static = np.vstack([static, self._predicted_movers(obstacles)])
        start = self.pose + (self._speed, self._steering)
        path = self.planner(start, targets, static, walls if len(walls) else None, self.params, self.planner_config)
        if path is None:
            self._stats["plan_failures"] += 1
            self.path, self.follower = None, None
            self._next_try = self._step + self.cognitive.retry_period
            return False
        cfg = self.cognitive
        self.plan = path
        """The planner's last result (its sequence, candidates, cost)."""
        if cfg.steering_rate_cap != math.inf:
            speed = steering_rate_speeds(path, self.params.wheelbase, cfg.steering_rate_cap, cfg.brake, cfg.min_speed)
            path = PathSamples(path.x, path.y, path.theta, speed, path.curvature, path.s)
        self.path = path
        self.follower = FrenetFollower(path, cfg.lookahead, cfg.search_length)
        self._blocked_by_mover = False
        return True

    def _plan_round_movers(self, obstacles: np.ndarray, walls: np.ndarray) -> None:
        """A moving obstacle blocks the plan: plan round where the movers are predicted; if that
        fails or is still blocked, the reactive MCA drives (and this is tried again later)."""
        if self._plan(obstacles, walls, replan=True, movers=True) and not len(self._blockers(obstacles, walls)[0]):
            return
        self.path, self.follower, self._blocked_by_mover = None, None, True

    def _blockers(self, obstacles: np.ndarray, walls: np.ndarray) -> tuple[np.ndarray, bool]:
        """(rows of ``obstacles`` that block the remaining path, whether a wall does): module docstring."""
        path, seg = self.path, self.follower.segment
        s = np.asarray(path.s, dtype=float)
        stop = int(np.searchsorted(s, s[seg] + self.cognitive.check_horizon, side="right"))
        xs, ys = np.asarray(path.x, dtype=float)[seg:stop], np.asarray(path.y, dtype=float)[seg:stop]
        speed = np.maximum(np.asarray(path.speed, dtype=float)[seg:stop], self.config.prediction_speed)
        ds = np.diff(s[seg:stop], prepend=s[seg])
        times = np.minimum(np.cumsum(ds / speed), self.config.prediction_horizon)
        grow = self.params.radius + self.cognitive.check_margin
        return blocking_rows(xs, ys, times, obstacles, grow, self.config.reaction_time), near_walls(xs, ys, walls, grow)

    # --------------------------------------------------------------- control
    def _follow(self, f: dict[str, list]) -> tuple[float, float, bool]:
        """(v, gamma, recovered) of the control law toward the Frenet set-point."""
        proj, target = self.follower.setpoint(self.pose[:2])
        self.last_info["lateral"] = proj.lateral
        gains = self.cognitive.gains
        v_t = lookahead_speed(target.speed, self.cognitive.lookahead, gains)
        x_t, y_t, th_t = to_ego(self.pose, target.x, target.y, target.theta)
        c_t = target.curvature
        if self.cognitive.preview > 0.0:
            c_t = point_at(self.path, target.s + self.cognitive.preview * max(f["ego"][0], 0.0)).curvature
        set_point = (x_t, y_t, th_t, v_t, c_t)
        v, gamma, errors = control_with_errors(
            EGO_POSE, set_point, gains, self.params.wheelbase, self.config.regularization, self.config.line_scale
        )
        e_th = errors[3]
        if not -HALF_PI < e_th < HALF_PI or v <= 0.0:
            v, gamma = recovery_control(EGO_POSE, set_point, self.params, self.config.recovery, avoid_orbit=False)
            return v, gamma, True
        return v, gamma, False

    def _reactive(self, f: dict[str, list]) -> tuple[float, float]:
        return self._act_lists(f["ego"], f["waypoint"], f["obstacles"], f["obstacle_mask"])

    def act_fields(self, f: dict[str, list]) -> tuple[float, float]:
        """Normalized action for one observation given as plain lists of its fields."""
        self.last_modes = []
        self.last_info = {}
        changed = self._track_pose(f)
        self._speed, self._steering = f["ego"][0], f["ego"][1]
        obstacles = self._update_map(f)
        cfg = self.cognitive
        checking = self._step % cfg.check_period == 0 and (self.follower is not None or self._blocked_by_mover)
        retrying = self.follower is None and not self._blocked_by_mover and self._step >= self._next_try
        walls = scan_walls(f["lidar"], self.layout.max_range, self.pose) if changed or checking or retrying else None
        if changed:
            self._plan(obstacles, walls, replan=False)
        elif checking:
            if self.follower is not None:
                proj = self.follower.project(self.pose[:2])
                blockers, wall_hit = self._blockers(obstacles, walls)
                if abs(proj.lateral) > cfg.max_lateral:
                    self._plan(obstacles, walls, replan=True)
                elif len(blockers) and np.any(obstacles[blockers, 5:7] != 0.0):
                    self._plan_round_movers(obstacles, walls)
                elif len(blockers) or wall_hit:
                    self._plan(obstacles, walls, replan=True)
            else:  # a mover blocked the plan: plan again
                self._plan_round_movers(obstacles, walls)
        elif retrying:
            self._plan(obstacles, walls, replan=True)
        self._step += 1

        x_w, y_w = f["waypoint"][0], f["waypoint"][1]
        final = f["is_final"][0] > 0.5
        if final and x_w * x_w + y_w * y_w <= self.config.final_approach_radius**2:
            self.last_info.update(controller="final", fallback=False)
            action = self._reactive(f)
        elif self.follower is None:
            reason = "a moving obstacle blocks the plan" if self._blocked_by_mover else "no valid plan"
            self.last_info.update(controller="reactive", fallback=not self._blocked_by_mover, reason=reason)
            action = self._reactive(f)
        else:
            v, gamma, recovered = self._follow(f)
            v, gamma = saturate_and_rate_limit(v, gamma, f["ego"][0], f["ego"][1], self.params, self.config.control_period)
            self.last_modes.append("path-recover" if recovered else "path")
            self.last_info.update(controller="path", fallback=False)
            action = command_to_action(v, gamma, self.params)
        self.last_info.update(self._stats, pose=self.pose)
        return action

    def predict(
        self,
        observation: np.ndarray | Mapping[str, np.ndarray],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's predict for one observation (Dict or flat); ``episode_start`` true resets the episode."""
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        action = self.act_fields(self._fields(observation))
        return np.array(action, dtype=np.float32), state


def mca_cognitive(env: Any) -> CognitiveMCAPolicy:
    """The leaderboard factory of the ``mca-cognitive`` spec: the cognitive MCA with its defaults."""
    return CognitiveMCAPolicy.from_env(env)
