"""Command line of the leaderboard: ``mca-leaderboard`` / ``python -m mca_gym.leaderboard``.

Subcommands: ``evaluate``, ``sweep``, ``render``, ``verify``, ``aggregate`` (see ``--help`` of each).
User errors end with one line on stderr and exit status 2; a ``verify`` that finds a
difference exits with 1. Ctrl-C exits with 130 and SIGTERM with 143, both after stopping the
worker processes and writing nothing.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from mca_gym.leaderboard.errors import LeaderboardError, Terminated
from mca_gym.leaderboard.evaluation import DEFAULT_OUT

PROG = "mca-leaderboard"


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (no usage dump)."""

    def error(self, message: str):  # type: ignore[override]
        command = self.prog[len(PROG):].strip()
        self.exit(2, f"{PROG}: error: {command + ': ' if command else ''}{message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = _Parser(prog=PROG, description="Score policies on fixed seeded suites next to the analytic MCA reference.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    ev = sub.add_parser("evaluate", help="play a policy on a seed suite and write its entry")
    ev.add_argument("--env", required=True, help="env id, e.g. MCAWaypoint-v0")
    ev.add_argument(
        "--policy",
        required=True,
        action="append",
        metavar="SPEC",
        help="'mca', 'sb3:ALGO:PATH.zip' or 'module:factory'; repeat it for several runs (training seeds) of one method",
    )
    ev.add_argument("--suite", default="test", help="seed suite: test (default), validation or train")
    ev.add_argument("--episodes", type=int, default=None, metavar="N", help="play the first N seeds of the suite (default: all)")
    ev.add_argument("--workers", type=int, default=None, metavar="W", help="worker processes (default: min(cpu count, 2))")
    _add_backend_flags(ev)
    ev.add_argument(
        "--out", default=DEFAULT_OUT, metavar="DIR",
        help=f"leaderboard folder (default: ./{DEFAULT_OUT}, ignored by git; the shipped entries are in ./leaderboards)",
    )
    ev.add_argument("--name", default=None, help="entry name (default: derived from the spec)")
    ev.add_argument(
        "--force", action="store_true",
        help="replace an entry of another evaluation (policy, checkpoint, suite or seeds) at the destination",
    )
    ev.add_argument(
        "--training-info", default=None, metavar="JSON_FILE",
        help="training details to store: a JSON object (algorithm, total_timesteps, seed, wall_time_s...) or a list, one per run",
    )
    _add_env_kwargs_flag(ev)
    ev.add_argument("--no-progress", action="store_true", help="no progress bar (it shows only when stderr is a terminal)")

    sw = sub.add_parser("sweep", help="evaluate a policy at every level of a disturbance: one entry per level")
    sw.add_argument("--env", required=True, help="env id, e.g. MCAWaypoint-v0")
    sw.add_argument("--policy", required=True, action="append", metavar="SPEC", help="as for evaluate")
    sw.add_argument(
        "--disturbance", required=True, metavar="NAME=v1,v2,...",
        help="the setting and its levels: a disturbance key (lidar_noise_std=0,0.05,0.1) or a dotted path "
        "into the env kwargs (sensors.max_range=6,10)",
    )
    sw.add_argument("--suite", required=True, choices=["validation", "test"], help="seed suite")
    sw.add_argument("--episodes", type=int, default=None, metavar="N", help="play the first N seeds of the suite (default: all)")
    sw.add_argument("--workers", type=int, default=None, metavar="W", help="worker processes (default: min(cpu count, 2))")
    _add_backend_flags(sw)
    sw.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"leaderboard folder (default: ./{DEFAULT_OUT})")
    sw.add_argument("--name", default=None, help="base name of the entries (default: derived from the spec); each is NAME@SETTING=LEVEL")
    sw.add_argument("--force", action="store_true", help="replace entries of other evaluations at the destinations")
    _add_env_kwargs_flag(sw, "settings common to every level (the swept one is set on top)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar (it shows only when stderr is a terminal)")

    rd = sub.add_parser("render", help="regenerate <DIR>/README.md and <DIR>/plots/")
    rd.add_argument("--out", default="leaderboards", metavar="DIR", help="leaderboard folder (default: ./leaderboards)")

    vf = sub.add_parser("verify", help="re-run an entry and check that every number reproduces exactly")
    vf.add_argument("entry", metavar="ENTRY", help="path of the entry JSON")
    vf.add_argument(
        "--episodes", type=int, default=None, metavar="N",
        help="replay only the first N seeds of each run (the others are checked for consistency only)",
    )
    vf.add_argument("--workers", type=int, default=None, metavar="W", help="worker processes (default: min(cpu count, 2))")
    _add_backend_flags(vf)
    vf.add_argument("--no-progress", action="store_true", help="no progress bar (it shows only when stderr is a terminal)")

    ag = sub.add_parser("aggregate", help="combine entries of one method (one per training seed) into one with R runs")
    ag.add_argument("entries", nargs="+", metavar="ENTRY", help="entry JSON files, same env and seeds")
    ag.add_argument("--name", required=True, help="name of the combined entry")
    ag.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"leaderboard folder (default: ./{DEFAULT_OUT})")
    return parser


def _add_env_kwargs_flag(parser: argparse.ArgumentParser, what: str | None = None) -> None:
    parser.add_argument(
        "--env-kwargs", default=None, metavar="JSON",
        help=what or "env constructor kwargs, a JSON object, e.g. '{\"disturbances\": {\"lidar_noise_std\": 0.05}}'; "
        "stored in the entry, whose default name becomes NAME@SETTING=VALUE",
    )


def _add_backend_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--backend", choices=["process", "ray"], default="process",
        help="where episodes run: local processes (default) or Ray tasks; results are identical",
    )
    parser.add_argument(
        "--ray-address", default=None, metavar="ADDR",
        help="Ray cluster for --backend ray (auto, ray://host:10001); default: start a local Ray",
    )


def _display(path: Path) -> str:
    """``path`` relative to the current folder when it lies below it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _shipped_counterpart(env_id: str, destination: Path) -> tuple[Path, dict | None] | None:
    """(path, content) of the shipped entry named like ``destination``, read now (before it may be replaced)."""
    from mca_gym.leaderboard.paths import shipped_leaderboards

    folder = shipped_leaderboards()
    if folder is None:
        return None
    shipped = folder / destination.parent.name / destination.name
    if not shipped.is_file():
        return None
    try:
        return shipped, json.loads(shipped.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return shipped, None


def _evaluate(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.evaluation import entry_destination, evaluate, load_training_info
    from mca_gym.leaderboard.verify import compare_entries

    training = None if args.training_info is None else load_training_info(args.training_info)
    shipped = _shipped_counterpart(args.env, entry_destination(args.env, args.policy, args.out, args.name, args.env_kwargs))
    path, entry = evaluate(
        args.env,
        args.policy,
        suite=args.suite,
        episodes=args.episodes,
        workers=args.workers,
        out=args.out,
        name=args.name,
        training=training,
        progress=not args.no_progress,
        backend=args.backend,
        ray_address=args.ray_address,
        force=args.force,
        env_kwargs=args.env_kwargs,
    )
    agg, ev = entry["aggregates"], entry["evaluation"]
    sr, cr = agg["success"]["mean"], agg["collision"]["mean"]
    print(
        f"wrote {path}: {entry['aggregation']['num_runs']} run(s) x {entry['suite']['num_episodes']} episodes, "
        f"success rate {sr:.3f}, collision rate {cr:.3f}, {ev['wall_time_s']:.1f} s "
        + (f"with {ev['workers']} worker(s)" if args.backend == "process" else "on Ray")
    )
    if shipped is None:
        print(f"no shipped entry leaderboards/{path.parent.name}/{path.name} to compare with")
        return 0
    shipped_path, shipped_entry = shipped
    replaced = shipped_path.resolve() == path.resolve()
    label = f"{'the entry it replaced, ' if replaced else ''}the shipped entry {_display(shipped_path)}"
    if shipped_entry is None:
        print(f"not compared with {label}: it is not readable JSON")
        return 0
    for line in compare_entries(entry, shipped_entry, label):
        print(line)
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.sweep import run_sweep

    results = run_sweep(
        args.env, args.policy, args.disturbance, suite=args.suite, episodes=args.episodes, workers=args.workers,
        out=args.out, name=args.name, env_kwargs=args.env_kwargs, progress=not args.no_progress,
        backend=args.backend, ray_address=args.ray_address, force=args.force,
    )
    for path, entry in results:
        agg = entry["aggregates"]
        print(
            f"wrote {_display(path)}: {entry['sweep']['name']} = {entry['sweep']['value']}, "
            f"success rate {agg['success']['mean']:.3f}, collision rate {agg['collision']['mean']:.3f}, "
            f"{entry['evaluation']['wall_time_s']:.1f} s"
        )
    return 0


def _render(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.render import render

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise LeaderboardError(f"--out {out} is not a folder")
    try:
        readme = render(out)
    except OSError as exc:
        raise LeaderboardError(f"cannot write the tables under {out}: {exc.strerror or exc}") from None
    print(f"wrote {readme}")
    return 0


def _verify(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.tolerance import describe as describe_tolerance
    from mca_gym.leaderboard.verify import seed_ranges, verify_entry

    report = verify_entry(
        args.entry, episodes=args.episodes, workers=args.workers, progress=not args.no_progress,
        backend=args.backend, ray_address=args.ray_address,
    )
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    if not report.replayable:
        print(
            f"verify failed for {report.entry}: the entry is inconsistent ({len(report.differences)} problem(s)); "
            "no episode was replayed",
            file=sys.stderr,
        )
        for line in report.differences[:50]:
            print(f"  {line}", file=sys.stderr)
        return 1
    what = f"{report.runs} run(s) x {report.episodes} episode(s)"
    replayed = f"replayed seeds {seed_ranges(report.replayed)}"
    if report.sampled:
        rest = report.total_episodes - report.episodes
        scope = (
            f"{replayed} (the first {report.episodes} of {report.total_episodes} per run); the other {rest} episode(s) "
            "per run were NOT replayed, only checked for consistency (suite seeds, one episode per run and seed, "
            "aggregates recomputed from the stored metrics)"
        )
    else:
        scope = f"{replayed}: every episode of the entry"
    if report.ok:
        if report.inexact:
            how = (f"reproduce within the tolerance ({describe_tolerance()}; {report.inexact} differ in their last "
                   f"bits, largest relative deviation {report.largest_deviation:.2g})")
        else:
            how = "reproduce exactly"
        if report.rounded:
            how += f" ({report.rounded} trajectory points rounded to the neighbouring millimetre)"
        print(f"verified {report.entry}: all {report.numbers} numbers of {what} {how}; "
              "the entry is consistent with its suite, env, policy and aggregates")
        print(scope)
        return 0
    print(f"verify failed for {report.entry}: {len(report.differences)} of {report.numbers} numbers differ beyond the "
          f"tolerance ({describe_tolerance()}; {what})", file=sys.stderr)
    print(scope, file=sys.stderr)
    for line in report.differences[:50]:
        print(f"  {line}", file=sys.stderr)
    if len(report.differences) > 50:
        print(f"  ... and {len(report.differences) - 50} more", file=sys.stderr)
    return 1


def _aggregate(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.entry import entry_path, read_entry, write_entry
    from mca_gym.leaderboard.evaluation import combine_entries

    entry = combine_entries([read_entry(p) for p in args.entries], args.name)
    path = entry_path(args.out, entry["env_id"], entry["name"])
    try:
        write_entry(path, entry)
    except OSError as exc:
        raise LeaderboardError(f"cannot write entry {path}: {exc}") from None
    print(f"wrote {path}: {entry['aggregation']['num_runs']} runs x {entry['aggregation']['num_episodes']} episodes")
    return 0


_COMMANDS = {"evaluate": _evaluate, "sweep": _sweep, "render": _render, "verify": _verify, "aggregate": _aggregate}


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(signum)


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """While inside, SIGTERM raises :class:`Terminated` (main thread only; elsewhere a no-op)."""
    try:
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 1 verify mismatch, 2 user error)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a one-line usage error
        return exc.code if isinstance(exc.code, int) else 2
    if os.getcwd() not in sys.path:  # so that module:factory finds modules of the working folder
        sys.path.append(os.getcwd())
    try:
        with _sigterm_raises():
            return _COMMANDS[args.command](args)
    except LeaderboardError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; nothing written", file=sys.stderr)
        return 130
    except Terminated:
        print(f"{PROG}: terminated (SIGTERM); nothing written", file=sys.stderr)
        return 143
