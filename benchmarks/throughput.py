"""One throughput table for the whole project, each figure also a ratio to a peer measured in the same run.

    python -m benchmarks.throughput [--repeats 3] [--scale 1.0] [--json FILE]

Absolute steps per second move by a factor of two between shared machines of the same kind;
a ratio to a peer stepped in the same process does not. So every row is the median of
``--repeats`` runs (at least 3), printed beside its ratio to the peer of its kind:

- ``MCAWaypoint-v0`` single env, random actions and driven by the analytic MCA (policy + env),
  and the native batched env (:mod:`mca_gym.batched`) at 1, 64 and 1,024 envs with fresh
  layouts, numpy backend (the default set-up's) and numba (the ``fast`` extra) where installed:
  against **CartPole-v1**, single env, random actions;
- ``formation_v0`` (PettingZoo parallel API, 2 followers; one step moves every vehicle):
  against MPE2 **simple_spread** with 3 agents where ``mpe2`` is installed, and CartPole-v1;
- highway-env **parking-v0**, where installed, as a driving peer (against CartPole-v1);
- the cost of a reset on a fresh layout, per registered MCAWaypoint id, in ms.

The goals of issue 34 are printed beside their rows (``>= 6x`` CartPole for the native batch of
1,024, ``>= 0.2x`` for the single env, ``>= 2x`` MPE2 for formation_v0); a row missing its peer
or its package says so instead of a number. ``--json`` writes the same figures to a file.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import mca_gym  # noqa: F401  (registers the envs)
from benchmarks.bench_envs import env_rate, formation_rate, median_rate, simple_spread_rate
from benchmarks.bench_vector import native_rate
from mca_gym.registration import WAYPOINT_VARIANTS

BATCHES = (1, 64, 1024)
MIN_REPEATS = 3


@dataclass
class Row:
    """One figure of the table."""

    name: str
    rate: float | None
    """Steps per second (all envs counted), median of the repeats; None when not measured."""
    peer: str | None = None
    ratio: float | None = None
    """``rate`` over the peer's rate, both from this run."""
    goal: float | None = None
    """The ratio the issue asks for, if any."""
    note: str = ""

    @property
    def met(self) -> bool | None:
        """Whether the ratio reaches the goal (None without a goal or a ratio)."""
        return None if self.goal is None or self.ratio is None else self.ratio >= self.goal


def mca_driven_rate(steps: int, repeats: int) -> float:
    """Steps per second of MCAWaypoint-v0 driven by the analytic MCA (its predict included)."""
    from baselines.mca_analytic import MCAPolicy

    env = gym.make("MCAWaypoint-v0")
    policy = MCAPolicy.from_env(env)
    state = {"obs": env.reset(seed=0)[0]}

    def run() -> int:
        obs = state["obs"]
        for _ in range(steps):
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                obs, _ = env.reset()
        state["obs"] = obs
        return steps

    return median_rate(run, repeats)


def parking_rate(steps: int, repeats: int) -> float | None:
    """Steps per second of highway-env's parking-v0 with random actions; None without highway-env."""
    if importlib.util.find_spec("highway_env") is None:
        return None
    import highway_env  # noqa: F401  (registers its envs)

    return env_rate("parking-v0", steps, repeats)


def reset_cost_ms(env_id: str, resets: int) -> float:
    """Median ms of ``reset`` with a fresh layout (a new layout seed each time)."""
    env = gym.make(env_id)
    env.reset(seed=0)
    costs = []
    for i in range(resets):
        start = time.perf_counter()
        env.reset(seed=i + 1)
        costs.append(1e3 * (time.perf_counter() - start))
    return statistics.median(costs)


def measure(repeats: int = MIN_REPEATS, scale: float = 1.0, resets: int = 10,
            progress: Callable[[str], None] | None = None) -> tuple[list[Row], dict[str, float]]:
    """The table's rows and the reset costs (ms per env id); ``scale`` multiplies every run's length."""
    if repeats < MIN_REPEATS:
        raise ValueError(f"repeats must be at least {MIN_REPEATS} (medians of several runs), got {repeats!r}")
    if not scale > 0:
        raise ValueError(f"scale must be positive, got {scale!r}")
    say = progress or (lambda text: None)
    n = lambda base: max(20, int(base * scale))  # noqa: E731

    say("CartPole-v1")
    cartpole = env_rate("CartPole-v1", n(20_000), repeats)
    rows = [Row("CartPole-v1, single env, random", cartpole, note="the peer of the rows below")]

    def against_cartpole(name: str, rate: float | None, goal: float | None = None, note: str = "") -> Row:
        return Row(name, rate, "CartPole-v1", None if rate is None else rate / cartpole, goal, note)

    say("MCAWaypoint-v0 single env")
    rows.append(against_cartpole("MCAWaypoint-v0, single env, random", env_rate("MCAWaypoint-v0", n(3_000), repeats), 0.2))
    rows.append(against_cartpole("MCAWaypoint-v0, single env, driven by the MCA", mca_driven_rate(n(1_500), repeats)))
    backends = ["numpy"] + (["numba"] if importlib.util.find_spec("numba") else [])
    for backend in backends:
        for batch in BATCHES:
            say(f"native batch {batch}, {backend}")
            if backend == "numba":
                native_rate("MCAWaypoint-v0", batch, n(2_000), 1, backend=backend)  # compile outside the timing
            wall, _ = native_rate("MCAWaypoint-v0", batch, n(60_000 if batch > 1 else 2_000), repeats, backend=backend)
            goal = 6.0 if (batch == 1024 and backend == "numpy") else None
            rows.append(against_cartpole(f"native batch of {batch}, {backend}, fresh layouts", wall, goal))
    if "numba" not in backends:
        rows.append(Row("native batch, numba", None, note="numba not installed (the fast extra)"))

    say("formation_v0 and MPE2 simple_spread")
    formation = formation_rate(2, n(3_000), repeats)
    spread = simple_spread_rate(3, n(3_000), repeats)
    if spread is None:
        rows.append(Row("MPE2 simple_spread, 3 agents", None, note="mpe2 not installed (pip install --no-deps mpe2)"))
        rows.append(against_cartpole("formation_v0, 2 followers", formation, note="no MPE2 to compare with"))
    else:
        rows.append(against_cartpole("MPE2 simple_spread, 3 agents", spread, note="the peer of formation_v0"))
        rows.append(Row("formation_v0, 2 followers", formation, "MPE2 simple_spread", formation / spread, 2.0))
    rows.append(Row("native batched formation, 1,024 formations", None, goal=3.0, note="not built yet (issue 34)"))

    say("highway-env parking-v0")
    parking = parking_rate(n(500), repeats)
    rows.append(against_cartpole("highway-env parking-v0, single env, random", parking,
                                 note="" if parking is not None else "highway-env not installed"))

    costs = {}
    for env_id in WAYPOINT_VARIANTS:
        say(f"reset cost {env_id}")
        costs[env_id] = reset_cost_ms(env_id, resets)
    return rows, costs


def format_table(rows: list[Row], costs: dict[str, float]) -> str:
    """The rows as an aligned text table, then the reset costs."""
    lines = [f"{'figure':50s} {'steps/s':>10s} {'ratio':>8s}  {'to':22s} {'goal':>6s}  note"]
    for r in rows:
        rate = "-" if r.rate is None else f"{r.rate:,.0f}"
        ratio = "-" if r.ratio is None else f"{r.ratio:.3g}x"
        goal = "" if r.goal is None else f">={r.goal:g}x"
        met = {True: "met", False: "NOT met", None: ""}[r.met]
        lines.append(f"{r.name:50s} {rate:>10s} {ratio:>8s}  {r.peer or '':22s} {goal:>6s}  {' '.join(x for x in (met, r.note) if x)}")
    lines.append("")
    lines.append("reset with a fresh layout (median ms): " + ", ".join(f"{k} {v:.1f}" for k, v in costs.items()))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.throughput", description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=MIN_REPEATS, help=f"runs per figure, the median is printed (>= {MIN_REPEATS})")
    parser.add_argument("--scale", type=float, default=1.0, help="multiplies the length of every run (0.1 for a quick look)")
    parser.add_argument("--resets", type=int, default=10, help="fresh-layout resets timed per env id")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    try:
        rows, costs = measure(args.repeats, args.scale, args.resets, progress=lambda t: print(f"[throughput] {t}", flush=True))
    except ValueError as exc:
        parser.error(str(exc))
    print(format_table(rows, costs))
    if args.json is not None:
        data = {"rows": [{**asdict(r), "met": r.met} for r in rows], "reset_ms": costs, "repeats": args.repeats, "scale": args.scale}
        args.json.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
