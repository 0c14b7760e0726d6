"""The pymunk world and the sensors: lidar against exact ray-ellipse intersections and the
collision shapes, clearance, collisions and moving obstacles."""

import math

import numpy as np
import pymunk
import pytest

from mca_gym.scenarios.schema import Obstacle
from mca_gym.simulator.sensors import Lidar, nearest_obstacles
from mca_gym.simulator.vehicle import VehicleParams
from mca_gym.simulator.world import World


def exact_ray_ellipse(origin, angle, ob, max_range):
    """Independent method: bisection on the implicit ellipse function along the ray."""
    c, s = math.cos(ob.angle), math.sin(ob.angle)

    def inside(t):
        px = origin[0] + t * math.cos(angle) - ob.center[0]
        py = origin[1] + t * math.sin(angle) - ob.center[1]
        lx, ly = c * px + s * py, -s * px + c * py
        return (lx / ob.axes[0]) ** 2 + (ly / ob.axes[1]) ** 2 <= 1.0

    ts = np.linspace(0.0, max_range, 20001)
    hits = [t for t in ts if inside(t)]
    if not hits:
        return max_range
    hi = hits[0]
    lo = max(hi - ts[1], 0.0)
    if inside(lo):
        return lo
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if inside(mid) else (mid, hi)
    return hi


OBSTACLES = [
    Obstacle((5.0, 1.0), (2.0, 1.0), 0.4),
    Obstacle((-4.0, -3.0), (1.5, 0.7), -1.1),
    Obstacle((0.5, -6.0), (3.0, 2.0), 2.0),
]


def test_lidar_matches_exact_intersection_and_collision_shapes():
    world = World(OBSTACLES, [], [(0.0, 0.0, 0.3)], VehicleParams())
    lidar = Lidar(n_rays=72, max_range=10.0)
    ranges = lidar.scan(world)
    everything = pymunk.ShapeFilter(group=1)
    n_hits = 0
    for rel, r in zip(lidar.relative_angles, ranges):
        ang = 0.3 + rel
        exact = min(exact_ray_ellipse((0.0, 0.0), ang, ob, 10.0) for ob in OBSTACLES)
        assert r == pytest.approx(exact, abs=1e-6)
        end = (10.0 * math.cos(ang), 10.0 * math.sin(ang))
        hit = world.space.segment_query_first((0.0, 0.0), end, 0.0, everything)
        shape_range = 10.0 if hit is None else hit.alpha * 10.0
        # the pymunk polygon and the ellipse describe the same obstacle to within 1 cm along any ray
        assert abs(shape_range - r) < 0.01
        n_hits += r < 10.0
    assert n_hits > 10  # the check above compared real hits, not only empty rays


def test_lidar_sees_walls_vehicles_and_max_range():
    walls = [((5.0, -20.0), (5.0, 20.0))]
    world = World([], walls, [(0.0, 0.0, 0.0), (-4.0, 0.0, 0.0)], VehicleParams())
    lidar = Lidar(n_rays=4, max_range=10.0)  # rays at -pi, -pi/2, 0, pi/2 relative to heading
    ranges = lidar.scan(world, 0)
    assert ranges[2] == pytest.approx(5.0)  # ahead: the wall
    assert ranges[0] == pytest.approx(4.0 - 1.2)  # behind: the other vehicle's circle
    assert ranges[1] == 10.0 and ranges[3] == 10.0


def test_lidar_inside_an_obstacle_reads_zero():
    world = World([Obstacle((0.0, 0.0), (2.0, 1.0))], [], [(0.5, 0.0, 0.0)], VehicleParams())
    assert np.all(Lidar(8).scan(world) == 0.0)


def test_clearance_and_collision_come_from_the_shapes():
    p = VehicleParams()
    world = World([Obstacle((10.0, 0.0), (2.0, 2.0))], [], [(0.0, 0.0, 0.0)], p)
    # the polygon of a circle of radius 2 lies within 2.5 mm of it
    assert world.clearance() == pytest.approx(10.0 - 2.0 - p.radius, abs=0.0025)
    assert not world.collision()
    for _ in range(200):  # drive straight at it at full speed
        world.step([(p.v_max, 0.0)])
        if world.collision():
            break
    assert world.collision()
    s = world.vehicles[0]
    assert s.x == pytest.approx(10.0 - 2.0 - p.radius, abs=0.25)  # touched when the circles meet
    assert world.clearance() <= 0.0


def test_moving_obstacle_advances_in_arrays_and_in_pymunk():
    p = VehicleParams()
    ob = Obstacle((10.0, 0.0), (1.0, 1.0), 0.0, (-1.0, 0.0))
    world = World([ob], [], [(0.0, 0.0, 0.0)], p)
    for _ in range(30):
        world.step([(0.0, 0.0)])
    assert world.obstacle_centers[0] == pytest.approx([7.0, 0.0])
    assert world.clearance() == pytest.approx(7.0 - 1.0 - p.radius, abs=0.01)
    hit = False
    for _ in range(80):
        world.step([(0.0, 0.0)])
        hit = hit or world.collision()
    assert hit  # the obstacle ran into the standing vehicle


def test_actuator_limits_apply_to_any_command():
    p = VehicleParams()
    world = World([], [], [(0.0, 0.0, 0.0)], p)
    world.step([(100.0, 100.0)])
    s = world.vehicles[0]
    assert s.v == pytest.approx(p.accel_max * 0.1)
    assert s.gamma == pytest.approx(p.steer_rate_max * 0.1)
    for _ in range(50):
        world.step([(100.0, 100.0)])
    assert s.v == pytest.approx(p.v_max) and s.gamma == pytest.approx(p.gamma_max)


def test_nearest_obstacles_order():
    world = World(OBSTACLES, [], [(0.0, 0.0, 0.0)], VehicleParams())
    idx = nearest_obstacles(world, 0.0, 0.0, 2)
    # scores: 5.10 - 2 = 3.10, 5.0 - 1.5 = 3.5, 6.02 - 3 = 3.02
    assert idx.tolist() == [2, 0]


def test_bad_lidar_config():
    with pytest.raises(ValueError, match="n_rays"):
        Lidar(0)
    with pytest.raises(ValueError, match="max_range"):
        Lidar(8, -1.0)
