"""Prove an entry: check that it is well formed and consistent, re-run it, compare every number.

Three stages, each reported separately:

1. **Form** (:func:`check_form`): every field has its schema type, every episode names an
   existing run. A malformed entry is a user error (:class:`LeaderboardError`, one line
   naming the field, exit status 2), not a difference.
2. **Consistency** (:func:`check_consistency`), re-derived from the code, never read from
   the entry: the seeds are exactly the first ``suite.num_episodes`` seeds of the named suite
   of :data:`mca_gym.scenarios.generator.SUITES` (set, order, count), ``seeds_hash`` and ``complete``
   are recomputed from that definition; the episodes are exactly one per (run, seed), in
   order, without duplicates or extras; ``env`` is what the env's runner describes now; each
   run's spec, import path, checkpoint (path, hashes) and observation form are what parsing
   its spec gives now; ``policy`` and ``reference`` follow from the runs; the aggregates and
   their ``aggregation`` are recomputed from the stored episodes with
   :func:`mca_gym.leaderboard.entry.compute_aggregates`; ``evaluation.deterministic`` holds.
3. **Replay**: the episodes (all, or the first N seeds of every run with ``episodes=N``) are
   played again and each metric and stored trajectory must come out the same (after the same
   JSON round trip): discrete outcomes (success, collision, episode length, switches) exactly,
   continuous metrics and trajectory points within :mod:`mca_gym.leaderboard.tolerance`,
   which covers the last-bit differences of other SIMD kernels (another CPU) and nothing
   more. An entry whose seeds or episode list are inconsistent is not replayed; other
   inconsistencies are reported beside the replay's differences.

A sampled verify (``episodes=N``) proves the replayed episodes and only the consistency of the
others; :attr:`VerifyReport.replayed` says which seeds were replayed.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mca_gym.scenarios.generator import SUITES, seeds_hash
from mca_gym.leaderboard.entry import check_name, compute_aggregates, package_versions, read_entry
from mca_gym.leaderboard.env_kwargs import EnvKwargsError, get_path, has_path, parse_env_kwargs, parse_path
from mca_gym.leaderboard.errors import LeaderboardError
from mca_gym.leaderboard.evaluation import TRAJECTORY_EPISODES, check_workers, parse_stored_spec, play_runs
from mca_gym.leaderboard.parallel import check_backend
from mca_gym.leaderboard.paths import entry_root
from mca_gym.leaderboard.runners import runner_for
from mca_gym.leaderboard.specs import PolicySpec, policy_source
from mca_gym.leaderboard.tolerance import TRAJECTORY_ATOL, aggregate_close, close, metric_close, relative_deviation
from mca_gym.leaderboard.tolerance import describe as describe_tolerance

#: Differences listed in full before the rest is counted.
MAX_LISTED = 20


@dataclass
class VerifyReport:
    """Outcome of :func:`verify_entry`."""

    entry: str
    episodes: int
    """Episodes replayed per run."""
    runs: int
    total_episodes: int = 0
    """Episodes per run in the entry (its suite's first ``suite.num_episodes`` seeds)."""
    replayed: list[int] = field(default_factory=list)
    """Seeds replayed (the same for every run); the others were only checked for consistency."""
    numbers: int = 0
    """Numbers compared."""
    inexact: int = 0
    """Compared numbers that matched within the tolerance but not bit for bit."""
    largest_deviation: float = 0.0
    """Largest relative deviation among those (0.0 when every number matched exactly)."""
    rounded: int = 0
    """Trajectory points that came out one step of their stored rounding away (within the tolerance)."""
    differences: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    """Hints on why numbers may differ (package versions) and other remarks."""
    consistent: bool = True
    """Whether the entry passed the consistency checks."""
    replayable: bool = True
    """Whether its episodes are exactly one per run and suite seed (it is replayed only then)."""

    @property
    def ok(self) -> bool:
        """Whether the entry is consistent and every compared number matched."""
        return not self.differences

    @property
    def sampled(self) -> bool:
        """Whether only part of the episodes was replayed."""
        return len(self.replayed) < self.total_episodes


# ----------------------------------------------------------------------------- form


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Form:
    """Type checks that raise one LeaderboardError naming the field."""

    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, name: str, expected: str, value: Any) -> None:
        shown = repr(value)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise LeaderboardError(f"{self.where}: malformed entry: {name} must be {expected}, got {shown}")

    def get(self, obj: Mapping[str, Any], key: str, name: str) -> Any:
        if key not in obj:
            raise LeaderboardError(f"{self.where}: malformed entry: {name} is missing")
        return obj[key]

    def obj(self, value: Any, name: str) -> Mapping[str, Any]:
        if not isinstance(value, dict):
            self.fail(name, "an object", value)
        return value

    def list(self, value: Any, name: str, nonempty: bool = False) -> list[Any]:
        if not isinstance(value, list) or (nonempty and not value):
            self.fail(name, "a non-empty list" if nonempty else "a list", value)
        return value

    def str(self, value: Any, name: str, optional: bool = False) -> None:
        if not (isinstance(value, str) or (optional and value is None)):
            self.fail(name, "a string or null" if optional else "a string", value)

    def int(self, value: Any, name: str, lo: int | None = None, hi: int | None = None) -> None:
        if not _is_int(value) or (lo is not None and value < lo) or (hi is not None and value >= hi):
            if lo is not None and hi is not None:
                self.fail(name, f"an integer in [{lo}, {hi})", value)
            self.fail(name, "an integer" if lo is None else f"an integer >= {lo}", value)

    def bool(self, value: Any, name: str) -> None:
        if not isinstance(value, bool):
            self.fail(name, "true or false", value)

    def numbers(self, values: Any, name: str, optional: bool = False) -> None:
        for i, v in enumerate(self.list(values, name)):
            if not (_is_number(v) or (optional and v is None)):
                self.fail(f"{name}[{i}]", "a number or null" if optional else "a number", v)


def check_form(entry: Mapping[str, Any], where: str = "entry") -> None:
    """LeaderboardError naming the first field that does not have its schema type.

    The schema is in :mod:`mca_gym.leaderboard.entry`; the top-level keys and schema version
    are checked by :func:`~mca_gym.leaderboard.entry.read_entry`.
    """
    f = _Form(where)
    f.str(entry["name"], "name")
    check_name(entry["name"])
    f.str(entry["env_id"], "env_id")
    if "env_kwargs" in entry:
        f.obj(entry["env_kwargs"], "env_kwargs")
    if "sweep" in entry:
        sweep = f.obj(entry["sweep"], "sweep")
        f.str(f.get(sweep, "name", "sweep.name"), "sweep.name")
        value = f.get(sweep, "value", "sweep.value")
        if not _is_number(value) and not isinstance(value, bool):
            f.fail("sweep.value", "a number or true/false", value)
    f.obj(entry["env"], "env")
    suite = f.obj(entry["suite"], "suite")
    f.str(f.get(suite, "name", "suite.name"), "suite.name")
    for i, s in enumerate(f.list(f.get(suite, "seeds", "suite.seeds"), "suite.seeds", nonempty=True)):
        f.int(s, f"suite.seeds[{i}]")
    f.str(f.get(suite, "seeds_hash", "suite.seeds_hash"), "suite.seeds_hash")
    f.int(f.get(suite, "num_episodes", "suite.num_episodes"), "suite.num_episodes", lo=1)
    f.bool(f.get(suite, "complete", "suite.complete"), "suite.complete")
    f.str(entry["policy"], "policy")
    f.bool(entry["reference"], "reference")
    runs = f.list(entry["runs"], "runs", nonempty=True)
    for i, run in enumerate(runs):
        name = f"runs[{i}]"
        f.obj(run, name)
        f.str(f.get(run, "policy", f"{name}.policy"), f"{name}.policy")
        f.str(f.get(run, "import_path", f"{name}.import_path"), f"{name}.import_path", optional=True)
        f.str(f.get(run, "observation_format", f"{name}.observation_format"), f"{name}.observation_format")
        if run.get("training") is not None:
            f.obj(run["training"], f"{name}.training")
        ck = f.get(run, "checkpoint", f"{name}.checkpoint")
        if ck is not None:
            f.obj(ck, f"{name}.checkpoint")
            for key in ("algorithm", "path", "sha256"):
                f.str(f.get(ck, key, f"{name}.checkpoint.{key}"), f"{name}.checkpoint.{key}")
            vn = f.get(ck, "vecnormalize", f"{name}.checkpoint.vecnormalize")
            if vn is not None:
                f.obj(vn, f"{name}.checkpoint.vecnormalize")
                for key in ("path", "sha256"):
                    f.str(f.get(vn, key, f"{name}.checkpoint.vecnormalize.{key}"), f"{name}.checkpoint.vecnormalize.{key}")
    for i, ep in enumerate(f.list(entry["episodes"], "episodes", nonempty=True)):
        name = f"episodes[{i}]"
        f.obj(ep, name)
        f.int(f.get(ep, "run", f"{name}.run"), f"{name}.run", lo=0, hi=len(runs))
        f.int(f.get(ep, "seed", f"{name}.seed"), f"{name}.seed")
        metrics = f.obj(f.get(ep, "metrics", f"{name}.metrics"), f"{name}.metrics")
        for key, value in metrics.items():
            if not (_is_number(value) or value is None):
                f.fail(f"{name}.metrics.{key}", "a number or null", value)
    for key, value in f.obj(entry["aggregates"], "aggregates").items():
        for stat, number in f.obj(value, f"aggregates.{key}").items():
            if not (_is_number(number) or number is None):
                f.fail(f"aggregates.{key}.{stat}", "a number or null", number)
    f.obj(entry["aggregation"], "aggregation")
    for i, tr in enumerate(f.list(entry["trajectories"], "trajectories")):
        name = f"trajectories[{i}]"
        f.obj(tr, name)
        f.int(f.get(tr, "run", f"{name}.run"), f"{name}.run", lo=0, hi=len(runs))
        f.int(f.get(tr, "seed", f"{name}.seed"), f"{name}.seed")
        f.int(f.get(tr, "stride", f"{name}.stride"), f"{name}.stride", lo=1)
        f.obj(f.get(tr, "layout", f"{name}.layout"), f"{name}.layout")
        for path_name, path in f.obj(f.get(tr, "paths", f"{name}.paths"), f"{name}.paths").items():
            f.obj(path, f"{name}.paths.{path_name}")
            for axis in ("x", "y"):
                f.numbers(f.get(path, axis, f"{name}.paths.{path_name}.{axis}"), f"{name}.paths.{path_name}.{axis}")
    evaluation = f.obj(entry["evaluation"], "evaluation")
    f.bool(f.get(evaluation, "deterministic", "evaluation.deterministic"), "evaluation.deterministic")
    f.obj(entry["versions"], "versions")
    f.str(entry["git_commit"], "git_commit", optional=True)


# ----------------------------------------------------------------------------- consistency


def _same(stored: Any, recomputed: Any) -> bool:
    if stored is None or recomputed is None:
        return stored is None and recomputed is None
    if isinstance(stored, float) and isinstance(recomputed, float) and math.isnan(stored) and math.isnan(recomputed):
        return True
    return stored == recomputed and type(stored) is type(recomputed)


def _roundtrip(value: Any) -> Any:
    return json.loads(json.dumps(value, allow_nan=False))


def seed_ranges(seeds: Sequence[int]) -> str:
    """Seeds as compact ranges: ``2000000-2000004, 2000010``."""
    parts: list[str] = []
    i = 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ", ".join(parts)


def _compare_pairs(what: str, stored: Sequence[tuple[int, int]], expected: Sequence[tuple[int, int]], out: list[str]) -> None:
    """Differences between a stored and the expected list of (run, seed) pairs."""
    if list(stored) == list(expected):
        return
    counts, want = Counter(stored), set(expected)
    duplicates = sorted(p for p, n in counts.items() if n > 1)
    extra = sorted(set(counts) - want)
    missing = sorted(want - set(counts))

    def show(pairs: list[tuple[int, int]]) -> str:
        text = ", ".join(f"run {r} seed {s}" for r, s in pairs[:5])
        return text + (f" and {len(pairs) - 5} more" if len(pairs) > 5 else "")

    if duplicates:
        out.append(f"{what}: duplicated: {show(duplicates)}")
    if extra:
        out.append(f"{what}: not in the suite (or no such run): {show(extra)}")
    if missing:
        out.append(f"{what}: missing: {show(missing)}")
    if not (duplicates or extra or missing):
        out.append(f"{what}: not in suite order (run-major, then the suite's seed order)")


def expected_seeds(entry: Mapping[str, Any]) -> list[int]:
    """The seeds an entry must hold: the first ``suite.num_episodes`` of its named suite.

    Raises:
        LeaderboardError: for a suite that :data:`mca_gym.scenarios.generator.SUITES` does not define.
    """
    suite = entry["suite"]
    if suite["name"] not in SUITES:
        raise LeaderboardError(f"suite.name {suite['name']!r} is not a suite of mca_gym.scenarios.generator ({', '.join(SUITES)})")
    return list(SUITES[suite["name"]][: suite["num_episodes"]])


def check_consistency(
    entry: Mapping[str, Any], specs: Sequence[PolicySpec], report: VerifyReport
) -> list[int]:
    """Append to ``report.differences`` whatever in the entry the code does not re-derive.

    Returns the seeds the entry must hold (from the suite definition).
    """
    out = report.differences
    suite = entry["suite"]
    seeds = expected_seeds(entry)
    full = SUITES[suite["name"]]
    if suite["num_episodes"] > len(full):
        out.append(f"suite.num_episodes is {suite['num_episodes']}, but suite {suite['name']!r} has {len(full)} seeds")
    stored_seeds = [int(s) for s in suite["seeds"]]
    if stored_seeds != seeds:
        out.append(
            f"suite.seeds: {len(stored_seeds)} seeds that are not the first {suite['num_episodes']} "
            f"(suite.num_episodes) of suite {suite['name']!r} in order"
        )
    if suite["seeds_hash"] != seeds_hash(seeds):
        out.append(f"suite.seeds_hash {suite['seeds_hash']!r} is not the hash of those seeds, {seeds_hash(seeds)!r}")
    if suite["complete"] != (len(seeds) == len(full)):
        out.append(f"suite.complete is {suite['complete']}, but {len(seeds)} of the {len(full)} seeds were played")

    runs = entry["runs"]
    pairs = [(int(ep["run"]), int(ep["seed"])) for ep in entry["episodes"]]
    before = len(out)
    _compare_pairs("episodes", pairs, [(r, s) for r in range(len(runs)) for s in seeds], out)
    report.replayable = not out
    shaped = len(out) == before
    traj = [(int(t["run"]), int(t["seed"])) for t in entry["trajectories"]]
    _compare_pairs("trajectories", traj, [(0, s) for s in seeds[:TRAJECTORY_EPISODES]], out)

    runner = runner_for(entry["env_id"])
    for i, (run, spec) in enumerate(zip(runs, specs)):
        source = policy_source(spec)
        derived = {**source.details(), "observation_format": source.observation_format}
        for key in ("policy", "import_path", "observation_format"):
            if run[key] != derived[key]:
                out.append(f"runs[{i}].{key} is {run[key]!r}, but its spec gives {derived[key]!r}")
        stored_ck, now_ck = run["checkpoint"], derived["checkpoint"]
        if (stored_ck is None) != (now_ck is None):
            out.append(f"runs[{i}].checkpoint is {stored_ck!r}, but its spec gives {now_ck!r}")
        elif stored_ck is not None:
            for key in ("algorithm", "path", "sha256"):
                if stored_ck[key] != now_ck[key]:
                    what = "changed since the entry was made" if key == "sha256" else f"is {now_ck[key]!r} by its spec"
                    out.append(f"runs[{i}].checkpoint.{key}: {stored_ck[key]!r} stored; the checkpoint {what}")
            if stored_ck["vecnormalize"] != now_ck["vecnormalize"]:
                out.append(
                    f"runs[{i}].checkpoint.vecnormalize: {stored_ck['vecnormalize']!r} stored, "
                    f"the file beside the checkpoint gives {now_ck['vecnormalize']!r}"
                )
    if entry["policy"] != runs[0]["policy"]:
        out.append(f"policy is {entry['policy']!r}, but runs[0].policy is {runs[0]['policy']!r}")
    reference = all(run["policy"] == "mca" for run in runs)
    if entry["reference"] is not reference:
        out.append(f"reference is {entry['reference']}, but the runs' policies make it {reference}")
    env_kwargs = entry_env_kwargs(entry, out)
    env = dict(entry["env"])
    if env_kwargs is None:
        report.replayable = False
        env_kwargs = dict(entry["env_kwargs"])
    else:
        try:
            env = _roundtrip(runner.describe(entry["env_id"], policy_source(specs[0]).observation_format, env_kwargs))
        except EnvKwargsError as exc:
            out.append(f"env_kwargs: {exc}")
            report.replayable = False
    for key in sorted(set(env) | set(entry["env"])):
        if entry["env"].get(key, "<missing>") != env.get(key, "<missing>"):
            out.append(f"env.{key} is {entry['env'].get(key, '<missing>')!r}, but {entry['env_id']} gives {env.get(key, '<missing>')!r}")
    check_sweep_record(entry, env_kwargs, out)
    if entry["evaluation"]["deterministic"] is not True:
        out.append("evaluation.deterministic is false; the leaderboard plays deterministic actions only")

    if shaped:  # the aggregates are recomputable only from a well-shaped episode list
        aggregates, aggregation = compute_aggregates(entry["episodes"], len(runs))
        stored = _roundtrip(entry["aggregates"])
        for metric in sorted(set(aggregates) | set(stored)):
            a, b = stored.get(metric), _roundtrip(aggregates.get(metric))
            report.numbers += len(b or {})
            if not aggregate_close(a, b):
                out.append(f"aggregates: {metric!r} stored {a!r}, recomputed from the stored episodes {b!r}")
        stored_how = _roundtrip(entry["aggregation"])
        for key, value in _roundtrip(aggregation).items():
            if stored_how.get(key) != value:
                out.append(f"aggregation.{key} is {stored_how.get(key)!r}, recomputed {value!r}")
    if Path(report.entry).stem != entry["name"]:
        report.notes.append(f"the entry is named {entry['name']!r} but its file is {Path(report.entry).name}")
    return seeds


def entry_env_kwargs(entry: Mapping[str, Any], out: list[str]) -> dict[str, Any] | None:
    """The entry's env kwargs as :func:`parse_env_kwargs` accepts them (``{}`` when absent).

    An ``env_kwargs`` present but empty (the nominal env has none) is reported in ``out``; a
    kwarg the leaderboard reserves too, and then the result is None (not replayable).
    """
    if "env_kwargs" not in entry:
        return {}
    if not entry["env_kwargs"]:
        out.append("env_kwargs is empty; an entry of the nominal env has no env_kwargs")
    try:
        return parse_env_kwargs(entry["env_kwargs"], "env_kwargs")
    except EnvKwargsError as exc:
        out.append(str(exc))
        return None


def check_sweep_record(entry: Mapping[str, Any], env_kwargs: Mapping[str, Any], out: list[str]) -> None:
    """Report in ``out`` a ``sweep`` record whose level is not the one its env kwargs set."""
    sweep = entry.get("sweep")
    if sweep is None:
        return
    try:
        path = parse_path(sweep["name"], "sweep.name")
    except EnvKwargsError as exc:
        out.append(str(exc))
        return
    if not has_path(env_kwargs, path):
        out.append(f"sweep.name {sweep['name']!r} is not set by env_kwargs {env_kwargs!r}")
    elif not _same(sweep["value"], get_path(env_kwargs, path)):
        out.append(f"sweep.value is {sweep['value']!r}, but env_kwargs set {sweep['name']} to {get_path(env_kwargs, path)!r}")


# ----------------------------------------------------------------------------- replay


def _compare_metrics(where: str, stored: Mapping[str, Any], fresh: Mapping[str, Any], report: VerifyReport) -> None:
    for key in sorted(set(stored) | set(fresh)):
        if key not in fresh:
            report.differences.append(f"{where}: metric {key!r} is stored but no longer computed")
            continue
        if key not in stored:
            report.differences.append(f"{where}: metric {key!r} is computed but not stored")
            continue
        report.numbers += 1
        if not metric_close(key, stored[key], fresh[key]):
            report.differences.append(f"{where}: metric {key!r} stored {stored[key]!r}, recomputed {fresh[key]!r}")
        elif not _same(stored[key], fresh[key]):  # within the tolerance, not bit for bit
            report.inexact += 1
            report.largest_deviation = max(report.largest_deviation, relative_deviation(stored[key], fresh[key]))


def _compare_trajectory(where: str, stored: Mapping[str, Any], fresh: Mapping[str, Any], report: VerifyReport) -> None:
    for key in ("stride", "layout"):
        report.numbers += 1
        if stored.get(key) != fresh.get(key):
            report.differences.append(f"{where}: trajectory {key} stored {stored.get(key)!r}, recomputed {fresh.get(key)!r}")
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
                if not close(u, v, atol=TRAJECTORY_ATOL, rtol=0.0):
                    report.differences.append(f"{where}: trajectory {name}.{axis}[{i}] stored {u!r}, recomputed {v!r}")
                    break
                if u != v:  # rounded the other way, within one step of the rounding
                    report.rounded += 1


def verify_entry(
    path: str | Path,
    *,
    episodes: int | None = None,
    workers: int | None = None,
    progress: bool = True,
    backend: str = "process",
    ray_address: str | None = None,
) -> VerifyReport:
    """Prove the entry at ``path`` (module docstring): form, consistency, then a replay.

    Args:
        path: the entry file; checkpoint paths in it resolve against its root
            (:func:`mca_gym.leaderboard.paths.entry_root`).
        episodes: replay only the first N seeds of each run (the rest is checked for
            consistency only); default all.
        workers, progress, backend, ray_address: where and how episodes run
            (:func:`mca_gym.leaderboard.parallel.run_tasks`).

    Raises:
        LeaderboardError: for an unreadable or malformed entry (naming the field), a bad
            ``episodes``, or a policy that cannot be rebuilt (e.g. a missing checkpoint).
    """
    entry = read_entry(path)
    check_form(entry, str(path))
    env_id = entry["env_id"]
    runner = runner_for(env_id)
    seeds = expected_seeds(entry)
    if episodes is not None:
        if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= len(seeds):
            raise LeaderboardError(f"--episodes must be an integer in [1, {len(seeds)}] for this entry, got {episodes!r}")
    workers = check_workers(workers)
    check_backend(backend)
    root = entry_root(path)
    runs = entry["runs"]
    specs = [parse_stored_spec(run["policy"], runner.reference, root) for run in runs]
    report = VerifyReport(entry=str(path), episodes=0, runs=len(runs), total_episodes=len(seeds))
    versions = package_versions()
    changed = [f"{k} {entry['versions'].get(k)} -> {v}" for k, v in versions.items() if entry["versions"].get(k) != v]
    if changed:
        report.notes.append("package versions differ from the entry's: " + ", ".join(changed))

    check_consistency(entry, specs, report)
    report.consistent = not report.differences
    if not report.replayable:
        return report
    replay = seeds if episodes is None else seeds[:episodes]
    report.replayed, report.episodes = list(replay), len(replay)
    results = play_runs(
        env_id, specs, replay, workers, progress=progress, desc=f"verify {entry['name']}",
        backend=backend, ray_address=ray_address, env_kwargs=entry.get("env_kwargs") or {},
    )
    stored_eps = {(int(ep["run"]), int(ep["seed"])): ep["metrics"] for ep in entry["episodes"]}
    for r, run_results in enumerate(results):
        for res in run_results:
            _compare_metrics(f"run {r}, seed {res.seed}", stored_eps[(r, res.seed)], _roundtrip(res.metrics), report)
    stored_traj = {int(t["seed"]): t for t in entry["trajectories"]}
    for res in results[0]:
        if res.trajectory is not None and res.seed in stored_traj:
            _compare_trajectory(f"run 0, seed {res.seed}", stored_traj[res.seed], _roundtrip(res.trajectory), report)
    return report


# ----------------------------------------------------------------------------- two entries


def compare_entries(new: Mapping[str, Any], old: Mapping[str, Any], label: str, *, max_lines: int = 8) -> list[str]:
    """Lines saying how ``new``'s numbers compare with those of entry ``old`` (called ``label``).

    Episodes are compared on the (run, seed) pairs both hold, metric by metric, as a verify
    compares them (:mod:`mca_gym.leaderboard.tolerance`: discrete outcomes exactly, the rest
    within the tolerance); aggregates only when both hold the same episodes. An episode that
    differs beyond the tolerance is named with its metrics. Never raises on a malformed
    ``old``: it says so instead.
    """
    try:
        new_runs = [run["policy"] for run in new["runs"]]
        old_runs = [run["policy"] for run in old["runs"]]
        if new["env_id"] != old["env_id"] or new_runs != old_runs:
            return [f"not compared with {label}: it is another policy or env ({old['env_id']}, {old_runs[0]!r})"]
        a = {(int(e["run"]), int(e["seed"])): _roundtrip(e["metrics"]) for e in new["episodes"]}
        b = {(int(e["run"]), int(e["seed"])): _roundtrip(e["metrics"]) for e in old["episodes"]}
        common = [k for k in a if k in b]
        if not common:
            return [f"not compared with {label}: no episode in common"]
        beyond = {k: _metrics_beyond(b[k], a[k]) for k in common}
        differ = [k for k in common if beyond[k]]
        same_set = set(a) == set(b)
        per_run = len({s for _, s in common})
        if not differ:
            inexact = [
                relative_deviation(b[k][m], a[k][m]) for k in common for m in a[k] if not _same(b[k][m], a[k][m])
            ]
            values = sum(len(a[k]) for k in common)
            how = (f"{len(inexact)} of {values} metric values differ in their last bits, largest relative "
                   f"deviation {max(inexact):.2g}" if inexact else "every metric value identical, bit for bit")
            scope = f"{len(common)} episodes" if same_set else f"the {per_run} seeds played, {len(common)} episodes; it holds {len(b)}"
            return [f"matches {label} ({scope}, within {describe_tolerance()}): {how}"]
        worst = max(relative_deviation(b[k].get(m), a[k].get(m)) for k in differ for m in beyond[k])
        lines = [
            f"differs from {label}: {len(differ)} of {len(common)} common episodes differ beyond the tolerance "
            f"({describe_tolerance()}; largest relative change of a metric: {worst:.2g})"
        ]
        for run, seed in differ[:max_lines]:
            shown = ", ".join(f"{m} {b[(run, seed)].get(m)!r} -> {a[(run, seed)].get(m)!r}" for m in beyond[(run, seed)][:3])
            more = len(beyond[(run, seed)]) - 3
            lines.append(f"  run {run}, seed {seed}: {shown}" + (f" and {more} more metric(s)" if more > 0 else ""))
        if len(differ) > max_lines:
            lines.append(f"  ... and {len(differ) - max_lines} more episodes")
        if not same_set:
            return lines + [f"  (aggregates not compared: it holds {len(b)} episodes, this run {len(a)})"]
        changed = []
        for metric in sorted(set(new["aggregates"]) | set(old["aggregates"])):
            x, y = new["aggregates"].get(metric) or {}, old["aggregates"].get(metric) or {}
            if not aggregate_close(_roundtrip(y), _roundtrip(x)):
                mean, mean_old = _fmt_pair(x.get("mean"), y.get("mean"))
                iqm, iqm_old = _fmt_pair(x.get("iqm"), y.get("iqm"))
                changed.append(f"  {metric}: mean {mean} (shipped {mean_old}), IQM {iqm} (shipped {iqm_old})")
        more = len(changed) - max_lines
        return lines + changed[:max_lines] + ([f"  ... and {more} more aggregates differ"] if more > 0 else [])
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        return [f"not compared with {label}: it is not a well-formed entry ({type(exc).__name__}: {exc})"]


def _metrics_beyond(stored: Mapping[str, Any], fresh: Mapping[str, Any]) -> list[str]:
    """Names of the metrics that differ beyond the tolerance (or are on one side only), sorted."""
    return sorted(m for m in set(stored) | set(fresh) if m not in stored or m not in fresh or not metric_close(m, stored[m], fresh[m]))


def _fmt_pair(new: Any, old: Any) -> tuple[str, str]:
    """Both values to 4 significant digits, or in full when those would look the same."""

    def fmt(v: Any, full: bool) -> str:
        return "–" if v is None else (repr(v) if full else f"{v:.4g}")

    short = fmt(new, False), fmt(old, False)
    return (fmt(new, True), fmt(old, True)) if short[0] == short[1] and new != old else short
