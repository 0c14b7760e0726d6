"""README tables: the displayed metrics, the ratios to the analytic reference, the composite score.

Composite score (the rows' order), for an entry E compared with the reference entry R (the
``mca`` policy) on exactly E's seeds::

    score(E) = SR(E) * mean_k clip(q_k, 0, 2)

* SR(E): success rate of E, the mean of ``success`` over all its runs x episodes.
* k runs over the env kind's :data:`COMPOSITE_BY_KIND` metrics. MCAWaypoint: steering-rate
  RMS and lateral-jerk RMS (smoothness), switch distance (tracking), minimal clearance
  (safety) and time to complete (efficiency). Formation: steering-rate RMS, lateral-jerk RMS,
  formation-error RMS and minimal clearance.
* x_k(E) and x_k(R): IQM of metric k. For the safety metrics (minimal clearance) over the
  runs x episodes of E, and over R's episodes on E's seeds. For the smoothness and tracking
  metrics and the time to complete (:data:`COMPLETED_ONLY`) over the *paired completed*
  episodes only: E's successful episodes on the layouts R also completed, against
  R's episodes on those layouts. A policy that stands still or times out is then neither
  smooth nor precise by default; it is compared where it drove the whole course, and
  a policy with no such episode gets q_k = 0.
* q_k = x_k(R) / x_k(E) when lower is better, x_k(E) / x_k(R) when higher is better, so the
  reference has q_k = 1 and q_k > 1 means better than the reference; q_k = 1 when both are
  equal, 2 when E's value is 0 where lower is better, 0 when E's value is undefined (NaN).
* Terms whose reference value is undefined or not positive are left out of the mean.

The README cells follow the same rule: a smoothness or tracking cell is the statistic over the
entry's completed episodes, and its ratio (×) the paired one; other cells are over all episodes.

The reference scores exactly its own success rate; a policy that never succeeds scores 0
however smooth it is; no single metric can add more than 2/K of the mean (the cap). There is
no score without a reference entry covering E's seeds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from mca_gym.evaluation.aggregate import aggregate_iqm, aggregate_mean
from mca_gym.evaluation.metrics import METRICS

#: Cap of each reference-normalized term of the composite score.
RATIO_CAP = 2.0

#: Smoothness and tracking metrics, and the time to complete: shown over completed episodes,
#: compared on paired completed layouts (module docstring). Failed episodes (a timeout spent
#: standing) would flatter the first; the layouts a policy fails are often the long ones.
COMPLETED_ONLY: frozenset[str] = frozenset(
    {
        "steering_rate_rms_rad_s",
        "steering_at_limit_frac",
        "lateral_jerk_rms_m_s3",
        "curvature_rate_rms_1_m_s",
        "action_smoothness",
        "switch_distance_mean_m",
        "switch_heading_error_mean_rad",
        "target_line_distance_rms_m",
        "formation_error_rms_m",
        "formation_error_worst50_m",
        "time_to_complete_s",
    }
)


@dataclass(frozen=True)
class Column:
    """One metric column of the README table."""

    metric: str
    label: str
    stat: str
    """``"mean"`` (rates of 0/1 metrics) or ``"iqm"``."""

    @property
    def lower_is_better(self) -> bool | None:
        """Direction of the metric (from :data:`mca_gym.evaluation.metrics.METRICS`)."""
        info = METRICS.get(self.metric)
        return None if info is None else info.lower_is_better


WAYPOINT_COLUMNS: tuple[Column, ...] = (
    Column("success", "success rate", "mean"),
    Column("collision", "collision rate", "mean"),
    Column("time_to_complete_s", "time to complete (s)", "iqm"),
    Column("min_clearance_m", "min clearance (m)", "iqm"),
    Column("time_in_margin_frac", "time in margin", "iqm"),
    Column("steering_rate_rms_rad_s", "steering rate RMS (rad/s)", "iqm"),
    Column("steering_at_limit_frac", "steering at rate limit", "iqm"),
    Column("lateral_jerk_rms_m_s3", "lateral jerk RMS (m/s³)", "iqm"),
    Column("action_smoothness", "action smoothness Sm", "iqm"),
    Column("switch_distance_mean_m", "switch distance (m)", "iqm"),
    Column("target_line_distance_rms_m", "target-line distance RMS (m)", "iqm"),
)
FORMATION_COLUMNS: tuple[Column, ...] = (
    Column("success", "success rate", "mean"),
    Column("collision", "collision rate", "mean"),
    Column("formation_error_rms_m", "formation error RMS (m)", "iqm"),
    Column("formation_error_worst50_m", "formation error, worst 50% (m)", "iqm"),
    Column("min_clearance_m", "min clearance (m)", "iqm"),
    Column("time_in_margin_frac", "time in margin", "iqm"),
    Column("steering_rate_rms_rad_s", "steering rate RMS (rad/s)", "iqm"),
    Column("steering_at_limit_frac", "steering at rate limit", "iqm"),
    Column("lateral_jerk_rms_m_s3", "lateral jerk RMS (m/s³)", "iqm"),
    Column("action_smoothness", "action smoothness Sm", "iqm"),
)
#: README columns of each env kind (``entry["env"]["kind"]``, the runner's name).
COLUMNS_BY_KIND: dict[str, tuple[Column, ...]] = {"waypoint": WAYPOINT_COLUMNS, "formation": FORMATION_COLUMNS}
COLUMNS = WAYPOINT_COLUMNS

#: Metrics of the composite score per env kind (IQM, reference-normalized; see the module docstring).
COMPOSITE_BY_KIND: dict[str, tuple[str, ...]] = {
    "waypoint": (
        "steering_rate_rms_rad_s",
        "steering_at_limit_frac",
        "lateral_jerk_rms_m_s3",
        "switch_distance_mean_m",
        "min_clearance_m",
        "time_to_complete_s",
    ),
    "formation": (
        "steering_rate_rms_rad_s",
        "steering_at_limit_frac",
        "lateral_jerk_rms_m_s3",
        "formation_error_rms_m",
        "min_clearance_m",
    ),
}
COMPOSITE_METRICS = COMPOSITE_BY_KIND["waypoint"]


def kind_of(entry: Mapping[str, Any]) -> str:
    """The env kind of an entry (``"waypoint"`` or ``"formation"``)."""
    return str(entry.get("env", {}).get("kind", "waypoint"))


def columns_for(kind: str) -> tuple[Column, ...]:
    """README columns of an env kind."""
    return COLUMNS_BY_KIND.get(kind, WAYPOINT_COLUMNS)


def composite_metrics_for(kind: str) -> tuple[str, ...]:
    """Composite-score metrics of an env kind."""
    return COMPOSITE_BY_KIND.get(kind, COMPOSITE_BY_KIND["waypoint"])


def _completed(ep: Mapping[str, Any]) -> bool:
    return (ep["metrics"].get("success") or 0.0) > 0.5


def _values(
    entry: Mapping[str, Any], metric: str, seeds: set[int] | None = None, completed: bool = False
) -> list[float]:
    return [
        math.nan if ep["metrics"].get(metric) is None else float(ep["metrics"][metric])
        for ep in entry["episodes"]
        if (seeds is None or int(ep["seed"]) in seeds) and (not completed or _completed(ep))
    ]


def statistic(
    entry: Mapping[str, Any], metric: str, stat: str, seeds: set[int] | None = None, completed: bool = False
) -> float:
    """Mean or IQM of a metric over an entry's runs x episodes (only ``seeds`` if given, only the
    successful episodes if ``completed``)."""
    values = _values(entry, metric, seeds, completed)
    if not values:
        return math.nan
    return aggregate_mean(values) if stat == "mean" else aggregate_iqm(values)


def completed_seeds(entry: Mapping[str, Any]) -> set[int]:
    """Layout seeds on which an entry completed at least one episode."""
    return {int(ep["seed"]) for ep in entry["episodes"] if _completed(ep)}


def paired_statistics(
    entry: Mapping[str, Any], reference: Mapping[str, Any], metric: str, stat: str
) -> tuple[float, float]:
    """(x(E), x(R)) of a metric over the paired completed episodes: E's successful episodes on
    layouts R completed, and R's successful episodes on the layouts where E has one."""
    seeds = completed_seeds(entry) & completed_seeds(reference)
    if not seeds:
        return math.nan, math.nan
    return (
        statistic(entry, metric, stat, seeds, completed=True),
        statistic(reference, metric, stat, seeds, completed=True),
    )


def compared(
    entry: Mapping[str, Any], reference: Mapping[str, Any], metric: str, stat: str
) -> tuple[float, float]:
    """(x(E), x(R)) as the composite score and the ratio column compare them (module docstring)."""
    if metric in COMPLETED_ONLY:
        return paired_statistics(entry, reference, metric, stat)
    seeds = {int(s) for s in entry["suite"]["seeds"]}
    return statistic(entry, metric, stat), statistic(reference, metric, stat, seeds)


def covers(reference: Mapping[str, Any], entry: Mapping[str, Any]) -> bool:
    """Whether the reference played every seed of the entry."""
    return set(entry["suite"]["seeds"]) <= set(reference["suite"]["seeds"])


def normalized_term(x: float, ref: float, lower_is_better: bool) -> float | None:
    """q_k of the composite score clipped to [0, RATIO_CAP]; None when left out."""
    if math.isnan(ref) or ref <= 0.0:
        return None
    if math.isnan(x):
        return 0.0
    if x == ref:
        return 1.0
    if lower_is_better:
        q = RATIO_CAP if x <= 0.0 else ref / x
    else:
        q = x / ref
    return min(RATIO_CAP, max(0.0, q))


def composite_score(entry: Mapping[str, Any], reference: Mapping[str, Any] | None) -> float | None:
    """The composite score of the module docstring; None without a covering reference."""
    if reference is None or not covers(reference, entry):
        return None
    sr = statistic(entry, "success", "mean")
    ref_seeds = {int(s) for s in entry["suite"]["seeds"]}
    terms = []
    for metric in composite_metrics_for(kind_of(entry)):
        x, ref = compared(entry, reference, metric, "iqm")
        if metric in COMPLETED_ONLY and math.isnan(ref):  # no paired layout: E never completed one
            ref = statistic(reference, metric, "iqm", ref_seeds, completed=True)
        q = normalized_term(x, ref, bool(METRICS[metric].lower_is_better))
        if q is not None:
            terms.append(q)
    if math.isnan(sr) or not terms:
        return None
    return sr * sum(terms) / len(terms)


def pick_reference(entries: Sequence[Mapping[str, Any]]) -> Mapping[str, Any] | None:
    """The reference entry: the ``mca`` entry named ``mca`` if any, else the one with most seeds."""
    refs = [e for e in entries if e.get("reference")]
    if not refs:
        return None
    return sorted(refs, key=lambda e: (e["name"] != "mca", -len(e["suite"]["seeds"]), e["name"]))[0]


def _fmt(x: float) -> str:
    if math.isnan(x):
        return "–"
    if x == 0:
        return "0"
    return f"{x:.3g}" if abs(x) >= 1e-3 else f"{x:.2e}"


def cell(entry: Mapping[str, Any], column: Column, reference: Mapping[str, Any] | None) -> str:
    """``value (×ratio)``: the entry's statistic (over its completed episodes for the metrics of
    :data:`COMPLETED_ONLY`) and its ratio to the reference's (paired, see the module docstring)."""
    x = statistic(entry, column.metric, column.stat, completed=column.metric in COMPLETED_ONLY)
    text = _fmt(x)
    if reference is not None and covers(reference, entry):
        x, ref = compared(entry, reference, column.metric, column.stat)
        if not math.isnan(x) and not math.isnan(ref) and ref != 0:
            text += f" (×{x / ref:.2f})"
        elif x == ref:
            text += " (×1.00)"
    return text


def ranked(entries: Sequence[Mapping[str, Any]], reference: Mapping[str, Any] | None) -> list[tuple[Mapping[str, Any], float | None]]:
    """(entry, score) by decreasing score; entries without a score last, then by name."""
    scored = [(e, composite_score(e, reference)) for e in entries]
    return sorted(scored, key=lambda es: (es[1] is None, -(es[1] or 0.0), es[0]["name"]))


def markdown_table(entries: Sequence[Mapping[str, Any]], reference: Mapping[str, Any] | None) -> str:
    """The ranked table of one env and suite, GitHub markdown."""
    columns = columns_for(kind_of(entries[0])) if entries else WAYPOINT_COLUMNS
    head = ["#", "entry", "policy", "runs × episodes", "score"] + [c.label for c in columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---:", ":---", ":---", "---:", "---:"] + ["---:"] * len(columns)) + "|"]
    for rank, (e, score) in enumerate(ranked(entries, reference), start=1):
        agg = e["aggregation"]
        name = f"**{e['name']}** (reference)" if reference is not None and e is reference else e["name"]
        policy = e["policy"] if len(e["runs"]) == 1 else f"{e['policy']} (+{len(e['runs']) - 1} more)"
        row = [
            str(rank),
            name,
            f"`{policy}`",
            f"{agg['num_runs']} × {agg['num_episodes']}",
            "–" if score is None else f"{score:.3f}",
        ] + [cell(e, c, reference) for c in columns]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def provenance_table(entries: Sequence[Mapping[str, Any]]) -> str:
    """Who made each entry with what: commit, versions, wall time, training details."""
    lines = [
        "| entry | git commit | mca_gym | gymnasium | torch | sb3 | workers | wall time (s) | created (UTC) | training |",
        "|:---|:---|:---|:---|:---|:---|---:|---:|:---|:---|",
    ]
    for e in sorted(entries, key=lambda e: e["name"]):
        v, ev = e["versions"], e["evaluation"]
        commit = (e["git_commit"] or "–")[:10]
        training = []
        for run in e["runs"]:
            t = run.get("training") or {}
            bits = [f"{k}={t[k]}" for k in ("algorithm", "total_timesteps", "timesteps", "seed", "wall_time_s") if k in t]
            if bits:
                training.append(", ".join(bits))
        lines.append(
            "| "
            + " | ".join(
                [
                    e["name"],
                    commit,
                    str(v.get("mca_gym") or "–"),
                    str(v.get("gymnasium") or "–"),
                    str(v.get("torch") or "–"),
                    str(v.get("stable_baselines3") or "–"),
                    str(ev.get("workers") if ev.get("workers") is not None else "–"),
                    str(ev.get("wall_time_s") if ev.get("wall_time_s") is not None else "–"),
                    str(ev.get("created_utc") or "–"),
                    "; ".join(training) or "–",
                ]
            )
            + " |"
        )
    return "\n".join(lines)
