"""Numerical paths: replay shipped entries under other SIMD kernels and measure how far they move.

numpy picks its SIMD kernels at import time from what the CPU offers (AVX2, AVX-512, ...) and
torch does the same for its CPU kernels; kernels of different widths round a few operations
differently, so a metric can move in its last bit from one machine to the next. This module
names the numerical paths reachable on the running machine (:func:`numerical_paths`), replays
entries under one of them in a fresh process, and compares replays with the stored entries
metric by metric (:func:`compare_replays`); that measurement is what
:mod:`mca_gym.leaderboard.tolerance` rests on.

    python -m mca_gym.leaderboard.numerics paths
    python -m mca_gym.leaderboard.numerics replay --path numpy-lowered --out runs/numerics [ENTRY ...]
    python -m mca_gym.leaderboard.numerics compare --out runs/numerics
    python -m mca_gym.leaderboard.numerics verify --path lowered --episodes 1 [ENTRY ...]

``verify`` runs the leaderboard's verify of each entry under the path (CI's second numerical
path: a machine-dependent bit that passes on one CPU and fails on the next is caught here).
``replay`` writes one JSON file per entry under ``OUT/PATH/`` (an entry already there is
skipped, so an interrupted replay resumes) and sets the path's environment variables in a
child process, since numpy and torch read them only when first imported.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: numpy's switch for its runtime SIMD dispatch (a space-separated list of features to skip).
NPY_VARIABLE = "NPY_DISABLE_CPU_FEATURES"
#: torch's switch for its CPU kernels ("default" = no vector extensions beyond the build's baseline).
ATEN_VARIABLE = "ATEN_CPU_CAPABILITY"


def numpy_dispatch_features() -> list[str]:
    """numpy's dispatched (non-baseline) SIMD features that this CPU offers, lowest first."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]


def lowered_numpy_features(features: Sequence[str] | None = None) -> list[str]:
    """The features to disable for a numpy path one level below the best one here.

    Every dispatched feature above the lowest one the CPU offers (on an AVX-512 machine:
    AVX-512 off, AVX2 kept); where only one is offered, that one (AVX2 off: SSE4.2 baseline).
    An empty list means there is no lower numpy path on this machine.
    """
    features = list(numpy_dispatch_features() if features is None else features)
    return features[1:] if len(features) > 1 else features


@dataclass(frozen=True)
class NumericalPath:
    """A set of environment variables that changes the SIMD kernels numpy or torch runs."""

    name: str
    env: dict[str, str] = field(default_factory=dict)
    description: str = ""


def numerical_paths(features: Sequence[str] | None = None) -> dict[str, NumericalPath]:
    """The numerical paths of this machine, by name.

    - ``default``: numpy and torch at their best kernels here;
    - ``numpy-lowered``: numpy held one level lower (:func:`lowered_numpy_features`);
    - ``numpy-baseline``: numpy at its compiled baseline, every dispatched feature off;
    - ``torch-default``: torch's CPU kernels at ``ATEN_CPU_CAPABILITY=default``;
    - ``lowered``: numpy lowered and torch at default together (the test suite's second path).
    Paths that would equal ``default`` here (nothing to lower) are left out.
    """
    features = list(numpy_dispatch_features() if features is None else features)
    lowered = lowered_numpy_features(features)
    paths = {"default": NumericalPath("default", {}, "numpy and torch at their best kernels")}
    if lowered:
        paths["numpy-lowered"] = NumericalPath(
            "numpy-lowered", {NPY_VARIABLE: " ".join(lowered)}, f"numpy without {', '.join(lowered)}"
        )
    if len(features) > 1:
        paths["numpy-baseline"] = NumericalPath(
            "numpy-baseline", {NPY_VARIABLE: " ".join(features)}, "numpy at its compiled baseline"
        )
    paths["torch-default"] = NumericalPath("torch-default", {ATEN_VARIABLE: "default"}, "torch CPU kernels without vector extensions")
    paths["lowered"] = NumericalPath(
        "lowered", {**paths.get("numpy-lowered", NumericalPath("")).env, ATEN_VARIABLE: "default"},
        "numpy lowered and torch at default",
    )
    return paths


def path_environment(path: NumericalPath, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with the path's variables set.

    Variables of another path that ``base`` may carry are removed first, so the child runs
    exactly ``path``.
    """
    env = {k: v for k, v in (os.environ if base is None else base).items() if k not in (NPY_VARIABLE, ATEN_VARIABLE)}
    env.update(path.env)
    return env


def kernels_in_use() -> dict[str, Any]:
    """What this process runs: numpy's enabled dispatch features and torch's CPU capability."""
    info: dict[str, Any] = {"numpy": numpy_dispatch_features()}
    try:
        import torch

        info["torch"] = torch.backends.cpu.get_cpu_capability()
    except ImportError:  # pragma: no cover - torch is a dependency
        info["torch"] = None
    return info


# ----------------------------------------------------------------------------- replay


def replay_entry(path: str | Path, *, workers: int = 1, progress: bool = False) -> dict[str, Any]:
    """Every episode of the entry at ``path`` played again here: metrics and trajectories.

    The episodes are played as :func:`mca_gym.leaderboard.verify.verify_entry` plays them
    (the entry's suite, specs and env kwargs), without comparing.
    """
    from mca_gym.leaderboard.entry import read_entry
    from mca_gym.leaderboard.evaluation import parse_stored_spec, play_runs
    from mca_gym.leaderboard.paths import entry_root
    from mca_gym.leaderboard.runners import runner_for
    from mca_gym.leaderboard.verify import expected_seeds

    entry = read_entry(path)
    runner = runner_for(entry["env_id"])
    root = entry_root(path)
    specs = [parse_stored_spec(run["policy"], runner.reference, root) for run in entry["runs"]]
    seeds = expected_seeds(entry)
    results = play_runs(
        entry["env_id"], specs, seeds, workers, progress=progress, desc=f"replay {entry['name']}",
        env_kwargs=entry.get("env_kwargs") or {},
    )
    return json.loads(json.dumps({
        "episodes": [{"run": r, "seed": res.seed, "metrics": res.metrics} for r, run in enumerate(results) for res in run],
        "trajectories": [{"run": 0, **res.trajectory} for res in results[0] if res.trajectory is not None],
        "kernels": kernels_in_use(),
    }, allow_nan=False))


def replay_file(out: Path, entry: Path, root: Path) -> Path:
    """Where :func:`replay_entry`'s result for ``entry`` (below ``root``) is written under ``out``."""
    rel = entry.resolve().relative_to(root.resolve())
    return out / ("__".join(rel.parts[1:]) if rel.parts[0] == "leaderboards" else "__".join(rel.parts))


# ----------------------------------------------------------------------------- compare


@dataclass
class Deviation:
    """Largest deviation of one metric between stored and replayed values."""

    absolute: float = 0.0
    relative: float = 0.0
    where: str = ""
    changed: int = 0
    """Values that differ at all."""
    compared: int = 0


def _update(dev: Deviation, a: Any, b: Any, where: str) -> None:
    dev.compared += 1
    if a == b or (a is None and b is None):
        return
    dev.changed += 1
    if a is None or b is None or isinstance(a, bool) or isinstance(b, bool):
        dev.absolute = dev.relative = math.inf
        dev.where = where
        return
    absolute = abs(float(a) - float(b))
    relative = absolute / max(abs(float(a)), abs(float(b)))
    if relative > dev.relative or (relative == dev.relative and absolute > dev.absolute):
        dev.where = where
    dev.absolute = max(dev.absolute, absolute)
    dev.relative = max(dev.relative, relative)


def compare_replays(stored: Mapping[str, Any], replayed: Mapping[str, Any], name: str, out: dict[str, Deviation]) -> None:
    """Fold the deviations between an entry and its replay into ``out`` (metric -> Deviation).

    Trajectory coordinates are folded under ``trajectory.x`` / ``trajectory.y`` and their
    point counts under ``trajectory.points``.
    """
    fresh = {(e["run"], e["seed"]): e["metrics"] for e in replayed["episodes"]}
    for ep in stored["episodes"]:
        key = (ep["run"], ep["seed"])
        for metric, value in ep["metrics"].items():
            _update(out.setdefault(metric, Deviation()), value, fresh[key].get(metric), f"{name} run {key[0]} seed {key[1]}")
    fresh_tr = {t["seed"]: t for t in replayed["trajectories"]}
    for tr in stored["trajectories"]:
        other = fresh_tr.get(tr["seed"])
        for path_name, xy in tr["paths"].items():
            for axis in ("x", "y"):
                a, b = xy[axis], other["paths"][path_name][axis]
                where = f"{name} seed {tr['seed']} {path_name}.{axis}"
                _update(out.setdefault("trajectory.points", Deviation()), len(a), len(b), where)
                for u, v in zip(a, b):
                    _update(out.setdefault(f"trajectory.{axis}", Deviation()), u, v, where)


def _run_in_child(path: NumericalPath, command: str, arguments: list[str]) -> int:
    """Run ``command`` of this module in a child under ``path``: numpy and torch read its variables only when imported."""
    cmd = [sys.executable, "-m", "mca_gym.leaderboard.numerics", command, "--child", "--path", path.name, *arguments]
    return subprocess.run(cmd, env=path_environment(path), check=False).returncode


def _replay_main(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.paths import repo_root

    root = repo_root()
    path = numerical_paths()[args.path]
    entries = [Path(e) for e in args.entries] or sorted((root / "leaderboards").glob("*/*.json"))
    folder = Path(args.out) / path.name
    folder.mkdir(parents=True, exist_ok=True)
    if not args.child:
        return _run_in_child(path, "replay", ["--out", args.out, "--workers", str(args.workers), *map(str, entries)])
    print(f"[{path.name}] kernels {kernels_in_use()}", flush=True)
    failed = 0
    for entry in entries:
        target = replay_file(folder, entry, root)
        if target.exists():
            continue
        try:
            result = replay_entry(entry, workers=args.workers)
        except Exception as exc:  # one entry that cannot be played (a missing extra) must not stop the rest
            print(f"[{path.name}] {target.name}: not replayed ({type(exc).__name__}: {exc})", flush=True)
            failed += 1
            continue
        tmp = target.with_suffix(".tmp")
        tmp.write_text(json.dumps(result), encoding="utf-8")
        tmp.replace(target)
        print(f"[{path.name}] {target.name}: {len(result['episodes'])} episodes", flush=True)
    return 1 if failed else 0


def verify_entries(entries: Sequence[Path], episodes: int | None) -> dict[str, Any]:
    """Verify each entry here (:func:`~mca_gym.leaderboard.verify.verify_entry`, ``episodes`` per run).

    Returns ``{"kernels": ..., "entries": {path: {"status": "ok" | "failed" | "skipped", ...}}}``;
    an entry that needs a missing extra is skipped with the reason.
    """
    from mca_gym.leaderboard.entry import read_entry
    from mca_gym.leaderboard.specs import missing_extra
    from mca_gym.leaderboard.verify import verify_entry

    results: dict[str, Any] = {}
    for entry in entries:
        why = missing_extra(read_entry(entry)["runs"])
        if why:
            results[str(entry)] = {"status": "skipped", "reason": why}
            continue
        report = verify_entry(entry, episodes=episodes, workers=1, progress=False)
        results[str(entry)] = {
            "status": "ok" if report.ok else "failed", "numbers": report.numbers, "inexact": report.inexact,
            "largest_deviation": report.largest_deviation, "differences": report.differences[:5],
        }
    return {"kernels": kernels_in_use(), "entries": results}


def _verify_main(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.paths import repo_root

    path = numerical_paths()[args.path]
    entries = [Path(e) for e in args.entries] or sorted((repo_root() / "leaderboards").glob("*/*.json"))
    if not args.child:
        return _run_in_child(path, "verify", [*(["--episodes", str(args.episodes)] if args.episodes else []),
                                              *(["--json", args.json] if args.json else []), *map(str, entries)])
    result = verify_entries(entries, args.episodes)
    counts = Counter(r["status"] for r in result["entries"].values())
    for name, r in result["entries"].items():
        if r["status"] != "ok":
            print(f"[{path.name}] {r['status']}: {name}: {r.get('reason') or '; '.join(r['differences'])}")
    inexact = sum(r.get("inexact", 0) for r in result["entries"].values())
    worst = max((r.get("largest_deviation", 0.0) for r in result["entries"].values()), default=0.0)
    print(f"[{path.name}] kernels {result['kernels']}: {counts['ok']} verified, {counts['failed']} failed, "
          f"{counts['skipped']} skipped; {inexact} numbers matched within the tolerance but not bit for bit "
          f"(largest relative deviation {worst:.2g})")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1), encoding="utf-8")
    return 1 if counts["failed"] else 0


def _compare_main(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.paths import repo_root

    root = repo_root()
    out = Path(args.out)
    summary: dict[str, dict[str, Deviation]] = {}
    for folder in sorted(p for p in out.iterdir() if p.is_dir()):
        devs: dict[str, Deviation] = {}
        n = 0
        for replay in sorted(folder.glob("*.json")):
            parts = replay.name.split("__")
            stored = json.loads((root / "leaderboards" / parts[0] / "__".join(parts[1:])).read_text(encoding="utf-8"))
            compare_replays(stored, json.loads(replay.read_text(encoding="utf-8")), replay.stem, devs)
            n += 1
        summary[folder.name] = devs
        print(f"\n## {folder.name}: {n} entries replayed, against the stored entries")
        print(f"{'metric':36s} {'compared':>9s} {'changed':>8s} {'max abs':>10s} {'max rel':>10s}  where")
        for metric, d in sorted(devs.items()):
            print(f"{metric:36s} {d.compared:9d} {d.changed:8d} {d.absolute:10.3g} {d.relative:10.3g}  {d.where}")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {p: {m: vars(d) for m, d in devs.items()} for p, devs in summary.items()}, indent=1), encoding="utf-8")
    if args.markdown:
        Path(args.markdown).write_text(markdown_table(summary) + "\n", encoding="utf-8")
    return 0


def markdown_table(summary: Mapping[str, Mapping[str, Deviation]]) -> str:
    """One row per metric, one column per path: values changed / compared, largest relative change."""
    paths = list(summary)
    metrics = sorted({m for devs in summary.values() for m in devs})
    lines = ["| metric | " + " | ".join(paths) + " |", "| --- |" + " --- |" * len(paths)]
    for m in metrics:
        cells = []
        for p in paths:
            d = summary[p].get(m)
            cells.append("-" if d is None else ("0 / " + f"{d.compared:,}" if not d.changed else
                                               f"{d.changed:,} / {d.compared:,}, {d.relative:.1e}"))
        lines.append(f"| `{m}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``paths``, ``replay``, ``compare`` (module docstring)."""
    parser = argparse.ArgumentParser(prog="python -m mca_gym.leaderboard.numerics", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("paths", help="the numerical paths of this machine")
    rp = sub.add_parser("replay", help="replay entries under one numerical path")
    rp.add_argument("--path", required=True, choices=sorted(numerical_paths()))
    rp.add_argument("--out", required=True)
    rp.add_argument("--workers", type=int, default=1)
    rp.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    rp.add_argument("entries", nargs="*", help="entry files (default: every shipped entry)")
    vf = sub.add_parser("verify", help="verify entries under one numerical path, in a child process")
    vf.add_argument("--path", required=True, choices=sorted(numerical_paths()))
    vf.add_argument("--episodes", type=int, default=None, help="episodes per run (default: all)")
    vf.add_argument("--json", default=None, help="also write the per-entry results and kernels to this JSON file")
    vf.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    vf.add_argument("entries", nargs="*", help="entry files (default: every shipped entry)")
    cp = sub.add_parser("compare", help="the largest deviation per metric of every replayed path")
    cp.add_argument("--out", required=True)
    cp.add_argument("--json", default=None, help="also write the table to this JSON file")
    cp.add_argument("--markdown", default=None, help="also write a markdown table (changed / compared, largest relative change)")
    args = parser.parse_args(argv)
    if args.command == "paths":
        for p in numerical_paths().values():
            print(f"{p.name:15s} {' '.join(f'{k}={v!r}' for k, v in p.env.items()) or '(nothing set)':60s} {p.description}")
        return 0
    return {"replay": _replay_main, "verify": _verify_main, "compare": _compare_main}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
