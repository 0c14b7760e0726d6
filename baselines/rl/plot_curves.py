"""Learning curves of the shipped learned runs: validation success, collisions and RMS steering rate.

    python -m baselines.rl.plot_curves --env MCAWaypoint-v0
    # -> leaderboards/MCAWaypoint-v0__learning_curves.png
    python -m baselines.rl.plot_curves --env formation_v0   # + the RMS formation error

Reads every run folder ``<root>/<env>__*`` (default root ``baselines/rl/checkpoints``) that has a
``training.json`` with a per-round history (``baselines.rl.imitation`` writes one, with the
per-episode validation outcomes, and ``curves.csv`` beside it), groups the runs by method
(``bc``, ``dagger``, ...; the ``method`` field, else the algorithm) and draws, for each method,
the mean over seeds against the cumulative env steps (top row) and the cumulative wall-clock
time (bottom row), with the leaderboard's 95% CI: the stratified bootstrap of the
(seeds, validation layouts) matrix, seeds resampled per layout
(:func:`mca_gym.evaluation.aggregate.stratified_bootstrap_ci`).
Every run of a method is evaluated on the same validation layouts, so round k of the seeds is
one (seeds, layouts) matrix; its x position is the seeds' mean. A method with one round (BC)
is one point with its CI. Runs without a per-round history (the shipped PPO and SAC
checkpoints keep only their best validation score) are named in the figure's footnote.
The analytic MCA on the same validation layouts is drawn as a horizontal line (``--no-expert``
leaves it out). An x axis whose values span more than :data:`LOG_SPAN` (a 10M-step run beside
100k-step ones) is drawn on a log scale, so the short runs are not squeezed into its first tick.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

METRICS = (
    ("episode_success", "validation success rate"),
    ("episode_collision", "validation collision rate"),
    ("episode_steering_rate_rms_rad_s", "RMS steering rate (rad/s)"),
)
"""Per-episode validation outcomes plotted, with their axis labels."""
FORMATION_ERROR = ("episode_formation_error_rms_m", "RMS formation error (m)")
"""Plotted too when every round of every run has it (the formation followers, ``baselines.rl.imitation_formation``)."""
RATES = ("episode_success", "episode_collision")
"""Metrics drawn on a [0, 1] axis."""
X_AXES = (("cumulative_env_steps", "env steps (training, cumulative)"), ("wall_time_s", "wall-clock time (s, cumulative)"))


@dataclass
class Curve:
    """One method's curve: per round, the mean x, the point estimate and the CI of each metric."""

    method: str
    seeds: list[int]
    layouts: list[int]
    x: dict[str, np.ndarray]
    y: dict[str, np.ndarray]
    low: dict[str, np.ndarray]
    high: dict[str, np.ndarray]


def find_runs(root: Path, env_id: str) -> tuple[dict[str, list[dict[str, Any]]], list[str]]:
    """Training records with a per-round history, grouped by method; and the run names without one."""
    grouped: dict[str, list[dict[str, Any]]] = defaultdict(list)
    without: list[str] = []
    for path in sorted(root.glob(f"{env_id}__*/training.json")):
        record = json.loads(path.read_text(encoding="utf-8"))
        if record.get("env_id") != env_id:
            continue
        history = record.get("round_history") or []
        if history and all("episode_success" in (row.get("validation") or {}) for row in history):
            grouped[str(record.get("method") or record.get("algorithm"))].append(record)
        else:
            without.append(path.parent.name)
    return dict(grouped), without


def metrics_of(records: Sequence[dict[str, Any]]) -> tuple[tuple[str, str], ...]:
    """:data:`METRICS`, and :data:`FORMATION_ERROR` when every validated round of ``records`` has it."""
    rows = [row.get("validation") or {} for r in records for row in r.get("round_history") or []]
    return METRICS + ((FORMATION_ERROR,) if rows and all(FORMATION_ERROR[0] in v for v in rows) else ())


def method_curve(method: str, records: Sequence[dict[str, Any]], reps: int = 2000, metrics: Sequence[tuple[str, str]] = METRICS) -> Curve:
    """Mean and 95% stratified-bootstrap CI (seeds x layouts) per round over the runs of one method.

    Raises:
        ValueError: the runs were validated on different layouts.
    """
    from mca_gym.evaluation.aggregate import stratified_bootstrap_ci

    layouts = {tuple(r.get("eval_layouts") or ()) for r in records}
    if len(layouts) != 1:
        raise ValueError(f"{method}: the runs were validated on different layouts; they cannot share a CI")
    n_rounds = min(len(r["round_history"]) for r in records)
    x = {key: np.zeros(n_rounds) for key, _ in X_AXES}
    y = {key: np.zeros(n_rounds) for key, _ in metrics}
    low = {key: np.zeros(n_rounds) for key, _ in metrics}
    high = {key: np.zeros(n_rounds) for key, _ in metrics}
    for k in range(n_rounds):
        rows = [r["round_history"][k] for r in records]
        for key, _ in X_AXES:
            x[key][k] = float(np.mean([row[key] for row in rows]))
        for key, _ in metrics:
            scores = np.array([row["validation"][key] for row in rows], dtype=np.float64)  # (seeds, layouts)
            point, ci = stratified_bootstrap_ci(scores, np.mean, reps=reps, seed=k)
            y[key][k], low[key][k], high[key][k] = point[0], ci[0, 0], ci[1, 0]
    return Curve(method, sorted(int(r["seed"]) for r in records), list(layouts.pop()), x, y, low, high)


def expert_line(env_id: str, layouts: Sequence[int]) -> dict[str, float]:
    """The analytic MCA's validation figures on ``layouts`` (the same episodes the curves use).

    For the formation followers it is the imitated expert (``imitation_formation.memoryless_expert``).
    """
    import gymnasium as gym

    from baselines.rl.envs import is_parallel_env

    if is_parallel_env(env_id):
        from baselines.rl.imitation_formation import expert_validation

        got = expert_validation(layouts)
        return {key: float(np.mean(got[key])) for key, _ in (*METRICS, FORMATION_ERROR)}

    from baselines.mca_analytic import MCAPolicy
    from baselines.rl.envs import EVAL_SEED_SET, env_kwargs_for
    from baselines.rl.imitation import validate

    expert = MCAPolicy.from_env(gym.make(env_id, **env_kwargs_for(env_id, EVAL_SEED_SET, None)))
    got = validate(lambda obs: expert.predict(obs)[0], env_id, layouts)
    return {key: float(np.mean(got[key])) for key, _ in METRICS}


LOG_SPAN = 30.0
"""An x axis whose positive values span more than this factor is drawn on a log scale (10M-step runs beside 100k-step ones)."""


def wants_log_axis(values: Sequence[float], span: float = LOG_SPAN) -> bool:
    """True when the positive ``values`` span more than ``span`` (largest / smallest); non-positive values are ignored."""
    positive = [float(v) for v in values if v > 0]
    return bool(positive) and max(positive) / min(positive) > span


def format_steps(value: float) -> str:
    """An env-step count for a tick label: 500, 50k, 1.5M, 10M."""
    for scale, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(value) >= scale:
            return f"{value / scale:.3g}{suffix}"
    return f"{value:.3g}"


def _runs_by_method(names: Sequence[str]) -> str:
    """``ppo (3 runs), sac (3 runs)`` from run names ``<env>__<method>__s<seed>``."""
    counts: dict[str, int] = defaultdict(int)
    for name in names:
        parts = name.split("__")
        counts[parts[1] if len(parts) > 2 else name] += 1
    return ", ".join(f"{m} ({n} run{'s' if n > 1 else ''})" for m, n in sorted(counts.items()))


def plot(
    curves: Sequence[Curve], out: Path, env_id: str, expert: dict[str, float] | None, without: Sequence[str],
    metrics: Sequence[tuple[str, str]] = METRICS,
) -> None:
    """Draw the 2 x len(metrics) figure (x: env steps, wall time; y: success, collisions, steering rate[, formation error]) to ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    mixed = len({len(c.layouts) for c in curves}) > 1  # methods validated on different numbers of layouts
    fig, axes = plt.subplots(len(X_AXES), len(metrics), figsize=(5 * len(metrics), 8.5), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, (xkey, xlabel) in enumerate(X_AXES):
        for col, (ykey, ylabel) in enumerate(metrics):
            ax = axes[row][col]
            for i, c in enumerate(curves):
                color = colors[i % len(colors)]
                label = f"{c.method} ({len(c.seeds)} seeds" + (f", {len(c.layouts)} layouts)" if mixed else ")")
                style = {"marker": "o", "markersize": 4} if len(c.x[xkey]) > 1 else {"marker": "s", "markersize": 7}
                ax.plot(c.x[xkey], c.y[ykey], color=color, label=label, **style)
                if len(c.x[xkey]) > 1:
                    ax.fill_between(c.x[xkey], c.low[ykey], c.high[ykey], color=color, alpha=0.2, linewidth=0)
                else:
                    ax.errorbar(c.x[xkey], c.y[ykey], yerr=[c.y[ykey] - c.low[ykey], c.high[ykey] - c.y[ykey]], color=color, capsize=4)
            if expert is not None:
                ax.axhline(expert[ykey], color="black", linestyle="--", linewidth=1, label="analytic MCA (expert" + (f", {max(len(c.layouts) for c in curves)} layouts)" if mixed else ")"))
            log_x = wants_log_axis([v for c in curves for v in c.x[xkey]])
            if log_x:
                ax.set_xscale("log")
            ax.set_xlabel(f"{xlabel}, log scale" if log_x else xlabel)
            ax.set_ylabel(ylabel)
            if xkey == "cumulative_env_steps":
                ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: format_steps(v)))
            if ykey in RATES:
                ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
    axes[0][0].legend(loc="best", fontsize=8)
    n_layouts = "N (in the legend)" if mixed else len(curves[0].layouts)
    fig.suptitle(
        f"{env_id}: learning curves on the first {n_layouts} validation layouts, all episodes\n"
        "(mean over seeds; 95% stratified-bootstrap CI, seeds resampled per layout, as in the leaderboard)"
    )
    note = (
        "Wall-clock time: one CPU thread on the shared 2-core machine, validation included. "
        "Runs without a per-round history (not plotted): " + (_runs_by_method(without) if without else "none")
    )
    fig.text(0.01, 0.005, note, fontsize=8, ha="left", va="bottom")
    fig.tight_layout(rect=(0, 0.03, 1, 0.96))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; exit 2 with one line when no run has a per-round history."""
    p = argparse.ArgumentParser(prog="python -m baselines.rl.plot_curves", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="MCAWaypoint-v0", help="env id (default MCAWaypoint-v0)")
    p.add_argument("--root", type=Path, default=Path("baselines/rl/checkpoints"), help="folder of run folders")
    p.add_argument("--out", type=Path, default=None, help="PNG (default leaderboards/<env>__learning_curves.png)")
    p.add_argument("--no-expert", action="store_true", help="leave out the analytic MCA's line")
    args = p.parse_args(argv)
    grouped, without = find_runs(args.root, args.env)
    if not grouped:
        p.error(f"no run under {args.root} for {args.env} has a per-round history")
    metrics = metrics_of([r for m in grouped for r in grouped[m]])
    curves = [method_curve(m, grouped[m], metrics=metrics) for m in sorted(grouped)]
    layouts = max((runs[0]["eval_layouts"] for runs in grouped.values()), key=len)  # the largest set (each is a prefix)
    expert = None if args.no_expert else expert_line(args.env, layouts)
    out = args.out or Path("leaderboards") / f"{args.env}__learning_curves.png"
    plot(curves, out, args.env, expert, without, metrics)
    for c in curves:
        print(
            f"{c.method} (seeds {c.seeds}): last round success {c.y['episode_success'][-1]:.3f} "
            f"[{c.low['episode_success'][-1]:.3f}, {c.high['episode_success'][-1]:.3f}], "
            f"collisions {c.y['episode_collision'][-1]:.3f}, steering rate {c.y['episode_steering_rate_rms_rad_s'][-1]:.3f} rad/s, "
            + (f"formation error {c.y[FORMATION_ERROR[0]][-1]:.3f} m, " if FORMATION_ERROR[0] in c.y else "")
            + f"{c.x['cumulative_env_steps'][-1]:.0f} env steps, {c.x['wall_time_s'][-1]:.0f} s"
        )
    if expert is not None:
        print(f"analytic MCA on the same layouts: {expert}")
    if without:
        print(f"no per-round history (not plotted): {', '.join(without)}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
