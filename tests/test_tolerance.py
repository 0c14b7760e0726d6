"""What a replay must reproduce exactly and what within a tolerance (issue 38), and the numerical
paths that the tolerance was measured on (:mod:`mca_gym.leaderboard.numerics`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mca_gym.evaluation.metrics import METRICS
from mca_gym.leaderboard import numerics, tolerance
from mca_gym.leaderboard.tolerance import aggregate_close, close, metric_close, relative_deviation


@pytest.mark.parametrize(
    "a, b, expected",
    [
        (1.0, 1.0, True),
        (1.0, 1.0 + 1e-10, True),  # 1e-10 <= 1e-12 + 1e-9 * 1.0
        (1.0, 1.0 + 2e-9, False),
        (1000.0, 1000.0 * (1 + 5e-10), True),
        (1000.0, 1000.0 * (1 + 1e-6), False),  # a tampering of a relative 1e-6
        (0.0, 5e-13, True),  # at zero the absolute tolerance decides
        (0.0, 2e-12, False),
        (-3.0, 3.0, False),
        (None, None, True),
        (None, 0.0, False),
        (0.0, None, False),
        (1, 1.0, False),  # another JSON type is another value
        (True, 1.0, False),
        (True, True, True),
    ],
)
def test_close_by_hand(a, b, expected):
    assert close(a, b) is expected


def test_exact_asks_for_the_same_bits():
    assert close(0.5, 0.5, exact=True)
    assert not close(0.5, math.nextafter(0.5, 1.0), exact=True)
    assert close(0.5, math.nextafter(0.5, 1.0))


def test_discrete_outcomes_are_exact_and_continuous_metrics_within_the_tolerance():
    one_ulp = math.nextafter(300.0, 0.0)
    for name in ("success", "collision", "num_steps", "duration_s", "num_switches", "time_to_complete_s"):
        assert not metric_close(name, 300.0, one_ulp), name
    assert metric_close("path_length_m", 300.0, one_ulp)
    assert not metric_close("path_length_m", 300.0, 300.0 * (1 + 1e-6))
    assert metric_close("time_to_complete_s", None, None) and not metric_close("time_to_complete_s", None, 41.2)


def test_the_exact_metrics_are_metrics_of_the_catalogue():
    assert tolerance.EXACT_METRICS <= set(METRICS)
    assert {"success", "collision", "num_steps"} <= tolerance.EXACT_METRICS


def test_aggregates_match_within_the_tolerance_and_their_count_exactly():
    a = {"n": 100, "mean": 0.25, "iqm": 0.2}
    assert aggregate_close(a, {"n": 100, "mean": 0.25 * (1 + 3e-16), "iqm": 0.2})
    assert not aggregate_close(a, {"n": 99, "mean": 0.25, "iqm": 0.2})
    assert not aggregate_close(a, {"n": 100, "mean": 0.25})
    assert not aggregate_close(a, {"n": 100, "mean": 0.2501, "iqm": 0.2})
    assert aggregate_close(None, None) and not aggregate_close(a, None)


def test_relative_deviation_by_hand():
    assert relative_deviation(2.0, 1.0) == 0.5
    assert relative_deviation(-1.0, 1.0) == 2.0
    assert relative_deviation(3.0, 3.0) == 0.0 and relative_deviation(None, None) == 0.0
    assert relative_deviation(None, 1.0) == math.inf


def test_the_tolerance_is_stated_as_the_command_line_prints_it():
    assert tolerance.describe() == "relative 1e-09, absolute 1e-12; discrete outcomes exact"
    assert tolerance.TRAJECTORY_ATOL == pytest.approx(1e-3, rel=1e-5)


# ----------------------------------------------------------------------------- numerical paths


def test_the_lowered_numpy_path_drops_every_level_above_the_lowest():
    assert numerics.lowered_numpy_features(["X86_V3", "X86_V4", "AVX512_ICL"]) == ["X86_V4", "AVX512_ICL"]
    assert numerics.lowered_numpy_features(["X86_V3"]) == ["X86_V3"]  # AVX2 off: the SSE4.2 baseline
    assert numerics.lowered_numpy_features([]) == []


def test_the_paths_of_an_avx512_machine():
    paths = numerics.numerical_paths(["X86_V3", "X86_V4", "AVX512_ICL"])
    assert paths["numpy-lowered"].env == {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL"}
    assert paths["numpy-baseline"].env == {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL"}
    assert paths["torch-default"].env == {"ATEN_CPU_CAPABILITY": "default"}
    assert paths["lowered"].env == {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL", "ATEN_CPU_CAPABILITY": "default"}
    assert paths["default"].env == {}


def test_a_machine_with_nothing_to_lower_keeps_the_torch_paths_only():
    paths = numerics.numerical_paths([])
    assert "numpy-lowered" not in paths and "numpy-baseline" not in paths
    assert paths["lowered"].env == {"ATEN_CPU_CAPABILITY": "default"}


def test_a_child_runs_exactly_its_path():
    base = {"PATH": "/bin", "NPY_DISABLE_CPU_FEATURES": "X86_V4", "ATEN_CPU_CAPABILITY": "avx2"}
    env = numerics.path_environment(numerics.numerical_paths(["X86_V3"])["torch-default"], base)
    assert env == {"PATH": "/bin", "ATEN_CPU_CAPABILITY": "default"}


def _entry(values, xs):
    return {
        "episodes": [{"run": 0, "seed": s, "metrics": {"success": 1.0, "path_length_m": v}} for s, v in enumerate(values)],
        "trajectories": [{"seed": 0, "paths": {"ego": {"x": xs, "y": [0.0] * len(xs)}}}],
    }


def test_compare_replays_keeps_the_largest_deviation_per_metric_and_where():
    out: dict = {}
    numerics.compare_replays(_entry([10.0, 20.0], [0.0, 0.1]), _entry([10.0, 20.0 * (1 + 1e-15)], [0.0, 0.101]), "e", out)
    assert out["success"].changed == 0 and out["success"].compared == 2
    assert out["path_length_m"].changed == 1 and out["path_length_m"].where == "e run 0 seed 1"
    assert out["path_length_m"].relative == pytest.approx(1e-15, rel=0.2)
    assert out["trajectory.x"].changed == 1 and out["trajectory.x"].absolute == pytest.approx(1e-3)
    assert out["trajectory.points"].changed == 0


# ----------------------------------------------------------------------------- portable functions

_ATAN_BITS = """
import hashlib, sys, numpy as np
from mca_gym.simulator.geometry import portable_arctan, portable_atan2
rng = np.random.default_rng(3)
y, x = rng.normal(0, 5, 5000), rng.normal(0, 5, 5000)
digest = lambda a: hashlib.sha256(a.tobytes()).hexdigest()
print(digest(portable_atan2(y, x)), digest(portable_arctan(y)), digest(np.arctan2(y, x)))
"""


def test_the_portable_functions_are_the_c_librarys_elementwise():
    from mca_gym.simulator.geometry import portable_arctan, portable_atan2

    y, x = np.array([[1.0, -1.0], [0.0, 3.0]]), np.array([[1.0, 0.0], [-2.0, 4.0]])
    got = portable_atan2(y, x)
    assert got.shape == (2, 2) and got[0, 0] == math.atan2(1.0, 1.0) and got[1, 0] == math.pi
    assert portable_atan2(np.zeros(3), 1.0).tolist() == [0.0, 0.0, 0.0]  # broadcast
    assert portable_arctan(np.array([1.0, -1e308])).tolist() == [math.atan(1.0), math.atan(-1e308)]


def test_the_portable_functions_give_the_same_bits_whatever_numpys_simd_level():
    """The child with numpy's dispatch lowered computes the same bits (numpy's own arctan2 may not)."""
    import subprocess
    import sys

    paths = numerics.numerical_paths()
    lowered = paths.get("numpy-lowered")
    if lowered is None:
        pytest.skip("numpy has no lower SIMD level on this CPU")
    runs = [subprocess.run([sys.executable, "-c", _ATAN_BITS], capture_output=True, text=True, check=True,
                           env=numerics.path_environment(p)).stdout.split() for p in (paths["default"], lowered)]
    assert runs[0][:2] == runs[1][:2]


def test_the_markdown_table_shows_changed_over_compared_and_the_largest_change():
    out: dict = {}
    numerics.compare_replays(_entry([10.0, 20.0], [0.0]), _entry([10.0, 20.0 * (1 + 1e-15)], [0.0]), "e", out)
    table = numerics.markdown_table({"default": out, "other": {}}).splitlines()
    assert table[0] == "| metric | default | other |"
    assert "| `path_length_m` | 1 / 2, 1.1e-15 | - |" in table and "| `success` | 0 / 2 | - |" in table
