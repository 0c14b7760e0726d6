"""Scenario schema: start pose, waypoints, elliptic obstacles and walls, with validation.

A scenario is what a user can write by hand (a JSON file or a dict)::

    {"start": [x, y, theta],
     "waypoints": [[x, y], [x, y, v_T], ...],
     "obstacles": [{"center": [h, k], "axes": [a, b], "angle": omega, "velocity": [vx, vy]}],
     "walls": [[[x1, y1], [x2, y2]], ...],
     "e_dis": 0.5, "e_angle": 0.35, "time_limit": 120.0}

Units: metres, radians, seconds, m/s. ``axes`` are the semi-axes (a, b) of the ellipse
(h, k, a, b, Omega) of the paper (sec. II-A); ``velocity`` is optional (a moving obstacle
translates at that constant velocity). A waypoint given as [x, y] takes the default set-point
speed (capped at the vehicle's v_max), except the last, whose speed is 0 (sec. III-A:
v_Tj != 0 except for the final one).

Ranges (the arena is hundreds of metres; the constants below hold them):

- every position (start, waypoints, obstacle centres, wall ends): |x|, |y| <= 1000 m;
- headings and ellipse angles: |angle| <= 2 pi rad;
- semi-axes: 0.01 to 100 m; obstacle speed |velocity| <= 10 m/s;
- v_T: 0 to v_max (10 m/s when the vehicle is not known), nonzero except on the last waypoint;
- every leg (start to the first waypoint, then waypoint to waypoint): longer than E_dis and at
  most 500 m (no duplicate waypoints, no waypoint on the start);
- E_dis in (0, 10] m, E_angle in (0, pi] rad, time_limit in (0, 3600] s;
- at most 1000 waypoints, obstacles and walls each; ``obstacles`` and ``walls`` are lists;
- with the vehicle's radius R_R known, the start must leave the vehicle's circle clear of every
  obstacle and wall, and every waypoint clear of the static obstacles and the walls (an exact
  point-to-ellipse distance, :func:`check_point_clear`).

Anything else (unknown or non-string keys, missing required keys, a value of the wrong type,
NaN/inf, a number outside its range) raises ValueError naming the field. A file must be UTF-8
JSON of at most 16 MiB; an unreadable, undecodable or malformed one raises ValueError naming the file.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence, Union

import numpy as np

from mca_gym.simulator.geometry import point_ellipse_distance, point_segment_distance
from mca_gym.validation import check_keys, check_number

ScenarioSpec = Union[str, "os.PathLike[str]", Mapping[str, Any], "Scenario"]

DEFAULT_WAYPOINT_SPEED = 1.5
"""Set-point speed v_Tj of an intermediate waypoint given without one, in m/s."""

COORDINATE_BOUND = 1000.0
"""Largest |x| and |y| of any position (start, waypoint, obstacle centre, wall end), in m."""
ANGLE_BOUND = 2.0 * math.pi
"""Largest |angle| of a heading or an ellipse orientation, in rad."""
AXIS_RANGE = (0.01, 100.0)
"""Range of an obstacle semi-axis, in m (the top is the observation's AXIS_BOUND)."""
OBSTACLE_SPEED_BOUND = 10.0
"""Largest speed of a moving obstacle, in m/s (the observation's SPEED_BOUND)."""
WAYPOINT_SPEED_BOUND = 10.0
"""Largest set-point speed v_T when the vehicle's v_max is not known, in m/s."""
LEG_BOUND = 500.0
"""Longest leg (start to first waypoint, waypoint to waypoint), in m: the observation's
POSITION_BOUND, so that the next waypoint's position is seen unclipped from the leg's start."""
E_DIS_RANGE = (0.0, 10.0)
"""E_dis lies in (0, 10] m."""
E_ANGLE_RANGE = (0.0, math.pi)
"""E_angle lies in (0, pi] rad."""
TIME_LIMIT_RANGE = (0.0, 3600.0)
"""time_limit lies in (0, 3600] s (36,000 control periods)."""
MAX_ITEMS = 1000
"""Most waypoints, obstacles or walls in a scenario."""
MAX_FILE_BYTES = 16 * 1024 * 1024
"""Largest scenario file, in bytes."""

_TOP_KEYS = {"start", "waypoints", "obstacles", "walls", "e_dis", "e_angle", "time_limit"}
_OBSTACLE_KEYS = {"center", "axes", "angle", "velocity"}


@dataclass(frozen=True)
class Obstacle:
    """An elliptic obstacle (h, k, a, b, Omega) of the paper, optionally moving."""

    center: tuple[float, float]
    """(h, k), centre in the world frame, in m."""
    axes: tuple[float, float]
    """(a, b), semi-axes along the ellipse's own x and y axes, in m."""
    angle: float = 0.0
    """Omega, orientation of the ellipse's x axis, in rad."""
    velocity: tuple[float, float] = (0.0, 0.0)
    """(vx, vy), constant translation velocity in the world frame, in m/s."""

    @property
    def moving(self) -> bool:
        """Whether the obstacle translates."""
        return self.velocity != (0.0, 0.0)


@dataclass(frozen=True)
class Scenario:
    """A complete single-vehicle layout (sec. III-A)."""

    start: tuple[float, float, float]
    """(x, y, theta) of the vehicle at O_m, in m, m, rad."""
    waypoints: tuple[tuple[float, float, float], ...]
    """(x, y, v_T) of each waypoint T_j; theta_Tj follows from eq. 14."""
    obstacles: tuple[Obstacle, ...] = ()
    walls: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()
    """Wall and road-border segments ((x1, y1), (x2, y2)), in m."""
    e_dis: float = 0.5
    """E_dis, distance tolerance of Algorithm 1, in m."""
    e_angle: float = 0.35
    """E_angle, heading tolerance of Algorithm 1, in rad."""
    time_limit: float = 120.0
    """Episode length before truncation, in s."""
    name: str = field(default="", compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The scenario in the JSON schema of this module (round-trips through :func:`load_scenario`)."""
        return {
            "start": list(self.start),
            "waypoints": [list(w) for w in self.waypoints],
            "obstacles": [
                {"center": list(o.center), "axes": list(o.axes), "angle": o.angle, "velocity": list(o.velocity)}
                for o in self.obstacles
            ],
            "walls": [[list(p), list(q)] for p, q in self.walls],
            "e_dis": self.e_dis,
            "e_angle": self.e_angle,
            "time_limit": self.time_limit,
        }


def _number(value: Any, where: str, low: float = -math.inf, high: float = math.inf, low_open: bool = False) -> float:
    return check_number(value, f"scenario field {where}", low, high, low_open=low_open)


def _is_list(value: Any) -> bool:
    """A list, a tuple or a numpy array of at least one dimension (not a str, a dict or a number)."""
    return isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim >= 1)


def _vector(value: Any, n: int, where: str) -> tuple[float, ...]:
    if not _is_list(value) or len(value) != n:
        raise ValueError(f"scenario field {where} must be a list of {n} numbers, got {value!r}"[:300])
    return tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(value))


def _sequence(value: Any, where: str, what: str, min_len: int = 0) -> Sequence[Any]:
    """A list (or tuple) of at most MAX_ITEMS entries; anything else raises ValueError."""
    if not _is_list(value) or not min_len <= len(value) <= MAX_ITEMS:
        size = "non-empty " if min_len else ""
        raise ValueError(
            f"scenario field {where} must be a {size}list of at most {MAX_ITEMS} {what}, got {type(value).__name__}"
            + (f" of length {len(value)}" if isinstance(value, (list, tuple)) else "")
        )
    return value


def _position(value: Any, where: str) -> tuple[float, float]:
    """(x, y) in m, each within COORDINATE_BOUND."""
    x, y = _vector(value, 2, where)
    for i, c in enumerate((x, y)):
        _number(c, f"{where}[{i}]", -COORDINATE_BOUND, COORDINATE_BOUND)
    return x, y


def _pose(value: Any, where: str) -> tuple[float, float, float]:
    """(x, y, theta) in m, m, rad: a position within COORDINATE_BOUND and |theta| <= ANGLE_BOUND."""
    x, y, theta = _vector(value, 3, where)
    _position((x, y), where)
    _number(theta, f"{where}[2]", -ANGLE_BOUND, ANGLE_BOUND)
    return x, y, theta


def _obstacle(ob: Any, where: str) -> Obstacle:
    if not isinstance(ob, Mapping):
        raise ValueError(f"scenario field {where} must be a dict with keys center, axes, angle, velocity")
    check_keys(ob, f"scenario field {where}", _OBSTACLE_KEYS)
    for key in ("center", "axes"):
        if key not in ob:
            raise ValueError(f"scenario field {where}.{key} is required")
    center = _position(ob["center"], f"{where}.center")
    axes = _vector(ob["axes"], 2, f"{where}.axes")
    for m, ax in enumerate(axes):
        _number(ax, f"{where}.axes[{m}]", *AXIS_RANGE)
    angle = _number(ob.get("angle", 0.0), f"{where}.angle", -ANGLE_BOUND, ANGLE_BOUND)
    velocity = _vector(ob.get("velocity", [0.0, 0.0]), 2, f"{where}.velocity")
    _number(math.hypot(*velocity), f"{where}.velocity (speed)", 0.0, OBSTACLE_SPEED_BOUND)
    return Obstacle(center, axes, angle, velocity)  # type: ignore[arg-type]


def _waypoints(raw: Any, start: tuple[float, float, float], e_dis: float, v_max: float | None) -> list:
    raw_wps = _sequence(raw, "waypoints", "[x, y] or [x, y, v_T]", min_len=1)
    v_high = WAYPOINT_SPEED_BOUND if v_max is None else min(float(v_max), WAYPOINT_SPEED_BOUND)
    waypoints = []
    previous, before = start[:2], "the start"
    for j, wp in enumerate(raw_wps):
        where = f"waypoints[{j}]"
        last = j == len(raw_wps) - 1
        if _is_list(wp) and len(wp) == 2:
            x, y = _position(wp, where)
            v = 0.0 if last else min(DEFAULT_WAYPOINT_SPEED, v_high)
        else:
            x, y, v = _vector(wp, 3, where)
            _position((x, y), where)
            _number(v, f"{where}[2] (v_T)", 0.0, v_high)
            if v == 0.0 and not last:
                raise ValueError(f"scenario field {where}[2] (v_T) must be nonzero except on the last waypoint")
        leg = math.dist(previous, (x, y))
        if leg <= e_dis:
            raise ValueError(f"scenario field {where} lies within e_dis = {e_dis:g} m of {before} ({leg:g} m away)")
        if leg > LEG_BOUND:
            raise ValueError(f"scenario field {where} lies {leg:g} m from {before}; a leg is at most {LEG_BOUND:g} m")
        waypoints.append((x, y, v))
        previous, before = (x, y), where
    return waypoints


def _wall(wall: Any, where: str) -> tuple[tuple[float, float], tuple[float, float]]:
    if not _is_list(wall) or len(wall) != 2:
        raise ValueError(f"scenario field {where} must be [[x1, y1], [x2, y2]]")
    p = _position(wall[0], f"{where}[0]")
    q = _position(wall[1], f"{where}[1]")
    if p == q:
        raise ValueError(f"scenario field {where} has zero length")
    return p, q


def parse_scenario(data: Mapping[str, Any], vehicle_radius: float | None = None, v_max: float | None = None) -> Scenario:
    """Build and validate a :class:`Scenario` from a dict in the schema of this module.

    Args:
        data: the scenario dict.
        vehicle_radius: R_R in m; if given, the start must leave the vehicle's circle clear of
            every obstacle and wall, and every waypoint clear of the static ones.
        v_max: the vehicle's top speed in m/s; if given, no waypoint's v_T may exceed it
            (else WAYPOINT_SPEED_BOUND).
    Raises:
        ValueError: naming the first offending field (the ranges are in the module docstring).
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"a scenario must be a dict (or a JSON file path), got {type(data).__name__}")
    check_keys(data, "scenario", _TOP_KEYS)
    for key in ("start", "waypoints"):
        if key not in data:
            raise ValueError(f"scenario field {key} is required")
    start = _pose(data["start"], "start")
    e_dis = _number(data.get("e_dis", 0.5), "e_dis", *E_DIS_RANGE, low_open=True)
    e_angle = _number(data.get("e_angle", 0.35), "e_angle", *E_ANGLE_RANGE, low_open=True)
    time_limit = _number(data.get("time_limit", 120.0), "time_limit", *TIME_LIMIT_RANGE, low_open=True)
    waypoints = _waypoints(data["waypoints"], start, e_dis, v_max)
    raw_obstacles = _sequence(data.get("obstacles", []), "obstacles", "obstacle dicts")
    obstacles = [_obstacle(ob, f"obstacles[{i}]") for i, ob in enumerate(raw_obstacles)]
    raw_walls = _sequence(data.get("walls", []), "walls", "[[x1, y1], [x2, y2]] segments")
    walls = [_wall(wall, f"walls[{i}]") for i, wall in enumerate(raw_walls)]
    scenario = Scenario(
        start=start,
        waypoints=tuple(waypoints),
        obstacles=tuple(obstacles),
        walls=tuple(walls),
        e_dis=e_dis,
        e_angle=e_angle,
        time_limit=time_limit,
    )
    if vehicle_radius is not None:
        check_start_clear(scenario, vehicle_radius)
        static = [(i, ob) for i, ob in enumerate(scenario.obstacles) if not ob.moving]
        for j, (x, y, _) in enumerate(scenario.waypoints):
            check_point_clear(x, y, static, scenario.walls, vehicle_radius, f"waypoints[{j}]")
    return scenario


def simulated_excess(axes: tuple[float, float]) -> float:
    """How far the polygon that stands for an ellipse in the physics reaches outside it, in m.

    :func:`mca_gym.simulator.world.ellipse_polygon` puts its vertices on the ellipse scaled by
    2 / (1 + cos(pi / n)), so no point of the polygon lies farther than (scale - 1) max(a, b)
    outside the ellipse.
    """
    from mca_gym.simulator.world import ELLIPSE_VERTICES  # the world imports this module

    return (2.0 / (1.0 + math.cos(math.pi / ELLIPSE_VERTICES)) - 1.0) * max(axes)


def check_point_clear(
    x: float, y: float, obstacles: Iterable[tuple[int, Obstacle]],
    walls: Sequence[tuple[tuple[float, float], tuple[float, float]]], vehicle_radius: float, where: str,
) -> None:
    """Raise ValueError if the vehicle's circle at (x, y) overlaps one of the (index, obstacle) pairs or a wall.

    The test is exact: the distance from the point to each ellipse (:func:`point_ellipse_distance`)
    must reach R_R plus the physics polygon's excess (:func:`simulated_excess`), so a circle
    accepted here does not touch the simulated obstacle either.
    """
    for i, ob in obstacles:
        need = vehicle_radius + simulated_excess(ob.axes)
        if math.dist((x, y), ob.center) - max(ob.axes) >= need:  # a lower bound of the distance: clear
            continue
        if point_ellipse_distance(x, y, ob.center, ob.axes, ob.angle) < need:
            raise ValueError(f"scenario field {where} lies inside obstacles[{i}] (grown by the vehicle radius)")
    for i, (p, q) in enumerate(walls):
        if point_segment_distance(x, y, p, q) < vehicle_radius:
            raise ValueError(f"scenario field {where} lies on walls[{i}] (within the vehicle radius)")


def check_start_clear(scenario: Scenario, vehicle_radius: float) -> None:
    """Raise ValueError if the vehicle's circle at the start overlaps an obstacle or a wall."""
    sx, sy, _ = scenario.start
    check_point_clear(sx, sy, enumerate(scenario.obstacles), scenario.walls, vehicle_radius, "start")


def load_scenario(spec: ScenarioSpec, vehicle_radius: float | None = None, v_max: float | None = None) -> Scenario:
    """A :class:`Scenario` from a JSON file path, a dict, or a Scenario, validated by :func:`parse_scenario`."""
    if isinstance(spec, Scenario):
        parse_scenario(spec.to_dict(), vehicle_radius, v_max)
        return spec
    if isinstance(spec, (str, os.PathLike)):
        return parse_scenario(read_scenario_file(spec), vehicle_radius, v_max)
    return parse_scenario(spec, vehicle_radius, v_max)


def read_scenario_file(path: "str | os.PathLike[str]") -> Any:
    """The JSON content of a scenario file (UTF-8, at most MAX_FILE_BYTES); ValueError naming the file otherwise."""
    name = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"cannot read scenario file {name!r}: {exc.strerror}") from exc
    if len(raw) > MAX_FILE_BYTES:
        raise ValueError(f"scenario file {name!r} is larger than {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"scenario file {name!r} is not UTF-8 text: {exc.reason} at byte {exc.start}") from exc
    try:
        return json.loads(text)
    except RecursionError as exc:
        raise ValueError(f"scenario file {name!r} is nested too deeply to be a scenario") from exc
    except ValueError as exc:  # json.JSONDecodeError, or an integer literal too long to convert
        raise ValueError(f"scenario file {name!r} is not valid JSON: {exc}") from exc
