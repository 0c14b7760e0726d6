"""Leaderboard entries: the versioned JSON schema, its checks and atomic file IO.

An entry is ``<out>/<env id>/<entry name>.json`` with these keys (``schema_version`` 1):

``schema_version``  1.
``name``            entry name (also the file name).
``env_id``          Gymnasium id of the env.
``env_kwargs``      optional: env constructor kwargs played on top of the id (a JSON object,
                    :mod:`mca_gym.leaderboard.env_kwargs`); absent for the nominal env.
``sweep``           optional: ``{name, value}`` of the sweep level the entry is
                    (:mod:`mca_gym.leaderboard.sweep`); absent otherwise.
``env``             env details: ``kind`` (runner), ``difficulty``, ``observation_format``,
                    ``control_period_s``, ``safety_margin_m``, ``wheelbase_m``.
``suite``           ``name``, ``seeds`` (the layout seeds played, in order), ``seeds_hash``
                    (:func:`mca_gym.scenarios.generator.seeds_hash` of ``seeds``), ``num_episodes``,
                    ``complete`` (all seeds of the suite were played).
``policy``          spec of the first run (see :mod:`mca_gym.leaderboard.specs`).
``reference``       true for the analytic reference (``mca``).
``runs``            one object per run (training seed): ``policy`` spec, ``import_path``
                    (what ``mca`` / ``module:factory`` resolved to, null for sb3), ``checkpoint``
                    (``algorithm``, ``path`` relative to the entry's root, see
                    :mod:`mca_gym.leaderboard.paths`, ``sha256``,
                    ``vecnormalize``: ``{path, sha256}`` or null) or null, ``training``
                    (user-given details: algorithm, timesteps, seed, wall time...) or null,
                    ``observation_format`` the policy read.
``episodes``        one object per (run, seed): ``run`` index, ``seed``, ``metrics``
                    (:func:`mca_gym.evaluation.metrics.episode_metrics`, NaN written as null).
``aggregates``      per metric: ``n``, ``mean``, ``mean_ci_low``, ``mean_ci_high``, ``iqm``,
                    ``iqm_ci_low``, ``iqm_ci_high`` (:func:`mca_gym.evaluation.aggregate.aggregate_metrics`).
``aggregation``     how: ``layout`` (runs x episodes), ``num_runs``, ``num_episodes``,
                    ``reps``, ``confidence``, ``bootstrap_seed``, ``method``.
``trajectories``    the first episodes' paths of run 0: ``run``, ``seed``, ``stride``,
                    ``paths`` ``{name: {x, y}}`` (m, every ``stride``-th row and the last),
                    ``layout`` (start, waypoints, obstacles ``[cx, cy, a, b, omega, vx, vy]``,
                    walls ``[x1, y1, x2, y2]``).
``evaluation``      ``deterministic``, ``workers``, ``wall_time_s``, ``created_utc``.
``versions``        python, mca_gym, gymnasium, numpy, pymunk, pettingzoo, torch,
                    stable_baselines3, sb3_contrib (null when absent).
``git_commit``      ``git rev-parse HEAD`` of the repository, or null.

Files are written atomically: the JSON is serialized first, written to a temporary file in
the same folder and moved into place with :func:`os.replace`; on any failure the temporary
file is removed, so an interrupted run leaves no entry and no partial file behind.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import importlib.metadata
import json
import os
import platform
import re
import secrets
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mca_gym
from mca_gym.evaluation.aggregate import DEFAULT_REPS, aggregate_metrics
from mca_gym.leaderboard.errors import LeaderboardError
from mca_gym.leaderboard.paths import repo_root

SCHEMA_VERSION = 1
REQUIRED_KEYS = (
    "schema_version", "name", "env_id", "env", "suite", "policy", "reference", "runs",
    "episodes", "aggregates", "aggregation", "trajectories", "evaluation", "versions", "git_commit",
)
CONFIDENCE = 0.95
BOOTSTRAP_SEED = 0
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+@=-]{0,99}$")
_VERSIONED = {
    "mca_gym": None, "gymnasium": "gymnasium", "numpy": "numpy", "pymunk": "pymunk",
    "pettingzoo": "pettingzoo", "torch": "torch", "stable_baselines3": "stable-baselines3",
    "sb3_contrib": "sb3-contrib",
}


# ------------------------------------------------------------------------- names and paths


def check_name(name: str) -> str:
    """An entry name: letters, digits and ``._+-@=``, starting with a letter or digit.

    ``@`` and ``=`` appear in the names of entries with env kwargs (``mca@lidar_noise_std=0.05``).
    """
    if not _NAME_RE.match(name):
        raise LeaderboardError(f"bad entry name {name!r}: use letters, digits and ._+-@= (at most 100)")
    return name


def safe_name(text: str) -> str:
    """``text`` made into a valid entry or file name."""
    out = re.sub(r"[^A-Za-z0-9._+-]+", "-", text).strip("-._+") or "entry"
    return out[:100]


def entry_path(out: str | os.PathLike[str], env_id: str, name: str) -> Path:
    """``<out>/<env id>/<name>.json``."""
    return Path(out) / safe_name(env_id) / f"{check_name(name)}.json"


# ------------------------------------------------------------------------- provenance


def package_versions() -> dict[str, str | None]:
    """Versions of python and of the packages the numbers depend on (None when absent)."""
    out: dict[str, str | None] = {"python": platform.python_version(), "mca_gym": mca_gym.__version__}
    for key, dist in _VERSIONED.items():
        if dist is None:
            continue
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            module = sys.modules.get(key)
            out[key] = getattr(module, "__version__", None) if module is not None else None
    return out


def git_commit() -> str | None:
    """``git rev-parse HEAD`` of the repository that holds mca_gym, or None."""
    try:
        proc = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=repo_root(), capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = proc.stdout.strip()
    return commit if proc.returncode == 0 and re.fullmatch(r"[0-9a-f]{40,64}", commit) else None


def utc_now() -> str:
    """Current UTC time, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


# ------------------------------------------------------------------------- aggregates


def runs_matrix(episodes: Sequence[Mapping[str, Any]], num_runs: int) -> list[list[dict[str, Any]]]:
    """Metric dicts of an entry's episodes as runs x episodes (suite order within a run)."""
    runs: list[list[dict[str, Any]]] = [[] for _ in range(num_runs)]
    for ep in episodes:
        runs[int(ep["run"])].append(ep["metrics"])
    return runs


def compute_aggregates(episodes: Sequence[Mapping[str, Any]], num_runs: int) -> tuple[dict, dict]:
    """(aggregates, aggregation) of an entry's episodes (see the module docstring)."""
    runs = runs_matrix(episodes, num_runs)
    summaries = aggregate_metrics(runs, reps=DEFAULT_REPS, confidence=CONFIDENCE, seed=BOOTSTRAP_SEED)
    aggregation = {
        "method": "mean and IQM (25% trimmed mean) with percentile CIs of the stratified bootstrap "
        "(rliable), NaN scores left out; mca_gym.evaluation.aggregate",
        "layout": "runs x episodes" if num_runs > 1 else "episodes (one run)",
        "num_runs": num_runs,
        "num_episodes": len(runs[0]) if runs else 0,
        "reps": DEFAULT_REPS,
        "confidence": CONFIDENCE,
        "bootstrap_seed": BOOTSTRAP_SEED,
    }
    return {name: s.to_dict() for name, s in summaries.items()}, aggregation


# ------------------------------------------------------------------------- IO


def dumps(data: Mapping[str, Any]) -> str:
    """Strict JSON (no NaN), indented, with a final newline."""
    return json.dumps(data, indent=1, allow_nan=False) + "\n"


def write_atomic(path: str | os.PathLike[str], content: str | bytes) -> Path:
    """Write ``content`` to ``path`` atomically (temporary file in the same folder + os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = content.encode() if isinstance(content, str) else content
    tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # mode under the umask, like open()
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def write_entry(path: str | os.PathLike[str], entry: Mapping[str, Any]) -> Path:
    """Check and write an entry atomically; returns its path."""
    validate(entry, str(path))
    return write_atomic(path, dumps(entry))


def validate(entry: Any, where: str = "entry") -> dict[str, Any]:
    """The entry if it has the keys of schema version 1; LeaderboardError otherwise."""
    if not isinstance(entry, dict):
        raise LeaderboardError(f"{where} is not a leaderboard entry (not a JSON object)")
    version = entry.get("schema_version")
    if version != SCHEMA_VERSION:
        raise LeaderboardError(f"{where} has schema_version {version!r}; this mca_gym reads {SCHEMA_VERSION}")
    missing = [k for k in REQUIRED_KEYS if k not in entry]
    if missing:
        raise LeaderboardError(f"{where} is not a leaderboard entry: missing {', '.join(missing)}")
    if not entry["runs"] or not entry["episodes"]:
        raise LeaderboardError(f"{where} has no runs or no episodes")
    return entry


#: Largest entry file read, bytes (the shipped ones are below 0.5 MiB).
MAX_ENTRY_BYTES = 64 * 2**20
#: Deepest nesting of arrays and objects read (the schema needs 6).
MAX_ENTRY_DEPTH = 32


class _StrictJSONError(ValueError):
    """A JSON text that is valid for Python's json module but not strict JSON."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        duplicated = sorted({k for k in keys if keys.count(k) > 1})
        raise _StrictJSONError(f"duplicate key {duplicated[0]!r} in one object")
    return dict(pairs)


def _no_constant(name: str) -> Any:
    raise _StrictJSONError(f"{name} is not a JSON number")


def _check_depth(text: str, where: str) -> None:
    """LeaderboardError when brackets outside strings nest deeper than :data:`MAX_ENTRY_DEPTH`."""
    depth = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > MAX_ENTRY_DEPTH:
                raise LeaderboardError(f"cannot read entry {where}: JSON nested too deeply (over {MAX_ENTRY_DEPTH} levels)")
        elif ch in "]}":
            depth -= 1


def read_entry(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load and check an entry file, as strict JSON and within size limits.

    Refused, with a :class:`LeaderboardError` naming the file: a file over
    :data:`MAX_ENTRY_BYTES` (checked before it is read), nesting deeper than
    :data:`MAX_ENTRY_DEPTH`, ``NaN`` / ``Infinity``, and duplicate keys in one object (which
    JSON parsers resolve differently, so that two readers could see two entries).
    """
    try:
        size = os.stat(path).st_size
        if size > MAX_ENTRY_BYTES:
            raise LeaderboardError(f"cannot read entry {path}: {size:,} bytes, over the limit of {MAX_ENTRY_BYTES:,}")
        with open(path, encoding="utf-8") as f:
            text = f.read(MAX_ENTRY_BYTES + 1)
        if len(text.encode("utf-8")) > MAX_ENTRY_BYTES:  # a file that grew, or a special file
            raise LeaderboardError(f"cannot read entry {path}: over the limit of {MAX_ENTRY_BYTES:,} bytes")
        _check_depth(text, str(path))
        data = json.loads(text, object_pairs_hook=_unique_keys, parse_constant=_no_constant)
    except FileNotFoundError:
        raise LeaderboardError(f"entry not found: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, _StrictJSONError) as exc:
        raise LeaderboardError(f"cannot read entry {path}: {exc}") from None
    except RecursionError:
        raise LeaderboardError(f"cannot read entry {path}: JSON nested too deeply") from None
    return validate(data, str(path))


def find_entries(out: str | os.PathLike[str]) -> list[Path]:
    """Entry files ``<out>/<env>/*.json``, sorted."""
    root = Path(out)
    return sorted(p for p in root.glob("*/*.json") if p.is_file() and not p.name.startswith("."))
