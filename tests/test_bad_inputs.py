"""Bad inputs give one clear error, never a hang, a traceback or silent nonsense.

Every case here raised OverflowError, TypeError, RecursionError or MemoryError, hung, or was
accepted before the checks of mca_gym.validation and the scenario schemas' ranges existed. Each
asserts a ValueError naming the field (or the file, or the agent), and where an environment is
involved, that it is left as it was.
"""

from __future__ import annotations

import copy
import json
import math

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401
from mca_gym.envs import formation_v0
from mca_gym.scenarios.formation import MAX_PATH_LENGTH, parse_formation_scenario
from mca_gym.simulator.geometry import point_ellipse_distance
from mca_gym.tasks.observation import AXIS_BOUND, POSITION_BOUND, SPEED_BOUND
from mca_gym.scenarios.schema import (
    AXIS_RANGE,
    LEG_BOUND,
    OBSTACLE_SPEED_BOUND,
    load_scenario,
    parse_scenario,
    simulated_excess,
)
from mca_gym.simulator.vehicle import VehicleParams
from mca_gym.simulator.world import ellipse_polygon

R_R = VehicleParams().radius
HUGE = 10**400  # an int no float can hold

GOOD = {
    "start": [0.0, 0.0, 0.0],
    "waypoints": [[10.0, 0.0], [20.0, 5.0, 1.2], [30.0, 0.0]],
    "obstacles": [{"center": [15.0, 6.0], "axes": [2.0, 1.0], "angle": 0.3, "velocity": [0.1, 0.0]}],
    "walls": [[[-5.0, -10.0], [40.0, -10.0]]],
}


def scenario(**changes) -> dict:
    """GOOD with some top-level keys replaced."""
    out = copy.deepcopy(GOOD)
    out.update(changes)
    return out


def obstacle(**changes) -> dict:
    """GOOD with its obstacle's keys replaced."""
    ob = dict(GOOD["obstacles"][0], **changes)
    return scenario(obstacles=[ob])


def step_all(env, action):
    """One parallel step of the formation env with the same action for every live agent."""
    return env.step({a: np.asarray(action, dtype=np.float32) for a in env.agents})


# ------------------------------------------------------------------------------- 7. actions
@pytest.mark.parametrize("action", [[HUGE, 0.0], [0.0, -HUGE], [np.nan, 0.0], "fast", [0.0, 0.0, 0.0]])
def test_waypoint_bad_action_raises_at_the_call_and_leaves_the_env_as_it_was(action):
    env, twin = gym.make("MCAWaypoint-v0"), gym.make("MCAWaypoint-v0")
    env.reset(seed=3)
    twin.reset(seed=3)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    got, want = env.step([0.5, 0.2]), twin.step([0.5, 0.2])
    np.testing.assert_array_equal(got[0]["lidar"], want[0]["lidar"])
    np.testing.assert_array_equal(got[4]["pose"], want[4]["pose"])


@pytest.mark.parametrize("action", [[HUGE, 0.0], [np.nan, 0.0]])
def test_formation_parallel_bad_action_raises_and_leaves_the_env_as_it_was(action):
    env, twin = formation_v0.parallel_env(), formation_v0.parallel_env()
    env.reset(seed=1)
    twin.reset(seed=1)
    actions = {a: [0.3, 0.0] for a in env.agents}
    actions["follower_1"] = action
    with pytest.raises(ValueError, match="follower_1: action"):
        env.step(actions)
    got, want = step_all(env, [0.3, 0.1]), step_all(twin, [0.3, 0.1])
    for agent in want[4]:
        np.testing.assert_array_equal(got[4][agent]["pose"], want[4][agent]["pose"])


@pytest.mark.parametrize("action", [[np.nan, 0.0], [HUGE, 0.0], None, [1.0]])
def test_aec_bad_action_raises_at_its_own_step_and_the_cycle_goes_on(action):
    env, twin = formation_v0.env(), formation_v0.env()
    env.reset(seed=0)
    twin.reset(seed=0)
    first = env.agent_selection
    with pytest.raises(ValueError, match=f"{first}: action"):
        env.step(action)
    assert env.agent_selection == first  # the bad action was not taken
    for _ in range(2 * len(twin.agents)):  # two full cycles: physics advances with the last agent
        a = np.array([0.4, -0.1], dtype=np.float32)
        env.step(a)
        twin.step(a)
    for agent in twin.agents:
        np.testing.assert_array_equal(env.observe(agent)["lidar"], twin.observe(agent)["lidar"])
        assert env.infos[agent]["pose"].tolist() == twin.infos[agent]["pose"].tolist()


# ------------------------------------------------------------------------- 8. scenario values
@pytest.mark.parametrize(
    "data, field",
    [
        (scenario(start=[1e300, 0.0, 0.0]), r"start\[0\] must be in \[-1000, 1000\]"),
        (scenario(start=[HUGE, 0.0, 0.0]), r"start\[0\] must be finite"),
        (scenario(start=[0.0, 0.0, 1e300]), r"start\[2\]"),
        (scenario(waypoints=[[10.0, 0.0], [20.0, 1e300]]), r"waypoints\[1\]\[1\]"),
        (obstacle(center=[1e300, 6.0]), r"obstacles\[0\]\.center\[0\]"),
        (obstacle(axes=[1e15, 1.0]), r"obstacles\[0\]\.axes\[0\] must be in \[0.01, 100\]"),
        (obstacle(axes=[2.0, HUGE]), r"obstacles\[0\]\.axes\[1\]"),
        (obstacle(axes=[1e-300, 1.0]), r"obstacles\[0\]\.axes\[0\]"),
        (obstacle(angle=1e300), r"obstacles\[0\]\.angle"),
        (obstacle(velocity=[1e300, 0.0]), r"obstacles\[0\]\.velocity"),
        (obstacle(velocity=[8.0, 8.0]), r"obstacles\[0\]\.velocity \(speed\)"),
        (scenario(walls=[[[-5.0, -10.0], [1e300, -10.0]]]), r"walls\[0\]\[1\]\[0\]"),
        (scenario(e_dis=1e15), r"e_dis must be in \(0, 10\]"),
        (scenario(e_dis=HUGE), "e_dis must be finite"),
        (scenario(time_limit=1e300), "time_limit"),
        (scenario(obstacles=5), "obstacles must be a list"),
        (scenario(obstacles=0), "obstacles must be a list"),
        (scenario(obstacles=False), "obstacles must be a list"),
        (scenario(obstacles={}), "obstacles must be a list"),
        (scenario(walls=True), "walls must be a list"),
        (scenario(walls=0), "walls must be a list"),
        (scenario(waypoints=[[10.0, 0.0]] * 1001), "waypoints must be a non-empty list of at most 1000"),
        ({**GOOD, 1: 2, "colour": 3}, "scenario keys must be strings, got 1"),
        (scenario(obstacles=[{**GOOD["obstacles"][0], 2: 1, "colour": 3}]), r"obstacles\[0\] keys must be strings"),
    ],
)
def test_scenario_values_out_of_range_or_of_the_wrong_type_name_the_field(data, field):
    with pytest.raises(ValueError, match=field):
        parse_scenario(data, vehicle_radius=R_R)
    with pytest.raises(ValueError, match=field):
        gym.make("MCAWaypoint-v0", scenario=data)


@pytest.mark.parametrize(
    "content, why",
    [
        (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
        (b'{"start": "\xff\xfe"}', "not UTF-8"),
        (b'{"start": [1' + b"0" * 5000 + b', 0, 0]}', "not valid JSON"),  # past Python's int-string limit
        (b"\x00" * (16 * 1024 * 1024 + 1), "larger than"),
    ],
)
def test_bad_scenario_files_name_the_file(tmp_path, content, why):
    path = tmp_path / "layout.json"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=rf"scenario file '.*layout\.json' .*{why}"):
        load_scenario(str(path))


def test_scenario_ranges_match_the_observation_bounds():
    """A scenario within its ranges is observed unclipped: semi-axes, obstacle speeds, a leg."""
    assert AXIS_RANGE[1] == AXIS_BOUND and OBSTACLE_SPEED_BOUND == SPEED_BOUND and LEG_BOUND == POSITION_BOUND


def test_extreme_accepted_values_render():
    """The largest semi-axes and E_dis accepted draw in bounded time (1e15 hung render())."""
    data = scenario(
        waypoints=[[20.0, 0.0], [40.0, 5.0], [60.0, 0.0]], obstacles=[{"center": [15.0, 120.0], "axes": [100.0, 100.0]}],
        e_dis=10.0,
    )
    env = gym.make("MCAWaypoint-v0", scenario=data, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    env.close()


# ----------------------------------------------------------------------------- 9. nonsense
@pytest.mark.parametrize(
    "data, field",
    [
        (scenario(waypoints=[[10.0, 0.0], [10.0, 0.0], [30.0, 0.0]]), r"waypoints\[1\] lies within e_dis .* of waypoints\[0\]"),
        (scenario(waypoints=[[0.0, 0.0], [30.0, 0.0]]), r"waypoints\[0\] lies within e_dis .* of the start"),
        (scenario(waypoints=[[0.3, 0.2], [30.0, 0.0]]), r"waypoints\[0\] lies within e_dis"),
        (obstacle(center=[20.0, 5.0], velocity=[0.0, 0.0]), r"waypoints\[1\] lies inside obstacles\[0\]"),
        (scenario(walls=[[[5.0, 0.5], [15.0, 0.5]]]), r"waypoints\[0\] lies on walls\[0\]"),
        (scenario(waypoints=[[10.0, 0.0, 3.0], [30.0, 0.0]]), r"waypoints\[0\]\[2\] \(v_T\) must be in \[0, 2\]"),
        (scenario(e_angle=4.0), r"e_angle must be in \(0, 3.14159\]"),
        (scenario(waypoints=[[1e300, 0.0], [30.0, 0.0]]), r"waypoints\[0\]\[0\]"),
        (scenario(waypoints=[[10.0, 0.0], [10.0, 600.0]]), r"waypoints\[1\] lies 600 m from waypoints\[0\]"),
    ],
)
def test_nonsense_scenarios_are_rejected(data, field):
    with pytest.raises(ValueError, match=field):
        gym.make("MCAWaypoint-v0", scenario=data)
    env = gym.make("MCAWaypoint-v0", scenario=GOOD)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=field):
        env.reset(options={"scenario": data})
    assert env.unwrapped.scenario == load_scenario(GOOD)  # the bad reset changed nothing


def test_v_T_is_checked_against_the_vehicle_and_the_default_is_capped():
    slow = {"v_max": 1.0}
    with pytest.raises(ValueError, match=r"waypoints\[1\]\[2\] \(v_T\) must be in \[0, 1\]"):
        gym.make("MCAWaypoint-v0", scenario=GOOD, vehicle=slow)
    data = scenario(waypoints=[[10.0, 0.0], [30.0, 0.0]])
    env = gym.make("MCAWaypoint-v0", scenario=data, vehicle=slow)
    env.reset(seed=0)
    assert env.unwrapped.scenario.waypoints[0][2] == 1.0  # the default 1.5 m/s, capped at v_max


def test_scenario_and_layout_seed_exclude_each_other_in_both_envs():
    env = gym.make("MCAWaypoint-v0")
    with pytest.raises(ValueError, match="scenario and layout_seed exclude each other"):
        env.reset(options={"scenario": GOOD, "layout_seed": 3})
    fenv = formation_v0.parallel_env()
    with pytest.raises(ValueError, match="scenario and layout_seed exclude each other"):
        fenv.reset(options={"scenario": GOOD, "layout_seed": 3})


# ------------------------------------------------------------------ 10. exact ellipse overlap
@pytest.mark.parametrize(
    "point, center, axes, angle, expected",
    [
        ((0.0, 1.7), (0.0, 0.0), (100.0, 0.5), 0.0, 1.2),  # over the flat side: y - b
        ((103.0, 0.0), (0.0, 0.0), (100.0, 0.5), 0.0, 3.0),  # beyond the tip: x - a
        ((1.0, 10.0), (1.0, 2.0), (3.0, 3.0), 0.7, 5.0),  # a circle: |p - c| - r
        ((-2.0, 4.0), (-2.0, 1.0), (1.0, 2.0), math.pi / 2, 2.0),  # turned a quarter: the tip on +y
        ((0.2, 0.1), (0.0, 0.0), (2.0, 1.0), 0.3, 0.0),  # inside
    ],
)
def test_point_ellipse_distance_closed_forms(point, center, axes, angle, expected):
    assert point_ellipse_distance(*point, center, axes, angle) == pytest.approx(expected, abs=1e-12)


def test_point_ellipse_distance_matches_a_numerical_minimum():
    """Against the nearest boundary point found by scipy (a coarse scan, then Brent's method)."""
    from scipy.optimize import minimize_scalar

    rng = np.random.default_rng(5)
    phi = np.linspace(0.0, 2.0 * math.pi, 20_001)
    for _ in range(40):
        a, b = rng.uniform(0.05, 100.0, 2)
        angle = rng.uniform(-6.0, 6.0)
        c = rng.uniform(-50.0, 50.0, 2)
        p = c + rng.uniform(-1.5, 1.5, 2) * max(a, b)
        ca, sa = math.cos(angle), math.sin(angle)
        lx, ly = ca * (p[0] - c[0]) + sa * (p[1] - c[1]), -sa * (p[0] - c[0]) + ca * (p[1] - c[1])

        def gap(t):
            return math.hypot(a * math.cos(t) - lx, b * math.sin(t) - ly)

        t0 = phi[int(np.argmin(np.hypot(a * np.cos(phi) - lx, b * np.sin(phi) - ly)))]
        step = phi[1]
        best = minimize_scalar(gap, bounds=(t0 - 2 * step, t0 + 2 * step), method="bounded", options={"xatol": 1e-13}).fun
        expected = 0.0 if (lx / a) ** 2 + (ly / b) ** 2 <= 1.0 else best
        assert point_ellipse_distance(p[0], p[1], tuple(c), (a, b), angle) == pytest.approx(expected, abs=1e-9)


def long_ellipse(start, **extra) -> dict:
    return {
        "start": [*start, 0.0], "waypoints": [[start[0] + 15.0, start[1] + 10.0]],
        "obstacles": [{"center": [0.0, 0.0], "axes": [100.0, 0.5]}], **extra,
    }


@pytest.mark.parametrize(
    "start",
    [
        (0.4363, 0.5 + R_R - 0.01),  # between two boundary samples of the old test: -0.01 m clearance
        (100.0 + R_R + 0.01, 0.0),  # clear of the ellipse, not of the 64-gon that stands for it
    ],
)
def test_start_overlapping_a_long_ellipse_is_rejected(start):
    with pytest.raises(ValueError, match=r"start lies inside obstacles\[0\]"):
        gym.make("MCAWaypoint-v0", scenario=long_ellipse(start))
    data = parse_formation_scenario(long_ellipse((0.0, 30.0)), vehicle_radius=R_R).to_dict()
    data["follower_starts"] = [[*start, 0.0], [0.0, 40.0, 0.0]]
    with pytest.raises(ValueError, match=r"follower_starts\[0\] lies inside obstacles\[0\]"):
        formation_v0.parallel_env(scenario=data)


@pytest.mark.parametrize("axes", [(100.0, 0.5), (0.5, 100.0), (3.0, 1.0), (2.0, 2.0)])
def test_simulated_excess_is_how_far_the_physics_polygon_reaches_out(axes):
    reach = max(math.hypot(x, y) for x, y in ellipse_polygon(axes, 0.0))
    assert simulated_excess(axes) == pytest.approx(reach - max(axes), rel=1e-9)


@pytest.mark.parametrize("phi", np.linspace(0.0, math.pi, 7))
def test_an_accepted_start_next_to_a_long_ellipse_is_clear_in_the_physics(phi):
    a, b = 100.0, 0.5
    normal = np.array([math.cos(phi) / a, math.sin(phi) / b])
    normal /= np.linalg.norm(normal)
    start = np.array([a * math.cos(phi), b * math.sin(phi)]) + (R_R + simulated_excess((a, b)) + 1e-6) * normal
    env = gym.make("MCAWaypoint-v0", scenario=long_ellipse(tuple(start)))
    _, info = env.reset(seed=0)
    assert info["clearance"] >= 0.0
    _, _, terminated, _, info = env.step([-1.0, 0.0])
    assert not info["collision"]


# --------------------------------------------------------------- 11. formation reset is bounded
def zigzag(n_legs: int) -> dict:
    """A leader path of ``n_legs`` legs of 490.4 m across a 1 km arena, nothing else in it."""
    waypoints = [[245.0 if k % 2 == 0 else -245.0, -900.0 + 20.0 * (k + 1)] for k in range(n_legs)]
    return {"start": [-245.0, -900.0, 0.0], "waypoints": waypoints, "obstacles": [], "walls": [], "time_limit": 3600.0}


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"formations": {"triangle": [[-1e300, 0.0], [-5.0, -4.0]]}}, r"formations\.triangle\[0\]\[0\] must be in \[-100, 100\]"),
        ({"formations": {"triangle": [[-5.0, 4.0], [-5.0, HUGE]]}}, r"formations\.triangle\[1\]\[1\]"),
        ({"waypoints": [[1e6, 0.0]], "walls": []}, r"waypoints\[0\]\[0\]"),
        ({"start": [-1e300, 0.0, 0.0]}, r"start\[0\]"),
        ({"follower_starts": [[-1e300, 0.0, 0.0], [-5.0, -4.0, 0.0]]}, r"follower_starts\[0\]\[0\]"),
        (zigzag(21), r"the leader's path is 10\d{3}(\.\d+)? m long, more than 10000 m"),
    ],
)
def test_formation_inputs_that_hung_reset_are_rejected(changes, field):
    data = dict(copy.deepcopy(GOOD), time_limit=200.0)
    data.update(changes)
    env = formation_v0.parallel_env()
    env.reset(seed=0)
    before = env.scenario
    with pytest.raises(ValueError, match=field):
        env.reset(options={"scenario": data})
    assert env.scenario is before
    with pytest.raises(ValueError, match=field):
        formation_v0.parallel_env(scenario=data)


def test_the_longest_accepted_leader_path_resets():
    data = zigzag(20)
    assert 9000.0 < sum(math.dist(p, q) for p, q in zip([data["start"][:2]] + data["waypoints"], data["waypoints"])) <= MAX_PATH_LENGTH
    env = formation_v0.parallel_env(scenario=data)
    env.reset(seed=0)
    assert len(env.formation_task.path) <= (MAX_PATH_LENGTH + 100.0) / 0.25


@pytest.mark.parametrize("n_followers", [0, 101, 2.0, True, HUGE])
def test_follower_count_is_bounded(n_followers):
    with pytest.raises(ValueError, match="n_followers must be an integer"):
        formation_v0.parallel_env(n_followers=n_followers)


# ----------------------------------------------------------------------- 12. config values
def make_waypoint(**kwargs):
    return gym.make("MCAWaypoint-v0", **kwargs)


def make_formation(**kwargs):
    return formation_v0.parallel_env(**kwargs)


BAD_ARGUMENTS = [
    ({"safety_margin": "0.5"}, "safety_margin must be a number, got '0.5'"),
    ({"safety_margin": 1e300}, r"safety_margin must be in \[0, 100\]"),
    ({"safety_margin": True}, "safety_margin must be a number"),
    ({"n_substeps": None}, "n_substeps must be an integer, got None"),
    ({"n_substeps": 2.0}, "n_substeps must be an integer, got 2.0"),
    ({"n_substeps": 10**9}, r"n_substeps must be an integer in \[1, 100\]"),
    ({"vehicle": {"v_max": "2"}}, r"vehicle\.v_max must be a number, got '2'"),
    ({"vehicle": {"v_min": None}}, r"vehicle\.v_min must be a number, got None"),
    ({"vehicle": {"wheelbase": HUGE}}, r"vehicle\.wheelbase must be finite"),
    ({"reward_weights": {"progress": None}}, r"reward_weights\.progress must be a number, got None"),
    ({"reward_weights": {"collision": "-20"}}, r"reward_weights\.collision must be a number"),
    ({"sensors": {"n_rays": 36.0}}, r"SensorConfig\.n_rays must be an integer, got 36.0"),
    ({"sensors": {"n_rays": 10**12}}, r"SensorConfig\.n_rays must be an integer in \[1, 3600\]"),
    ({"sensors": {"n_obstacles": 10**9}}, r"SensorConfig\.n_obstacles must be an integer in \[1, 100\]"),
    ({"sensors": {"max_range": 1e300}}, r"SensorConfig\.max_range must be in \(0, 100\]"),
    ({"sensors": {1: 36, "n_rays": 36}}, "sensors keys must be strings, got 1"),
]


@pytest.mark.parametrize("kwargs, message", BAD_ARGUMENTS)
def test_bad_config_values_give_the_same_error_in_both_envs(kwargs, message):
    errors = []
    for make in (make_waypoint, make_formation):
        with pytest.raises(ValueError, match=message) as info:
            make(**kwargs)
        errors.append(str(info.value))
    assert errors[0] == errors[1]


@pytest.mark.parametrize(
    "options, message",
    [
        (5, "reset options must be a dict, got int"),
        ("layout_seed", "reset options must be a dict, got str"),
        ({1: 2, "layout_seed": 3}, "reset option keys must be strings, got 1"),
        ({"layout_seed": -1}, "layout_seed must be a non-negative integer, got -1"),
        ({"layout_seed": 3.0}, "layout_seed must be a non-negative integer, got 3.0"),
        ({"seed": 3}, r"unknown reset option key\(s\) \['seed'\]"),
    ],
)
def test_bad_reset_options_give_the_same_error_in_both_envs_and_change_nothing(options, message):
    errors = []
    for make in (make_waypoint, make_formation):
        env = make()
        env.reset(seed=4)
        scenario_before = env.unwrapped.scenario
        with pytest.raises(ValueError, match=message) as info:
            env.reset(seed=9, options=options)
        assert env.unwrapped.scenario is scenario_before
        errors.append(str(info.value))
    assert errors[0] == errors[1]


def test_bad_reset_options_do_not_reseed_the_waypoint_env():
    env, twin = gym.make("MCAWaypoint-v0"), gym.make("MCAWaypoint-v0")
    env.reset(seed=4)
    twin.reset(seed=4)
    with pytest.raises(ValueError):
        env.reset(seed=9, options=5)
    assert env.reset()[1]["target"].tolist() == twin.reset()[1]["target"].tolist()


def test_generated_suites_pass_the_schema():
    """Every validation and test layout (and the first train ones) passes the ranges and the exact overlap tests."""
    from mca_gym.scenarios.formation import FORMATION_DIFFICULTIES, generate_formation_scenario
    from mca_gym.scenarios.generator import DIFFICULTIES, generate_scenario, suite_seeds

    p = VehicleParams()
    seeds = suite_seeds("validation") + suite_seeds("test")
    for difficulty in DIFFICULTIES:
        for seed in seeds:
            sc = generate_scenario(seed, difficulty)
            assert parse_scenario(sc.to_dict(), p.radius, p.v_max) == sc
    for difficulty in FORMATION_DIFFICULTIES:
        for seed in seeds:
            sc = generate_formation_scenario(seed, difficulty)
            assert parse_formation_scenario(sc.to_dict(), 2, p.radius, v_max=p.v_max) == sc


def test_a_scenario_json_round_trip_stays_accepted(tmp_path):
    path = tmp_path / "good.json"
    path.write_text(json.dumps(GOOD))
    assert load_scenario(str(path), R_R, 2.0) == parse_scenario(GOOD, R_R, 2.0)
