"""Aggregate per-episode metrics: mean, IQM and stratified-bootstrap confidence intervals.

The definitions are rliable's (Agarwal et al., "Deep reinforcement learning at the edge of
the statistical precipice", NeurIPS 2021; ``rliable.metrics`` and ``rliable.library``),
re-implemented with numpy so that the benchmark does not depend on rliable's stack:

* ``aggregate_iqm``: the interquartile mean, ``scipy.stats.trim_mean(x, 0.25, axis=None)``:
  sort the n scores, drop ``int(0.25 n)`` from each end, average the rest.
* stratified bootstrap (``StratifiedBootstrap``, ``task_bootstrap=False``): a score matrix
  of shape (num_runs, num_strata) is resampled by drawing, independently for each column,
  num_runs rows with replacement; the statistic of each resample is recomputed.
* ``get_interval_estimates`` with ``method="percentile"``: the CI is the
  (1 - c) / 2 and 1 - (1 - c) / 2 percentiles (numpy's linear interpolation, as arch does)
  of the bootstrap statistics; the point estimate is the statistic of the full matrix.

Differences from rliable: a seeded ``np.random.Generator`` makes results deterministic
(rliable draws from numpy's global state), the default is 2,000 replicates (rliable: 50,000;
pass ``reps``) and NaN scores (undefined metrics such as ``time_to_complete_s`` of a failed
episode) are left out of every statistic instead of turning it into NaN; a replicate whose
resample holds no defined score is left out of the percentiles.

Layouts for :func:`aggregate_metrics`: a flat list of episode dicts (one training seed) is a
(num_episodes, 1) matrix, i.e. an ordinary bootstrap over episodes; a list of lists (runs x
episodes, several seeds evaluated on the same episode list) is a (num_runs, num_episodes)
matrix stratified by episode, exactly rliable's runs x tasks layout with episodes as tasks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: Bootstrap replicates used unless told otherwise (rliable's default is 50,000).
DEFAULT_REPS = 2000

_CHUNK_CELLS = 2_000_000  # resampled cells generated at once


def aggregate_mean(scores: np.ndarray) -> float:
    """Mean of all non-NaN scores (NaN when there are none), in the scores' unit."""
    v = np.asarray(scores, dtype=np.float64).reshape(-1)
    v = v[~np.isnan(v)]
    return float(np.mean(v)) if v.size else math.nan


def aggregate_iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all non-NaN scores, rliable's 25% trimmed mean.

    IQM = mean(s_(k+1), ..., s_(n-k)) of the sorted scores s_(1) <= ... <= s_(n) with
    k = int(0.25 n); e.g. IQM(1..8) = mean(3, 4, 5, 6) = 4.5. NaN when there are no scores.
    """
    return float(_iqm_rows(np.asarray(scores, dtype=np.float64).reshape(1, -1))[0])


def _mean_rows(a: np.ndarray) -> np.ndarray:
    valid = ~np.isnan(a)
    count = valid.sum(axis=1)
    total = np.where(valid, a, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _iqm_rows(a: np.ndarray) -> np.ndarray:
    """Row-wise trimmed mean of (m, n) data, NaN ignored (np.sort puts NaN last)."""
    s = np.sort(a, axis=1)
    count = (~np.isnan(a)).sum(axis=1)
    cut = (0.25 * count).astype(np.int64)
    j = np.arange(a.shape[1])[None, :]
    keep = (j >= cut[:, None]) & (j < (count - cut)[:, None])
    kept = keep.sum(axis=1)
    total = np.where(keep, s, 0.0).sum(axis=1)
    return np.where(kept > 0, total / np.maximum(kept, 1), np.nan)


def _as_matrix(scores: Any) -> np.ndarray:
    m = np.asarray(scores, dtype=np.float64)
    if m.ndim == 1:
        m = m[:, None]
    if m.ndim != 2 or m.shape[0] < 1 or m.shape[1] < 1:
        raise ValueError(f"scores must be a non-empty (num_runs, num_strata) matrix, got shape {m.shape}")
    return m


def _bootstrap_samples(m: np.ndarray, reps: int, seed: int) -> Iterator[np.ndarray]:
    """Yield (chunk, R, S) stratified resamples of m (rows drawn per column)."""
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    rng = np.random.default_rng(seed)
    n_runs, n_strata = m.shape
    cols = np.arange(n_strata)[None, None, :]
    chunk = max(1, _CHUNK_CELLS // m.size)
    done = 0
    while done < reps:
        size = min(chunk, reps - done)
        rows = rng.integers(0, n_runs, size=(size, n_runs, n_strata))
        yield m[rows, cols]
        done += size


def _percentile_ci(stats: np.ndarray, confidence: float) -> tuple[float, float]:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    stats = stats[~np.isnan(stats)]
    if stats.size == 0:
        return math.nan, math.nan
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.percentile(stats, [100.0 * alpha, 100.0 * (1.0 - alpha)])
    return float(lo), float(hi)


def stratified_bootstrap_ci(
    scores: Any,
    statistic: Callable[[np.ndarray], Any],
    *,
    reps: int = DEFAULT_REPS,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Point estimate and percentile CI of any statistic under the stratified bootstrap.

    Args:
        scores: (num_runs, num_strata) matrix (a 1-D array is one stratum).
        statistic: maps a matrix of that shape to a float or a 1-D array of k statistics,
            like rliable's ``func``; it is called once per replicate.
        reps, confidence, seed: replicates, coverage and seed of the Generator.

    Returns:
        ``(point, ci)`` with point of shape (k,) and ci of shape (2, k): lower, upper bounds,
        as rliable's ``get_interval_estimates`` returns them.
    """
    m = _as_matrix(scores)
    point = np.atleast_1d(np.asarray(statistic(m), dtype=np.float64))
    boot = []
    for block in _bootstrap_samples(m, reps, seed):
        boot.extend(np.atleast_1d(np.asarray(statistic(sample), dtype=np.float64)) for sample in block)
    values = np.asarray(boot).reshape(len(boot), -1)
    ci = np.array([_percentile_ci(values[:, i], confidence) for i in range(values.shape[1])]).T
    return point, ci


def get_interval_estimates(
    score_dict: Mapping[str, Any],
    func: Callable[[np.ndarray], Any],
    *,
    reps: int = DEFAULT_REPS,
    confidence_interval_size: float = 0.95,
    seed: int = 0,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """rliable-style ``get_interval_estimates`` (percentile method, stratified bootstrap).

    ``score_dict`` maps a name (an algorithm) to its (num_runs, num_strata) score matrix;
    returns ``(point_estimates, interval_estimates)`` dicts of (k,) and (2, k) arrays.
    """
    points, intervals = {}, {}
    for key, scores in score_dict.items():
        points[key], intervals[key] = stratified_bootstrap_ci(
            scores, func, reps=reps, confidence=confidence_interval_size, seed=seed
        )
    return points, intervals


@dataclass(frozen=True)
class MetricSummary:
    """Mean and IQM of one metric with their bootstrap CIs, in the metric's unit."""

    n: int
    """Number of non-NaN scores used."""
    mean: float
    mean_ci_low: float
    mean_ci_high: float
    iqm: float
    iqm_ci_low: float
    iqm_ci_high: float

    def to_dict(self) -> dict[str, float | int | None]:
        """JSON-safe dict (NaN as None)."""
        return {k: (v if isinstance(v, int) or math.isfinite(v) else None) for k, v in asdict(self).items()}


def summarize(
    scores: Any, *, reps: int = DEFAULT_REPS, confidence: float = 0.95, seed: int = 0
) -> MetricSummary:
    """Mean and IQM with stratified-bootstrap percentile CIs of a (num_runs, num_strata) matrix.

    Vectorized equivalent of :func:`stratified_bootstrap_ci` with
    ``statistic = [aggregate_mean, aggregate_iqm]`` (same resamples for the same seed).
    """
    m = _as_matrix(scores)
    flat = m.reshape(1, -1)
    means, iqms = [], []
    for block in _bootstrap_samples(m, reps, seed):
        rows = block.reshape(block.shape[0], -1)
        means.append(_mean_rows(rows))
        iqms.append(_iqm_rows(rows))
    mean_lo, mean_hi = _percentile_ci(np.concatenate(means), confidence)
    iqm_lo, iqm_hi = _percentile_ci(np.concatenate(iqms), confidence)
    return MetricSummary(
        n=int(np.sum(~np.isnan(m))),
        mean=float(_mean_rows(flat)[0]),
        mean_ci_low=mean_lo,
        mean_ci_high=mean_hi,
        iqm=float(_iqm_rows(flat)[0]),
        iqm_ci_low=iqm_lo,
        iqm_ci_high=iqm_hi,
    )


def _value(episode: Mapping[str, Any], name: str) -> float:
    v = episode.get(name)
    return math.nan if v is None else float(v)


def metric_matrix(
    episodes: Sequence[Mapping[str, Any]] | Sequence[Sequence[Mapping[str, Any]]], name: str
) -> np.ndarray:
    """Score matrix of one metric: (num_episodes, 1) for a flat list of episode dicts,
    (num_runs, num_episodes) for a list of runs (a single run is treated as a flat list).
    Missing entries and None become NaN."""
    if len(episodes) == 0:
        raise ValueError("no episodes to aggregate")
    if isinstance(episodes[0], Mapping):
        return np.array([[_value(ep, name)] for ep in episodes], dtype=np.float64)
    runs = [list(run) for run in episodes]
    lengths = {len(run) for run in runs}
    if len(lengths) != 1 or 0 in lengths:
        raise ValueError(f"every run must hold the same non-zero number of episodes, got {sorted(lengths)}")
    if len(runs) == 1:
        return metric_matrix(runs[0], name)
    return np.array([[_value(ep, name) for ep in run] for run in runs], dtype=np.float64)


def aggregate_metrics(
    episodes: Sequence[Mapping[str, Any]] | Sequence[Sequence[Mapping[str, Any]]],
    *,
    metrics: Sequence[str] | None = None,
    reps: int = DEFAULT_REPS,
    confidence: float = 0.95,
    seed: int = 0,
) -> dict[str, MetricSummary]:
    """Summarize per-episode metric dicts (see the module docstring for the two layouts).

    Args:
        episodes: episode dicts from :func:`mca_gym.evaluation.metrics.episode_metrics` (or JSON, with
            None for NaN), flat or as runs x episodes.
        metrics: names to aggregate; default: every name found in any episode, sorted.
        reps, confidence, seed: bootstrap replicates, CI coverage and Generator seed; every
            metric uses the same resampled indices.

    Returns:
        name -> :class:`MetricSummary`; the mean of a 0/1 metric (``collision``,
        ``success``) is its rate.
    """
    if len(episodes) == 0:
        raise ValueError("no episodes to aggregate")
    flat = list(episodes) if isinstance(episodes[0], Mapping) else [ep for run in episodes for ep in run]
    names = sorted({k for ep in flat for k in ep}) if metrics is None else list(metrics)
    return {
        name: summarize(metric_matrix(episodes, name), reps=reps, confidence=confidence, seed=seed)
        for name in names
    }
