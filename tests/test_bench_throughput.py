"""Tests of baselines/rl/bench_throughput.py: the timings add up and the rate once learning counts only the steps after the first update."""

from __future__ import annotations

import math

from baselines.rl.bench_throughput import measure


def test_sac_rate_once_learning_counts_the_steps_after_learning_starts():
    r = measure(
        "sac", "MCAWaypoint-v0", 1, 120, "dummy",
        ["learning_starts=80", "train_freq=1", "gradient_steps=1", "batch_size=16", "buffer_size=500"], threads=1,
    )
    assert r["steps"] == 120
    # SB3 calls train() once num_timesteps > learning_starts: after steps 81..120
    assert r["learning_steps"] == 120 - 81
    assert r["learning_steps_per_s"] > 0 and math.isfinite(r["learning_steps_per_s"])
    parts = r["env_s"] + r["normalize_s"] + r["train_s"] + r["other_s"]
    assert math.isclose(parts, r["total_s"], rel_tol=1e-9)
    assert 0 < r["train_s"] < r["total_s"]


def test_without_any_update_there_is_no_rate_once_learning():
    r = measure("sac", "MCAWaypoint-v0", 1, 30, "dummy", ["learning_starts=100", "buffer_size=500"], threads=1)
    assert r["learning_steps"] == 0 and math.isnan(r["learning_steps_per_s"])
    assert r["train_s"] == 0.0
