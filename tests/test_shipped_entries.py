"""Every shipped leaderboard entry reproduces: its checkpoints (or the analytic reference),
replayed on the entry's first test seed, give exactly the stored numbers of that episode.

A learned entry without its checkpoint files in the repo fails here, as does one whose numbers
were produced by anything else than the evaluation script on the current code.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from mca_gym.leaderboard.paths import repo_root
from mca_gym.leaderboard.verify import verify_entry

ENTRIES = sorted((repo_root() / "leaderboards").glob("*/*.json"))

#: Policy specs that need an optional extra: (the extra, the module it installs). Their entries
#: are skipped, with the reason, where the module is missing (CI's first stage); the second
#: stage installs the extras and replays them.
NEEDS_EXTRA = {"classical:mpc": ("mpc", "casadi")}


def _missing_extra(entry: dict) -> str | None:
    """Why the entry cannot be replayed here (a missing extra), or None."""
    for run in entry["runs"]:
        extra, module = NEEDS_EXTRA.get(run.get("policy"), (None, None))
        if module is not None and importlib.util.find_spec(module) is None:
            return f"{run['policy']} needs {module}: pip install 'mca-gym[{extra}]'"
    return None


def test_the_repo_ships_entries_with_checkpoints():
    assert ENTRIES, "no leaderboard entries under leaderboards/"
    learned = [p for p in ENTRIES if any(run.get("checkpoint") for run in json.loads(p.read_text())["runs"])]
    assert learned, "no learned (checkpoint) entries shipped"


def test_an_entry_whose_extra_is_missing_is_skipped_with_the_reason(monkeypatch):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert _missing_extra({"runs": [{"policy": "classical:mpc"}]}) == "classical:mpc needs casadi: pip install 'mca-gym[mpc]'"
    assert _missing_extra({"runs": [{"policy": "mca"}, {"policy": "classical:dwa"}]}) is None


@pytest.mark.parametrize("path", ENTRIES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_shipped_entry_reproduces_its_first_episode(path: Path):
    entry = json.loads(path.read_text())
    missing = _missing_extra(entry)
    if missing:
        pytest.skip(missing)
    for run in entry["runs"]:
        ck = run.get("checkpoint")
        if ck:
            assert (repo_root() / ck["path"]).is_file(), f"checkpoint {ck['path']} is not in the repo"
    report = verify_entry(path, episodes=1, workers=1, progress=False)
    assert report.ok, report.differences[:5]
    assert not [n for n in report.notes if "changed since" in n or "differs" in n], report.notes
