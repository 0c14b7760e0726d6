"""Tests of baselines/rl/plot_curves.py: the per-round mean and CI over seeds x layouts, grouping, the figure."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from baselines.rl import plot_curves as pc  # noqa: E402


def _record(seed, method="dagger", layouts=(7, 8), rounds=((1, 0), (1, 1)), rates=((0.2, 0.4), (0.3, 0.3))):
    history = []
    for k, (succ, steer) in enumerate(zip(rounds, rates)):
        history.append({
            "round": k,
            "cumulative_env_steps": 100 * (k + 1) + seed,
            "wall_time_s": 10.0 * (k + 1),
            "validation": {
                "episode_success": [bool(s) for s in succ],
                "episode_collision": [not s for s in succ],
                "episode_steering_rate_rms_rad_s": list(steer),
            },
        })
    return {"env_id": "MCAWaypoint-v0", "method": method, "seed": seed, "eval_layouts": list(layouts), "round_history": history}


def test_method_curve_is_the_mean_over_seeds_and_layouts_with_a_ci_around_it():
    a = _record(1, rounds=((1, 0), (1, 1)))
    b = _record(2, rounds=((1, 1), (0, 1)))
    c = pc.method_curve("dagger", [a, b], reps=500)
    np.testing.assert_allclose(c.y["episode_success"], [0.75, 0.75])
    np.testing.assert_allclose(c.y["episode_collision"], [0.25, 0.25])
    np.testing.assert_allclose(c.y["episode_steering_rate_rms_rad_s"], [0.3, 0.3])
    np.testing.assert_allclose(c.x["cumulative_env_steps"], [101.5, 201.5])
    np.testing.assert_allclose(c.x["wall_time_s"], [10.0, 20.0])
    assert np.all(c.low["episode_success"] <= c.y["episode_success"]) and np.all(c.y["episode_success"] <= c.high["episode_success"])
    assert c.low["episode_success"][0] >= 0.5 and c.high["episode_success"][0] <= 1.0
    assert c.low["episode_success"][0] < c.high["episode_success"][0]
    assert c.seeds == [1, 2]


def test_runs_on_different_layouts_cannot_share_a_curve():
    with pytest.raises(ValueError, match="different layouts"):
        pc.method_curve("dagger", [_record(1), _record(2, layouts=(7, 9))])


def test_find_runs_groups_by_method_and_names_runs_without_history(tmp_path):
    for name, record in {
        "MCAWaypoint-v0__dagger__s1": _record(1),
        "MCAWaypoint-v0__bc__s1": _record(1, method="bc", rounds=((1, 0),), rates=((0.1, 0.1),)),
        "MCAWaypoint-v0__ppo__s1": {"env_id": "MCAWaypoint-v0", "algorithm": "ppo", "seed": 1},
    }.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "training.json").write_text(json.dumps(record))
    grouped, without = pc.find_runs(tmp_path, "MCAWaypoint-v0")
    assert sorted(grouped) == ["bc", "dagger"] and without == ["MCAWaypoint-v0__ppo__s1"]
    curves = [pc.method_curve(m, grouped[m], reps=200) for m in sorted(grouped)]
    out = tmp_path / "curves.png"
    pc.plot(curves, out, "MCAWaypoint-v0", {"episode_success": 1.0, "episode_collision": 0.0, "episode_steering_rate_rms_rad_s": 0.2}, without)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_formation_runs_get_the_formation_error_curve_and_waypoint_runs_do_not(tmp_path):
    a, b = _record(1), _record(2, rounds=((1, 1), (0, 1)))
    assert pc.metrics_of([a, b]) == pc.METRICS
    for record, errors in ((a, ((0.2, 0.4), (0.1, 0.3))), (b, ((0.4, 0.6), (0.3, 0.1)))):
        for row, e in zip(record["round_history"], errors):
            row["validation"]["episode_formation_error_rms_m"] = list(e)
    metrics = pc.metrics_of([a, b])
    assert metrics == (*pc.METRICS, pc.FORMATION_ERROR)
    c = pc.method_curve("dagger", [a, b], reps=200, metrics=metrics)
    np.testing.assert_allclose(c.y["episode_formation_error_rms_m"], [0.4, 0.2])
    del b["round_history"][1]["validation"]["episode_formation_error_rms_m"]  # one round without it: left out
    assert pc.metrics_of([a, b]) == pc.METRICS
    out = tmp_path / "curves.png"
    expert = {"episode_success": 1.0, "episode_collision": 0.0, "episode_steering_rate_rms_rad_s": 0.2, "episode_formation_error_rms_m": 0.17}
    pc.plot([c], out, "formation_v0", expert, [], metrics)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_an_axis_spanning_more_than_the_log_span_is_drawn_on_a_log_scale():
    assert pc.wants_log_axis([1e5, 2e5, 1e7])  # 100x
    assert not pc.wants_log_axis([1e5, 2e6])  # 20x
    assert not pc.wants_log_axis([0.0, 5.0, 100.0])  # 20x once the zero is left out
    assert pc.wants_log_axis([0.0, 1.0, 31.0])
    assert not pc.wants_log_axis([0.0, -1.0])
    assert not pc.wants_log_axis([])


def test_step_counts_read_as_k_and_m():
    assert [pc.format_steps(v) for v in (0, 500, 5e4, 1.5e6, 1e7, 2.5e5)] == ["0", "500", "50k", "1.5M", "10M", "250k"]


def test_a_wide_step_range_gives_log_x_axes(tmp_path, monkeypatch):
    import matplotlib.figure

    short = pc.method_curve("bc", [_record(1), _record(2)], reps=50)
    long = pc.method_curve("ppo", [_record(1), _record(2)], reps=50)
    long.x["cumulative_env_steps"] = long.x["cumulative_env_steps"] * 1e4
    scales = []
    real_savefig = matplotlib.figure.Figure.savefig

    def spy(fig, *args, **kwargs):
        scales.extend(ax.get_xscale() for ax in fig.axes)
        return real_savefig(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    expert = {"episode_success": 1.0, "episode_collision": 0.0, "episode_steering_rate_rms_rad_s": 0.2}
    pc.plot([short, long], tmp_path / "wide.png", "MCAWaypoint-v0", expert, [])
    assert scales == ["log"] * 3 + ["linear"] * 3  # env steps (top row) span 1e4; wall time (bottom) 2x
    scales.clear()
    pc.plot([short], tmp_path / "narrow.png", "MCAWaypoint-v0", expert, [])
    assert scales == ["linear"] * 6
