"""Env kwargs on the leaderboard and sweeps: recorded, replayed by verify, rendered apart.

The mechanism is tested with a reward weight (``reward_weights.time`` changes only the
``return`` metric, so a forged value shows in a replay) and the tiny GoalSeeker policy of
``tests.test_leaderboard``; one disturbance sweep of the analytic reference plays one episode
per level.
"""

from __future__ import annotations

import json
import shutil

import pytest

from mca_gym.leaderboard import cli, entry as entry_mod
from mca_gym.leaderboard.env_kwargs import EnvKwargsError, label, name_with, parse_env_kwargs
from mca_gym.leaderboard.errors import LeaderboardError
from mca_gym.leaderboard.evaluation import evaluate
from mca_gym.leaderboard.paths import repo_root
from mca_gym.leaderboard.sweep import parse_disturbance, run_sweep
from mca_gym.leaderboard.sweep_report import breaking_points, group_sweeps
from mca_gym.leaderboard.verify import verify_entry
from tests.test_leaderboard import files_under, run_main

ENV = "MCAWaypoint-v0"
SEEKER = "tests.test_leaderboard:GoalSeeker"
TIME = {"reward_weights": {"time": -0.5}}


@pytest.fixture(scope="module")
def time_entries(tmp_path_factory):
    """GoalSeeker on 2 test seeds, nominal and with a time weight of -0.5 (CLI, --env-kwargs)."""
    out = tmp_path_factory.mktemp("lb")
    base = ["--env", ENV, "--policy", SEEKER, "--episodes", "2", "--workers", "1", "--out", str(out), "--no-progress"]
    assert cli.main(["evaluate", *base]) == 0
    assert cli.main(["evaluate", *base, "--env-kwargs", json.dumps(TIME)]) == 0
    return out, out / ENV / "GoalSeeker.json", out / ENV / "GoalSeeker@reward_weights.time=-0.5.json"


# ----------------------------------------------------------------------------- env kwargs


@pytest.mark.parametrize(
    "text, expected",
    [
        ("{not json", "must be a JSON object"),
        ("[1, 2]", "must be a JSON object"),
        ('"sensors"', "must be a JSON object"),
        ('{"sensors": {"max_range": NaN}}', "NaN"),
        ('{"observation_format": "flat"}', "may not set 'observation_format'"),
        ('{"scenario": {}}', "may not set 'scenario'"),
        ('{"final_leg_starts": 0.5}', "may not set 'final_leg_starts'"),
        ('{"e_dis": 1.0}', "may not set 'e_dis'"),
    ],
)
def test_bad_env_kwargs_are_one_value_error_naming_the_flag(text, expected):
    with pytest.raises(ValueError, match="--env-kwargs") as info:
        parse_env_kwargs(text)
    assert isinstance(info.value, EnvKwargsError) and expected in str(info.value)


@pytest.mark.parametrize("text", ["{not json", "[1]", '{"no_such_kwarg": 1}', '{"sensors": {"n_rays": -3}}'])
def test_bad_env_kwargs_on_the_command_line_are_one_line_and_write_nothing(text, tmp_path, capsys):
    out = tmp_path / "lb"
    code, _, err = run_main(["evaluate", "--env", ENV, "--policy", SEEKER, "--episodes", "1", "--workers", "1",
                             "--out", out, "--no-progress", "--env-kwargs", text], capsys)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "--env-kwargs" in err, err
    assert files_under(out) == []


def test_names_carry_the_settings():
    assert label({"disturbances": {"lidar_noise_std": 0.05}}) == "lidar_noise_std=0.05"
    assert label({"sensors": {"map": False}, "disturbances": {"pose_noise_std": 0.1, "actuator_delay_steps": 2}}) == (
        "actuator_delay_steps=2+pose_noise_std=0.1+sensors.map=false"
    )
    assert name_with("mca", {}) == "mca"
    assert name_with("ppo", {"disturbances": {"wheelbase_scale": 1.25}}) == "ppo@wheelbase_scale=1.25"
    entry_mod.check_name("mca@lidar_noise_std=0.05")  # a valid entry name


def test_env_kwargs_are_recorded_and_change_the_episodes(time_entries):
    _, nominal_path, path = time_entries
    nominal, entry = json.loads(nominal_path.read_text()), json.loads(path.read_text())
    assert "env_kwargs" not in nominal and "sweep" not in nominal
    assert entry["env_kwargs"] == TIME and "sweep" not in entry
    assert entry["name"] == "GoalSeeker@reward_weights.time=-0.5"
    for a, b in zip(nominal["episodes"], entry["episodes"]):
        assert a["metrics"]["success"] == b["metrics"]["success"]  # the same driving,
        assert a["metrics"]["return"] != b["metrics"]["return"]  # another reward


def test_verify_replays_with_the_env_kwargs_and_catches_a_forged_one(time_entries, tmp_path):
    _, _, path = time_entries
    report = verify_entry(path, workers=1, progress=False)
    assert report.ok, report.differences
    data = json.loads(path.read_text())
    for forged in ({"reward_weights": {"time": -0.01}}, None):
        copy = dict(data)
        if forged is None:
            del copy["env_kwargs"]
        else:
            copy["env_kwargs"] = forged
        tampered = tmp_path / ENV / path.name
        tampered.parent.mkdir(exist_ok=True)
        tampered.write_text(json.dumps(copy))
        report = verify_entry(tampered, episodes=1, workers=1, progress=False)
        assert not report.ok and any("'return'" in d for d in report.differences), report.differences
    copy = dict(data, env_kwargs=[1])
    tampered.write_text(json.dumps(copy))
    with pytest.raises(LeaderboardError, match="env_kwargs must be an object"):
        verify_entry(tampered, episodes=1, workers=1, progress=False)


def test_a_rerun_with_other_env_kwargs_under_the_same_name_is_refused(time_entries):
    out, _, _ = time_entries
    with pytest.raises(LeaderboardError, match="env_kwargs"):
        evaluate(ENV, SEEKER, episodes=2, workers=1, out=out, progress=False, name="GoalSeeker",
                 env_kwargs={"reward_weights": {"time": -0.2}})


def test_env_kwargs_update_a_registered_variant_key_by_key():
    import gymnasium as gym

    from mca_gym.leaderboard.env_kwargs import merged_with
    from mca_gym.leaderboard.runners import _make_waypoint

    assert merged_with({"difficulty": "x", "disturbances": {"a": 1, "b": 2}}, {"disturbances": {"b": 3}, "c": {"d": 4}}) == (
        {"disturbances": {"a": 1, "b": 3}, "c": {"d": 4}}
    )
    registered = gym.spec("MCAWaypointNoisy-v0").kwargs["disturbances"]
    other = next(k for k in registered if k != "lidar_noise_std")
    env = _make_waypoint("MCAWaypointNoisy-v0", "dict", {"disturbances": {"lidar_noise_std": 0.2}})
    try:
        assert env.unwrapped.disturbances.lidar_noise_std == 0.2
        assert getattr(env.unwrapped.disturbances, other) == pytest.approx(registered[other])  # kept
    finally:
        env.close()


# ----------------------------------------------------------------------------- sweeps


@pytest.mark.parametrize(
    "text, expected",
    [
        ("lidar_noise_std", "NAME=v1,v2"),
        ("=0.1", "bad setting name"),
        ("lidar-noise=0.1", "bad setting name"),
        ("lidar_noise_std=", "not a number"),
        ("lidar_noise_std=0.1,low", "'low' is not a number"),
        ("lidar_noise_std=0.1,0.1", "given twice"),
        ("observation_format.x=1", "may not set"),
    ],
)
def test_bad_disturbance_syntax_is_one_error_naming_it(text, expected, tmp_path, capsys):
    with pytest.raises(ValueError, match="--disturbance"):
        parse_disturbance(text)
    out = tmp_path / "lb"
    code, _, err = run_main(["sweep", "--env", ENV, "--policy", "mca", "--disturbance", text, "--suite", "validation",
                             "--out", out, "--no-progress"], capsys)
    assert code == 2 and err.count("\n") == 1 and "--disturbance" in err and expected in err, err
    assert files_under(out) == []


def test_unknown_disturbance_key_is_one_error_naming_it_before_any_episode(tmp_path, capsys):
    out = tmp_path / "lb"
    code, _, err = run_main(["sweep", "--env", ENV, "--policy", SEEKER, "--disturbance", "no_such_noise=0,0.1",
                             "--suite", "validation", "--episodes", "1", "--out", out, "--no-progress"], capsys)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "--disturbance no_such_noise=0" in err and "no_such_noise" in err.split(":", 3)[-1], err
    assert files_under(out) == []


def test_sweep_writes_one_verifiable_entry_per_level(tmp_path):
    results = run_sweep(ENV, SEEKER, "reward_weights.time=-0.01,-0.5", suite="validation", episodes=1, workers=1,
                        out=tmp_path, progress=False)
    assert [p.name for p, _ in results] == [
        "GoalSeeker@reward_weights.time=-0.01.json", "GoalSeeker@reward_weights.time=-0.5.json"
    ]
    for (path, entry), value in zip(results, (-0.01, -0.5)):
        assert entry["env_kwargs"] == {"reward_weights": {"time": value}}
        assert entry["sweep"] == {"name": "reward_weights.time", "value": value}
        assert entry["suite"]["name"] == "validation" and entry["suite"]["seeds"] == [1_000_000]
        assert json.loads(path.read_text()) == entry
        assert verify_entry(path, workers=1, progress=False).ok
    a, b = (e["episodes"][0]["metrics"]["return"] for _, e in results)
    assert a != b


def test_a_sweep_with_a_name_names_each_level_after_it(tmp_path):
    evaluate(ENV, SEEKER, suite="validation", episodes=1, workers=1, out=tmp_path, progress=False, name="seeker")
    nominal = (tmp_path / ENV / "seeker.json").read_text()
    results = run_sweep(ENV, SEEKER, "reward_weights.time=-0.5", suite="validation", episodes=1, workers=1,
                        out=tmp_path, progress=False, name="seeker")
    assert [p.name for p, _ in results] == ["seeker@reward_weights.time=-0.5.json"]
    assert (tmp_path / ENV / "seeker.json").read_text() == nominal  # the nominal entry is not touched


def test_a_sweep_record_that_contradicts_the_env_kwargs_is_inconsistent(tmp_path):
    (path, entry), = run_sweep(ENV, SEEKER, "reward_weights.time=-0.5", suite="validation", episodes=1, workers=1,
                               out=tmp_path, progress=False)
    entry["sweep"]["value"] = -0.25
    path.write_text(json.dumps(entry))
    report = verify_entry(path, workers=1, progress=False)
    assert not report.ok and any(d.startswith("sweep.value") for d in report.differences), report.differences


def test_disturbance_sweep_of_the_reference(tmp_path):
    results = run_sweep(ENV, "mca", "lidar_noise_std=0,0.1", suite="validation", episodes=1, workers=1,
                        out=tmp_path, progress=False)
    assert [e["env_kwargs"] for _, e in results] == [
        {"disturbances": {"lidar_noise_std": 0}}, {"disturbances": {"lidar_noise_std": 0.1}}
    ]
    assert [e["name"] for _, e in results] == ["mca@lidar_noise_std=0", "mca@lidar_noise_std=0.1"]


# ----------------------------------------------------------------------------- render


def _fake(name: str, value: float, success: float) -> dict:
    return {"name": name, "env_id": ENV, "suite": {"name": "test"}, "sweep": {"name": "lidar_noise_std", "value": value},
            "env_kwargs": {"disturbances": {"lidar_noise_std": value}}, "aggregates": {"success": {"mean": success}}}


def test_breaking_point_is_the_first_level_from_nominal_below_90_percent():
    entries = [_fake(f"mca@lidar_noise_std={v}", v, s) for v, s in ((0.0, 1.0), (0.1, 0.95), (0.2, 0.89), (0.4, 0.95))]
    (sweep,) = group_sweeps(entries)
    assert list(sweep.curves) == ["mca"] and [e["sweep"]["value"] for e in sweep.curves["mca"]] == [0.0, 0.1, 0.2, 0.4]
    assert breaking_points(sweep.curves["mca"], 0.0) == [0.2]
    assert breaking_points(sweep.curves["mca"][:2], 0.0) == []
    two_sided = [_fake("m", v, s) for v, s in ((0.5, 0.5), (0.8, 0.85), (1.0, 1.0), (1.2, 0.95), (1.5, 0.2))]
    assert breaking_points(two_sided, 1.0) == [1.5, 0.8]


def test_nominal_level_is_the_disturbance_default_in_the_levels_type():
    from mca_gym.leaderboard.sweep_report import nominal_level

    assert nominal_level("actuator_delay_steps", [1, 2]) == 0 and type(nominal_level("actuator_delay_steps", [1, 2])) is int
    assert nominal_level("wheelbase_scale", [1.5, 2.0]) == 1.0
    assert nominal_level("sensors.max_range", [10, 6]) == 6  # no default known: the smallest level


def test_a_curve_gets_the_nominal_entry_at_the_nominal_level():
    runs, suite = [{"policy": "mca"}], {"name": "test", "seeds": [1, 2]}
    levels = [dict(_fake(f"mca@lidar_noise_std={v}", v, 1.0), runs=runs, suite=suite) for v in (0.1, 0.2)]
    nominal = {"name": "mca", "env_id": ENV, "suite": suite, "runs": runs, "aggregates": {"success": {"mean": 1.0}}}
    (sweep,) = group_sweeps([*levels, nominal])
    assert [e["sweep"]["value"] for e in sweep.curves["mca"]] == [0.0, 0.1, 0.2]  # lidar_noise_std's default, 0
    assert sweep.curves["mca"][0]["name"] == "mca"
    for other in ({"runs": [{"policy": "other"}]}, {"suite": {"name": "test", "seeds": [1]}}):  # not the curve's runs
        (sweep,) = group_sweeps([*levels, {**nominal, **other}])
        assert [e["sweep"]["value"] for e in sweep.curves["mca"]] == [0.1, 0.2]


def test_the_nominal_point_keeps_the_curves_runs_and_seeds_only():
    runs, suite = [{"policy": "b"}], {"name": "test", "seeds": [1, 2]}
    levels = [dict(_fake(f"p@lidar_noise_std={v}", v, 0.5), runs=runs, suite=suite) for v in (0.1, 0.2)]
    metrics = {(r, s): {"success": float(r == 1 and s != 3)} for r in (0, 1) for s in (1, 2, 3)}
    nominal = {"name": "p", "env_id": ENV, "runs": [{"policy": "a"}, {"policy": "b"}],
               "suite": {"name": "test", "seeds": [1, 2, 3]}, "aggregates": {"success": {"mean": 0.333}},
               "episodes": [{"run": r, "seed": s, "metrics": m} for (r, s), m in metrics.items()]}
    (sweep,) = group_sweeps([*levels, nominal])
    point = sweep.curves["p"][0]
    assert point["sweep"]["value"] == 0.0 and [r["policy"] for r in point["runs"]] == ["b"]
    assert [(e["run"], e["seed"]) for e in point["episodes"]] == [(0, 1), (0, 2)]
    assert point["aggregates"]["success"]["mean"] == 1.0  # run b on seeds 1 and 2 only


def test_render_draws_the_sweep_and_keeps_the_main_tables(time_entries, tmp_path, capsys):
    src, nominal_path, _ = time_entries
    out = tmp_path / "lb"
    (out / ENV).mkdir(parents=True)
    shutil.copy(nominal_path, out / ENV)
    assert run_main(["render", "--out", out], capsys)[0] == 0
    before = (out / "README.md").read_text()
    run_sweep(ENV, SEEKER, "reward_weights.time=-0.01,-0.5", suite="test", episodes=2, workers=1, out=out, progress=False)
    shutil.copy(src / ENV / "GoalSeeker@reward_weights.time=-0.5.json", out / ENV / "other@reward_weights.time=-0.5.json")
    assert run_main(["render", "--out", out], capsys)[0] == 0
    after = (out / "README.md").read_text()
    assert after.startswith(before.rstrip("\n"))  # the main tables are those without the sweep
    png = out / "plots" / "MCAWaypoint-v0__test__sweep_reward_weights.time.png"
    assert png.stat().st_size > 1000 and f"(plots/{png.name})" in after
    assert "Breaking point" in after and "GoalSeeker@reward_weights.time=-0.5" in after


# ----------------------------------------------------------------------------- existing entries


def test_shipped_entries_keep_their_form():
    entries = sorted((repo_root() / "leaderboards").glob("*/*.json"))
    nominal = [json.loads(p.read_text()) for p in entries if "@" not in p.stem]
    assert nominal
    for e in nominal:
        assert "env_kwargs" not in e and "sweep" not in e, e["name"]
        assert set(e) == set(entry_mod.REQUIRED_KEYS), e["name"]
