"""Every picture in docs/, by one command: the example scripts, one after the other.

    python examples/make_docs.py [--out docs] [--fast]

Runs ``examples/mca_figures.py`` (Fig. 3 phase portraits, Fig. 12-like run),
``examples/formation_figure.py`` (Fig. 15-like run), ``examples/pelc_figures.py`` (Fig. 5-like
PELC shapes, Fig. 4-like global plan), ``examples/env_gifs.py`` (the README's
GIFs and the rendered frame) and ``examples/dense_failures.py`` (two failures of the MCA on the
dense tier), each in its own process, as a user would. ``--fast`` makes the
GIFs and the frame from a few steps at a small size, to check that the command works; the figures
are always made in full (they take seconds). Rerun it whenever the analytic policies change.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DENSE_FAILURES = (1_000_002, 1_000_023)
"""Validation layouts of MCAWaypointDense-v0 whose failures docs/dense_failure_1.png and _2.png
show (an obstacle behind a waypoint, a slow mover)."""


def commands(out: str, fast: bool) -> list[list[str]]:
    """The scripts to run, as argument lists for ``subprocess.run`` from the repository root."""
    py = sys.executable
    return [
        [py, os.path.join(HERE, "mca_figures.py"), "--out", out],
        [py, os.path.join(HERE, "formation_figure.py"), "--out", os.path.join(out, "formation_fig15.png")],
        [py, os.path.join(HERE, "pelc_figures.py"), "--out", out],
        [py, os.path.join(HERE, "env_gifs.py"), "--out", out, *(["--fast"] if fast else [])],
        [py, os.path.join(HERE, "dense_failures.py"), "--draw", ",".join(map(str, DENSE_FAILURES)), "--pictures", out],
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs", help="folder for the pictures")
    parser.add_argument("--fast", action="store_true", help="small GIFs from a few steps (a check that it runs)")
    args = parser.parse_args(argv)
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    for cmd in commands(out, args.fast):
        print(f"[make_docs] {os.path.relpath(cmd[1], ROOT)}", flush=True)
        subprocess.run(cmd, cwd=ROOT, env=env, check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
