"""Evaluate policies on a seeded suite and build leaderboard entries (and combine them).

:func:`evaluate` is what ``mca-leaderboard evaluate`` runs; RL scripts can call it directly,
passing their training details as a dict::

    from mca_gym.leaderboard import evaluate
    path, entry = evaluate("MCAWaypoint-v0", "sb3:PPO:runs/ppo/seed0/best_model.zip",
                           training={"algorithm": "PPO", "total_timesteps": 1_000_000,
                                     "seed": 0, "wall_time_s": 3600.0})
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mca_gym.scenarios.generator import SUITES, seeds_hash
from mca_gym.leaderboard.entry import (
    SCHEMA_VERSION,
    check_name,
    compute_aggregates,
    entry_path,
    git_commit,
    package_versions,
    safe_name,
    utc_now,
    validate,
    write_entry,
)
from mca_gym.leaderboard.env_kwargs import EnvKwargsError, name_with, parse_env_kwargs
from mca_gym.leaderboard.errors import LeaderboardError
from mca_gym.leaderboard.parallel import Task, check_backend, default_workers, run_tasks
from mca_gym.leaderboard.paths import leaderboard_root, resolve_portable, scrub_paths
from mca_gym.leaderboard.runners import EpisodeResult, runner_for
from mca_gym.leaderboard.specs import ALIASES, PolicySpec, parse_spec, policy_source

#: Episodes (first of the suite, run 0) whose trajectories an entry keeps for the plots.
TRAJECTORY_EPISODES = 3
#: Largest suite evaluated in full without --episodes.
MAX_FULL_SUITE = 10_000
#: Where ``evaluate`` writes by default: an ignored folder, so that a run leaves a checkout
#: clean; the shipped entries live in ``leaderboards/`` and are written there only on request.
DEFAULT_OUT = "runs/leaderboard"


def select_seeds(suite: str, episodes: int | None = None) -> list[int]:
    """The first ``episodes`` layout seeds of a suite (all of them when None)."""
    if suite not in SUITES:
        raise LeaderboardError(f"unknown suite {suite!r}; known: {', '.join(sorted(SUITES))}")
    seeds = SUITES[suite]
    if episodes is None:
        if len(seeds) > MAX_FULL_SUITE:
            raise LeaderboardError(f"suite {suite!r} has {len(seeds)} seeds; pass --episodes N")
        return list(seeds)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= len(seeds):
        raise LeaderboardError(f"--episodes must be an integer in [1, {len(seeds)}] for suite {suite!r}, got {episodes!r}")
    return list(seeds[:episodes])


def check_workers(workers: int | None) -> int:
    """Worker count, default :func:`default_workers`."""
    if workers is None:
        return default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise LeaderboardError(f"--workers must be a positive integer, got {workers!r}")
    return workers


def load_training_info(path: str | os.PathLike[str]) -> Any:
    """Training details from a JSON file: an object, or a list of objects (one per run)."""
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise LeaderboardError(f"training info file not found: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LeaderboardError(f"cannot read training info {path}: {exc}") from None


def _training_per_run(training: Any, num_runs: int, root: Path) -> list[dict[str, Any] | None]:
    if training is None:
        return [None] * num_runs
    if isinstance(training, Mapping):
        items = [dict(training)] * num_runs
    elif isinstance(training, Sequence) and not isinstance(training, str) and len(training) == num_runs:
        items = [None if t is None else t for t in training]
    else:
        raise LeaderboardError(f"training info must be a JSON object or a list of {num_runs} objects (one per run)")
    for item in items:
        if item is not None and not isinstance(item, Mapping):
            raise LeaderboardError("training info must hold JSON objects")
    try:
        json.dumps(items, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise LeaderboardError(f"training info is not plain JSON: {exc}") from None
    return [None if t is None else scrub_paths(dict(t), root) for t in items]  # type: ignore[misc]


def default_name(specs: Sequence[PolicySpec]) -> str:
    """Entry name derived from the first spec (``-<R>runs`` appended for several runs)."""
    spec = specs[0]
    if spec.kind == "mca":
        base = "mca"
    elif spec.text in ALIASES:
        base = spec.text
    elif spec.kind == "sb3":
        base = f"{spec.target.lower()}-{Path(spec.path or '').stem}"
    elif spec.kind == "residual":
        base = f"residual-{spec.target.lower()}-{Path(spec.path or '').stem}"
    else:
        base = spec.target.rsplit(":", 1)[-1].rsplit(".", 1)[-1]
    base = safe_name(base)
    return base if len(specs) == 1 else f"{base}-{len(specs)}runs"


_FIELDS_BEFORE_PATH = {"sb3": 2, "residual": 3}
"""Checkpoint specs: the ``:``-separated fields before PATH (``sb3:ALGO:``, ``residual:ALGO:BOUND:``)."""


def parse_stored_spec(text: str, reference: str, root: str | os.PathLike[str]) -> PolicySpec:
    """Parse a spec as stored in an entry whose root is ``root`` (checkpoint paths relative to it)."""
    fields = _FIELDS_BEFORE_PATH.get(text.partition(":")[0])
    if fields is not None:
        parts = text.split(":", fields)
        if len(parts) == fields + 1:
            text = ":".join([*parts[:-1], str(resolve_portable(parts[-1], root))])
    return parse_spec(text, reference, root)


def check_destination(path: Path) -> None:
    """LeaderboardError unless an entry can be written at ``path`` (checked before playing).

    Every existing folder on the way must be a folder, and the nearest existing one must
    accept a new file (probed with a temporary file, removed at once); nothing is created.
    """
    if path.is_dir():
        raise LeaderboardError(f"cannot write entry {path}: it is a folder")
    folder = path.parent
    while not folder.exists():
        if folder.is_symlink():  # a dangling link
            raise LeaderboardError(f"cannot write entry {path}: {folder} is a broken link")
        folder = folder.parent
    if not folder.is_dir():
        raise LeaderboardError(f"cannot write entry {path}: {folder} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".mca-gym-probe-", dir=folder)
    except OSError as exc:
        raise LeaderboardError(f"cannot write entry {path}: {folder} is not writable ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


def _identity(entry: Mapping[str, Any]) -> dict[str, Any]:
    """What makes two entries the same evaluation: env, suite, seeds, policies and their files."""
    return {
        "env_id": entry.get("env_id"),
        "env_kwargs": entry.get("env_kwargs") or {},
        "suite": (entry.get("suite") or {}).get("name"),
        "seeds": (entry.get("suite") or {}).get("seeds"),
        "policies": [run.get("policy") for run in entry.get("runs") or [] if isinstance(run, Mapping)],
        "checkpoints": [
            (run.get("checkpoint") or {}).get("sha256") for run in entry.get("runs") or [] if isinstance(run, Mapping)
        ],
    }


def check_overwrite(path: Path, planned: Mapping[str, Any]) -> None:
    """LeaderboardError when ``path`` holds an entry of another evaluation than ``planned``.

    A re-run of the same evaluation (env, env kwargs, suite, seeds, policy specs and checkpoint
    hashes) replaces its entry; anything else there is kept unless the caller forces it.
    """
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        old = None
    hint = "pass --name NAME to keep both, or --force to replace it"
    if not isinstance(old, Mapping):
        raise LeaderboardError(f"{path} exists and is not a leaderboard entry; {hint}")
    a, b = _identity(old), _identity(planned)
    differs = [k for k in a if a[k] != b[k]]
    if differs:
        policy = a["policies"][0] if a["policies"] else None
        raise LeaderboardError(
            f"{path} holds the entry of another evaluation ({', '.join(differs)} differ; its policy is {policy!r}); {hint}"
        )


def play_runs(
    env_id: str,
    specs: Sequence[PolicySpec],
    seeds: Sequence[int],
    workers: int,
    *,
    progress: bool,
    desc: str,
    backend: str = "process",
    ray_address: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> list[list[EpisodeResult]]:
    """Results of every (run, seed), runs x seeds; trajectories of run 0's first episodes.

    ``backend`` and ``ray_address`` choose where episodes run (:func:`parallel.run_tasks`);
    ``env_kwargs`` go to every env constructor (:mod:`mca_gym.leaderboard.env_kwargs`).
    """
    runner = runner_for(env_id)
    for spec in specs:  # fail fast, in this process, before any worker starts
        runner.check(env_id, policy_source(spec), seeds[0], env_kwargs)
    tasks = [
        Task(env_id, spec, seed, keep_trajectory=(run == 0 and j < TRAJECTORY_EPISODES), env_kwargs=env_kwargs or None)
        for run, spec in enumerate(specs)
        for j, seed in enumerate(seeds)
    ]
    flat = run_tasks(tasks, workers, progress=progress, desc=desc, backend=backend, ray_address=ray_address)
    n = len(seeds)
    return [flat[r * n : (r + 1) * n] for r in range(len(specs))]


def build_entry(
    *,
    name: str,
    env_id: str,
    env: dict[str, Any],
    suite: str,
    seeds: Sequence[int],
    runs: list[dict[str, Any]],
    results: list[list[EpisodeResult]],
    evaluation: dict[str, Any],
    versions: dict[str, Any] | None = None,
    commit: str | None | bool = False,
    env_kwargs: Mapping[str, Any] | None = None,
    sweep: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """An entry (schema in :mod:`mca_gym.leaderboard.entry`) from played results.

    ``env_kwargs`` and ``sweep`` are stored only when given (non-empty), so an entry of the
    nominal env has exactly the keys it always had.
    """
    episodes = [
        {"run": r, "seed": res.seed, "metrics": res.metrics} for r, run in enumerate(results) for res in run
    ]
    aggregates, aggregation = compute_aggregates(episodes, len(runs))
    trajectories = [
        {"run": 0, **res.trajectory} for res in results[0] if res.trajectory is not None
    ]
    return {
        "schema_version": SCHEMA_VERSION,
        "name": name,
        "env_id": env_id,
        **({"env_kwargs": dict(env_kwargs)} if env_kwargs else {}),
        **({"sweep": dict(sweep)} if sweep else {}),
        "env": env,
        "suite": {
            "name": suite,
            "seeds": [int(s) for s in seeds],
            "seeds_hash": seeds_hash([int(s) for s in seeds]),
            "num_episodes": len(seeds),
            "complete": len(seeds) == len(SUITES[suite]),
        },
        "policy": runs[0]["policy"],
        "reference": all(run["policy"] == "mca" for run in runs),
        "runs": runs,
        "episodes": episodes,
        "aggregates": aggregates,
        "aggregation": aggregation,
        "trajectories": trajectories,
        "evaluation": evaluation,
        "versions": package_versions() if versions is None else versions,
        "git_commit": git_commit() if commit is False else commit,
    }


def evaluate(
    env_id: str,
    policies: str | Sequence[str],
    *,
    suite: str = "test",
    episodes: int | None = None,
    workers: int | None = None,
    out: str | os.PathLike[str] = DEFAULT_OUT,
    name: str | None = None,
    training: Any = None,
    progress: bool = True,
    backend: str = "process",
    ray_address: str | None = None,
    force: bool = False,
    env_kwargs: str | Mapping[str, Any] | None = None,
    sweep: Mapping[str, Any] | None = None,
) -> tuple[Path, dict[str, Any]]:
    """Evaluate one policy (or several runs of one method) and write its entry.

    Args:
        env_id: a registered MCAWaypoint id (e.g. ``"MCAWaypoint-v0"``).
        policies: a policy spec, or several (one per training seed: one entry with R runs).
        suite: ``"test"``, ``"validation"`` or ``"train"`` (train needs ``episodes``).
        episodes: play the first N seeds of the suite; default all.
        workers: processes, default min(cpu count, 2); results do not depend on it.
        out: leaderboard folder; the entry goes to ``<out>/<env id>/<name>.json``. Default
            ``runs/leaderboard`` (ignored by git); the shipped entries are in ``leaderboards``.
        name: entry name; default derived from the spec, followed by ``@<settings>`` with
            env kwargs (:func:`mca_gym.leaderboard.env_kwargs.name_with`).
        training: training details, a dict (or a list of dicts, one per run).
        progress: show a progress bar when stderr is a terminal.
        backend: ``"process"`` (local processes, default) or ``"ray"`` (Ray tasks); the
            episodes' results are the same.
        ray_address: Ray cluster address for ``backend="ray"``; default the running or a new
            local Ray instance.
        force: replace an entry of another evaluation at the destination (by default that is
            an error: a re-run of the same evaluation replaces its entry, nothing else does).
        env_kwargs: env constructor kwargs on top of the id, a JSON object or its text (``--env-kwargs``),
            stored in the entry and replayed by ``verify``.
        sweep: the ``{"name", "value"}`` record of a sweep level (:mod:`mca_gym.leaderboard.sweep`).

    Returns:
        (path of the entry, the entry).

    Raises:
        LeaderboardError: for a bad env, suite, spec, checkpoint, name, an unwritable
            destination, another evaluation's entry there, or a misfit policy; all but the
            last are found before any episode is played, and nothing is written then.
    """
    workers = check_workers(workers)
    check_backend(backend)
    plan = _prepare(env_id, policies, env_kwargs, suite=suite, episodes=episodes, out=out, name=name,
                    training=training, force=force)
    specs, seeds, path, env, runs, kwargs = plan.specs, plan.seeds, plan.path, plan.env, plan.runs, plan.env_kwargs
    name = path.stem
    start = time.perf_counter()
    results = play_runs(
        env_id, specs, seeds, workers, progress=progress, desc=name, backend=backend, ray_address=ray_address,
        env_kwargs=kwargs,
    )
    wall = time.perf_counter() - start
    entry = build_entry(
        name=name,
        env_id=env_id,
        env=env,
        suite=suite,
        seeds=seeds,
        runs=runs,
        results=results,
        evaluation={
            "deterministic": True,
            "backend": backend,
            "workers": workers if backend == "process" else None,
            "wall_time_s": round(wall, 3),
            "created_utc": utc_now(),
        },
        env_kwargs=kwargs,
        sweep=sweep,
    )
    try:
        write_entry(path, entry)
    except OSError as exc:
        raise LeaderboardError(f"cannot write entry {path}: {exc}") from None
    return path, entry


def _plan(
    env_id: str,
    policies: str | Sequence[str],
    out: str | os.PathLike[str],
    name: str | None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> tuple[list[PolicySpec], Path]:
    runner = runner_for(env_id)
    texts = [policies] if isinstance(policies, str) else list(policies)
    if not texts:
        raise LeaderboardError("no policy given")
    root = leaderboard_root(out)
    specs = [parse_spec(t, runner.reference, root) for t in texts]
    if name is None:
        name = name_with(default_name(specs), env_kwargs or {})
        if len(name) > 100:
            raise LeaderboardError(f"the default entry name {name!r} is longer than 100 characters: pass --name NAME")
    return specs, entry_path(out, env_id, check_name(name))


@dataclass(frozen=True)
class _Prepared:
    """An evaluation checked before any episode is played."""

    specs: list[PolicySpec]
    seeds: list[int]
    path: Path
    env: dict[str, Any]
    runs: list[dict[str, Any]]
    env_kwargs: dict[str, Any]


def _prepare(
    env_id: str,
    policies: str | Sequence[str],
    env_kwargs: str | Mapping[str, Any] | None,
    *,
    suite: str,
    episodes: int | None,
    out: str | os.PathLike[str],
    name: str | None,
    training: Any = None,
    force: bool = False,
    flag: str = "--env-kwargs",
) -> _Prepared:
    """Every check of :func:`evaluate` that needs no episode (the env built with its kwargs).

    ``flag`` is what errors on the env kwargs name: the option that gave them.
    """
    runner = runner_for(env_id)
    seeds = select_seeds(suite, episodes)
    kwargs = parse_env_kwargs(env_kwargs, flag)
    specs, path = _plan(env_id, policies, out, name, kwargs)
    check_destination(path)
    per_run_training = _training_per_run(training, len(specs), leaderboard_root(out))
    sources = [policy_source(s) for s in specs]
    try:
        env = runner.describe(env_id, sources[0].observation_format, kwargs)
    except EnvKwargsError as exc:
        raise EnvKwargsError(f"{flag}: {exc}") from None
    runs = []
    for source, info in zip(sources, per_run_training):
        details = source.details()
        details["observation_format"] = source.observation_format
        details["training"] = info
        runs.append(details)
    if not force:
        check_overwrite(
            path, {"env_id": env_id, "env_kwargs": kwargs, "suite": {"name": suite, "seeds": seeds}, "runs": runs}
        )
    return _Prepared(specs, seeds, path, env, runs, kwargs)


def check_level(
    env_id: str,
    policies: str | Sequence[str],
    env_kwargs: Mapping[str, Any],
    *,
    suite: str,
    episodes: int | None,
    out: str | os.PathLike[str],
    name: str | None,
    force: bool = False,
    flag: str = "--env-kwargs",
) -> Path:
    """Check one evaluation with ``env_kwargs`` (a sweep level) and take one step of it; its entry's path.

    Raises:
        LeaderboardError: whatever :func:`evaluate` would raise before playing, or the
            policy's first step with those env kwargs; errors on the kwargs name ``flag``.
    """
    plan = _prepare(
        env_id, policies, env_kwargs, suite=suite, episodes=episodes, out=out, name=name, force=force, flag=flag
    )
    runner = runner_for(env_id)
    for spec in plan.specs:
        try:
            runner.check(env_id, policy_source(spec), plan.seeds[0], plan.env_kwargs)
        except EnvKwargsError as exc:
            raise EnvKwargsError(f"{flag}: {exc}") from None
    return plan.path


def entry_destination(
    env_id: str,
    policies: str | Sequence[str],
    out: str | os.PathLike[str] = DEFAULT_OUT,
    name: str | None = None,
    env_kwargs: str | Mapping[str, Any] | None = None,
) -> Path:
    """The path :func:`evaluate` would write its entry to (``<out>/<env id>/<name>.json``)."""
    return _plan(env_id, policies, out, name, parse_env_kwargs(env_kwargs))[1]


def combine_entries(entries: Sequence[Mapping[str, Any]], name: str) -> dict[str, Any]:
    """One entry with the runs of several (e.g. one per training seed) on the same seeds.

    Raises:
        LeaderboardError: when the entries differ in env, env details, env kwargs or seeds.
    """
    if len(entries) < 1:
        raise LeaderboardError("aggregate needs at least one entry")
    first = entries[0]
    for e in entries[1:]:
        if e["env_id"] != first["env_id"]:
            raise LeaderboardError(f"entries {first['name']!r} and {e['name']!r} are for different envs")
        if e["suite"]["seeds"] != first["suite"]["seeds"]:
            raise LeaderboardError(f"entries {first['name']!r} and {e['name']!r} were played on different seeds")
        if {k: v for k, v in e["env"].items() if k != "observation_format"} != {
            k: v for k, v in first["env"].items() if k != "observation_format"
        }:
            raise LeaderboardError(f"entries {first['name']!r} and {e['name']!r} differ in env settings")
        if (e.get("env_kwargs") or {}) != (first.get("env_kwargs") or {}) or e.get("sweep") != first.get("sweep"):
            raise LeaderboardError(f"entries {first['name']!r} and {e['name']!r} differ in env kwargs")
    runs: list[dict[str, Any]] = []
    episodes: list[dict[str, Any]] = []
    for e in entries:
        offset = len(runs)
        runs.extend(e["runs"])
        episodes.extend({**ep, "run": int(ep["run"]) + offset} for ep in e["episodes"])
    aggregates, aggregation = compute_aggregates(episodes, len(runs))
    differs = [e["name"] for e in entries if e["versions"] != first["versions"] or e["git_commit"] != first["git_commit"]]
    if differs:
        print(f"warning: {', '.join(differs)} were made with other package versions or commit than {first['name']}", file=sys.stderr)
    walls = [e["evaluation"].get("wall_time_s") for e in entries]
    entry = {
        **{k: first[k] for k in ("schema_version", "env_id", "env", "suite", "policy", "trajectories", "versions", "git_commit")},
        **{k: first[k] for k in ("env_kwargs", "sweep") if first.get(k)},
        "name": check_name(name),
        "reference": all(r["policy"] == "mca" for r in runs),
        "runs": runs,
        "episodes": episodes,
        "aggregates": aggregates,
        "aggregation": aggregation,
        "evaluation": {
            "deterministic": True,
            "workers": None,
            "wall_time_s": None if any(w is None for w in walls) else round(math.fsum(walls), 3),
            "created_utc": utc_now(),
            "combined_from": [e["name"] for e in entries],
        },
    }
    return validate(entry)
