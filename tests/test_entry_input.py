"""Entries from strangers: files that are too large, too deep, not strict JSON, of wrong types in
any field, or whose checkpoint path leaves the entry's folder, are each refused by ``verify`` with
one line naming the file or field, exit status 2, nothing written (issue 36, item 3)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from mca_gym.leaderboard.entry import MAX_ENTRY_BYTES, MAX_ENTRY_DEPTH
from mca_gym.leaderboard.paths import repo_root
from tests.test_leaderboard import run_main

ENV = "MCAWaypoint-v0"
BASE = repo_root() / "leaderboards" / ENV / "ppo.json"  # a learned entry: it names checkpoints


def _tree_digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module", autouse=True)
def leaderboards_untouched():
    before = _tree_digest(repo_root() / "leaderboards")
    yield
    assert _tree_digest(repo_root() / "leaderboards") == before, "a refused entry changed leaderboards/"


def _write(tmp_path: Path, content: bytes | str) -> Path:
    path = tmp_path / "lb" / ENV / "ppo.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(content.encode() if isinstance(content, str) else content)
    return path


def _refused(path: Path, capsys, *needles: str) -> str:
    code, out, err = run_main(["verify", path, "--workers", "1", "--no-progress"], capsys)
    assert code == 2, (code, out, err[-2000:])
    assert err.startswith("mca-leaderboard: error:") and err.count("\n") == 1 and "Traceback" not in err, err[-2000:]
    for needle in needles:
        assert needle in err, err
    return err


def test_an_entry_of_1_gb_is_refused_before_it_is_read(tmp_path, capsys):
    path = _write(tmp_path, b"")
    with open(path, "r+b") as f:
        f.truncate(2**30)  # sparse: 1 GB on paper, nothing on disk
    _refused(path, capsys, str(path), "1,073,741,824 bytes", f"{MAX_ENTRY_BYTES:,}")


def test_an_entry_nested_1e5_deep_is_refused(tmp_path, capsys):
    _refused(_write(tmp_path, "[" * 100_000 + "]" * 100_000), capsys, str(tmp_path), f"nested too deeply (over {MAX_ENTRY_DEPTH} levels)")


def test_brackets_inside_strings_do_not_count_as_nesting(tmp_path, capsys):
    entry = json.loads(BASE.read_text())
    entry["name"] = "[" * 100  # a valid JSON string, an invalid name
    _refused(_write(tmp_path, json.dumps(entry)), capsys, "name")


@pytest.mark.parametrize("constant", ["NaN", "Infinity", "-Infinity"])
def test_nan_and_infinity_are_not_json(constant, tmp_path, capsys):
    text = BASE.read_text().replace('"success": 1.0', f'"success": {constant}', 1)
    assert constant in text
    _refused(_write(tmp_path, text), capsys, f"{constant} is not a JSON number")


def test_duplicate_keys_are_refused(tmp_path, capsys):
    text = BASE.read_text().replace("{", '{\n "name": "someone-else",', 1)
    _refused(_write(tmp_path, text), capsys, "duplicate key 'name'")


def _wrong(value):
    """A value of another JSON type than ``value``."""
    if isinstance(value, bool):
        return "yes"
    if isinstance(value, (int, float)):
        return "1"
    if isinstance(value, str):
        return 5
    if isinstance(value, list):
        return {"0": value[:1]}
    if isinstance(value, dict):
        return ["not", "an", "object"]
    return 5  # null


ENTRY = json.loads(BASE.read_text())
FIELDS = sorted(ENTRY) + [f"suite.{k}" for k in sorted(ENTRY["suite"])] + [f"runs[0].{k}" for k in sorted(ENTRY["runs"][0])]


@pytest.mark.parametrize("field", FIELDS)
def test_a_wrong_type_in_any_field_is_one_error_naming_it(field, tmp_path, capsys):
    entry = json.loads(BASE.read_text())
    if "." in field:
        head, key = field.split(".")
        target = entry["runs"][0] if head == "runs[0]" else entry[head]
    else:
        target, key = entry, field
    target[key] = _wrong(target[key])
    err = _refused(_write(tmp_path, json.dumps(entry)), capsys)
    assert field.split(".")[-1] in err or field in err, err


@pytest.mark.parametrize("where", ["parent", "absolute", "symlink"])
def test_a_checkpoint_path_that_leaves_the_entry_folder_is_refused(where, tmp_path, capsys):
    outside = tmp_path / "outside" / "model.zip"
    outside.parent.mkdir()
    outside.write_bytes((repo_root() / ENTRY["runs"][0]["checkpoint"]["path"]).read_bytes())
    root = tmp_path / "root"
    (root / ".git").mkdir(parents=True)  # the entry's root: a checkout
    if where == "parent":
        stored = "../outside/model.zip"
    elif where == "absolute":
        stored = str(outside)
    else:
        (root / "link").symlink_to(outside.parent, target_is_directory=True)
        stored = "link/model.zip"
    entry = json.loads(BASE.read_text())
    for run in entry["runs"]:
        run["policy"] = f"sb3:PPO:{stored}"
    path = root / "lb" / ENV / "ppo.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(entry))
    _refused(path, capsys, "outside")
    assert sorted(os.listdir(outside.parent)) == ["model.zip"]
