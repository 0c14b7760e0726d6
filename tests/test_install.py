"""The install: a light default (no Ray), exact pins for every fresh setup, the extras' tests in CI."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([A-Za-z0-9.+!-]+)$")


def _name(requirement: str) -> str:
    """The normalized project name of a requirement string ("ray[rllib]>=2.50" -> "ray")."""
    return re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9._-]+", requirement).group(0)).lower()


def _project() -> dict:
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["project"]


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            match = PIN.match(line.strip())
            assert match, f"constraints.txt: not an exact pin: {line!r}"
            pins[_name(match.group(1))] = match.group(2)
    return pins


def _closure(extra: str, extras: dict[str, list[str]]) -> set[str]:
    """Every requirement name an extra pulls, through its self-references (mca-gym[rl])."""
    names: set[str] = set()
    for req in extras[extra]:
        if _name(req) == "mca-gym":
            for inner in re.search(r"\[(.*)\]", req).group(1).split(","):
                names |= _closure(inner.strip(), extras)
        else:
            names.add(_name(req))
    return names


def test_the_default_setup_installs_no_ray():
    extras = _project()["optional-dependencies"]
    assert "ray" not in _closure("dev", extras) and "moviepy" not in _closure("dev", extras)
    assert "ray" in _closure("ray", extras)
    assert "moviepy" in _closure("video", extras)  # what gymnasium's RecordVideo needs


def test_constraints_pin_every_package_of_every_extra():
    project, pins = _project(), _pins()
    wanted = {_name(r) for r in project["dependencies"]}
    for extra in project["optional-dependencies"]:
        wanted |= _closure(extra, project["optional-dependencies"])
    wanted -= {"torch"}  # setup.sh installs it first from MCA_TORCH_SPEC (torch==2.13.0 by default)
    assert wanted <= set(pins), f"not pinned: {sorted(wanted - set(pins))}"
    assert "torch" not in pins and "mca-gym" not in pins


def test_every_shipped_entry_was_made_at_the_pinned_versions():
    """RLlib requires one exact gymnasium; with the same pin everywhere, no extra moves it, and
    every shipped entry (made on the default setup) records the pinned versions."""
    import json

    pins = _pins()
    entries = sorted((ROOT / "leaderboards").glob("*/*.json"))
    assert len(entries) >= 6
    for path in entries:
        versions = json.loads(path.read_text(encoding="utf-8"))["versions"]
        for package in ("gymnasium", "numpy", "pymunk", "pettingzoo", "stable_baselines3"):
            assert versions[package] == pins[_name(package)], (path.name, package)


def test_setup_installs_with_the_constraints_and_ci_runs_the_extras_tests():
    setup = (ROOT / "scripts" / "setup.sh").read_text(encoding="utf-8")
    assert "pip install -qq -c constraints.txt" in setup
    assert "torch==2.13.0" in setup
    ci = [line for line in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines() if not line.startswith("#")]
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    test_command = "bash scripts/setup.sh && .venv/bin/python -m pytest -q"
    assert test_command in readme and test_command in ci
    after = ci[ci.index(test_command) + 1 :]
    installs = [re.search(r"MCA_EXTRAS=(\S+) bash scripts/setup.sh", line) for line in after]
    extras = {name for m in installs if m for name in m.group(1).split(",")}
    assert {"ray", "video", "fast", "mpc"} <= extras, extras
    runs = " ".join(line for line in after if "pytest" in line)
    for test_file in ("tests/test_ray.py", "tests/test_video.py", "tests/test_mpc.py", "tests/test_shipped_entries.py"):
        assert test_file in runs, test_file
