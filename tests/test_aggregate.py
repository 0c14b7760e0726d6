"""IQM, stratified bootstrap and per-metric summaries against hand-worked cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mca_gym.evaluation import aggregate as A


def test_iqm_hand_cases():
    assert A.aggregate_iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean(3, 4, 5, 6)
    # n = 10: int(2.5) = 2 dropped per end, mean(3..8), whatever the outlier
    assert A.aggregate_iqm([1, 2, 3, 4, 5, 6, 7, 8, 9, 1000]) == pytest.approx(5.5)
    assert A.aggregate_iqm([4.0, 1.0, 3.0]) == pytest.approx(8.0 / 3.0)  # int(0.75) = 0: plain mean
    assert A.aggregate_iqm(np.arange(1, 9).reshape(4, 2)) == pytest.approx(4.5)  # over all cells
    # NaN (undefined metric) is left out: IQM of 1..8
    assert A.aggregate_iqm([np.nan, 8, 7, 6, 5, 4, 3, 2, 1]) == pytest.approx(4.5)
    assert math.isnan(A.aggregate_iqm([np.nan, np.nan]))
    assert A.aggregate_mean([1.0, np.nan, 3.0]) == 2.0


def test_iqm_matches_scipy_trim_mean():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 5, 7, 8, 13, 100):
        x = rng.standard_cauchy(size=n)
        assert A.aggregate_iqm(x) == pytest.approx(stats.trim_mean(x, 0.25, axis=None), rel=1e-12)


def test_stratified_bootstrap_resamples_within_columns():
    # column 0 always 0, column 1 always 1: stratified resamples keep one 0-column and one
    # 1-column, so the mean is 0.5 in every replicate; pooled resampling would spread it
    scores = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    s = A.summarize(scores, reps=500, seed=1)
    assert (s.mean, s.mean_ci_low, s.mean_ci_high) == (0.5, 0.5, 0.5)
    # a two-run stratum {0, 1}: resampled means are 0, 0.5, 1 w.p. 1/4, 1/2, 1/4,
    # so the 95% percentile CI is [0, 1] and the share of 0.5 is about 1/2
    point, ci = A.stratified_bootstrap_ci([[0.0], [1.0]], A.aggregate_mean, reps=4000, seed=2)
    assert point.tolist() == [0.5] and ci[:, 0].tolist() == [0.0, 1.0]
    draws = []
    A.stratified_bootstrap_ci([[0.0], [1.0]], lambda m: draws.append(A.aggregate_mean(m)) or 0.0,
                              reps=4000, seed=2)
    assert np.mean(np.asarray(draws[1:]) == 0.5) == pytest.approx(0.5, abs=0.03)


def test_bootstrap_ci_of_mean_matches_normal_theory_and_is_deterministic():
    rng = np.random.default_rng(5)
    x = rng.normal(3.0, 2.0, size=400)
    s = A.summarize(x, reps=2000, seed=0)
    half = 1.96 * np.std(x) / math.sqrt(x.size)
    assert s.mean == pytest.approx(np.mean(x))
    assert s.mean_ci_low == pytest.approx(s.mean - half, abs=0.1 * half)
    assert s.mean_ci_high == pytest.approx(s.mean + half, abs=0.1 * half)
    assert s.iqm_ci_low < s.iqm < s.iqm_ci_high
    assert A.summarize(x, reps=2000, seed=0) == s
    assert A.summarize(x, reps=2000, seed=1) != s


def test_vectorized_summary_equals_generic_bootstrap():
    rng = np.random.default_rng(7)
    scores = rng.exponential(size=(4, 6))
    scores[1, 2] = np.nan
    s = A.summarize(scores, reps=300, seed=3)
    point, ci = A.stratified_bootstrap_ci(
        scores, lambda m: [A.aggregate_mean(m), A.aggregate_iqm(m)], reps=300, seed=3
    )
    assert [s.mean, s.iqm] == pytest.approx(point.tolist(), rel=1e-12)
    assert [s.mean_ci_low, s.iqm_ci_low] == pytest.approx(ci[0].tolist(), rel=1e-12)
    assert [s.mean_ci_high, s.iqm_ci_high] == pytest.approx(ci[1].tolist(), rel=1e-12)
    assert s.n == 23


def test_aggregate_metrics_layouts_and_json():
    episodes = [{"success": float(i % 2), "time_to_complete_s": 10.0 + i if i % 2 else None}
                for i in range(8)]
    one_seed = A.aggregate_metrics(episodes, reps=200)
    assert one_seed["success"].mean == 0.5 and one_seed["success"].n == 8
    assert one_seed["time_to_complete_s"].n == 4
    assert one_seed["time_to_complete_s"].mean == pytest.approx(14.0)  # mean(11, 13, 15, 17)
    assert A.metric_matrix(episodes, "success").shape == (8, 1)
    runs = [episodes[:4], episodes[4:]]
    assert A.metric_matrix(runs, "success").shape == (2, 4)
    assert A.metric_matrix([episodes], "success").shape == (8, 1)
    two_seeds = A.aggregate_metrics(runs, metrics=["success"], reps=200)
    assert list(two_seeds) == ["success"] and two_seeds["success"].mean == 0.5
    with pytest.raises(ValueError, match="same"):
        A.metric_matrix([episodes[:3], episodes[3:]], "success")
    text = json.dumps({k: v.to_dict() for k, v in one_seed.items()}, allow_nan=False)
    assert json.loads(text)["success"]["n"] == 8
    empty = A.summarize([np.nan, np.nan], reps=10)
    assert empty.to_dict()["mean"] is None and empty.n == 0


def _rliable():
    try:
        from rliable import library, metrics
    except Exception as exc:  # rliable 1.2.0 raises TypeError on import with pandas >= 3
        pytest.skip(f"rliable not importable: {exc!r}")
    return library, metrics


def test_agrees_with_rliable_when_available():
    library, metrics = _rliable()
    rng = np.random.default_rng(11)
    scores = rng.normal(size=(5, 8))
    func = lambda m: np.array([metrics.aggregate_mean(m), metrics.aggregate_iqm(m)])  # noqa: E731
    np.random.seed(0)  # rliable draws from numpy's global state
    points, cis = library.get_interval_estimates({"a": scores}, func, reps=4000)
    ours = A.summarize(scores, reps=4000, seed=0)
    assert [ours.mean, ours.iqm] == pytest.approx(points["a"].tolist(), rel=1e-12)
    # different random streams: the bounds agree to Monte Carlo error
    width = cis["a"][1] - cis["a"][0]
    assert ours.mean_ci_low == pytest.approx(cis["a"][0][0], abs=0.05 * width[0])
    assert ours.iqm_ci_high == pytest.approx(cis["a"][1][1], abs=0.05 * width[1])
