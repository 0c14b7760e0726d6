"""The dense tier (``difficulty="dense"``): crowded layouts built around a guaranteed route.

A dense layout is drawn in three stages from the layout's own generator:

1. **Route.** The waypoints are drawn as for every tier (legs of 12-20 m turning by at most
   60 degrees). The polyline start, lead point (``LEAD_LENGTH`` along the start heading),
   waypoints, and on some legs a *detour* vertex offset sideways, has its corners filleted by
   circular arcs of radius ``ROUTE_RADIUS_FACTOR`` r_min, r_min = l_b / tan(gamma_max)
   (eq. 7). The result, lines and arcs, starts along the start heading and ends on the final
   waypoint; every filleted corner at a waypoint ends on the outgoing segment, past the
   waypoint's Y_Tj axis, where Algorithm 1 switches.
2. **Static obstacles** hug that route: *gates* (a pair, one on each side of the same route
   point), *blockers* on the straight line of each detoured leg (the reason for the detour),
   obstacles *behind waypoints* on the next leg, and obstacles scattered near the route. Each
   is slid toward the route until its ellipse lies ``corridor_width(params) / 2`` from it plus
   a draw from ``GATE_SLACK`` (gates) or ``HUG_SLACK`` (the others), so gaps across the route
   come down to the corridor width W = 2 R_R + ``GATE_MARGIN``.
3. **Moving obstacles** cross the route at constant velocity, slow ones (0.2-0.5 m/s) and fast
   ones (0.8-1.3 m/s), timed to meet the vehicle where it is expected to be.

Guarantees (checked on every candidate obstacle, which is left out where it fails one; the
movers are dropped, last first, until the schedule fits; see tests/test_dense.py):

- every point of the route lies at least W / 2 from every static obstacle's ellipse (and from
  its physics polygon), so every gap the route passes through is at least W wide, and the
  route stays at least W / 2 from the walls;
- any two static ellipses are at least W apart;
- the route's arcs have radius ``ROUTE_RADIUS_FACTOR`` r_min > r_min: a vehicle that stops at
  each change of curvature, turns its wheel there (steering moves at standstill) and drives
  each line or arc with a constant wheel angle follows the route exactly (eq. 6 gives arcs);
- every moving obstacle's path (the half-line it sweeps for t >= 0, grown by its larger
  semi-axis, R_R and ``MOVER_SLACK``) keeps clear of the start and every waypoint, and meets
  the route in one stretch (its *zone*), the zones of different movers disjoint. Outside the
  zones the route is never touched by a mover; a vehicle that waits before each zone until its
  mover has left it (it never comes back) crosses untouched;
- that stop-and-go schedule (``SCHEDULE_SPEED``, the vehicle's accelerations and steering
  rate, the waits) ends within the layout's time limit (``AVERAGE_SPEED_FOR_LIMIT`` on the
  route's length, plus 20 s).

So each dense layout is feasible for the vehicle. What the generator does not promise: more
obstacles than the map sensor's K rows (:class:`~mca_gym.config.SensorConfig`), so a policy
sees only the K nearest ellipses, the others only through its lidar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mca_gym.scenarios.generator import (
    ARENA_MARGIN,
    AVERAGE_SPEED_FOR_LIMIT,
    _box_walls,
    _random_axes,
    _waypoint_path,
)
from mca_gym.scenarios.schema import DEFAULT_WAYPOINT_SPEED, Obstacle, Scenario, simulated_excess
from mca_gym.simulator.geometry import points_ellipse_distances
from mca_gym.simulator.vehicle import VehicleParams

GATE_MARGIN = 0.6
"""Room beyond the vehicle's width 2 R_R in the narrowest gap, in m: W = 2 R_R + GATE_MARGIN."""
GATE_SLACK = (0.0, 0.5)
"""A gate's obstacles lie W / 2 plus a draw from this range from the route, in m."""
HUG_SLACK = (0.3, 2.0)
"""Any other hugging obstacle lies W / 2 plus a draw from this range from the route, in m."""
START_CLEARANCE = 4.0
"""Least distance from the start to a static obstacle's bounding circle or a mover's swept
path, in m (the vehicle starts at rest)."""
ROUTE_RADIUS_FACTOR = 1.25
"""Radius of the route's arcs as a multiple of the vehicle's least turning radius."""
LEAD_LENGTH = 3.0
"""Straight stretch of the route along the start heading, in m."""
DETOUR_OFFSET = (2.5, 3.5)
"""Sideways offset of a detour vertex from its leg, in m."""
SAMPLE_STEP = 0.05
"""Largest spacing of the route's samples, in m (the checks add half of it)."""
MOVER_SLACK = 0.3
"""Extra room kept between a mover's swept path and what it must not touch, in m."""
SCHEDULE_SPEED = 1.0
"""Cruise speed of the stop-and-go schedule that proves the time limit, in m/s."""
EXPECTED_SPEED = 1.3
"""Mean speed at which the vehicle is expected along the route, to time the movers, in m/s."""
SLOW_MOVER_SPEED = (0.2, 0.5)
"""Speed range of the slow movers, in m/s (the dynamic tier's)."""
FAST_MOVER_SPEED = (0.8, 1.3)
"""Speed range of the fast movers, in m/s."""


def corridor_width(params: VehicleParams) -> float:
    """W = 2 R_R + GATE_MARGIN, the narrowest gap on a dense layout's route, in m."""
    return 2.0 * params.radius + GATE_MARGIN


@dataclass(frozen=True)
class DenseLayout:
    """A dense layout and the route that proves it feasible."""

    scenario: Scenario
    route: np.ndarray
    """(N, 2) points along the guaranteed route, start to final waypoint, spaced <= SAMPLE_STEP."""
    route_length: float
    """Length of the route, in m."""
    n_pieces: int
    """Lines and arcs of the route (the schedule stops between two)."""
    corridor_width: float
    """W, in m."""
    kinds: tuple[str, ...]
    """Why each obstacle (in scenario order) is there: ``blocker`` (on the straight line of a
    detoured leg), ``behind_waypoint``, ``gate``, ``near_route``, ``scatter``, ``slow_mover``,
    ``fast_mover``."""
    zones: tuple[tuple[int, int], ...]
    """Per moving obstacle (in scenario order among the movers), the first and last index of
    the route samples within its swept path."""
    clear_times: tuple[float, ...]
    """Per moving obstacle, the time after which it is farther than its reach (its larger
    semi-axis, R_R and MOVER_SLACK) from every point of its zone, for good, in s."""
    schedule_time: float
    """Duration of the stop-and-go schedule (waits included), in s."""


# ----------------------------------------------------------------------------- the route
def _fillet(vertices: np.ndarray, radius: float) -> tuple[list[tuple], float] | None:
    """Lines and arcs through ``vertices`` with each corner replaced by an arc of ``radius``.

    Returns ([("line", p, q) | ("arc", centre, r, phi0, dphi)], length), or None where two
    fillets would overlap on a segment.
    """
    seg = np.diff(vertices, axis=0)
    lengths = np.hypot(*seg.T)
    dirs = seg / lengths[:, None]
    n = len(vertices)
    tangent = np.zeros(n)
    turns = np.zeros(n)
    for i in range(1, n - 1):
        cross = dirs[i - 1, 0] * dirs[i, 1] - dirs[i - 1, 1] * dirs[i, 0]
        turns[i] = math.atan2(cross, float(np.dot(dirs[i - 1], dirs[i])))
        tangent[i] = radius * math.tan(abs(turns[i]) / 2.0)
    if np.any(tangent[:-1] + tangent[1:] > lengths - 1e-6):
        return None
    pieces: list[tuple] = []
    total = 0.0
    cursor = vertices[0]
    for i in range(1, n):
        end = vertices[i] - tangent[i] * dirs[i - 1]
        if np.linalg.norm(end - cursor) > 1e-9:
            pieces.append(("line", cursor, end))
            total += float(np.linalg.norm(end - cursor))
        if i < n - 1 and abs(turns[i]) > 1e-9:
            side = 1.0 if turns[i] > 0 else -1.0  # left turn: centre on the left
            normal = np.array([-dirs[i - 1, 1], dirs[i - 1, 0]]) * side
            centre = end + radius * normal
            phi0 = math.atan2(*(end - centre)[::-1])
            pieces.append(("arc", centre, radius, phi0, turns[i]))
            total += radius * abs(turns[i])
            cursor = vertices[i] + tangent[i] * dirs[i]
        else:
            cursor = end
    return pieces, total


def _sample(pieces: list[tuple]) -> np.ndarray:
    """Points along the pieces, spaced at most SAMPLE_STEP, both ends of each piece included."""
    out = []
    for piece in pieces:
        if piece[0] == "line":
            _, p, q = piece
            m = max(1, int(math.ceil(np.linalg.norm(q - p) / SAMPLE_STEP)))
            t = np.linspace(0.0, 1.0, m + 1)[:, None]
            out.append(p + t * (q - p))
        else:
            _, c, r, phi0, dphi = piece
            m = max(1, int(math.ceil(r * abs(dphi) / SAMPLE_STEP)))
            phi = phi0 + np.linspace(0.0, dphi, m + 1)
            out.append(c + r * np.column_stack([np.cos(phi), np.sin(phi)]))
    points = np.vstack(out)
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.hypot(*np.diff(points, axis=0).T) > 1e-9  # pieces share their ends
    return points[keep]


def _route(rng: np.random.Generator, start, pts: np.ndarray, radius: float):
    """(vertices, pieces, length, detours) of a route through the waypoints; detours: [(leg, vertex)]."""
    s = np.array(start[:2])
    lead = s + LEAD_LENGTH * np.array([math.cos(start[2]), math.sin(start[2])])
    anchors = np.vstack([s, pts])
    for _ in range(10):
        verts, detours = [s, lead], []
        for leg in range(len(pts)):
            p, q = anchors[leg], anchors[leg + 1]
            if rng.random() < 0.6:
                u = q - p
                normal = np.array([-u[1], u[0]]) / np.linalg.norm(u)
                offset = float(rng.uniform(*DETOUR_OFFSET)) * float(rng.choice([-1.0, 1.0]))
                via = p + float(rng.uniform(0.4, 0.6)) * u + offset * normal
                detours.append((leg, via))
                verts.append(via)
            verts.append(q)
        verts = np.array(verts)
        built = _fillet(verts, radius)
        if built is not None:
            return verts, built[0], built[1], detours
    verts = np.vstack([s, lead, pts])  # without detours the fillets always fit (legs >= 12 m)
    built = _fillet(verts, radius)
    return verts, built[0], built[1], []


# -------------------------------------------------------------------- clearance checks
def _ellipse_distances(points: np.ndarray, ob: Obstacle) -> np.ndarray:
    """Exact distances (m, 0 inside) from points (N, 2) to the obstacle's ellipse."""
    return points_ellipse_distances(points, ob.center, ob.axes, ob.angle)


def _clear_of(points: np.ndarray, ob: Obstacle, need: float) -> bool:
    """Whether every point lies at least ``need`` from the obstacle's ellipse (exact distances)."""
    centre = np.hypot(*(points - ob.center).T)
    if centre.min() - min(ob.axes) < need:  # the ellipse holds the disc of radius b: surely too near
        return False
    near = centre - max(ob.axes) < need  # only these can be nearer than need
    return not near.any() or float(_ellipse_distances(points[near], ob).min()) >= need


def _boundary(ob: Obstacle, n: int = 256) -> tuple[np.ndarray, float]:
    """n points on the ellipse and the largest distance from the ellipse to the nearest of them."""
    phi = 2.0 * math.pi * np.arange(n) / n
    a, b = ob.axes
    c, s = math.cos(ob.angle), math.sin(ob.angle)
    lx, ly = a * np.cos(phi), b * np.sin(phi)
    pts = np.column_stack([c * lx - s * ly, s * lx + c * ly]) + ob.center
    return pts, 0.5 * 2.0 * math.pi * max(a, b) / n  # half the longest chord's arc length


def _ellipse_gap_at_least(o1: Obstacle, o2: Obstacle, gap: float) -> bool:
    """Whether the two ellipses are at least ``gap`` apart (conservatively: sampled boundary)."""
    if math.dist(o1.center, o2.center) - max(o1.axes) - max(o2.axes) >= gap:
        return True
    pts, err = _boundary(o1)
    return bool(_ellipse_distances(pts, o2).min() - err >= gap)


class _Placer:
    """Static obstacles accepted so far, and the checks a new one must pass."""

    def __init__(self, route: np.ndarray, anchors: np.ndarray, width: float, lo: np.ndarray, hi: np.ndarray) -> None:
        self.route = route
        self.keep_clear = np.vstack([route, anchors])
        """The route and the start and waypoints (a filleted corner passes beside its waypoint)."""
        self.width = width
        self.lo, self.hi = lo, hi
        self.obstacles: list[Obstacle] = []
        self.kinds: list[str] = []

    def need(self, ob: Obstacle) -> float:
        """Route clearance that ``ob`` must keep: W / 2, the polygon's excess, half a sample step."""
        return self.width / 2.0 + simulated_excess(ob.axes) + SAMPLE_STEP / 2.0

    def fits(self, ob: Obstacle) -> bool:
        if np.any(np.array(ob.center) < self.lo) or np.any(np.array(ob.center) > self.hi):
            return False
        if math.dist(ob.center, self.route[0]) - max(ob.axes) < START_CLEARANCE:
            return False
        if not _clear_of(self.keep_clear, ob, self.need(ob)):
            return False
        gap = self.width + simulated_excess(ob.axes) + 0.01
        return all(_ellipse_gap_at_least(ob, other, gap + simulated_excess(other.axes)) for other in self.obstacles)

    def hug(
        self, rng: np.random.Generator, seed_point: np.ndarray, a_range: tuple[float, float], kind: str,
        slack: tuple[float, float] = HUG_SLACK,
    ) -> bool:
        """Place an ellipse beside the route near ``seed_point``, slid toward the route until its
        clearance is W / 2 plus a draw from the range ``slack``; False if it fits nowhere on that line."""
        a, b = _random_axes(rng, a_range)
        angle = float(rng.uniform(0, math.pi))
        k = int(np.argmin(np.hypot(*(self.route - seed_point).T)))
        foot = self.route[k]
        away = seed_point - foot
        if np.hypot(*away) < 1e-3:
            tangent = self.route[min(k + 1, len(self.route) - 1)] - self.route[max(k - 1, 0)]
            away = np.array([-tangent[1], tangent[0]]) * float(rng.choice([-1.0, 1.0]))
        away = away / np.hypot(*away)
        slack = float(rng.uniform(*slack))

        def at(d: float) -> Obstacle:
            return Obstacle(tuple(map(float, foot + d * away)), (a, b), angle)

        need = self.width / 2.0 + slack
        lo, hi = 0.0, max(a, b) + need + 1.0
        if not _clear_of(self.keep_clear, at(hi), self.need(at(hi)) + slack):
            return False
        for _ in range(14):  # bisection on the slide: clearance grows with the distance
            mid = 0.5 * (lo + hi)
            ob = at(mid)
            if _clear_of(self.keep_clear, ob, self.need(ob) + slack):
                hi = mid
            else:
                lo = mid
        return self._add(at(hi), kind)

    def _add(self, ob: Obstacle, kind: str) -> bool:
        if not self.fits(ob):
            return False
        self.obstacles.append(ob)
        self.kinds.append(kind)
        return True

    def scatter(self, rng: np.random.Generator, a_range: tuple[float, float]) -> bool:
        a, b = _random_axes(rng, a_range)
        ob = Obstacle(tuple(map(float, rng.uniform(self.lo, self.hi))), (a, b), float(rng.uniform(0, math.pi)))
        return self._add(ob, "scatter")


# ------------------------------------------------------------------------------ movers
def _mover_reach(ob: Obstacle, params: VehicleParams) -> float:
    """How far from its centre's path a mover may touch the vehicle's O_m, with the slack, in m."""
    return max(ob.axes) + simulated_excess(ob.axes) + params.radius + MOVER_SLACK + SAMPLE_STEP / 2.0


def _half_line_distances(points: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances from points to the half-line origin + t direction (t >= 0), and each point's t."""
    rel = points - origin
    t = rel @ direction
    foot = np.maximum(t, 0.0)[:, None] * direction
    return np.hypot(*(rel - foot).T), t


def _piece_ends(pieces: list[tuple], route: np.ndarray) -> np.ndarray:
    """Arc length of every start of a piece, in m (the schedule stops there)."""
    lengths = [np.linalg.norm(p[2] - p[1]) if p[0] == "line" else p[2] * abs(p[4]) for p in pieces]
    return np.concatenate([[0.0], np.cumsum(lengths)])


def _drive_time(length: float, params: VehicleParams) -> float:
    """Time to drive ``length`` metres from rest to rest at SCHEDULE_SPEED, accelerations a_max, in s."""
    v = min(SCHEDULE_SPEED, params.v_max)
    ramp = v * v / params.accel_max  # distance to speed up and slow down
    if length >= ramp:
        return length / v + v / params.accel_max
    return 2.0 * math.sqrt(length / params.accel_max)


def _schedule(arc: np.ndarray, stops: np.ndarray, zones: list[tuple[int, float]], params: VehicleParams) -> float:
    """Duration of the stop-and-go schedule, in s: drive piece by piece (stopping between pieces
    to turn the wheel, at most 2 gamma_max at the steering rate), waiting before each zone.

    ``zones``: (route index where to wait, just before the zone; time the mover has left the
    zone) in route order.
    """
    points = sorted(set(stops.tolist()) | {float(arc[i]) for i, _ in zones})
    clear_at = {float(arc[i]): t for i, t in zones}  # i: the last sample before the zone
    steer = 2.0 * params.gamma_max / params.steer_rate_max
    t = 0.0
    for p0, p1 in zip(points[:-1], points[1:]):
        t = max(t, clear_at.get(p0, 0.0))
        t += _drive_time(p1 - p0, params) + steer
    return t


def _place_movers(rng, route, arc, anchors, params, count):
    """Moving obstacles across the route, each with its zone and the time it leaves it."""
    movers, zones = [], []
    taken = np.zeros(len(route), dtype=bool)
    length = float(arc[-1])
    for _ in range(count * 10):
        if len(movers) == count:
            break
        fast = rng.random() < 0.5
        speed = float(rng.uniform(*(FAST_MOVER_SPEED if fast else SLOW_MOVER_SPEED)))
        a, b = _random_axes(rng, (0.4, 0.8) if fast else (0.4, 1.0))
        k = int(np.searchsorted(arc, rng.uniform(8.0, length - 6.0)))
        tangent = route[min(k + 1, len(route) - 1)] - route[max(k - 1, 0)]
        heading = math.atan2(tangent[1], tangent[0]) + float(rng.choice([-1.0, 1.0])) * math.pi / 2
        heading += float(rng.uniform(-0.5, 0.5))
        direction = np.array([math.cos(heading), math.sin(heading)])
        meet = arc[k] / EXPECTED_SPEED * float(rng.uniform(0.7, 1.3))
        distance = float(np.clip(speed * meet, 4.0, 20.0))
        origin = route[k] - distance * direction
        ob = Obstacle(tuple(map(float, origin)), (a, b), float(rng.uniform(0, math.pi)), tuple(map(float, speed * direction)))
        reach = _mover_reach(ob, params)
        d_route, t_route = _half_line_distances(route, origin, direction)
        d_anchor, _ = _half_line_distances(anchors, origin, direction)
        inside = np.flatnonzero(d_route <= reach)
        if not len(inside) or np.any(d_anchor <= reach) or d_anchor[0] <= reach + START_CLEARANCE:
            continue
        first, last = int(inside[0]), int(inside[-1])
        if taken[max(first - 1, 0) : last + 2].any():
            continue
        taken[first : last + 1] = True
        leave = (float(t_route[first : last + 1].max()) + reach) / speed
        movers.append(ob)
        zones.append(((first, last), leave, "fast_mover" if fast else "slow_mover"))
    return movers, zones


# ---------------------------------------------------------------------------- the tier
def generate_dense(rng: np.random.Generator, params: VehicleParams, name: str) -> DenseLayout:
    """A dense layout drawn from ``rng`` (see the module docstring for what it guarantees)."""
    width = corridor_width(params)
    radius = ROUTE_RADIUS_FACTOR * params.min_turning_radius
    n_wp = int(rng.integers(4, 7))
    start, pts = _waypoint_path(rng, n_wp)
    anchors = np.vstack([[start[0], start[1]], pts])
    _, pieces, length, detours = _route(rng, start, pts, radius)
    route = _sample(pieces)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))])
    lo = route.min(axis=0) - ARENA_MARGIN
    hi = route.max(axis=0) + ARENA_MARGIN
    placer = _Placer(route, anchors, width, lo + 2.0, hi - 2.0)
    for j in range(n_wp - 1):  # behind a waypoint, on the next leg
        if rng.random() < 0.6:
            p, q = anchors[j + 1], anchors[j + 2]
            for _ in range(3):
                ahead = p + float(rng.uniform(3.0, 6.0)) * (q - p) / np.linalg.norm(q - p)
                if placer.hug(rng, ahead, (0.8, 2.0), "behind_waypoint"):
                    break
    for leg, via in detours:  # the blocker that the detour goes round
        p, q = anchors[leg], anchors[leg + 1]
        u = (q - p) / np.linalg.norm(q - p)
        placer.hug(rng, p + float(np.dot(via - p, u)) * u, (0.8, 2.0), "blocker")
    for _ in range(int(rng.integers(1, 3))):  # gates: one obstacle on each side of a route point
        k = int(rng.integers(len(route) // 10, len(route) - len(route) // 10))
        tangent = route[min(k + 1, len(route) - 1)] - route[k - 1]
        normal = np.array([-tangent[1], tangent[0]]) / np.hypot(*tangent)
        for side in (1.0, -1.0):
            placer.hug(rng, route[k] + side * 3.0 * normal, (0.8, 2.5), "gate", GATE_SLACK)
    for _ in range(int(rng.integers(1, 4))):  # near the route
        k = int(rng.integers(len(route)))
        for _ in range(10):
            if placer.hug(rng, route[k] + rng.uniform(-6.0, 6.0, 2), (0.6, 2.5), "near_route"):
                break
    for _ in range(int(rng.integers(1, 4))):  # anywhere
        for _ in range(10):
            if placer.scatter(rng, (0.6, 2.5)):
                break
    stops = _piece_ends(pieces, route)
    time_limit = round(length / AVERAGE_SPEED_FOR_LIMIT + 20.0, 1)
    movers, zones = _place_movers(rng, route, arc, anchors, params, int(rng.integers(2, 5)))
    while True:  # drop the last mover until the schedule fits the time limit
        order = sorted(range(len(zones)), key=lambda i: zones[i][0][0])
        schedule = _schedule(arc, stops, [(zones[i][0][0] - 1, zones[i][1]) for i in order], params)
        if schedule <= time_limit or not movers:
            break
        movers.pop()
        zones.pop()
    waypoints = tuple((float(x), float(y), DEFAULT_WAYPOINT_SPEED) for x, y in pts[:-1]) + (
        (float(pts[-1, 0]), float(pts[-1, 1]), 0.0),
    )
    scenario = Scenario(
        start=start,
        waypoints=waypoints,
        obstacles=tuple(placer.obstacles) + tuple(movers),
        walls=tuple(_box_walls(lo - 10.0, hi + 10.0)),
        time_limit=time_limit,
        name=name,
    )
    return DenseLayout(
        scenario=scenario,
        route=route,
        route_length=length,
        n_pieces=len(pieces),
        corridor_width=width,
        kinds=tuple(placer.kinds) + tuple(k for _, _, k in zones),
        zones=tuple(z for z, _, _ in zones),
        clear_times=tuple(t for _, t, _ in zones),
        schedule_time=schedule,
    )
