"""The scenario schema: parsing, round trip, and every bad input named by field."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401
from mca_gym.scenarios.schema import DEFAULT_WAYPOINT_SPEED, load_scenario, parse_scenario

GOOD = {
    "start": [0.0, 0.0, 0.0],
    "waypoints": [[10.0, 0.0], [20.0, 5.0, 1.2], [30.0, 0.0]],
    "obstacles": [{"center": [15.0, 6.0], "axes": [2.0, 1.0], "angle": 0.3, "velocity": [0.1, 0.0]}],
    "walls": [[[-5.0, -10.0], [40.0, -10.0]]],
    "e_dis": 0.6,
    "e_angle": 0.3,
    "time_limit": 90.0,
}


def test_parse_fills_defaults_and_round_trips(tmp_path):
    sc = parse_scenario(GOOD, vehicle_radius=1.2)
    assert sc.waypoints == ((10.0, 0.0, DEFAULT_WAYPOINT_SPEED), (20.0, 5.0, 1.2), (30.0, 0.0, 0.0))
    assert sc.obstacles[0].moving
    path = tmp_path / "s.json"
    path.write_text(json.dumps(sc.to_dict()))
    assert load_scenario(str(path)) == sc


def bad(**changes):
    d = json.loads(json.dumps(GOOD))
    for key, value in changes.items():
        if value is KeyError:
            del d[key]
        else:
            d[key] = value
    return d


@pytest.mark.parametrize(
    "data, field",
    [
        (bad(obstacles=[{"center": [15.0, 6.0], "axes": [0.0, 1.0]}]), r"obstacles\[0\]\.axes\[0\]"),
        (bad(obstacles=[{"center": [15.0, 6.0], "axes": [2.0, -1.0]}]), r"obstacles\[0\]\.axes\[1\]"),
        (bad(obstacles=[{"center": [1.0, 0.5], "axes": [1.0, 1.0]}]), "start lies inside obstacles"),
        (bad(walls=[[[0.5, -5.0], [0.5, 5.0]]]), "start lies on walls"),
        (bad(waypoints=[]), "waypoints"),
        (bad(waypoints=KeyError), "waypoints is required"),
        (bad(start=[0.0, math.nan, 0.0]), r"start\[1\] must be finite"),
        (bad(waypoints=[[1.0, 2.0], [math.inf, 0.0]]), r"waypoints\[1\]\[0\]"),
        (bad(waypoints=[[10.0, 0.0, 0.0], [20.0, 0.0]]), r"waypoints\[0\]\[2\]"),
        (bad(e_dis=-1.0), "e_dis"),
        (bad(time_limit="long"), "time_limit"),
        (bad(speed=3.0), r"unknown scenario key\(s\) \['speed'\]"),
        (bad(obstacles=[{"center": [15.0, 6.0], "axes": [2.0, 1.0], "colour": 1}]), r"obstacles\[0\]"),
        (bad(start=[0.0, 0.0]), "start must be a list of 3"),
    ],
)
def test_invalid_scenarios_name_the_field(data, field):
    with pytest.raises(ValueError, match=field):
        parse_scenario(data, vehicle_radius=1.2)


def test_unreadable_files(tmp_path):
    with pytest.raises(ValueError, match="cannot read scenario file"):
        load_scenario(str(tmp_path / "missing.json"))
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_scenario(str(tmp_path / "broken.json"))


def test_env_takes_user_scenarios_by_make_and_reset(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(GOOD))
    env = gym.make("MCAWaypoint-v0", scenario=str(path))
    _, info = env.reset(seed=0)
    assert info["target"][:2].tolist() == [10.0, 0.0]
    other = dict(GOOD, waypoints=[[5.0, 5.0]])
    _, info = env.reset(options={"scenario": other})
    assert info["target"][:2].tolist() == [5.0, 5.0]
    assert info["target"][3] == 0.0  # the only waypoint is the final one


def test_bad_scenario_on_reset_leaves_env_usable():
    env = gym.make("MCAWaypoint-v0", scenario=GOOD)
    env.reset(seed=0)
    obs_before, *_ = env.step(np.array([0.5, 0.0], np.float32))
    with pytest.raises(ValueError, match="axes"):
        env.reset(options={"scenario": bad(obstacles=[{"center": [15.0, 6.0], "axes": [-1.0, 1.0]}])})
    # the episode in progress is untouched: it goes on from where it was
    obs_after, *_ = env.step(np.array([0.5, 0.0], np.float32))
    assert obs_after["ego"][0] > obs_before["ego"][0]
    with pytest.raises(ValueError, match="axes"):
        gym.make("MCAWaypoint-v0", scenario=bad(obstacles=[{"center": [15.0, 6.0], "axes": [0.0, 1.0]}]))
