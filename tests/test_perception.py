"""Tests of the lidar-only obstacle estimation (baselines.mca_analytic.perception) and sensors={"map": False}."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401  (registers the envs)
from baselines.mca_analytic import MCAPolicy
from baselines.mca_analytic.perception import LidarMCAPolicy, PerceptionConfig
from baselines.mca_analytic.perception.clustering import scan_points, segment, split_walls
from baselines.mca_analytic.perception.ellipse_fit import Ellipse, fit_enclosing_ellipse
from baselines.mca_analytic.perception.odometry import dead_reckon, to_world
from baselines.mca_analytic.perception.tracking import ObstacleTracker
from mca_gym.config import SensorConfig
from mca_gym.scenarios.schema import Obstacle
from mca_gym.simulator.sensors import Lidar
from mca_gym.simulator.vehicle import VehicleParams, integrate_arc
from mca_gym.simulator.world import World

RAY_SPACING = 2.0 * math.pi / 36


def outline(e: Ellipse, t: np.ndarray) -> np.ndarray:
    """Points of ``e`` at parametric angles t."""
    c, s = math.cos(e.angle), math.sin(e.angle)
    u, v = e.a * np.cos(t), e.b * np.sin(t)
    return np.column_stack((e.x + c * u - s * v, e.y + s * u + c * v))


def angle_error(a: float, b: float) -> float:
    """|a - b| modulo pi (an ellipse's angle)."""
    return abs(math.remainder(a - b, math.pi))


KNOWN = [Ellipse(3.0, 1.0, 2.0, 1.0, 0.4), Ellipse(-4.0, 2.0, 2.5, 1.0, 2.6), Ellipse(0.0, -6.0, 1.2, 0.8, 1.2)]


@pytest.mark.parametrize("true", KNOWN)
def test_fit_recovers_known_ellipses_sampled_all_round_with_noise(true):
    rng = np.random.default_rng(7)
    pts = outline(true, rng.uniform(0.0, 2.0 * math.pi, 80)) + rng.normal(0.0, 0.02, (80, 2))
    fit, coverage = fit_enclosing_ellipse(pts, np.ones(80), np.array([true.x - 8.0, true.y]))
    assert coverage == 1.0
    # Bounds: 2 cm noise, and the enclosing scaling (every noisy sample inside) adds up to ~3 std.
    assert math.hypot(fit.x - true.x, fit.y - true.y) < 0.03
    assert abs(fit.a - true.a) < 0.1 and abs(fit.b - true.b) < 0.1
    assert fit.a >= true.a - 0.02 and fit.b >= true.b - 0.02
    assert angle_error(fit.angle, true.angle) < 0.05
    assert fit.normalized_radius(pts).max() <= 1.0 + 1e-9  # enclosing: every sample inside


def test_fit_from_one_side_encloses_and_puts_the_unseen_back_behind():
    true = KNOWN[0]
    pts = outline(true, np.linspace(-0.8, 0.8, 6) + math.pi / 2)  # the side facing +y in the ellipse frame
    c, s = math.cos(true.angle), math.sin(true.angle)
    viewpoint = np.array([true.x - 6.0 * s, true.y + 6.0 * c])  # 6 m out on that side
    fit, coverage = fit_enclosing_ellipse(pts, np.ones(6), viewpoint, aspect_prior=0.7)
    assert coverage < 0.6
    assert fit.normalized_radius(pts).max() <= 1.0 + 1e-9
    mean = pts.mean(axis=0)
    # The centre lies behind the seen points, away from the sensor, and inside the true ellipse.
    assert np.dot(np.array([fit.x, fit.y]) - mean, mean - viewpoint) > 0.0
    assert true.normalized_radius(np.array([[fit.x, fit.y]]))[0] < 1.0


def _world(obstacles, pose=(0.0, 0.0, 0.0)):
    world = World(obstacles, [], [pose], VehicleParams(), 0.1, 2)
    return world


def _set_pose(world, x, y, theta):
    v = world.vehicles[0]
    v.x, v.y, v.theta = x, y, theta


def test_clustering_separates_two_obstacles():
    obstacles = [Obstacle((5.0, 2.0), (1.5, 0.8), 0.3), Obstacle((4.0, -4.0), (1.0, 0.7), 1.0)]
    world = _world(obstacles)
    lidar = Lidar(36, 10.0)
    pts, rays = scan_points(lidar.scan(world), lidar.relative_angles, 10.0)
    clusters = segment(pts, rays, 36)
    assert len(clusters) == 2
    for cluster in clusters:
        near = {int(np.argmin([np.hypot(*(p - o.center)) for o in obstacles])) for p in pts[cluster]}
        assert len(near) == 1  # every point of a cluster lies on one obstacle
    assert {int(np.argmin([np.hypot(*(pts[c[0]] - o.center)) for o in obstacles])) for c in clusters} == {0, 1}


def test_clustering_keeps_an_obstacle_across_the_first_and_last_ray_whole():
    world = _world([Obstacle((-4.0, 0.0), (1.0, 1.0), 0.0)])  # straight behind: rays 0 and 35 both hit
    lidar = Lidar(36, 10.0)
    pts, rays = scan_points(lidar.scan(world), lidar.relative_angles, 10.0)
    assert 0 in rays and 35 in rays
    assert len(segment(pts, rays, 36)) == 1


def _track_error(track, true: Ellipse) -> float:
    x, y, a, b, _ = track.state
    return math.hypot(x - true.x, y - true.y) + abs(max(a, b) - true.a) + abs(min(a, b) - true.b)


def test_filter_converges_as_more_of_the_ellipse_comes_into_view():
    true = Ellipse(0.0, 0.0, 2.5, 1.0, 0.0)
    world = _world([Obstacle((0.0, 0.0), (2.5, 1.0), 0.0)], pose=(-6.0, 0.0, 0.0))
    lidar = Lidar(36, 10.0)
    tracker = ObstacleTracker()
    errors = []
    for phi in np.linspace(math.pi, -math.pi, 73):  # once round the obstacle at 6 m, from its tip
        x, y = 6.0 * math.cos(phi), 6.0 * math.sin(phi)
        _set_pose(world, x, y, phi - math.pi / 2)
        pose = (x, y, phi - math.pi / 2)
        pts, rays = scan_points(lidar.scan(world), lidar.relative_angles, 10.0)
        groups = segment(pts, rays, 36)
        r = np.hypot(pts[:, 0], pts[:, 1])
        tracker.update([to_world(pose, pts[g]) for g in groups], [r[g] for g in groups], np.array([x, y]), RAY_SPACING)
        assert len(tracker.tracks) == 1
        errors.append(_track_error(tracker.tracks[0], true))
        assert tracker.tracks[0].published.normalized_radius(tracker.tracks[0].points[:, :2]).max() <= 1.0 + 1e-6
    first, quarter, half, end = errors[0], errors[18], errors[36], errors[-1]
    assert first > 1.5  # seen from its tip, the long axis is not seen yet
    assert quarter < first and half < quarter and end < half
    assert end < 0.15


def test_dead_reckoning_follows_the_env_pose():
    env = gym.make("MCAWaypoint-v0")
    policy = MCAPolicy.from_env(env)
    obs, info = env.reset(seed=1000001, options={"layout_seed": 1000001})
    x0, y0, th0 = info["pose"]
    pose, last = (0.0, 0.0, 0.0), tuple(obs["ego"])
    for _ in range(300):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        pose = dead_reckon(pose, last, tuple(obs["ego"]), env.unwrapped.vehicle_params, 0.1)
        last = tuple(obs["ego"])
        if terminated or truncated:
            break
    c, s = math.cos(th0), math.sin(th0)
    dx, dy = info["pose"][0] - x0, info["pose"][1] - y0
    true = (c * dx + s * dy, -s * dx + c * dy)
    assert math.hypot(pose[0] - true[0], pose[1] - true[1]) < 0.01
    assert abs(math.remainder(pose[2] - (info["pose"][2] - th0), 2 * math.pi)) < 1e-3


def test_dead_reckoning_of_constant_inputs_is_the_exact_arc():
    got = dead_reckon((1.0, 2.0, 0.3), (1.5, 0.2), (1.5, 0.2), VehicleParams(wheelbase=1.28), 0.1)
    want = integrate_arc(1.0, 2.0, 0.3, 1.5, 0.2, 1.28, 0.1)
    assert np.allclose(got, want, atol=1e-12)


def test_map_off_zeroes_obstacle_rows_and_mask_and_keeps_everything_else():
    with_map, without = gym.make("MCAWaypoint-v0"), gym.make("MCAWaypoint-v0", sensors={"map": False})
    a, _ = with_map.reset(seed=1000003, options={"layout_seed": 1000003})
    b, _ = without.reset(seed=1000003, options={"layout_seed": 1000003})
    assert a["obstacle_mask"].sum() > 0
    assert not b["obstacles"].any() and not b["obstacle_mask"].any()
    for key in a:
        if key not in ("obstacles", "obstacle_mask"):
            np.testing.assert_array_equal(a[key], b[key])
    assert without.observation_space.contains(b)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_map_off_in_the_native_vector_env(backend):
    if backend == "numba":
        pytest.importorskip("numba")
    kw = dict(num_envs=2, vectorization_mode="vector_entry_point", backend=backend)
    with_map = gym.make_vec("MCAWaypoint-v0", **kw)
    without = gym.make_vec("MCAWaypoint-v0", sensors={"map": False}, **kw)
    sl = with_map.unwrapped.observation_layout.slices
    for envs in (with_map, without):
        envs.reset(options={"layout_seed": 1000003})
    a, *_ = with_map.step(np.zeros((2, 2), dtype=np.float32))
    b, *_ = without.step(np.zeros((2, 2), dtype=np.float32))
    assert a[:, sl["obstacle_mask"]].any()
    assert not b[:, sl["obstacles"]].any() and not b[:, sl["obstacle_mask"]].any()
    keep = np.ones(a.shape[1], dtype=bool)
    keep[sl["obstacles"]] = keep[sl["obstacle_mask"]] = False
    np.testing.assert_array_equal(a[:, keep], b[:, keep])  # the lidar and the rest unchanged


def test_map_off_in_formation():
    from mca_gym.envs import formation_v0

    with_map = formation_v0.parallel_env()
    without = formation_v0.parallel_env(sensors={"map": False})
    a, _ = with_map.reset(seed=1000003)
    b, _ = without.reset(seed=1000003)
    assert any(np.asarray(o["obstacle_mask"]).any() for o in a.values())
    for name, o in b.items():
        assert not np.asarray(o["obstacles"]).any() and not np.asarray(o["obstacle_mask"]).any()
        np.testing.assert_array_equal(o["lidar"], a[name]["lidar"])


def test_from_env_picks_the_lidar_estimator_without_a_map():
    assert type(MCAPolicy.from_env(gym.make("MCAWaypoint-v0"))) is MCAPolicy
    assert type(MCAPolicy.from_env(gym.make("MCAWaypoint-v0", sensors={"map": False}))) is LidarMCAPolicy
    assert SensorConfig().map is True


@pytest.mark.parametrize("seed", [1000000, 1000004, 1000008])
def test_lidar_only_mca_reaches_the_waypoints(seed):
    env = gym.make("MCAWaypoint-v0", sensors={"map": False})
    policy = MCAPolicy.from_env(env)
    obs, info = env.reset(seed=seed, options={"layout_seed": seed})
    first, avoided = True, False
    for _ in range(2000):
        action, _ = policy.predict(obs, episode_start=np.array([first]))
        avoided |= policy.last_modes[-1] == "avoid"
        first = False
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert info["is_success"] and not info["collision"]
    assert avoided  # the estimated obstacles were avoided, not missed


def test_episode_start_resets_the_estimates():
    env = gym.make("MCAWaypoint-v0", sensors={"map": False})
    policy = MCAPolicy.from_env(env)
    obs, _ = env.reset(seed=1000008, options={"layout_seed": 1000008})
    for _ in range(300):
        action, _ = policy.predict(obs)
        obs, *_ = env.step(action)
        if len(policy.estimators[0].tracker.tracks) >= 2:
            break
    assert policy.estimators[0].pose != (0.0, 0.0, 0.0)
    fresh = MCAPolicy.from_env(env)
    want, _ = fresh.predict(obs)
    got, _ = policy.predict(obs, episode_start=np.array([True]))
    assert policy.estimators[0].pose == (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(got, want)
    assert len(policy.estimators[0].tracker.tracks) == len(fresh.estimators[0].tracker.tracks)


@pytest.mark.parametrize(
    "sensors, field",
    [({"map": "no"}, "SensorConfig.map"), ({"map": 0}, "SensorConfig.map"), ({"map": None}, "SensorConfig.map")],
)
def test_bad_map_flag_is_one_clear_error(sensors, field):
    with pytest.raises(ValueError, match=field):
        gym.make("MCAWaypoint-v0", sensors=sensors)
    with pytest.raises(ValueError, match=field):
        gym.make_vec("MCAWaypoint-v0", num_envs=2, vectorization_mode="vector_entry_point", sensors=sensors)


@pytest.mark.parametrize(
    "kwargs, field",
    [({"margin": -0.1}, "margin"), ({"aspect_prior": 0.0}, "aspect_prior"), ({"grid": float("nan")}, "grid"),
     ({"max_points": 2}, "max_points"), ({"full_coverage": 1.5}, "full_coverage"), ({"process_std": "x"}, "process_std"),
     ({"miss_band": 0.0}, "miss_band")],
)
def test_bad_perception_config_is_one_clear_error(kwargs, field):
    with pytest.raises(ValueError, match=f"PerceptionConfig.{field}"):
        PerceptionConfig(**kwargs)


def test_bad_perception_argument_is_refused():
    env = gym.make("MCAWaypoint-v0", sensors={"map": False})
    u = env.unwrapped
    with pytest.raises(ValueError, match="perception"):
        LidarMCAPolicy(u.observation_layout, u.vehicle_params, perception={"margin": 0.1})


def test_wall_points_are_dropped_and_an_obstacle_beside_the_wall_kept():
    # An ellipse 0.3 m off a wall that runs along the view: one cluster of both, split into the obstacle alone.
    obstacles = [Obstacle((4.0, 2.1), (1.0, 0.6), 0.0)]
    world = World(obstacles, [((-10.0, 3.0), (20.0, 3.0))], [(0.0, 0.0, 0.0)], VehicleParams(), 0.1, 2)
    lidar = Lidar(36, 10.0)
    pts, rays = scan_points(lidar.scan(world), lidar.relative_angles, 10.0)
    on_obstacle = np.abs(pts[:, 1] - 3.0) > 1e-6
    (mixed,) = [c for c in segment(pts, rays, 36) if on_obstacle[c].any()]
    assert (~on_obstacle[mixed]).sum() >= 3  # the segmentation alone joins them
    parts, wall = split_walls(pts, mixed)
    assert sorted(np.concatenate(parts).tolist()) == np.flatnonzero(on_obstacle).tolist()
    assert not on_obstacle[wall].any()


def test_fit_of_most_of_an_outline_is_tight():
    # Two thirds of the outline seen (the far side missing): the tightest enclosing candidate.
    true = Ellipse(50.5, -23.15, 1.72, 1.51, 0.57)
    pts = outline(true, np.linspace(-0.6, 3.6, 40))
    fit, coverage = fit_enclosing_ellipse(pts, np.full(40, 0.15), np.array([45.0, -20.0]))
    assert coverage >= 0.6
    assert fit.normalized_radius(pts).max() <= 1.0 + 1e-9
    assert math.hypot(fit.x - true.x, fit.y - true.y) < 0.1
    assert abs(fit.a - true.a) < 0.1 and abs(fit.b - true.b) < 0.1


def test_rays_pulled_below_the_range_by_noise_are_misses():
    # Nothing in view, ranges noisy (0.03 m std, clipped to the range): no point, no obstacle.
    rng = np.random.default_rng(3)
    from baselines.mca_analytic.perception import ObstacleEstimator

    est = ObstacleEstimator(36, 10.0, VehicleParams(), 0.1)
    for _ in range(20):
        est.observe((1.0, 0.0), np.clip(10.0 + rng.normal(0.0, 0.03, 36), 0.0, 10.0))
    assert est.tracker.tracks == []
    assert not est.obstacle_rows(5)[1].any()
    pts, _ = scan_points(np.array([9.95, 9.85, 5.0]), np.zeros(3), 10.0, miss_band=0.1)
    assert len(pts) == 2
