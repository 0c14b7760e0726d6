"""Global planning by sequences of PELC (paper, sec. II-B.2 and Fig. 4, after its ref. [22]).

"As global planner, the aim is to find the optimal (or sub-optimal) global path leading the
vehicle from its initial configuration until a final configuration while avoiding all the
hindering obstacles", with invalid PELCs discarded (the "+" paths of Fig. 4). Here:

1. From the start, the vehicle is simulated with the kinematic model (eq. 6, the exact arc of
   :func:`~mca_gym.simulator.vehicle.integrate_arc`) under the actuator limits (saturation and
   rate limits, :func:`~baselines.mca_analytic.selection.saturate_and_rate_limit`), driven by the
   control law of eq. 10-13: toward the current waypoint (Algorithm 1 switches waypoints, the
   waypoint law of the reactive MCA with its cut guard), or along the PELC
   (:mod:`~baselines.mca_analytic.pelc`, set-point of sec. II-C.3.b) of the obstacle that hinders.
2. An obstacle hinders by the reactive MCA's rule (:func:`~baselines.mca_analytic.selection.closest_hindering`:
   x_RO < 0 in its frame R_OT and the straight way to the waypoint meets its ellipse of
   influence); the vehicle leaves the PELC when it no longer hinders (x_RO >= 0 or a free way).
3. When an obstacle starts to hinder with no decision yet, the simulation branches: one
   candidate per direction r = +-1 and per PELC offset R_R + margin (``PlannerConfig.margins``).
   Each candidate is simulated until the next undecided hindering obstacle, the final waypoint,
   or its end: a clearance (vehicle circle to any ellipse or wall) below
   ``clearance_margin``, leaving the arena, or ``max_steps``; those are invalid (Fig. 4's "+").
4. Search: a beam over the tree of decisions. At each depth every kept sequence is branched, and
   the ``max_branching`` cheapest valid partial sequences, by cost so far plus the straight-line
   length still to go (a lower bound), are kept; a partial sequence that cannot beat the best
   complete one is dropped. The search stops at ``max_depth`` decisions, after
   ``max_candidates`` simulated candidates, or when ``time_budget`` seconds of wall clock have
   passed; the best complete sequence found is returned then, None if there is none. The first
   two bounds are deterministic (the same inputs give the same plan on any machine); the clock
   is only a guard against a pathological scene, set well above what the shipped layouts need
   (benchmarks/bench_planning.py), since a plan cut by it depends on the machine's load.

Cost of a path: its length L plus ``curvature_weight`` times the integral of c^2 ds (plus
``margin_penalty`` per decision on a margin other than the first, where several are given). The
curvature term ranks two paths of nearly the same length by how hard they turn (a quarter turn at
the minimum turning radius 2.34 m adds 0.67 m at the default 1 m^2), which is what the
benchmark's smoothness metric (RMS steering rate) sees; 0 gives the shortest path alone.

Obstacles are taken as static at their given place (a moving obstacle is the follower's and the
replanner's business). Everything is in one planning frame (the caller's, e.g. anchored at the
episode's first pose).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from baselines.mca_analytic.control_law import control_with_errors, recovery_control
from baselines.mca_analytic.limit_cycle import avoidance_direction, to_obstacle_frame
from baselines.mca_analytic.pelc import ellipse_signed_distance, pelc_setpoint
from baselines.mca_analytic.selection import (
    MCAConfig,
    _needs_recovery,
    _reach,
    closest_hindering,
    saturate_and_rate_limit,
)
from mca_gym.scenarios.schema import DEFAULT_WAYPOINT_SPEED
from mca_gym.simulator.geometry import point_segment_distance
from mca_gym.simulator.vehicle import VehicleParams, integrate_arc
from mca_gym.tasks.waypoint import WaypointTask
from mca_gym.validation import check_integer, check_number, require_non_negative, require_positive


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of :func:`plan_path`."""

    margins: tuple[float, ...] = (0.6,)
    """Margins in m added to R_R to give the PELC offsets the search branches over (each with
    r = +-1). The first one also sizes the ellipse of influence of the hindering test (R_R +
    margin, as the reactive MCA's ``MCAConfig.margin``); the others (e.g. a tighter one for
    gaps narrower than two first-margin PELCs) cost ``margin_penalty`` per use."""
    margin_penalty: float = 2.0
    """Cost in m added for each decision that uses a margin other than the first: a tighter
    PELC is taken only where it saves more than this or where the first margin fails."""
    clearance_margin: float = 0.3
    """Least clearance in m between the vehicle's circle and any obstacle ellipse or wall along a
    valid candidate."""
    curvature_weight: float = 1.0
    """Weight in m^2 of the integral of c^2 ds in the cost (module docstring); 0 for length only."""
    max_depth: int = 16
    """Most avoidance decisions in a sequence; a deeper one is dropped."""
    max_branching: int = 4
    """Partial sequences kept at each depth of the search (the beam's width)."""
    max_candidates: int = 64
    """Most candidates simulated in one search (a deterministic bound on its cost)."""
    time_budget: float = 5.0
    """Wall-clock seconds after which no new candidate is simulated (a guard only: a plan cut by
    it depends on the machine's load)."""
    max_steps: int = 2000
    """Most control periods simulated for one candidate; a candidate that needs more is invalid."""
    e_dis: float = 0.5
    """E_dis of Algorithm 1, in m (the task's default)."""
    e_angle: float = 0.35
    """E_angle of Algorithm 1, in rad (the task's default)."""
    mca: MCAConfig = field(default_factory=MCAConfig)
    """The reactive MCA's parameters used in the simulation: gains, mu and R_S of the cycle (here
    the PELC), the avoidance speed, the cut guard, the control period."""

    def __post_init__(self) -> None:
        if not isinstance(self.margins, tuple) or not self.margins:
            raise ValueError(f"PlannerConfig.margins must be a non-empty tuple of distances, got {self.margins!r}")
        for i, m in enumerate(self.margins):
            check_number(m, f"PlannerConfig.margins[{i}]", 0.0)
        require_non_negative("PlannerConfig", self, ("clearance_margin", "curvature_weight", "margin_penalty"))
        require_positive("PlannerConfig", self, ("time_budget", "e_dis", "e_angle"))
        check_integer(self.max_depth, "PlannerConfig.max_depth", 0, 10_000)
        check_integer(self.max_branching, "PlannerConfig.max_branching", 1, 10_000)
        check_integer(self.max_candidates, "PlannerConfig.max_candidates", 1, 10_000_000)
        check_integer(self.max_steps, "PlannerConfig.max_steps", 1, 10_000_000)
        if not isinstance(self.mca, MCAConfig):
            raise ValueError(f"PlannerConfig.mca must be an MCAConfig, got {type(self.mca).__name__}")


@dataclass(frozen=True)
class Choice:
    """One avoidance decision of a sequence."""

    obstacle: int
    """Row of the obstacle in the planner's ``obstacles``."""
    waypoint_index: int
    """Waypoint the vehicle was heading to when the obstacle started to hinder."""
    r: int
    """Direction of the PELC: +1 clockwise, -1 counter-clockwise."""
    offset: float
    """Distance in m of the PELC from the obstacle's ellipse (R_R + margin)."""


@dataclass(frozen=True)
class Candidate:
    """One simulated candidate: a choice and the path it gave, up to the next decision."""

    choice: Choice
    depth: int
    """1 for a decision of the first hindering obstacle, and so on."""
    x: np.ndarray
    y: np.ndarray
    valid: bool
    outcome: str
    """'branch' (reached the next decision), 'complete' (the final waypoint), 'collision',
    'arena' (left the arena), 'steps' (max_steps) or 'depth' (max_depth)."""
    cost: float
    """Cost (module docstring) of the whole path from the start to the candidate's end, in m."""


@dataclass(frozen=True)
class PlannedPath:
    """A planned path through all the waypoints (samples one control period apart)."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    """Heading in rad (not wrapped)."""
    speed: np.ndarray
    """Planned speed in m/s (the simulated vehicle's, reaching the sample)."""
    curvature: np.ndarray
    """Path curvature tan(gamma) / l_b in 1/m (eq. 7)."""
    s: np.ndarray
    """Arc length from the start, in m."""
    waypoint_index: np.ndarray
    """Waypoint each sample heads to (Algorithm 1's current one)."""
    sequence: tuple[Choice, ...]
    """The chosen avoidance decisions, in order."""
    candidates: tuple[Candidate, ...]
    """Every simulated candidate, valid or not (for Fig. 4-like pictures)."""
    cost: float
    """Length plus curvature_weight * integral of c^2 ds, in m."""
    planning_time: float
    """Wall-clock seconds the search took."""


# ------------------------------------------------------------------------ inputs
def _rows(value: object, width: int, name: str) -> list[tuple[float, ...]]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"plan_path {name} must be numeric rows of {width}, got {value!r}"[:300]) from exc
    if arr.size == 0:
        return []
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"plan_path {name} must have shape (n, {width}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"plan_path {name} must be finite")
    return [tuple(row) for row in arr.tolist()]


def _walls(value: object) -> tuple[list[tuple[tuple[float, float], tuple[float, float]]], tuple[float, ...] | None]:
    """(wall segments, arena box or None) from None, an (N, 2, 2) array of segments or a box
    (x_min, y_min, x_max, y_max), whose four sides become walls."""
    if value is None:
        return [], None
    arr = np.asarray(value, dtype=float)
    if arr.shape == (4,):
        x0, y0, x1, y1 = arr.tolist()
        if not (np.all(np.isfinite(arr)) and x0 < x1 and y0 < y1):
            raise ValueError(f"plan_path walls_or_arena box must be finite (x_min, y_min, x_max, y_max), got {arr.tolist()}")
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        return [(corners[i], corners[(i + 1) % 4]) for i in range(4)], (x0, y0, x1, y1)
    if arr.size == 0:
        return [], None
    if arr.ndim != 3 or arr.shape[1:] != (2, 2) or not np.all(np.isfinite(arr)):
        raise ValueError(f"plan_path walls_or_arena must be None, a box of 4 numbers or finite (n, 2, 2) segments, got shape {arr.shape}")
    return [((float(p[0]), float(p[1])), (float(q[0]), float(q[1]))) for p, q in arr.tolist() if p != q], None


# ------------------------------------------------------------------------ simulation
@dataclass
class _Node:
    """A simulated stretch of path and the state at its end."""

    parent: "_Node | None"
    choice: Choice | None
    depth: int
    decisions: dict
    samples: list  # (x, y, theta, v, curvature, waypoint index) per control period
    state: tuple  # (x, y, theta, v, gamma, waypoint index)
    length: float
    bend: float  # integral of c^2 ds
    penalty: float = 0.0  # margin_penalty times the decisions off the first margin
    outcome: str = "branch"
    pending: tuple[int, int] | None = None  # (obstacle, waypoint index) awaiting a decision


@dataclass(frozen=True)
class _World:
    """What the simulation reads: obstacles (with their bounding radius), walls, waypoints."""

    obstacles: list
    walls: list
    box: tuple | None
    task: WaypointTask
    params: VehicleParams
    config: PlannerConfig


def _clearance_ok(x: float, y: float, world: _World) -> bool:
    """Whether the vehicle's circle at (x, y) keeps clearance_margin from every ellipse and wall."""
    need = world.params.radius + world.config.clearance_margin
    for h, k, a, b, om, reach in world.obstacles:
        if math.hypot(x - h, y - k) - reach < need and ellipse_signed_distance(x, y, (h, k, a, b, om))[0] < need:
            return False
    for p, q in world.walls:
        if point_segment_distance(x, y, p, q) < need:
            return False
    box = world.box
    return box is None or (box[0] < x < box[2] and box[1] < y < box[3])


def _follow_pelc(pose: tuple, ellipse: tuple, r: int, offset: float, world: _World) -> tuple[float, float]:
    """(v, gamma) tracking the PELC set-point (sec. II-C.3.b) with the control law (eq. 10-13)."""
    cfg, params = world.config.mca, world.params
    sx, sy, sth = pelc_setpoint(pose[:2], ellipse, offset, r, cfg.mu, cfg.R_S)
    target = (sx, sy, sth, cfg.avoid_speed, 0.0)
    v, gamma, errors = control_with_errors(pose, target, cfg.gains, params.wheelbase, cfg.regularization, cfg.line_scale)
    if _needs_recovery(errors, v):
        v, gamma = recovery_control(pose, target, params, cfg.recovery, avoid_orbit=False)
    return v, gamma


def _toward_waypoint(pose: tuple, target: tuple, decisions: dict, index: int, world: _World) -> tuple[float, float]:
    """(v, gamma) of the waypoint law in the vehicle's frame, with the reactive MCA's cut guard
    (selection's item 3) on the PELCs of the obstacles within guard_margin of them."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = target[0] - x, target[1] - y
    cfg = world.config.mca
    v, gamma, _ = _reach(c * dx + s * dy, -s * dx + c * dy, target[2] - th, target[3], world.params, cfg)
    if not cfg.cut_guard:
        return v, gamma
    offset0 = world.params.radius + world.config.margins[0]
    for j, (h, k, a, b, om, reach) in enumerate(world.obstacles):
        if math.hypot(x - h, y - k) - reach > offset0 + cfg.guard_margin:
            continue
        ellipse = (h, k, a, b, om)
        decided = decisions.get((j, index))
        r, offset = decided if decided else (avoidance_direction(to_obstacle_frame((x, y), (h, k), target[:2])[1]), offset0)
        if ellipse_signed_distance(x, y, ellipse)[0] >= offset + cfg.guard_margin:
            continue
        v_a, gamma_a = _follow_pelc(pose, ellipse, r, offset, world)
        if r * (gamma_a - gamma) > 0.0:
            return v_a, gamma_a
    return v, gamma


def _simulate(node: _Node, world: _World) -> _Node:
    """Drive from the node's state with its decisions until a new decision is needed, the final
    waypoint is reached, or the candidate fails; fills in the node's samples and outcome."""
    x, y, th, v, gamma, index = node.state
    params, cfg = world.params, world.config
    dt = cfg.mca.control_period
    task = world.task
    rel = [(h, k, a, b, om) for h, k, a, b, om, _ in world.obstacles]
    margin0 = cfg.margins[0]
    samples = node.samples
    for _ in range(cfg.max_steps):
        task.index, task.done = index, False
        task.update(x, y, th)
        if task.done:
            node.outcome = "complete"
            break
        index = task.index
        target = task.target()
        pose = (x, y, th)
        j = None
        if rel:
            shifted = [(h - x, k - y, a, b, om) for h, k, a, b, om in rel]
            j = closest_hindering(shifted, (target[0] - x, target[1] - y), params.radius, margin0)
        if j is not None:
            decided = node.decisions.get((j, index))
            if decided is None:
                node.pending = (j, index)
                node.outcome = "branch"
                break
            v_c, g_c = _follow_pelc(pose, rel[j], decided[0], decided[1], world)
        else:
            v_c, g_c = _toward_waypoint(pose, target, node.decisions, index, world)
        v, gamma = saturate_and_rate_limit(v_c, g_c, v, gamma, params, dt)
        x, y, th = integrate_arc(x, y, th, v, gamma, params.wheelbase, dt)
        c = math.tan(gamma) / params.wheelbase
        step = v * dt
        node.length += step
        node.bend += c * c * step
        samples.append((x, y, th, v, c, index))
        if not _clearance_ok(x, y, world):
            node.outcome = "arena" if world.box is not None and not (world.box[0] < x < world.box[2] and world.box[1] < y < world.box[3]) else "collision"
            break
    else:
        node.outcome = "steps"
    node.state = (x, y, th, v, gamma, index)
    return node


# ------------------------------------------------------------------------ search
def _to_go(node: _Node, world: _World) -> float:
    """Straight-line length from the node's end through the remaining waypoints (a lower bound)."""
    x, y, _, _, _, index = node.state
    rows = world.task.targets
    total = math.hypot(rows[index, 0] - x, rows[index, 1] - y)
    for j in range(index, len(rows) - 1):
        total += math.hypot(rows[j + 1, 0] - rows[j, 0], rows[j + 1, 1] - rows[j, 1])
    return total


def _cost(node: _Node, world: _World) -> float:
    return node.length + world.config.curvature_weight * node.bend + node.penalty


def _choices(node: _Node, world: _World) -> list[Choice]:
    """The candidates at the node's pending decision: the y_RO rule's direction first."""
    j, index = node.pending
    h, k = world.obstacles[j][:2]
    x, y = node.state[:2]
    target = world.task.targets[index]
    first = avoidance_direction(to_obstacle_frame((x, y), (h, k), (target[0], target[1]))[1])
    return [
        Choice(j, index, r, world.params.radius + m) for m in world.config.margins for r in (first, -first)
    ]


def _path(best: _Node, candidates: list[Candidate], world: _World, elapsed: float) -> PlannedPath:
    chain, sequence = [], []
    node = best
    while node is not None:
        chain.append(node)
        if node.choice is not None:
            sequence.append(node.choice)
        node = node.parent
    rows = [row for n in reversed(chain) for row in n.samples]
    arr = np.array(rows, dtype=float).reshape(-1, 6)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(arr[:, 0]), np.diff(arr[:, 1])))])
    return PlannedPath(
        x=arr[:, 0], y=arr[:, 1], theta=arr[:, 2], speed=arr[:, 3], curvature=arr[:, 4], s=s,
        waypoint_index=arr[:, 5].astype(int), sequence=tuple(reversed(sequence)),
        candidates=tuple(candidates), cost=_cost(best, world), planning_time=elapsed,
    )


def plan_path(
    start_pose: Sequence[float],
    waypoints: object,
    obstacles: object,
    walls_or_arena: object = None,
    vehicle_params: VehicleParams | None = None,
    config: PlannerConfig | None = None,
) -> PlannedPath | None:
    """The best valid PELC sequence through all the waypoints (module docstring), or None.

    start_pose = (x, y, theta) or (x, y, theta, speed, steering); waypoints = (N, 2) rows
    (x, y), or (N, 3) rows (x, y, v_T) (with 2 columns v_T is the scenario default, 0 for the
    last); obstacles = (K, 5) rows (h, k, a, b, Omega); walls_or_arena = None, (M, 2, 2) wall
    segments, or an arena box (x_min, y_min, x_max, y_max). All in one frame, in m and rad.
    """
    t0 = time.perf_counter()
    params = vehicle_params or VehicleParams()
    config = config or PlannerConfig()
    pose = [check_number(v, f"plan_path start_pose[{i}]") for i, v in enumerate(start_pose)]
    if len(pose) not in (3, 5):
        raise ValueError(f"plan_path start_pose must be (x, y, theta) or (x, y, theta, speed, steering), got {len(pose)} numbers")
    if len(pose) == 3:
        pose += [0.0, 0.0]
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim == 2 and wp.shape[1] == 2 and len(wp):
        wp = np.column_stack([wp, np.full(len(wp), DEFAULT_WAYPOINT_SPEED)])
        wp[-1, 2] = 0.0
    wp_rows = _rows(wp, 3, "waypoints")
    if not wp_rows:
        raise ValueError("plan_path waypoints must hold at least one waypoint")
    if any(row[2] < 0.0 for row in wp_rows):
        raise ValueError("plan_path waypoints set-point speeds v_T must be >= 0")
    obs = []
    for i, (h, k, a, b, om) in enumerate(_rows(obstacles, 5, "obstacles")):
        if not (a > 0.0 and b > 0.0):
            raise ValueError(f"plan_path obstacles[{i}] semi-axes must be positive, got {(a, b)}")
        obs.append((h, k, a, b, om, max(a, b)))
    walls, box = _walls(walls_or_arena)
    task = WaypointTask((pose[0], pose[1]), np.array(wp_rows), config.e_dis, config.e_angle)
    world = _World(obs, walls, box, task, params, config)

    root = _simulate(_Node(None, None, 0, {}, [(*pose[:3], pose[3], math.tan(pose[4]) / params.wheelbase, 0)],
                           (*pose, 0), 0.0, 0.0), world)
    candidates: list[Candidate] = []
    if root.outcome == "complete":
        return _path(root, candidates, world, time.perf_counter() - t0)
    if root.outcome != "branch":
        return None
    best: _Node | None = None
    frontier = [root]
    out_of_budget = False
    for depth in range(1, config.max_depth + 1):
        children = []
        for parent in frontier:
            for choice in _choices(parent, world):
                if len(candidates) >= config.max_candidates or time.perf_counter() - t0 > config.time_budget:
                    out_of_budget = True
                    break
                decisions = dict(parent.decisions)
                decisions[(choice.obstacle, choice.waypoint_index)] = (choice.r, choice.offset)
                penalty = parent.penalty + (config.margin_penalty if choice.offset != params.radius + config.margins[0] else 0.0)
                child = _simulate(
                    _Node(parent, choice, depth, decisions, [], parent.state, parent.length, parent.bend, penalty=penalty), world
                )
                if child.outcome == "branch" and depth == config.max_depth:
                    child.outcome = "depth"
                valid = child.outcome in ("branch", "complete")
                xy = np.array([parent.state[:2]] + [row[:2] for row in child.samples])  # from the branch point
                candidates.append(Candidate(choice, depth, xy[:, 0], xy[:, 1], valid, child.outcome, _cost(child, world)))
                if child.outcome == "complete":
                    if best is None or _cost(child, world) < _cost(best, world):
                        best = child
                elif valid:
                    children.append(child)
            if out_of_budget:
                break
        bound = math.inf if best is None else _cost(best, world)
        scored = sorted((_cost(c, world) + _to_go(c, world), i, c) for i, c in enumerate(children))
        frontier = [c for f, _, c in scored if f < bound][: config.max_branching]
        if out_of_budget or not frontier:
            break
    if best is None:
        return None
    return _path(best, candidates, world, time.perf_counter() - t0)
