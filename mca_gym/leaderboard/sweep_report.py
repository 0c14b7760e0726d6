"""The sweeps' part of the leaderboard README: curves against the level, tables, breaking points.

A sweep is the set of entries of one env and suite that carry a ``sweep`` record with the same
setting name and the same other env kwargs (:mod:`mca_gym.leaderboard.sweep`). Its entries are
grouped into one curve per policy (the entry name before ``@``), drawn against the level for
success rate, collision rate, steering-rate RMS and target-line distance RMS, each with the
entry's own 95% stratified-bootstrap CI (``aggregates``: mean for the 0/1 metrics, IQM for the
others, over all episodes).

The **breaking point** of a curve is the first level, going away from the nominal level, at
which the success rate falls below :data:`BREAKING_SUCCESS`. The nominal level is the
setting's default (:func:`nominal_level`: the disturbance's default where the env defines one,
else the smallest level); levels on each side of it are searched separately.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mca_gym.leaderboard.entry import compute_aggregates, safe_name
from mca_gym.leaderboard.env_kwargs import label, parse_path, without_path
from mca_gym.leaderboard.tables import Column

#: A curve breaks where its success rate falls below this.
BREAKING_SUCCESS = 0.9
#: Panels of a sweep plot and columns of its table.
SWEEP_COLUMNS: tuple[Column, ...] = (
    Column("success", "success rate", "mean"),
    Column("collision", "collision rate", "mean"),
    Column("steering_rate_rms_rad_s", "steering rate RMS (rad/s)", "iqm"),
    Column("target_line_distance_rms_m", "target-line distance RMS (m)", "iqm"),
)
_SUITE_ORDER = {"test": 0, "validation": 1, "train": 2}
_COLORS = ("0.35", "tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


@dataclass
class Sweep:
    """The entries of one sweep, by policy."""

    env_id: str
    suite: str
    name: str
    """The swept setting (``lidar_noise_std``, ``sensors.max_range``)."""
    base: dict[str, Any]
    """The env kwargs shared by every level (the swept setting left out)."""
    curves: dict[str, list[Mapping[str, Any]]]
    """Policy label (entry name before ``@``) -> its entries by increasing level."""

    @property
    def stem(self) -> str:
        """File stem of its plot: ``<env>__<suite>__sweep_<name>[__<base settings>]``."""
        extra = f"__{safe_name(label(self.base))}" if self.base else ""
        return f"{safe_name(self.env_id)}__{safe_name(self.suite)}__sweep_{safe_name(self.name)}{extra}"

    @property
    def levels(self) -> list[Any]:
        """Every level of any curve, increasing."""
        return sorted({level(e) for entries in self.curves.values() for e in entries}, key=_order)


def is_sweep(entry: Mapping[str, Any]) -> bool:
    """Whether an entry is one level of a sweep."""
    return isinstance(entry.get("sweep"), Mapping)


def level(entry: Mapping[str, Any]) -> Any:
    """A sweep entry's level (``sweep.value``)."""
    return entry["sweep"]["value"]


def _order(value: Any) -> float:
    return float(value)


def policy_label(entry: Mapping[str, Any]) -> str:
    """The curve an entry belongs to: its name before ``@``."""
    return str(entry["name"]).split("@", 1)[0]


def group_sweeps(entries: Sequence[Mapping[str, Any]]) -> list[Sweep]:
    """The sweeps among ``entries``, by env, suite and setting.

    A curve without an entry at the disturbance's nominal level gets the nominal entry of the
    same name (no env kwargs: the same env, all disturbances off) there, when that one holds
    the curve's runs on its seeds (see :func:`_with_nominal`).
    """
    groups: dict[tuple[str, str, str, str], dict[str, list[Mapping[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    bases: dict[tuple[str, str, str, str], dict[str, Any]] = {}
    nominal = {(e["env_id"], e["suite"]["name"], e["name"]): e for e in entries if not e.get("env_kwargs")}
    for e in entries:
        if not is_sweep(e):
            continue
        name = str(e["sweep"]["name"])
        base = without_path(e.get("env_kwargs") or {}, parse_path(name, "sweep.name"))
        key = (e["env_id"], e["suite"]["name"], name, json.dumps(base, sort_keys=True))
        bases[key] = base
        groups[key][policy_label(e)].append(e)
    out = []
    for key in sorted(groups, key=lambda k: (k[0], _SUITE_ORDER.get(k[1], 9), k[1], k[2], k[3])):
        curves = {
            p: sorted(_with_nominal(es, nominal.get((key[0], key[1], p)), key[2], bases[key]), key=lambda e: _order(level(e)))
            for p, es in sorted(groups[key].items(), key=lambda kv: (kv[0] != "mca", kv[0]))
        }
        out.append(Sweep(key[0], key[1], key[2], bases[key], curves))
    return out


def is_nominal_view(entry: Mapping[str, Any]) -> bool:
    """Whether a curve's point is a nominal entry drawn at the nominal level."""
    return bool(entry.get("_nominal_view"))


def _with_nominal(
    entries: list[Mapping[str, Any]], nominal: Mapping[str, Any] | None, name: str, base: Mapping[str, Any]
) -> list[Mapping[str, Any]]:
    """``entries`` plus a view of ``nominal`` at the disturbance's default level, if that fits.

    It fits when the sweep sets nothing else (``base`` empty), ``name`` is a disturbance with a
    default, no entry of the curve is at that level, and the nominal entry holds the curve's
    runs (the same specs) on the curve's seeds. The view keeps those episodes only, with their
    aggregates recomputed (:func:`~mca_gym.leaderboard.entry.compute_aggregates`): the
    episodes are deterministic, so these are the numbers the curve's runs give there.
    """
    default = _disturbance_default(name) if "." not in name else None
    if nominal is None or base or default is None or any(_order(level(e)) == default for e in entries):
        return entries
    runs = [r["policy"] for r in entries[0]["runs"]]
    seeds = [int(s) for s in entries[0]["suite"]["seeds"]]
    if any([r["policy"] for r in e["runs"]] != runs or [int(s) for s in e["suite"]["seeds"]] != seeds for e in entries):
        return entries
    specs = [r["policy"] for r in nominal["runs"]]
    if any(specs.count(r) != 1 for r in runs) or not set(seeds) <= {int(s) for s in nominal["suite"]["seeds"]}:
        return entries
    view = dict(nominal)
    if specs != runs or [int(s) for s in nominal["suite"]["seeds"]] != seeds:
        index = {specs.index(r): i for i, r in enumerate(runs)}
        by_pair = {(int(ep["run"]), int(ep["seed"])): ep for ep in nominal["episodes"]}
        if any((j, s) not in by_pair for j in index for s in seeds):
            return entries
        episodes = [{**by_pair[(j, s)], "run": i} for j, i in sorted(index.items(), key=lambda kv: kv[1]) for s in seeds]
        aggregates, aggregation = compute_aggregates(episodes, len(runs))
        view.update(runs=[nominal["runs"][j] for j in sorted(index, key=index.get)], episodes=episodes,
                    aggregates=aggregates, aggregation=aggregation, suite=entries[0]["suite"])
    value = bool(default) if isinstance(level(entries[0]), bool) else type(level(entries[0]))(default)
    return [*entries, {**view, "sweep": {"name": name, "value": value}, "_nominal_view": True}]


def nominal_level(name: str, levels: Sequence[Any]) -> Any:
    """The setting's nominal level: the default of a disturbance of :mod:`mca_gym.disturbances`
    where that module defines it (a dataclass field default), else the smallest level."""
    default = _disturbance_default(name)
    if default is None:
        return min(levels, key=_order)
    return type(levels[0])(default) if levels and not isinstance(levels[0], bool) else default


def _disturbance_default(name: str) -> float | None:
    try:
        module = importlib.import_module("mca_gym.disturbances")
    except ImportError:
        return None
    for obj in vars(module).values():
        if isinstance(obj, type) and dataclasses.is_dataclass(obj):
            for f in dataclasses.fields(obj):
                if f.name == name and isinstance(f.default, (int, float)):
                    return float(f.default)
    return None


def success(entry: Mapping[str, Any]) -> float:
    """The entry's success rate (mean of ``success``)."""
    value = (entry["aggregates"].get("success") or {}).get("mean")
    return math.nan if value is None else float(value)


def breaking_points(entries: Sequence[Mapping[str, Any]], nominal: Any) -> list[Any]:
    """The first level on each side of ``nominal`` (above first) where success < :data:`BREAKING_SUCCESS`.

    ``entries`` are one curve's, by increasing level; a side without such a level adds nothing.
    """
    above = [e for e in entries if _order(level(e)) >= _order(nominal)]
    below = [e for e in reversed(entries) if _order(level(e)) < _order(nominal)]
    out = []
    for side in (above, below):
        broken = next((e for e in side if success(e) < BREAKING_SUCCESS), None)
        if broken is not None:
            out.append(level(broken))
    return out


def _stat(entry: Mapping[str, Any], column: Column) -> tuple[float, float, float]:
    agg = entry["aggregates"].get(column.metric) or {}

    def num(key: str) -> float:
        v = agg.get(key)
        return math.nan if v is None else float(v)

    return num(column.stat), num(f"{column.stat}_ci_low"), num(f"{column.stat}_ci_high")


def _fmt(x: float) -> str:
    return "–" if math.isnan(x) else f"{x:.3g}"


def _level_text(value: Any) -> str:
    return json.dumps(value)


def sweep_plot(sweep: Sweep, path: Path) -> Path:
    """One panel per :data:`SWEEP_COLUMNS` metric against the level, a curve with CIs per policy."""
    from mca_gym.leaderboard.plots import _figure, _save

    fig = _figure(3.6 * len(SWEEP_COLUMNS), 3.4)
    levels = sweep.levels
    for i, column in enumerate(SWEEP_COLUMNS):
        ax = fig.add_subplot(1, len(SWEEP_COLUMNS), i + 1)
        for j, (policy, entries) in enumerate(sweep.curves.items()):
            xs = [_order(level(e)) for e in entries]
            stats = [_stat(e, column) for e in entries]
            ys = [s[0] for s in stats]
            lo = [0.0 if math.isnan(s[1]) or math.isnan(s[0]) else max(0.0, s[0] - s[1]) for s in stats]
            hi = [0.0 if math.isnan(s[2]) or math.isnan(s[0]) else max(0.0, s[2] - s[0]) for s in stats]
            color = _COLORS[j % len(_COLORS)]
            ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o-", color=color, capsize=3, markersize=4, linewidth=1.2, label=policy)
        if column.metric == "success":
            ax.axhline(BREAKING_SUCCESS, color="tab:red", linestyle=":", linewidth=0.8)
        ax.set_xticks([_order(v) for v in levels])
        ax.set_xticklabels([_level_text(v) for v in levels], fontsize=7, rotation=45 if len(levels) > 5 else 0)
        ax.set_xlabel(sweep.name, fontsize=8)
        direction = {True: " ↓", False: " ↑"}.get(column.lower_is_better, "")
        ax.set_title(f"{column.label}{direction}\n({column.stat}, 95% CI)", fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return _save(fig, path)


def sweep_table(sweep: Sweep) -> str:
    """Markdown: one row per (policy, level), each cell the statistic and its 95% CI."""
    head = ["policy", sweep.name] + [c.label for c in SWEEP_COLUMNS] + ["episodes", "entry"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join([":---", "---:"] + ["---:"] * len(SWEEP_COLUMNS) + ["---:", ":---"]) + "|"]
    for policy, entries in sweep.curves.items():
        for e in entries:
            cells = []
            for column in SWEEP_COLUMNS:
                x, lo, hi = _stat(e, column)
                cells.append(_fmt(x) + ("" if math.isnan(lo) or math.isnan(hi) else f" [{_fmt(lo)}, {_fmt(hi)}]"))
            agg = e["aggregation"]
            shown = f"{e['name']} (nominal entry)" if is_nominal_view(e) else e["name"]
            lines.append(
                "| " + " | ".join([f"`{policy}`", _level_text(level(e)), *cells,
                                    f"{agg['num_runs']} × {agg['num_episodes']}", shown]) + " |"
            )
    return "\n".join(lines)


def breaking_text(sweep: Sweep) -> str:
    """One line per policy: its breaking point(s), or that it holds over every level."""
    nominal = nominal_level(sweep.name, sweep.levels)
    parts = []
    for policy, entries in sweep.curves.items():
        points = breaking_points(entries, nominal)
        if points and _order(points[0]) == _order(nominal):
            parts.append(f"`{policy}` is below it already at the nominal level")
        elif points:
            parts.append(f"`{policy}` at {' and '.join(f'{sweep.name} = {_level_text(p)}' for p in points)}")
        else:
            top = max((level(e) for e in entries), key=lambda v: abs(_order(v) - _order(nominal)))
            parts.append(f"`{policy}` holds up to {sweep.name} = {_level_text(top)}")
    return (
        f"Breaking point (first level from the nominal {_level_text(nominal)} where success < "
        f"{BREAKING_SUCCESS:.0%}): " + "; ".join(parts) + "."
    )


def sweep_sections(entries: Sequence[Mapping[str, Any]], plots_dir: Path) -> tuple[list[str], set[Path]]:
    """(README parts, PNGs written) for every sweep among ``entries``; nothing without sweeps."""
    sweeps = group_sweeps(entries)
    if not sweeps:
        return [], set()
    parts = [
        "# Sweeps\n",
        "Each sweep plays the suite at every level of one env setting (`mca-leaderboard sweep`), "
        "one entry per level (`<policy>@<setting>=<level>.json`, with its `env_kwargs` and `sweep` "
        "record); they are left out of the tables above. A curve's point at the nominal level (all "
        "disturbances off) is the policy's nominal entry when the sweep has none there. The curves "
        "are each entry's statistic over all its episodes (mean for the success and collision rates, "
        "IQM otherwise) with its 95% stratified-bootstrap CI.\n",
    ]
    made: set[Path] = set()
    for sweep in sweeps:
        title = f"## {sweep.env_id} — suite `{sweep.suite}` — `{sweep.name}`"
        if sweep.base:
            title += f" (with `{label(sweep.base)}`)"
        parts.append(title + "\n")
        png = sweep_plot(sweep, plots_dir / f"{sweep.stem}.png")
        made.add(png)
        parts.append(f"![{sweep.name} sweep, {sweep.env_id} {sweep.suite}](plots/{png.name})\n")
        parts.append(breaking_text(sweep) + "\n")
        parts.append(sweep_table(sweep) + "\n")
    return parts, made
