"""Re-run an entry and compare every stored number with the recomputed one, exactly.

Episodes are deterministic, so each metric (after the same JSON round trip) and each stored
trajectory point must come out bit-for-bit equal; any difference is reported with its run,
seed, name and both values. The stored seeds (against the suite and ``seeds_hash``) and the
aggregates (against the stored episodes) are checked too.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mca_gym.generator import SUITES, seeds_hash
from mca_gym.leaderboard.entry import compute_aggregates, package_versions, read_entry
from mca_gym.leaderboard.errors import LeaderboardError
from mca_gym.leaderboard.evaluation import check_workers, parse_stored_spec, play_runs
from mca_gym.leaderboard.parallel import check_backend
from mca_gym.leaderboard.runners import runner_for
from mca_gym.leaderboard.specs import policy_source


@dataclass
class VerifyReport:
    """Outcome of :func:`verify_entry`."""

    entry: str
    episodes: int
    runs: int
    numbers: int = 0
    """Numbers compared."""
    differences: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    """Hints on why numbers may differ (changed checkpoint, versions)."""

    @property
    def ok(self) -> bool:
        """Whether every compared number matched."""
        return not self.differences


def _same(stored: Any, recomputed: Any) -> bool:
    if stored is None or recomputed is None:
        return stored is None and recomputed is None
    if isinstance(stored, float) and isinstance(recomputed, float) and math.isnan(stored) and math.isnan(recomputed):
        return True
    return stored == recomputed and type(stored) is type(recomputed)


def _roundtrip(value: Any) -> Any:
    return json.loads(json.dumps(value, allow_nan=False))


def _compare_metrics(where: str, stored: Mapping[str, Any], fresh: Mapping[str, Any], report: VerifyReport) -> None:
    for key in sorted(set(stored) | set(fresh)):
        if key not in fresh:
            report.differences.append(f"{where}: metric {key!r} is stored but no longer computed")
            continue
        if key not in stored:
            report.differences.append(f"{where}: metric {key!r} is computed but not stored")
            continue
        report.numbers += 1
        if not _same(stored[key], fresh[key]):
            report.differences.append(f"{where}: metric {key!r} stored {stored[key]!r}, recomputed {fresh[key]!r}")


def _compare_trajectory(where: str, stored: Mapping[str, Any], fresh: Mapping[str, Any], report: VerifyReport) -> None:
    for name in sorted(set(stored["paths"]) | set(fresh["paths"])):
        a, b = stored["paths"].get(name), fresh["paths"].get(name)
        if a is None or b is None:
            report.differences.append(f"{where}: trajectory path {name!r} missing on one side")
            continue
        for axis in ("x", "y"):
            sa, sb = a[axis], b[axis]
            report.numbers += min(len(sa), len(sb))
            if len(sa) != len(sb):
                report.differences.append(f"{where}: trajectory {name}.{axis} has {len(sa)} stored points, {len(sb)} recomputed")
                continue
            for i, (u, v) in enumerate(zip(sa, sb)):
                if u != v:
                    report.differences.append(f"{where}: trajectory {name}.{axis}[{i}] stored {u!r}, recomputed {v!r}")
                    break


def _check_integrity(entry: Mapping[str, Any], report: VerifyReport) -> None:
    """The stored seeds, their hash and the aggregates agree with the stored episodes."""
    suite, seeds = entry["suite"], [int(s) for s in entry["suite"]["seeds"]]
    if suite["name"] in SUITES and seeds != list(SUITES[suite["name"]][: len(seeds)]):
        report.differences.append(f"suite: the seeds are not the first {len(seeds)} of suite {suite['name']!r}")
    if seeds_hash(seeds) != suite.get("seeds_hash"):
        report.differences.append(f"suite: seeds_hash stored {suite.get('seeds_hash')!r}, recomputed {seeds_hash(seeds)!r}")
    aggregates, _ = compute_aggregates(entry["episodes"], len(entry["runs"]))
    stored = _roundtrip(entry["aggregates"])
    for metric in sorted(set(aggregates) | set(stored)):
        a, b = stored.get(metric), _roundtrip(aggregates.get(metric))
        report.numbers += len(b or {})
        if a != b:
            report.differences.append(f"aggregates: {metric!r} stored {a!r}, recomputed from the stored episodes {b!r}")


def verify_entry(
    path: str | Path,
    *,
    episodes: int | None = None,
    workers: int | None = None,
    progress: bool = True,
    backend: str = "process",
    ray_address: str | None = None,
) -> VerifyReport:
    """Re-run the entry at ``path`` (all its episodes or the first ``episodes`` seeds of each run).

    ``backend`` (``"process"`` or ``"ray"``) and ``ray_address`` choose where episodes run.

    Raises:
        LeaderboardError: for an unreadable entry, a bad ``episodes`` or a policy that
            cannot be rebuilt (e.g. a missing checkpoint).
    """
    entry = read_entry(path)
    env_id = entry["env_id"]
    runner = runner_for(env_id)
    seeds = [int(s) for s in entry["suite"]["seeds"]]
    if episodes is not None:
        if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= len(seeds):
            raise LeaderboardError(f"--episodes must be an integer in [1, {len(seeds)}] for this entry, got {episodes!r}")
        seeds = seeds[:episodes]
    workers = check_workers(workers)
    runs = entry["runs"]
    specs = [parse_stored_spec(run["policy"], runner.reference) for run in runs]
    report = VerifyReport(entry=str(path), episodes=len(seeds), runs=len(runs))
    for i, (run, spec) in enumerate(zip(runs, specs)):
        stored_ckpt = run.get("checkpoint")
        if stored_ckpt:
            now = policy_source(spec).details()["checkpoint"]
            if now["sha256"] != stored_ckpt.get("sha256"):
                report.notes.append(f"run {i}: checkpoint {spec.path} changed since the entry was made (sha256)")
            if (now["vecnormalize"] or {}).get("sha256") != (stored_ckpt.get("vecnormalize") or {}).get("sha256"):
                report.notes.append(f"run {i}: VecNormalize file beside {spec.path} differs from the entry's")
    versions = package_versions()
    changed = [f"{k} {entry['versions'].get(k)} -> {v}" for k, v in versions.items() if entry["versions"].get(k) != v]
    if changed:
        report.notes.append("package versions differ from the entry's: " + ", ".join(changed))

    _check_integrity(entry, report)
    results = play_runs(
        env_id, specs, seeds, workers, progress=progress, desc=f"verify {entry['name']}",
        backend=check_backend(backend), ray_address=ray_address,
    )
    stored_eps = {(int(ep["run"]), int(ep["seed"])): ep["metrics"] for ep in entry["episodes"]}
    for r, run_results in enumerate(results):
        for res in run_results:
            where = f"run {r}, seed {res.seed}"
            stored = stored_eps.get((r, res.seed))
            if stored is None:
                report.differences.append(f"{where}: episode missing from the entry")
                continue
            _compare_metrics(where, stored, _roundtrip(res.metrics), report)
    stored_traj = {(int(t["run"]), int(t["seed"])): t for t in entry["trajectories"]}
    for res in results[0]:
        if res.trajectory is not None and (0, res.seed) in stored_traj:
            _compare_trajectory(f"run 0, seed {res.seed}", stored_traj[(0, res.seed)], _roundtrip(res.trajectory), report)
    return report
