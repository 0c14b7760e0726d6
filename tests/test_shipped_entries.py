"""Every shipped leaderboard entry reproduces: its checkpoints (or the analytic reference),
replayed on the entry's first test seed, give the stored numbers of that episode (discrete
outcomes exactly, the rest within :mod:`mca_gym.leaderboard.tolerance`), here and under a
second numerical path (numpy's SIMD dispatch held lower, torch's CPU kernels at default) in a
subprocess, so that a machine-dependent bit cannot pass on one CPU and fail on the next.

A learned entry without its checkpoint files in the repo fails here, as does one whose numbers
were produced by anything else than the evaluation script on the current code.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from mca_gym.leaderboard.numerics import kernels_in_use, numerical_paths
from mca_gym.leaderboard.paths import repo_root
from mca_gym.leaderboard.specs import missing_extra
from mca_gym.leaderboard.verify import verify_entry

ENTRIES = sorted((repo_root() / "leaderboards").glob("*/*.json"))

def test_the_repo_ships_entries_with_checkpoints():
    assert ENTRIES, "no leaderboard entries under leaderboards/"
    learned = [p for p in ENTRIES if any(run.get("checkpoint") for run in json.loads(p.read_text())["runs"])]
    assert learned, "no learned (checkpoint) entries shipped"


def test_an_entry_whose_extra_is_missing_is_skipped_with_the_reason(monkeypatch):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert missing_extra([{"policy": "classical:mpc"}]) == "classical:mpc needs casadi: pip install 'mca-gym[mpc]'"
    assert missing_extra([{"policy": "mca"}, {"policy": "classical:dwa"}]) is None


@pytest.mark.parametrize("path", ENTRIES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_shipped_entry_reproduces_its_first_episode(path: Path):
    entry = json.loads(path.read_text())
    missing = missing_extra(entry["runs"])
    if missing:
        pytest.skip(missing)
    for run in entry["runs"]:
        ck = run.get("checkpoint")
        if ck:
            assert (repo_root() / ck["path"]).is_file(), f"checkpoint {ck['path']} is not in the repo"
    report = verify_entry(path, episodes=1, workers=1, progress=False)
    assert report.ok, report.differences[:5]
    assert not [n for n in report.notes if "changed since" in n or "differs" in n], report.notes


def test_every_shipped_entry_reproduces_its_first_episode_under_a_second_numerical_path(tmp_path):
    """The same replay in a child whose numpy and torch run lower SIMD kernels than this process."""
    out = tmp_path / "lowered.json"
    cmd = [sys.executable, "-m", "mca_gym.leaderboard.numerics", "verify", "--path", "lowered", "--episodes", "1",
           "--json", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=repo_root(), check=False)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    result = json.loads(out.read_text())
    here, lowered = kernels_in_use(), numerical_paths()["lowered"]
    assert result["kernels"]["torch"] == "DEFAULT", result["kernels"]
    if "numpy-lowered" in numerical_paths():  # numpy has a lower level on this CPU: the child ran it
        assert result["kernels"]["numpy"] != here["numpy"], (result["kernels"], here)
        assert not set(result["kernels"]["numpy"]) & set(lowered.env["NPY_DISABLE_CPU_FEATURES"].split())
    statuses = {name: r["status"] for name, r in result["entries"].items()}
    assert len(statuses) == len(ENTRIES) and "failed" not in statuses.values(), statuses
    assert all(r["reason"].startswith("classical:mpc") for r in result["entries"].values() if r["status"] == "skipped")
