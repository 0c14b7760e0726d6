"""The dense tier: its feasibility guarantees, its counts, determinism, the env checker and the
map sensor's fixed K rows when a layout has more obstacles than that.

The checks use the scalar point-to-ellipse distance of :mod:`mca_gym.simulator.geometry`
(bisection), not the vectorized evolute iteration the generator uses."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mca_gym  # noqa: F401  (registers the envs)
from mca_gym.scenarios.dense import MOVER_SLACK, SAMPLE_STEP, DenseLayout, corridor_width, generate_dense
from mca_gym.scenarios.generator import _layout_rng, dense_layout, generate_scenario
from mca_gym.scenarios.schema import parse_scenario, simulated_excess
from mca_gym.simulator.geometry import point_ellipse_distance, to_frame
from mca_gym.simulator.sensors import obstacle_offsets
from mca_gym.simulator.vehicle import VehicleParams
from mca_gym.tasks.waypoint import waypoint_headings

PARAMS = VehicleParams()
SEEDS = list(range(24))
"""Train seeds (the checks need no validation or test layout)."""


@pytest.fixture(scope="module")
def layouts() -> list[DenseLayout]:
    return [dense_layout(s) for s in SEEDS]


def _static(layout):
    return [o for o in layout.scenario.obstacles if not o.moving]


def _movers(layout):
    return [o for o in layout.scenario.obstacles if o.moving]


def _distances(points, ob, within):
    """Scalar exact distances from the points within ``within`` of the bounding circle (others: inf)."""
    out = np.full(len(points), np.inf)
    near = np.flatnonzero(np.hypot(*(points - ob.center).T) - max(ob.axes) < within)
    for i in near:
        out[i] = point_ellipse_distance(points[i, 0], points[i, 1], ob.center, ob.axes, ob.angle)
    return out


def test_corridor_width_is_the_vehicle_width_plus_the_margin():
    assert corridor_width(PARAMS) == pytest.approx(2 * 1.2 + 0.6)
    assert corridor_width(VehicleParams(radius=1.0)) == pytest.approx(2.6)


def test_every_gap_on_the_route_is_at_least_the_corridor_width(layouts):
    narrowest = []
    for layout in layouts:
        w = layout.corridor_width
        route = layout.route
        assert np.all(np.hypot(*np.diff(route, axis=0).T) <= SAMPLE_STEP + 1e-9)
        clearance = np.full(len(route), np.inf)
        for ob in _static(layout):
            d = _distances(route, ob, w)
            assert d.min() >= w / 2 + simulated_excess(ob.axes), layout.scenario.name
            clearance = np.minimum(clearance, d)
        for (x1, y1), (x2, y2) in layout.scenario.walls:  # the arena's walls are far
            t = np.clip(((route - (x1, y1)) @ (x2 - x1, y2 - y1)) / ((x2 - x1) ** 2 + (y2 - y1) ** 2), 0, 1)
            assert np.hypot(*(route - (x1, y1) - t[:, None] * (x2 - x1, y2 - y1)).T).min() >= w / 2
        narrowest.append(clearance.min())
    # The gaps do come down to the stated width: a gate leaves at most 0.5 m more on either side.
    assert np.mean(np.array(narrowest) <= corridor_width(PARAMS) / 2 + 0.5) > 0.8


def test_any_two_static_obstacles_are_at_least_the_corridor_width_apart(layouts):
    for layout in layouts[:8]:
        static = _static(layout)
        for i, o1 in enumerate(static):
            phi = np.linspace(0, 2 * math.pi, 720, endpoint=False)
            c, s = math.cos(o1.angle), math.sin(o1.angle)
            lx, ly = o1.axes[0] * np.cos(phi), o1.axes[1] * np.sin(phi)
            boundary = np.column_stack([c * lx - s * ly, s * lx + c * ly]) + o1.center
            for o2 in static[i + 1 :]:
                assert _distances(boundary, o2, layout.corridor_width).min() >= layout.corridor_width


def test_the_route_starts_on_the_start_heading_and_passes_every_waypoint(layouts):
    for layout in layouts:
        sc, route = layout.scenario, layout.route
        assert route[0] == pytest.approx(sc.start[:2])
        first = route[min(20, len(route) - 1)] - route[0]
        assert math.atan2(first[1], first[0]) == pytest.approx(sc.start[2], abs=1e-6)
        wp = np.array(sc.waypoints)
        assert route[-1] == pytest.approx(wp[-1, :2])  # the final waypoint is reached exactly
        # Algorithm 1 leaves T_j when x^Tj >= 0: the route crosses each Y_Tj axis, in order.
        headings = waypoint_headings(sc.start[:2], wp[:, :2])
        k = 0
        for (x, y), theta in zip(wp[:-1, :2], headings[:-1]):
            xs = np.array([to_frame(px, py, x, y, theta)[0] for px, py in route[k:]])
            k += int(np.argmax(xs >= 0.0))
            assert xs.max() >= 0.0


def test_the_route_bends_no_tighter_than_the_vehicle_turns(layouts):
    r_min = PARAMS.min_turning_radius
    for layout in layouts:
        p0, p1, p2 = layout.route[:-2], layout.route[1:-1], layout.route[2:]
        a, b, c = np.hypot(*(p1 - p0).T), np.hypot(*(p2 - p1).T), np.hypot(*(p2 - p0).T)
        cross = np.abs((p1 - p0)[:, 0] * (p2 - p0)[:, 1] - (p1 - p0)[:, 1] * (p2 - p0)[:, 0])
        with np.errstate(divide="ignore"):
            circumradius = a * b * c / (2.0 * cross)  # inf on a straight stretch
        assert circumradius.min() >= r_min


def test_movers_never_touch_the_route_outside_their_zones_and_leave_their_zones(layouts):
    for layout in layouts:
        movers = _movers(layout)
        assert len(movers) == len(layout.zones) == len(layout.clear_times)
        spans = sorted(layout.zones)
        assert all(a[1] < b[0] for a, b in zip(spans[:-1], spans[1:]))  # disjoint zones
        anchors = np.array([layout.scenario.start[:2]] + [w[:2] for w in layout.scenario.waypoints])
        for ob, (first, last), clear in zip(movers, layout.zones, layout.clear_times):
            reach = max(ob.axes) + PARAMS.radius + MOVER_SLACK
            v = np.array(ob.velocity)
            u = v / np.hypot(*v)

            def swept(points):  # distance from each point to the half-line the centre sweeps
                rel = points - ob.center
                return np.hypot(*(rel - np.maximum(rel @ u, 0.0)[:, None] * u).T)

            outside = np.r_[0:first, last + 1 : len(layout.route)]
            assert swept(layout.route[outside]).min() > reach
            assert swept(anchors).min() > reach  # the start and every waypoint
            zone = layout.route[first : last + 1]
            for t in (clear, clear + 10.0, clear + 1000.0):  # gone, for good
                assert np.hypot(*(zone - (np.array(ob.center) + t * v)).T).min() > reach


def test_the_stop_and_go_schedule_fits_the_time_limit(layouts):
    for layout in layouts:
        # At least the route driven at 1 m/s; never more than the time limit.
        assert layout.route_length <= layout.schedule_time <= layout.scenario.time_limit


def test_dense_layouts_pass_the_schema_and_have_what_the_tier_says(layouts):
    statics, movers, fast = [], [], 0
    for layout in layouts:
        parse_scenario(layout.scenario.to_dict(), vehicle_radius=PARAMS.radius, v_max=PARAMS.v_max)
        statics.append(len(_static(layout)))
        movers.append(len(_movers(layout)))
        fast += sum(math.hypot(*o.velocity) >= 0.8 for o in _movers(layout))
        assert len(layout.kinds) == len(layout.scenario.obstacles)
    assert min(statics) >= 6 and np.mean(statics) >= 8  # the cluttered tier has 4-13
    assert min(movers) >= 1 and fast >= len(layouts) // 2
    assert np.mean([s + m > 5 for s, m in zip(statics, movers)]) > 0.9  # more than the map's K = 5 rows
    kinds = {k for layout in layouts for k in layout.kinds}
    assert kinds == {"blocker", "behind_waypoint", "gate", "near_route", "scatter", "slow_mover", "fast_mover"}


def test_same_seed_same_layout_different_seeds_differ():
    a = generate_dense(_layout_rng(5, "dense"), PARAMS, "dense-5")
    b = generate_dense(_layout_rng(5, "dense"), PARAMS, "dense-5")
    assert a.scenario == b.scenario and np.array_equal(a.route, b.route)
    assert generate_scenario(5, "dense") == a.scenario
    assert generate_scenario(6, "dense") != a.scenario


def test_dense_env_passes_the_checker_and_is_deterministic():
    env = gym.make("MCAWaypointDense-v0")
    check_env(env.unwrapped, skip_render_check=True)
    twin = gym.make("MCAWaypointDense-v0")
    obs_a, _ = env.reset(seed=3)
    obs_b, _ = twin.reset(seed=3)
    for _ in range(30):
        action = np.array([0.5, 0.2], dtype=np.float32)
        obs_a, *_ = env.step(action)
        obs_b, *_ = twin.step(action)
    assert all(np.array_equal(obs_a[k], obs_b[k]) for k in obs_a)


def test_more_obstacles_than_rows_keeps_the_k_nearest():
    """A dense layout has more ellipses than the map sensor's K rows: the observation keeps its
    shape, fills all K rows with the K nearest by the ranking score, and the rest are left out."""
    env = gym.make("MCAWaypointDense-v0")
    k = env.unwrapped.sensor_config.n_obstacles
    layout = next(d for d in (dense_layout(s) for s in SEEDS) if len(d.scenario.obstacles) > k + 3)
    obs, _ = env.reset(options={"scenario": layout.scenario})
    assert env.observation_space.contains(obs)
    assert obs["obstacles"].shape == (k, 8) and obs["obstacle_mask"].tolist() == [1.0] * k
    world = env.unwrapped.world
    x, y, theta = layout.scenario.start
    rel, score = obstacle_offsets(world, x, y)
    nearest = np.argsort(score, kind="stable")[:k]
    c, s = math.cos(theta), math.sin(theta)
    expected = [(c * rel[j, 0] + s * rel[j, 1], -s * rel[j, 0] + c * rel[j, 1]) for j in nearest]
    np.testing.assert_allclose(obs["obstacles"][:, :2], expected, atol=1e-4)


def test_native_vector_env_loads_dense_layouts():
    env = gym.make_vec("MCAWaypointDense-v0", num_envs=2, vectorization_mode="vector_entry_point")
    seeds = [0, 1]
    obs, _ = env.reset(seed=0, options={"layout_seed": seeds})
    assert obs.shape == env.observation_space.shape
    state = env.unwrapped.state
    n_obs = [len(generate_scenario(s, "dense").obstacles) for s in seeds]
    assert state.n_obstacle_slots >= max(n_obs)
    assert state.ob_valid.sum(axis=1).tolist() == n_obs


def test_failure_analysis_counts_every_episode(capsys, monkeypatch):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "dense_failures.py"
    spec = importlib.util.spec_from_file_location("dense_failures", path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(__import__("sys").modules, "dense_failures", module)  # its dataclass looks itself up there
    spec.loader.exec_module(module)
    assert module.main(["--suite", "train", "--episodes", "3"]) == 0
    head = capsys.readouterr().out.splitlines()[0]
    counts = [int(part.split()[-1]) for part in head.split(": ", 1)[1].split(", ")]
    assert head.startswith("MCAWaypointDense-v0, train suite, 3 layouts") and sum(counts) == 3


def test_points_ellipse_distances_match_the_scalar_distance():
    from mca_gym.simulator.geometry import points_ellipse_distances

    rng = np.random.default_rng(11)
    seen = []
    for _ in range(30):
        a, b = rng.uniform(0.05, 100.0, 2)
        angle, c = float(rng.uniform(-6.0, 6.0)), tuple(rng.uniform(-50.0, 50.0, 2))
        pts = np.array(c) + rng.uniform(-3.0, 3.0, (50, 2)) * max(a, b)
        expected = [point_ellipse_distance(x, y, c, (a, b), angle) for x, y in pts]  # closed forms: test_bad_inputs
        np.testing.assert_allclose(points_ellipse_distances(pts, c, (a, b), angle), expected, rtol=0, atol=1e-9)
        seen += expected
    assert 0.0 in seen and max(seen) > 100.0  # points inside, near and far
