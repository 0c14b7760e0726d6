"""Command line of the leaderboard: ``mca-leaderboard`` / ``python -m mca_gym.leaderboard``.

Subcommands: ``evaluate``, ``render``, ``verify``, ``aggregate`` (see ``--help`` of each).
User errors end with one line on stderr and exit status 2; a ``verify`` that finds a
difference exits with 1.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from mca_gym.leaderboard.errors import LeaderboardError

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
    ev.add_argument("--out", default="leaderboards", metavar="DIR", help="leaderboard folder (default: ./leaderboards)")
    ev.add_argument("--name", default=None, help="entry name (default: derived from the spec)")
    ev.add_argument(
        "--training-info", default=None, metavar="JSON_FILE",
        help="training details to store: a JSON object (algorithm, total_timesteps, seed, wall_time_s...) or a list, one per run",
    )
    ev.add_argument("--no-progress", action="store_true", help="no progress bar (it shows only when stderr is a terminal)")

    rd = sub.add_parser("render", help="regenerate <DIR>/README.md and <DIR>/plots/")
    rd.add_argument("--out", default="leaderboards", metavar="DIR", help="leaderboard folder (default: ./leaderboards)")

    vf = sub.add_parser("verify", help="re-run an entry and check that every number reproduces exactly")
    vf.add_argument("entry", metavar="ENTRY", help="path of the entry JSON")
    vf.add_argument("--episodes", type=int, default=None, metavar="N", help="re-run only the first N seeds")
    vf.add_argument("--workers", type=int, default=None, metavar="W", help="worker processes (default: min(cpu count, 2))")
    _add_backend_flags(vf)
    vf.add_argument("--no-progress", action="store_true", help="no progress bar (it shows only when stderr is a terminal)")

    ag = sub.add_parser("aggregate", help="combine entries of one method (one per training seed) into one with R runs")
    ag.add_argument("entries", nargs="+", metavar="ENTRY", help="entry JSON files, same env and seeds")
    ag.add_argument("--name", required=True, help="name of the combined entry")
    ag.add_argument("--out", default="leaderboards", metavar="DIR", help="leaderboard folder (default: ./leaderboards)")
    return parser


def _add_backend_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--backend", choices=["process", "ray"], default="process",
        help="where episodes run: local processes (default) or Ray tasks; results are identical",
    )
    parser.add_argument(
        "--ray-address", default=None, metavar="ADDR",
        help="Ray cluster for --backend ray (auto, ray://host:10001); default: start a local Ray",
    )


def _evaluate(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.evaluation import evaluate, load_training_info

    training = None if args.training_info is None else load_training_info(args.training_info)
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
    )
    agg, ev = entry["aggregates"], entry["evaluation"]
    sr, cr = agg["success"]["mean"], agg["collision"]["mean"]
    print(
        f"wrote {path}: {entry['aggregation']['num_runs']} run(s) x {entry['suite']['num_episodes']} episodes, "
        f"success rate {sr:.3f}, collision rate {cr:.3f}, {ev['wall_time_s']:.1f} s "
        + (f"with {ev['workers']} worker(s)" if args.backend == "process" else "on Ray")
    )
    return 0


def _render(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.render import render

    print(f"wrote {render(args.out)}")
    return 0


def _verify(args: argparse.Namespace) -> int:
    from mca_gym.leaderboard.verify import verify_entry

    report = verify_entry(
        args.entry, episodes=args.episodes, workers=args.workers, progress=not args.no_progress,
        backend=args.backend, ray_address=args.ray_address,
    )
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    what = f"{report.runs} run(s) x {report.episodes} episode(s)"
    if report.ok:
        print(f"verified {report.entry}: all {report.numbers} numbers of {what} reproduce exactly")
        return 0
    print(f"verify failed for {report.entry}: {len(report.differences)} of {report.numbers} numbers differ ({what})", file=sys.stderr)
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


_COMMANDS = {"evaluate": _evaluate, "render": _render, "verify": _verify, "aggregate": _aggregate}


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
        return _COMMANDS[args.command](args)
    except LeaderboardError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; nothing written", file=sys.stderr)
        return 130
