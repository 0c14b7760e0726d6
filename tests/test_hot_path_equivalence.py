"""The optimised hot paths give bit for bit what their former, plainer implementations gave.

The ``reference_*`` functions below are the implementations the environments used before the
step was optimised (world step, lidar, map sensor, action validation), kept verbatim as the
specification. Every comparison is exact (``==`` on float64 / float32 bits), over poses spread
across generated layouts of every difficulty: in the open, grazing and inside obstacles, near
walls, among other vehicles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mca_gym.scenarios.formation import generate_formation_scenario
from mca_gym.scenarios.generator import DIFFICULTIES, _generate_cached, generate_scenario
from mca_gym.tasks.observation import ObservationLayout, fill_obstacles
from mca_gym.scenarios.schema import Obstacle
from mca_gym.simulator.sensors import Lidar, nearest_obstacles
from mca_gym.simulator.vehicle import VehicleParams, integrate_arc, rate_limit, validate_action
from mca_gym.simulator.world import World, ellipse_polygon

P = VehicleParams()


# ----------------------------------------------------------------------------- references
def reference_scan(lidar: Lidar, world: World, i: int = 0) -> np.ndarray:
    s = world.vehicles[i]
    angles = lidar.relative_angles + s.theta
    dx, dy = np.cos(angles), np.sin(angles)
    ranges = np.full(lidar.n_rays, lidar.max_range)
    if world.n_obstacles:
        rel = world.obstacle_centers - (s.x, s.y)
        near = np.hypot(rel[:, 0], rel[:, 1]) - world.obstacle_max_axis < lidar.max_range
        if near.any():
            rel, axes, omega = rel[near], world.obstacle_axes[near], world.obstacle_angles[near]
            c, sn = world.obstacle_cos[near], world.obstacle_sin[near]
            ox = -(c * rel[:, 0] + sn * rel[:, 1]) / axes[:, 0]
            oy = -(-sn * rel[:, 0] + c * rel[:, 1]) / axes[:, 1]
            local = angles[None, :] - omega[:, None]
            ux = np.cos(local) / axes[:, :1]
            uy = np.sin(local) / axes[:, 1:]
            qa = ux * ux + uy * uy
            qb = ox[:, None] * ux + oy[:, None] * uy
            qc = (ox * ox + oy * oy - 1.0)[:, None]
            disc = qb * qb - qa * qc
            with np.errstate(invalid="ignore"):
                t = (-qb - np.sqrt(disc)) / qa
            t = np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)
            t = np.where(qc < 0.0, 0.0, t)
            np.minimum(ranges, t.min(axis=0), out=ranges)
    if len(world.walls):
        r = lidar.max_range
        near = np.all((world.wall_box_min - r <= (s.x, s.y)) & ((s.x, s.y) <= world.wall_box_max + r), axis=1)
        if near.any():
            walls = world.walls[near]
            px = walls[:, 0, 0, None] - s.x
            py = walls[:, 0, 1, None] - s.y
            ex = walls[:, 1, 0, None] - walls[:, 0, 0, None]
            ey = walls[:, 1, 1, None] - walls[:, 0, 1, None]
            denom = dx[None, :] * ey - dy[None, :] * ex
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (px * ey - py * ex) / denom
                u = (px * dy[None, :] - py * dx[None, :]) / denom
            hit = (np.abs(denom) > 1e-12) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
            np.minimum(ranges, np.where(hit, t, np.inf).min(axis=0), out=ranges)
    if len(world.vehicles) > 1:
        centers = np.array([(o.x, o.y) for j, o in enumerate(world.vehicles) if j != i])
        ox = (s.x - centers[:, 0])[:, None]
        oy = (s.y - centers[:, 1])[:, None]
        qb = ox * dx[None, :] + oy * dy[None, :]
        qc = ox * ox + oy * oy - world.params.radius ** 2
        disc = qb * qb - qc
        with np.errstate(invalid="ignore"):
            t = -qb - np.sqrt(disc)
        t = np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)
        t = np.where(qc < 0.0, 0.0, t)
        np.minimum(ranges, t.min(axis=0), out=ranges)
    return ranges


def reference_obstacle_rows(world: World, x: float, y: float, theta: float, k: int) -> np.ndarray:
    rel = world.obstacle_centers - (x, y)
    idx = np.argsort(np.hypot(rel[:, 0], rel[:, 1]) - world.obstacle_max_axis, kind="stable")[:k]
    c, s = math.cos(theta), math.sin(theta)
    out = np.zeros((k, 8), dtype=np.float32)
    n = len(idx)
    rel, vel = world.obstacle_centers[idx] - (x, y), world.obstacle_velocities[idx]
    ang = 2.0 * (world.obstacle_angles[idx] - theta)
    out[:n, 0] = c * rel[:, 0] + s * rel[:, 1]
    out[:n, 1] = -s * rel[:, 0] + c * rel[:, 1]
    out[:n, 2] = np.cos(ang)
    out[:n, 3] = np.sin(ang)
    out[:n, 4:6] = world.obstacle_axes[idx]
    out[:n, 6] = c * vel[:, 0] + s * vel[:, 1]
    out[:n, 7] = -s * vel[:, 0] + c * vel[:, 1]
    return out


def reference_step(world: World, commands) -> None:
    """World.step as it was: every body set and the space stepped at every substep."""
    p = world.params
    dt = world.control_period / world.n_substeps
    for state, (v_cmd, gamma_cmd) in zip(world.vehicles, commands):
        state.v_cmd = min(max(v_cmd, p.v_min), p.v_max)
        state.gamma_cmd = min(max(gamma_cmd, -p.gamma_max), p.gamma_max)
    for _ in range(world.n_substeps):
        for state, body in zip(world.vehicles, world._bodies):
            state.v = rate_limit(state.v, state.v_cmd, p.accel_max, dt)
            state.gamma = rate_limit(state.gamma, state.gamma_cmd, p.steer_rate_max, dt)
            state.x, state.y, state.theta = integrate_arc(state.x, state.y, state.theta, state.v, state.gamma, p.wheelbase, dt)
            body.position = (state.x, state.y)
            body.angle = state.theta
        world.space.step(dt)
    if len(world._moving):
        world.obstacle_centers[world._moving] += world.obstacle_velocities[world._moving] * world.control_period
    world.time += world.control_period
    for state, trail in zip(world.vehicles, world.trails):
        state.theta = math.atan2(math.sin(state.theta), math.cos(state.theta))
        trail.append((state.x, state.y))


def reference_contact(world: World, i: int) -> tuple[bool, float]:
    """(collision, clearance) from pymunk's public queries, as World computed them."""
    s = world.vehicles[i]
    info = world.space.point_query_nearest((s.x, s.y), 100.0 + world.params.radius, world._filters[i])
    clearance = 100.0 if info is None else info.distance - world.params.radius
    return bool(world.space.shape_query(world._shapes[i])), clearance


def reference_polygon(axes, angle, n=64):
    grow = 2.0 / (1.0 + math.cos(math.pi / n))
    a, b = axes[0] * grow, axes[1] * grow
    c, s = math.cos(angle), math.sin(angle)
    pts = []
    for i in range(n):
        phi = 2.0 * math.pi * i / n
        lx, ly = a * math.cos(phi), b * math.sin(phi)
        pts.append((c * lx - s * ly, s * lx + c * ly))
    return pts


def reference_validate(action) -> np.ndarray:
    arr = np.asarray(action, dtype=np.float64)
    assert arr.shape == (2,) and np.all(np.isfinite(arr))
    return np.clip(arr, -1.0, 1.0)


# ------------------------------------------------------------------------------- helpers
def _layouts():
    """(obstacles, walls) of generated layouts: every waypoint difficulty, and formation layouts."""
    out = [(sc.obstacles, sc.walls) for d in DIFFICULTIES for sc in (generate_scenario(s, d) for s in range(6))]
    for d in ("obstacles", "narrow"):
        for s in range(3):
            leader = generate_formation_scenario(s, d, 2, P).leader
            out.append((leader.obstacles, leader.walls))
    return out


def _poses(obstacles, walls, rng, n):
    """Poses near obstacles (outside, grazing, inside), near wall ends and at random."""
    pts = [ob.center for ob in obstacles] + [p for wall in walls for p in wall]
    for _ in range(n):
        cx, cy = pts[rng.integers(len(pts))] if pts and rng.random() < 0.8 else (0.0, 0.0)
        r = rng.choice([0.0, 0.5, 1.0, 2.0, 4.0, 9.0, 12.0])
        a = rng.uniform(-math.pi, math.pi)
        yield cx + r * math.cos(a), cy + r * math.sin(a), float(rng.uniform(-math.pi, math.pi))


# --------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("n_rays,max_range", [(36, 10.0), (7, 25.0), (180, 4.0)])
def test_lidar_is_bitwise_the_former_scan(n_rays, max_range):
    rng = np.random.default_rng(0)
    lidar = Lidar(n_rays, max_range)
    checked = hits = 0
    for obstacles, walls in _layouts():
        for x, y, th in _poses(obstacles, walls, rng, 25):
            d = float(rng.choice([1.0, 2.5, 3.0, 6.0]))  # 1 m: inside the other vehicle's circle
            others = [(x + d * math.cos(th), y + d * math.sin(th), 0.0), (x - 2 * d, y, 1.0)] if rng.random() < 0.5 else []
            world = World(obstacles, walls, [(x, y, th), *others], P)
            new, old = lidar.scan(world, 0), reference_scan(lidar, world, 0)
            assert new.tobytes() == old.tobytes(), (x, y, th)
            checked += 1
            hits += int((old < max_range).any())
    assert checked > 500 and hits > checked // 3


def test_obstacle_rows_are_bitwise_the_former_ones():
    rng = np.random.default_rng(1)
    for k in (1, 5, 12):
        layout = ObservationLayout(n_rays=8, n_obstacles=k, v_max=P.v_max, gamma_max=P.gamma_max, max_range=10.0)
        sl = layout.slices
        for obstacles, walls in _layouts():
            world = World(obstacles, walls, [(0.0, 0.0, 0.0)], P)
            for x, y, th in _poses(obstacles, walls, rng, 5):
                flat = np.zeros(layout.size, dtype=np.float32)
                fill_obstacles(flat, sl, world, x, y, math.cos(th), math.sin(th), th, k)
                expect = reference_obstacle_rows(world, x, y, th, k)
                assert flat[sl["obstacles"]].tobytes() == expect.tobytes()
                n = min(k, len(obstacles))
                assert flat[sl["obstacle_mask"]].tolist() == [1.0] * n + [0.0] * (k - n)
                rel = world.obstacle_centers - (x, y)
                idx = np.argsort(np.hypot(rel[:, 0], rel[:, 1]) - world.obstacle_max_axis, kind="stable")[:k]
                assert nearest_obstacles(world, x, y, k).tolist() == idx.tolist()


def test_world_step_contacts_and_clearances_are_bitwise_the_former_ones():
    """Moving obstacles, contacts and several vehicles: the bodies set once per period give the same world."""
    rng = np.random.default_rng(2)
    moving = (Obstacle((6.0, -4.0), (0.8, 0.5), 0.3, (0.0, 0.6)), Obstacle((4.0, 1.0), (1.0, 1.0)))
    walls = (((-5.0, -2.5), (30.0, -2.5)),)
    for n_substeps in (1, 2, 3):
        for scenario in [(moving, walls), *[(sc.obstacles, sc.walls) for sc in (generate_scenario(s, "dynamic") for s in range(3))]]:
            starts = [(0.0, 0.0, 0.0), (-3.0, 1.5, 0.2), (-3.0, -1.5, -0.2)]
            new = World(*scenario, starts, P, 0.1, n_substeps)
            old = World(*scenario, starts, P, 0.1, n_substeps)
            contacts = 0
            for _ in range(150):
                cmds = [(float(rng.uniform(0.0, 2.0)), float(rng.uniform(-0.5, 0.5))) for _ in starts]
                new.step(cmds)
                reference_step(old, cmds)
                assert [vars(s) for s in new.vehicles] == [vars(s) for s in old.vehicles]
                assert new.obstacle_centers.tobytes() == old.obstacle_centers.tobytes()
                for i in range(len(starts)):
                    pair = reference_contact(old, i)
                    assert new.contact(i) == pair and (new.collision(i), new.clearance(i)) == pair
                    contacts += pair[0]
            assert new.trails == old.trails
    assert contacts > 0


def test_contact_skips_the_query_only_where_no_contact_can_be():
    """Vehicles driven into obstacles and walls: contact() agrees with the contact query at every step."""
    rng = np.random.default_rng(3)
    seen = 0
    for obstacles, walls in _layouts():
        for x, y, th in _poses(obstacles, walls, rng, 30):
            world = World(obstacles, walls, [(x, y, th)], P)
            collision, clearance = world.contact(0)
            assert (collision, clearance) == reference_contact(world, 0) == (world.collision(0), world.clearance(0))
            seen += collision
    assert seen > 20


def test_cached_polygons_are_the_former_ones():
    for axes, angle in [((1.0, 0.5), 0.3), ((2.5, 2.5), 0.0), ((0.61, 0.3), 3.1)]:
        assert list(ellipse_polygon(axes, angle)) == reference_polygon(axes, angle)
        assert list(ellipse_polygon(axes, angle, 12)) == reference_polygon(axes, angle, 12)


def test_cached_layouts_are_the_generated_ones():
    for d in DIFFICULTIES:
        assert generate_scenario(5, d) is generate_scenario(np.int64(5), d)
        fresh = _generate_cached.__wrapped__(5, d, P)
        assert generate_scenario(5, d).to_dict() == fresh.to_dict() and generate_scenario(5, d).name == fresh.name


def test_fast_action_validation_is_the_former_one():
    rng = np.random.default_rng(4)
    specials = [0.0, -0.0, 1.0, -1.0, 1.0000001, -1.0000001, 3.0, -7.5, 1e-300]
    values = list(rng.uniform(-2, 2, 200)) + specials
    for dtype in (np.float32, np.float64):
        for a in values:
            for b in (a, -a, 0.25):
                action = np.array([a, b], dtype=dtype)
                assert validate_action(action).tobytes() == reference_validate(action).tobytes()
    for bad in (np.array([np.nan, 0.0], np.float32), np.array([0.0, np.inf])):
        with pytest.raises(ValueError, match="finite"):
            validate_action(bad)


def test_single_observation_unflatten_matches_the_batched_path():
    layout = ObservationLayout(n_rays=9, n_obstacles=3, v_max=2.0, gamma_max=0.5, max_range=10.0)
    flat = np.arange(layout.size, dtype=np.float32)
    one, batch = layout.unflatten(flat), layout.unflatten(flat[None, :])
    assert list(one) == list(batch)
    for name in one:
        assert one[name].shape == batch[name].shape[1:] and np.array_equal(one[name], batch[name][0])
        assert np.shares_memory(one[name], flat)
