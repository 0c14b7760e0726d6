"""Seeded procedural layouts and the fixed seed suites.

:func:`generate_scenario` draws a layout from ``numpy.random.default_rng(layout_seed)`` alone,
so a layout seed means the same layout on every machine. Difficulty levels:

- ``open``: waypoints only, inside an arena of walls.
- ``cluttered``: static ellipses, some of them on the legs between waypoints (they must be
  avoided) and others scattered around.
- ``corridor``: an urban road with walls on both borders following the waypoints, and a few
  obstacles on the road that leave a wide side free.
- ``dynamic``: like ``cluttered`` with fewer static ellipses, plus obstacles that cross the
  legs at walking speed.
- ``dense``: the hard tier (:mod:`mca_gym.scenarios.dense`): many ellipses hugging a
  guaranteed route, with gaps down to the vehicle's width plus a margin, obstacles behind
  waypoints, and slow and fast obstacles crossing the route. Its feasibility guarantees are its
  own (a collision-free route of width 2 R_R + 0.6 m through every waypoint, movers that can be
  waited for), stated in that module; the guarantees below are those of the other four.

Feasibility, for the vehicle's turning radius: legs turn by at most 60 degrees and are at
least 12 m long; every obstacle keeps its bounding circle at least ``WAYPOINT_CLEARANCE`` from
every waypoint and the start (no start or waypoint inside an inflated obstacle); and any two
static obstacles leave a gap of at least ``PASS_GAP`` between their bounding circles, so the
vehicle's circle (diameter 2 R_R) passes between any two with room to spare.

Seed suites: ``train`` layouts use seeds [0, 1_000_000), ``validation`` 200 seeds from
1_000_000 and ``test`` 100 seeds from 2_000_000. The sets are disjoint by construction, and
a test pins a hash of the generated test layouts (tests/test_generator.py), so the published suite never changes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from typing import TYPE_CHECKING

import numpy as np

from mca_gym.scenarios.schema import DEFAULT_WAYPOINT_SPEED, Obstacle, Scenario
from mca_gym.simulator.vehicle import VehicleParams

if TYPE_CHECKING:
    from mca_gym.scenarios.dense import DenseLayout

DIFFICULTIES = ("open", "cluttered", "corridor", "dynamic", "dense")

SUITES: dict[str, range] = {
    "train": range(0, 1_000_000),
    "validation": range(1_000_000, 1_000_200),
    "test": range(2_000_000, 2_000_100),
}
"""Disjoint layout-seed sets."""

LEG_LENGTH = (12.0, 20.0)
"""Range of the distance between consecutive waypoints, in m."""
FIRST_LEG_LENGTH = (12.0, 16.0)
"""Range of the distance from the start to the first waypoint, in m."""
WAYPOINT_CLEARANCE = 6.0
"""Least distance from an obstacle's bounding circle to any waypoint or the start, in m.

It is R_R + 2 r_min of the default vehicle (1.2 + 2 x 2.34 = 5.9 m), rounded up: whatever the
direction in which it passes a waypoint, the vehicle can swerve by a full turning diameter
before it reaches an obstacle. (With 4 m, obstacles right behind a waypoint on the next leg
could not be avoided at cruise speed.)"""
PASS_GAP = 4.0
"""Least gap between the bounding circles of two static obstacles, in m."""
ROAD_WIDTH = 11.0
"""Width of the corridor road between its walls, in m."""
ARENA_MARGIN = 10.0
"""Distance from the path's bounding box to the arena walls, in m."""
AVERAGE_SPEED_FOR_LIMIT = 0.5
"""The time limit allows the path to be driven at this mean speed, plus 20 s, in m/s."""


def suite_seeds(name: str) -> list[int]:
    """The layout seeds of a named suite (``train``, ``validation`` or ``test``)."""
    if name not in SUITES:
        raise ValueError(f"unknown seed suite {name!r}; known: {sorted(SUITES)}")
    return list(SUITES[name])


def _waypoint_path(rng: np.random.Generator, n: int) -> tuple[tuple[float, float, float], np.ndarray]:
    theta0 = float(rng.uniform(-math.pi, math.pi))
    start = (0.0, 0.0, theta0)
    pts = []
    heading = theta0 + float(rng.uniform(-0.3, 0.3))
    x = y = 0.0
    for j in range(n):
        length = float(rng.uniform(*LEG_LENGTH)) if j else float(rng.uniform(*FIRST_LEG_LENGTH))
        if j:
            heading += float(rng.uniform(-math.pi / 3, math.pi / 3))
        x += length * math.cos(heading)
        y += length * math.sin(heading)
        pts.append((x, y))
    return start, np.array(pts)


def _far_from_path(center: np.ndarray, radius: float, anchors: np.ndarray) -> bool:
    return bool(np.all(np.hypot(*(anchors - center).T) - radius >= WAYPOINT_CLEARANCE))


def _far_from_obstacles(center: np.ndarray, radius: float, placed: list[tuple[np.ndarray, float]]) -> bool:
    return all(np.hypot(*(center - c)) - radius - r >= PASS_GAP for c, r in placed)


def _random_axes(rng: np.random.Generator, a_range: tuple[float, float]) -> tuple[float, float]:
    a = float(rng.uniform(*a_range))
    return a, float(rng.uniform(0.4, 1.0)) * a


def _place_on_legs(rng, anchors, placed, obstacles, count, a_range, lateral):
    legs = rng.permutation(len(anchors) - 1)[:count]
    for leg in legs:
        p, q = anchors[leg], anchors[leg + 1]
        for _ in range(20):
            a, b = _random_axes(rng, a_range)
            u = q - p
            normal = np.array([-u[1], u[0]]) / np.linalg.norm(u)
            center = p + float(rng.uniform(0.4, 0.6)) * u + float(rng.uniform(-lateral, lateral)) * normal
            if _far_from_path(center, a, anchors) and _far_from_obstacles(center, a, placed):
                placed.append((center, a))
                obstacles.append(Obstacle(tuple(center), (a, b), float(rng.uniform(0, math.pi))))
                break


def _scatter(rng, anchors, placed, obstacles, count, lo, hi, a_range):
    for _ in range(count * 20):
        if count <= 0:
            break
        a, b = _random_axes(rng, a_range)
        center = rng.uniform(lo, hi)
        if _far_from_path(center, a, anchors) and _far_from_obstacles(center, a, placed):
            placed.append((center, a))
            obstacles.append(Obstacle(tuple(center), (a, b), float(rng.uniform(0, math.pi))))
            count -= 1


def _box_walls(lo: np.ndarray, hi: np.ndarray) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    c = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
    return [(tuple(map(float, c[i])), tuple(map(float, c[(i + 1) % 4]))) for i in range(4)]


def _road_walls(anchors: np.ndarray, width: float) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Left and right borders of a road along the polyline (mitred joins), closed at both ends."""
    # Extend the road a little behind the start and beyond the final waypoint.
    first = anchors[1] - anchors[0]
    last = anchors[-1] - anchors[-2]
    pts = np.vstack(
        [anchors[0] - 6.0 * first / np.linalg.norm(first), anchors, anchors[-1] + 6.0 * last / np.linalg.norm(last)]
    )
    dirs = np.diff(pts, axis=0)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    normals = np.column_stack([-dirs[:, 1], dirs[:, 0]])
    offsets = [normals[0]]
    for j in range(1, len(pts) - 1):
        n = normals[j - 1] + normals[j]
        n /= np.linalg.norm(n)
        offsets.append(n / float(np.dot(n, normals[j])))
    offsets.append(normals[-1])
    offsets = np.array(offsets) * (width / 2.0)
    left, right = pts + offsets, pts - offsets
    walls = []
    for side in (left, right):
        walls += [(tuple(map(float, side[j])), tuple(map(float, side[j + 1]))) for j in range(len(side) - 1)]
    walls.append((tuple(map(float, left[0])), tuple(map(float, right[0]))))
    walls.append((tuple(map(float, left[-1])), tuple(map(float, right[-1]))))
    return walls


LAYOUT_CACHE_SIZE = 1024
"""Generated layouts kept in memory (least recently used dropped first): a layout played again
(the validation and test suites, ``options={"layout_seed": s}``) is not generated again."""


def generate_scenario(layout_seed: int, difficulty: str = "cluttered", params: VehicleParams | None = None) -> Scenario:
    """The layout of ``layout_seed`` at a difficulty level (see the module docstring).

    Layouts are immutable and cached (:data:`LAYOUT_CACHE_SIZE`): the same arguments return
    the same :class:`Scenario` object.
    """
    if difficulty not in DIFFICULTIES:
        raise ValueError(f"unknown difficulty {difficulty!r}; known: {list(DIFFICULTIES)}")
    return _generate_cached(int(layout_seed), difficulty, params or VehicleParams())


def _layout_rng(layout_seed: int, difficulty: str) -> np.random.Generator:
    """The generator a layout is drawn from: one stream per (seed, difficulty)."""
    return np.random.default_rng([int(layout_seed), DIFFICULTIES.index(difficulty)])


@functools.lru_cache(maxsize=64)
def dense_layout(layout_seed: int, params: VehicleParams | None = None) -> "DenseLayout":
    """The dense layout of ``layout_seed`` with the route that proves it feasible
    (:class:`mca_gym.scenarios.dense.DenseLayout`); its scenario is ``generate_scenario(seed, "dense")``."""
    from mca_gym.scenarios.dense import generate_dense  # it builds on this module's helpers

    seed = int(layout_seed)
    return generate_dense(_layout_rng(seed, "dense"), params or VehicleParams(), f"dense-{seed}")


@functools.lru_cache(maxsize=LAYOUT_CACHE_SIZE)
def _generate_cached(layout_seed: int, difficulty: str, params: VehicleParams) -> Scenario:
    if difficulty == "dense":
        return dense_layout(layout_seed, params).scenario
    rng = _layout_rng(layout_seed, difficulty)
    n_wp = int(rng.integers(4, 7))
    start, pts = _waypoint_path(rng, n_wp)
    anchors = np.vstack([[start[0], start[1]], pts])
    lo = anchors.min(axis=0) - ARENA_MARGIN
    hi = anchors.max(axis=0) + ARENA_MARGIN
    obstacles: list[Obstacle] = []
    placed: list[tuple[np.ndarray, float]] = []
    walls: list = []
    if difficulty == "cluttered":
        _place_on_legs(rng, anchors, placed, obstacles, int(rng.integers(2, n_wp)), (0.8, 2.5), 1.0)
        _scatter(rng, anchors, placed, obstacles, int(rng.integers(4, 9)), lo + 2, hi - 2, (0.6, 2.5))
        walls = _box_walls(lo, hi)
    elif difficulty == "dynamic":
        _place_on_legs(rng, anchors, placed, obstacles, int(rng.integers(1, 3)), (0.8, 2.0), 1.0)
        _scatter(rng, anchors, placed, obstacles, int(rng.integers(2, 5)), lo + 2, hi - 2, (0.6, 2.0))
        for leg in rng.permutation(n_wp)[: int(rng.integers(2, 4))]:
            p, q = anchors[leg], anchors[leg + 1]
            u = (q - p) / np.linalg.norm(q - p)
            normal = np.array([-u[1], u[0]]) * float(rng.choice([-1.0, 1.0]))
            speed = float(rng.uniform(0.2, 0.5))
            cross = p + float(rng.uniform(0.4, 0.7)) * (q - p)
            distance = float(rng.uniform(6.0, 12.0))
            center = cross + distance * normal
            a, b = _random_axes(rng, (0.4, 0.9))
            if _far_from_path(center, a, anchors):
                obstacles.append(Obstacle(tuple(center), (a, b), float(rng.uniform(0, math.pi)), tuple(-speed * normal)))
        walls = _box_walls(lo - 10.0, hi + 10.0)
    elif difficulty == "corridor":
        _place_on_legs(rng, anchors, placed, obstacles, int(rng.integers(1, n_wp)), (0.6, 1.2), 2.5)
        walls = _road_walls(anchors, ROAD_WIDTH)
    else:
        walls = _box_walls(lo, hi)
    waypoints = tuple((float(x), float(y), DEFAULT_WAYPOINT_SPEED) for x, y in pts[:-1]) + (
        (float(pts[-1, 0]), float(pts[-1, 1]), 0.0),
    )
    length = float(np.sum(np.hypot(*np.diff(anchors, axis=0).T)))
    return Scenario(
        start=start,
        waypoints=waypoints,
        obstacles=tuple(obstacles),
        walls=tuple(walls),
        time_limit=round(length / AVERAGE_SPEED_FOR_LIMIT + 20.0, 1),
        name=f"{difficulty}-{layout_seed}",
    )


def _rounded(value):
    if isinstance(value, float):
        return round(value, 9)
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_rounded(v) for v in value]
    return value


def layouts_hash(seeds: list[int], difficulty: str) -> str:
    """SHA-256 of the generated layouts of the given seeds (floats rounded to 1e-9 m)."""
    h = hashlib.sha256()
    for seed in seeds:
        data = _rounded(generate_scenario(seed, difficulty).to_dict())
        h.update(json.dumps(data, sort_keys=True).encode())
    return h.hexdigest()


def seeds_hash(seeds: list[int]) -> str:
    """SHA-256 of a list of layout seeds (names a suite in leaderboard entries)."""
    return hashlib.sha256(json.dumps(list(seeds)).encode()).hexdigest()
