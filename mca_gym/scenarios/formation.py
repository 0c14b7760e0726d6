"""Formation scenario schema (paper sec. IV, Fig. 13-15) and its seeded generator.

A formation scenario is a single-vehicle scenario of :mod:`mca_gym.scenarios.schema` for the **leader**
(its keys keep their meaning: ``start`` and ``waypoints`` are the leader's) plus the
formation keys::

    {"start": [x, y, theta],                       # the leader's start
     "waypoints": [[x, y], [x, y, v_T], ...],      # the leader's waypoints
     "obstacles": [...], "walls": [...],           # as in mca_gym.scenarios.schema
     "e_dis": 0.5, "e_angle": 0.35, "time_limit": 200.0,
     "follower_starts": [[x, y, theta], ...],      # optional, one per follower
     "formations": {"triangle": [[h, l], ...], "line": [[h, l], ...]},   # optional
     "formation": "triangle",                      # optional: the initial shape
     "narrow_formation": "line"}                   # optional: the shape for narrow passages

Units: metres, radians, seconds. A node (h, l) is a follower's virtual-target offset in the
leader's frame (eq. 15): h along the leader's heading (negative = behind), l to its left.
Follower k takes node k of every shape (the label H_i of sec. IV-A is kept across switches).

Defaults: ``formations`` are :func:`mca_gym.tasks.virtual_targets.formation_nodes` of every shape of
:data:`mca_gym.tasks.virtual_targets.FORMATIONS` for the number of followers (``n_followers``, else the
length of ``follower_starts``, else 2); ``formation`` is ``"triangle"`` when present, else the
first shape; ``narrow_formation`` is ``"line"`` when present and not the initial shape, else
null (no shape switching). ``follower_starts`` left out means "at the initial nodes, heading
like the leader" (or, in platoon mode, in a column behind the leader: see
:func:`default_follower_starts`).

Validation is that of :func:`mca_gym.scenarios.schema.parse_scenario` for the leader's keys (with its
ranges), and: unknown keys, shapes with different follower counts, nodes that are not finite or
lie beyond ``NODE_BOUND`` (|h|, |l| <= 100 m), more than ``MAX_FOLLOWERS`` (100) followers or
``MAX_SHAPES`` (100) shapes, a leader path longer than ``MAX_PATH_LENGTH`` (10 km), two nodes of
one shape (or a node and the leader) closer than a vehicle diameter, an initial or narrow shape
that is not defined, follower starts outside the position and angle ranges, and follower
starts that overlap an obstacle, a wall, the leader or each other all raise ValueError naming
the field.

:func:`generate_formation_scenario` draws layouts from ``numpy.random.default_rng`` of the
layout seed alone; the seed suites are those of :data:`mca_gym.scenarios.generator.SUITES`. Levels:

- ``open``: waypoints only, inside an arena of walls;
- ``obstacles``: static ellipses scattered off the path, every one leaving the initial shape
  (with margin) a free corridor along the leader's path, so that no switch is needed;
- ``narrow``: the passage of Fig. 15 on one inner leg: two elongated ellipses either side of
  the leg leave a gap (5-7 m) narrower than the triangle (with the vehicles' radius) and wider
  than a column, so the triangle must become a line and return to a triangle behind the
  passage. That leg is lengthened so that the whole column is out of the passage before the
  leader turns (``CORNER_ROOM``).

Legs are 20-30 m long and turn by at most 45 degrees, so that a leader path with 10 m corner
arcs keeps every node of the default shapes on the leader's side of its centre of curvature.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence, Union

import numpy as np

from mca_gym.tasks.virtual_targets import DEFAULT_SPACING, FORMATIONS, formation_nodes
from mca_gym.scenarios.generator import SUITES, _box_walls, _far_from_obstacles, _random_axes, suite_seeds
from mca_gym.simulator.geometry import point_segment_distance
from mca_gym.scenarios.schema import (
    Obstacle,
    Scenario,
    _is_list,
    _number,
    _pose,
    _vector,
    check_point_clear,
    parse_scenario,
    read_scenario_file,
)
from mca_gym.validation import check_integer, check_keys
from mca_gym.simulator.vehicle import VehicleParams

FormationScenarioSpec = Union[str, "os.PathLike[str]", Mapping[str, Any], "FormationScenario"]

FORMATION_DIFFICULTIES = ("open", "obstacles", "narrow")
"""Levels of :func:`generate_formation_scenario`."""

_LEADER_KEYS = {"start", "waypoints", "obstacles", "walls", "e_dis", "e_angle", "time_limit"}
_FORMATION_KEYS = {"follower_starts", "formations", "formation", "narrow_formation"}
_TOP_KEYS = _LEADER_KEYS | _FORMATION_KEYS

FORMATION_WAYPOINT_SPEED = 1.0
"""Set-point speed v_Tj of the generated intermediate waypoints, in m/s: the formation's pace,
which leaves the outer followers speed to spare in turns (v_max = 2 m/s)."""
LEG_LENGTH = (20.0, 30.0)
"""Range of the generated leg lengths, in m."""
MAX_TURN = math.pi / 4
"""Largest heading change between two generated legs, in rad."""
PASSAGE_GAP = (5.0, 7.0)
"""Range of the free gap between the two passage ellipses of ``narrow``, in m."""
CORNER_ROOM = 8.0
"""``narrow``: path length kept straight between the end of the passage and the next corner arc,
beyond the column's depth, in m (a rigid formation's rear swings out of the leader's path in
a turn, eq. 15, so the whole column leaves the passage before the leader turns)."""
CORRIDOR_MARGIN = 1.5
"""``obstacles``: free distance kept beyond the initial shape's half-width plus R_R, in m."""
ARENA_MARGIN = 10.0
"""Distance from the vehicles' and the path's bounding box to the arena walls, beyond the
formation's half-width, in m."""
AVERAGE_SPEED_FOR_LIMIT = 0.5
"""The generated time limit allows the path at this mean speed, plus 30 s, in m/s."""
MAX_FOLLOWERS = 100
"""Most followers in a formation."""
MAX_SHAPES = 100
"""Most shapes in ``formations``."""
NODE_BOUND = 100.0
"""Largest |h| and |l| of a node, in m."""
MAX_PATH_LENGTH = 10_000.0
"""Longest leader path (start to the final waypoint), in m: the reference path is sampled every
0.25 m at reset (:data:`mca_gym.tasks.formation.PATH_SPACING`), so this bounds that work."""

__all__ = [
    "FORMATION_DIFFICULTIES",
    "FormationScenario",
    "SUITES",
    "check_starts_clear",
    "default_follower_starts",
    "generate_formation_scenario",
    "load_formation_scenario",
    "parse_formation_scenario",
    "suite_seeds",
]


@dataclass(frozen=True)
class FormationScenario:
    """A leader-follower layout: the leader's single-vehicle scenario plus the formation shapes."""

    leader: Scenario
    """The leader's start, waypoints, the obstacles and walls, tolerances and time limit."""
    formations: tuple[tuple[str, tuple[tuple[float, float], ...]], ...]
    """(name, nodes) of every shape; nodes are one (h, l) per follower, in m, leader frame."""
    formation: str
    """Name of the initial shape."""
    narrow_formation: str | None = None
    """Name of the shape taken where the initial one cannot pass; None: no switching."""
    follower_starts: tuple[tuple[float, float, float], ...] | None = None
    """(x, y, theta) of each follower, in m, m, rad; None: see :func:`default_follower_starts`."""
    name: str = field(default="", compare=False)

    @property
    def n_followers(self) -> int:
        """Number of followers (nodes per shape)."""
        return len(self.formations[0][1])

    @property
    def formation_names(self) -> tuple[str, ...]:
        """Names of the defined shapes, in schema order."""
        return tuple(name for name, _ in self.formations)

    def nodes(self, name: str) -> np.ndarray:
        """(n_followers, 2) array of the (h, l) nodes of a shape, in m."""
        for key, nodes in self.formations:
            if key == name:
                return np.array(nodes, dtype=float)
        raise ValueError(f"unknown formation {name!r}; defined: {list(self.formation_names)}")

    def to_dict(self) -> dict[str, Any]:
        """The scenario in the JSON schema of this module (round-trips through :func:`load_formation_scenario`)."""
        out = self.leader.to_dict()
        out["formations"] = {name: [list(n) for n in nodes] for name, nodes in self.formations}
        out["formation"] = self.formation
        out["narrow_formation"] = self.narrow_formation
        if self.follower_starts is not None:
            out["follower_starts"] = [list(p) for p in self.follower_starts]
        return out


def _count(n_followers: Any) -> int:
    return check_integer(n_followers, "n_followers", 1, MAX_FOLLOWERS)


def _parse_formations(raw: Any, n: int | None, vehicle_radius: float | None) -> tuple:
    if not isinstance(raw, Mapping) or not 1 <= len(raw) <= MAX_SHAPES:
        raise ValueError(f"scenario field formations must be a dict of 1 to {MAX_SHAPES} entries name -> [[h, l], ...]")
    out = []
    for name, nodes in raw.items():
        where = f"formations.{name}"
        if not isinstance(name, str) or not name:
            raise ValueError(f"scenario field formations has a key that is not a non-empty string: {name!r}")
        if not _is_list(nodes) or not 1 <= len(nodes) <= MAX_FOLLOWERS:
            raise ValueError(f"scenario field {where} must be a list of 1 to {MAX_FOLLOWERS} [h, l] nodes")
        parsed = tuple(_node(node, f"{where}[{k}]") for k, node in enumerate(nodes))
        if n is None:
            n = len(parsed)
        if len(parsed) != n:
            raise ValueError(f"scenario field {where} has {len(parsed)} nodes, expected {n} (one per follower)")
        if vehicle_radius is not None:
            pts = [(0.0, 0.0)] + list(parsed)  # the leader sits at its own frame's origin
            for a in range(len(pts)):
                for b in range(a + 1, len(pts)):
                    if math.dist(pts[a], pts[b]) < 2.0 * vehicle_radius:
                        who = "the leader" if a == 0 else f"node {a - 1}"
                        raise ValueError(
                            f"scenario field {where}: node {b - 1} is closer than a vehicle diameter to {who}"
                        )
        out.append((name, parsed))
    return tuple(out)


def _node(value: Any, where: str) -> tuple[float, float]:
    """(h, l) in m, each within NODE_BOUND."""
    h, l = _vector(value, 2, where)
    return _number(h, f"{where}[0]", -NODE_BOUND, NODE_BOUND), _number(l, f"{where}[1]", -NODE_BOUND, NODE_BOUND)


def _check_path_length(leader: Scenario) -> None:
    points = [leader.start[:2]] + [w[:2] for w in leader.waypoints]
    length = sum(math.dist(p, q) for p, q in zip(points[:-1], points[1:]))
    if length > MAX_PATH_LENGTH:
        raise ValueError(f"scenario field waypoints: the leader's path is {length:g} m long, more than {MAX_PATH_LENGTH:g} m")


def default_follower_starts(
    leader_start: Sequence[float], nodes: np.ndarray
) -> tuple[tuple[float, float, float], ...]:
    """Follower poses at the nodes (h, l) of a straight-driving leader (eq. 15), heading like it."""
    x, y, theta = (float(v) for v in leader_start)
    c, s = math.cos(theta), math.sin(theta)
    return tuple((x + h * c - l * s, y + h * s + l * c, theta) for h, l in np.asarray(nodes, dtype=float))


def check_starts_clear(
    leader: Scenario, starts: Sequence[Sequence[float]], vehicle_radius: float, where: str = "follower_starts"
) -> None:
    """Raise ValueError if a follower's circle overlaps an obstacle, a wall, the leader or another follower."""
    poses = [tuple(leader.start[:2])] + [tuple(p[:2]) for p in starts]
    for k, (x, y) in enumerate(poses[1:]):
        check_point_clear(x, y, enumerate(leader.obstacles), leader.walls, vehicle_radius, f"{where}[{k}]")
        for j in range(k + 1):
            if math.dist((x, y), poses[j]) < 2.0 * vehicle_radius:
                other = "the leader's start" if j == 0 else f"{where}[{j - 1}]"
                raise ValueError(f"scenario field {where}[{k}] overlaps {other}")


def parse_formation_scenario(
    data: Mapping[str, Any], n_followers: int | None = None, vehicle_radius: float | None = None,
    spacing: float | Sequence[float] = DEFAULT_SPACING, v_max: float | None = None,
) -> FormationScenario:
    """Build and validate a :class:`FormationScenario` from a dict in the schema of this module.

    Args:
        data: the scenario dict.
        n_followers: if given, the scenario must have exactly this many followers.
        vehicle_radius: R_R in m; if given, starts must leave every vehicle clear and nodes be
            at least a vehicle diameter apart.
        spacing: (longitudinal, lateral) node spacing in m of the default shapes.
        v_max: the vehicles' top speed in m/s; if given, it bounds the waypoints' v_T.
    Raises:
        ValueError: naming the first offending field.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"a formation scenario must be a dict (or a JSON file path), got {type(data).__name__}")
    check_keys(data, "formation scenario", _TOP_KEYS)
    n = None if n_followers is None else _count(n_followers)
    leader = parse_scenario({k: v for k, v in data.items() if k in _LEADER_KEYS}, vehicle_radius, v_max)
    _check_path_length(leader)
    raw_starts = data.get("follower_starts")
    starts = None
    if raw_starts is not None:
        if not _is_list(raw_starts) or not 1 <= len(raw_starts) <= MAX_FOLLOWERS:
            raise ValueError(f"scenario field follower_starts must be a list of 1 to {MAX_FOLLOWERS} [x, y, theta]")
        starts = tuple(_pose(p, f"follower_starts[{k}]") for k, p in enumerate(raw_starts))
        if n is not None and len(starts) != n:
            raise ValueError(f"scenario field follower_starts has {len(starts)} poses, expected n_followers = {n}")
        n = len(starts)
    if "formations" in data and data["formations"] is not None:
        formations = _parse_formations(data["formations"], n, vehicle_radius)
    else:
        count = 2 if n is None else n
        formations = tuple(
            (name, tuple((float(h), float(l)) for h, l in formation_nodes(name, count, spacing))) for name in FORMATIONS
        )
        if vehicle_radius is not None:
            _parse_formations({k: v for k, v in formations}, count, vehicle_radius)
    names = [name for name, _ in formations]
    initial = data.get("formation")
    if initial is None:
        initial = "triangle" if "triangle" in names else names[0]
    if not isinstance(initial, str) or initial not in names:
        raise ValueError(f"scenario field formation must name one of the formations {names}, got {initial!r}")
    if "narrow_formation" in data:
        narrow = data["narrow_formation"]
        if narrow is not None and (not isinstance(narrow, str) or narrow not in names):
            raise ValueError(f"scenario field narrow_formation must name one of the formations {names} or be null, got {narrow!r}")
        if narrow == initial:
            raise ValueError(f"scenario field narrow_formation must differ from formation ({initial!r}); use null to disable switching")
    else:
        narrow = "line" if "line" in names and initial != "line" else None
    scenario = FormationScenario(leader, formations, initial, narrow, starts)
    if vehicle_radius is not None and starts is not None:
        check_starts_clear(leader, starts, vehicle_radius)
    return scenario


def load_formation_scenario(
    spec: FormationScenarioSpec, n_followers: int | None = None, vehicle_radius: float | None = None,
    spacing: float | Sequence[float] = DEFAULT_SPACING, v_max: float | None = None,
) -> FormationScenario:
    """A :class:`FormationScenario` from a JSON file path, a dict, or a FormationScenario, validated by
    :func:`parse_formation_scenario`."""
    if isinstance(spec, FormationScenario):
        if n_followers is not None and spec.n_followers != _count(n_followers):
            raise ValueError(f"the scenario has {spec.n_followers} followers, expected n_followers = {n_followers}")
        parse_formation_scenario(spec.to_dict(), n_followers, vehicle_radius, spacing, v_max)
        return spec
    if isinstance(spec, (str, os.PathLike)):
        return parse_formation_scenario(read_scenario_file(spec), n_followers, vehicle_radius, spacing, v_max)
    return parse_formation_scenario(spec, n_followers, vehicle_radius, spacing, v_max)


# --------------------------------------------------------------------------------- generator
def _polyline_distance(p: np.ndarray, anchors: np.ndarray) -> float:
    """Distance from a point to a polyline, in m."""
    return min(point_segment_distance(float(p[0]), float(p[1]), tuple(a), tuple(b)) for a, b in zip(anchors[:-1], anchors[1:]))


def generate_formation_scenario(
    layout_seed: int,
    difficulty: str = "narrow",
    n_followers: int = 2,
    params: VehicleParams | None = None,
    spacing: float | Sequence[float] = DEFAULT_SPACING,
) -> FormationScenario:
    """The formation layout of ``layout_seed`` at a difficulty level (see the module docstring).

    The layout depends on (layout_seed, difficulty, n_followers, spacing) only; the default
    shapes of :data:`mca_gym.tasks.virtual_targets.FORMATIONS` are included, initial shape ``triangle``,
    narrow shape ``line``, and the followers start at the triangle's nodes.
    """
    if difficulty not in FORMATION_DIFFICULTIES:
        raise ValueError(f"unknown difficulty {difficulty!r}; known: {list(FORMATION_DIFFICULTIES)}")
    n = _count(n_followers)
    params = params or VehicleParams()
    rng = np.random.default_rng([int(layout_seed), 100 + FORMATION_DIFFICULTIES.index(difficulty)])
    n_legs = int(rng.integers(3, 5))
    theta0 = float(rng.uniform(-math.pi, math.pi))
    triangle = formation_nodes("triangle", n, spacing)
    half_width = float(np.max(np.abs(triangle[:, 1])))
    # A column reaches ``depth`` behind the leader; the followers start on the path's extension
    # behind the leader, which the arena holds and the ``obstacles`` corridor keeps free.
    depth = float(-formation_nodes("line", n, spacing)[:, 0].min())
    passage_leg = int(rng.integers(1, n_legs - 1)) if difficulty == "narrow" else -1
    passage_axes = [(float(rng.uniform(3.0, 5.0)), float(rng.uniform(1.5, 2.5))) for _ in range(2)]
    passage_gap = float(rng.uniform(*PASSAGE_GAP))
    heading, x, y = theta0, 0.0, 0.0
    pts = [(0.0, 0.0)]
    for j in range(n_legs):
        if j:
            heading += float(rng.uniform(-MAX_TURN, MAX_TURN))
        length = float(rng.uniform(*LEG_LENGTH))
        if j == passage_leg:  # room for the whole column between the passage and the next turn
            length += depth + 2.0 * max(a for a, _ in passage_axes) + CORNER_ROOM
        x += length * math.cos(heading)
        y += length * math.sin(heading)
        pts.append((x, y))
    anchors = np.array(pts)
    starts = np.array(default_follower_starts((0.0, 0.0, theta0), triangle))[:, :2]
    tail = -(depth + 5.0) * np.array([math.cos(theta0), math.sin(theta0)])
    path = np.vstack([tail, anchors])
    extent = np.vstack([path, starts])
    margin = ARENA_MARGIN + half_width
    lo, hi = extent.min(axis=0) - margin, extent.max(axis=0) + margin
    obstacles: list[Obstacle] = []
    if difficulty == "obstacles":
        corridor = half_width + params.radius + CORRIDOR_MARGIN
        placed: list[tuple[np.ndarray, float]] = []
        count = int(rng.integers(6, 13))
        for _ in range(count * 30):
            if len(obstacles) >= count:
                break
            a, b = _random_axes(rng, (0.6, 2.5))
            center = rng.uniform(lo + 2.0, hi - 2.0)
            if _polyline_distance(center, path) - a >= corridor and _far_from_obstacles(center, a, placed):
                placed.append((center, a))
                obstacles.append(Obstacle((float(center[0]), float(center[1])), (a, b), float(rng.uniform(0, math.pi))))
    elif difficulty == "narrow":
        p, q = anchors[passage_leg], anchors[passage_leg + 1]
        u = (q - p) / np.linalg.norm(q - p)
        normal = np.array([-u[1], u[0]])
        a_max = max(a for a, _ in passage_axes)
        mid = q - (depth + CORNER_ROOM + a_max) * u
        angle = math.atan2(u[1], u[0])
        for side, (a, b) in zip((1.0, -1.0), passage_axes):
            center = mid + side * (0.5 * passage_gap + b) * normal
            obstacles.append(Obstacle((float(center[0]), float(center[1])), (a, b), angle))
    walls = _box_walls(lo, hi)
    waypoints = tuple((float(px), float(py), FORMATION_WAYPOINT_SPEED) for px, py in anchors[1:-1]) + (
        (float(anchors[-1, 0]), float(anchors[-1, 1]), 0.0),
    )
    length = float(np.sum(np.hypot(*np.diff(anchors, axis=0).T)))
    leader = Scenario(
        start=(0.0, 0.0, theta0),
        waypoints=waypoints,
        obstacles=tuple(obstacles),
        walls=tuple(walls),
        time_limit=round(length / AVERAGE_SPEED_FOR_LIMIT + 30.0, 1),
        name=f"formation-{difficulty}-{layout_seed}",
    )
    formations = tuple(
        (name, tuple((float(h), float(l)) for h, l in formation_nodes(name, n, spacing))) for name in FORMATIONS
    )
    return FormationScenario(leader, formations, "triangle", "line", None, name=leader.name)

