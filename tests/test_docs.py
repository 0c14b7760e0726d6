"""The README and docs/ against the code: numbers derived, not copied; every picture reproducible."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import mca_gym  # noqa: F401  (registers the environments)
from mca_gym.config import SensorConfig

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
GIF_LIMIT = 1.5e6
"""Bytes: a README GIF stays small."""


def _section(title: str) -> str:
    start = README.index(title)
    end = README.find("\n#", start + len(title))
    return README[start : end if end > 0 else None]


def test_readme_flat_observation_length_is_the_sum_of_its_table_and_the_code():
    section = _section("### Observation")
    sizes = {"K": SensorConfig().n_obstacles}
    total = 0
    for key, shape in re.findall(r"^\| `(\w+)` \| \(([^)]*)\) \|", section, flags=re.M):
        dims = [d.strip() for d in shape.split(",") if d.strip()]
        total += math.prod(sizes[d] if d in sizes else int(d) for d in dims)
    stated = int(re.search(r"one `Box` of length (\d+)", section).group(1))
    code = gym.make("MCAWaypoint-v0", observation_format="flat").observation_space.shape[0]
    assert total == stated == code


def test_readme_says_how_episodes_end_without_max_episode_steps():
    for env_id in ("MCAWaypoint-v0", "MCAWaypointDynamic-v0", "MCAWaypointOpen-v0", "MCAWaypointCorridor-v0"):
        assert gym.spec(env_id).max_episode_steps is None
    section = _section("## Environments")
    assert "`env.spec.max_episode_steps`\nis `None`" in section or "`env.spec.max_episode_steps` is `None`" in section
    # and what it says about the limit is what the env does: truncation after ceil(time_limit / T_s) steps
    env = gym.make("MCAWaypoint-v0", scenario={"start": [0, 0, 0], "waypoints": [[30, 0]], "time_limit": 1.05})
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = env.step([0.0, 0.0])
        steps += 1
        assert not terminated
    assert steps == math.ceil(1.05 / 0.1)


def test_readme_pictures_exist_and_gifs_are_small():
    paths = re.findall(r"!\[[^\]]*\]\((docs/[^)]+)\)", README)
    assert {"docs/waypoint.gif", "docs/dynamic.gif", "docs/corridor.gif", "docs/formation.gif"} <= set(paths)
    for rel in paths:
        path = ROOT / rel
        assert path.is_file(), rel
        if path.suffix == ".gif":
            assert path.stat().st_size <= GIF_LIMIT, rel


def test_one_command_makes_every_picture_in_docs(tmp_path):
    out = tmp_path / "docs"
    run = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "make_docs.py"), "--fast", "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    shipped = {p.name for p in (ROOT / "docs").iterdir() if p.suffix in (".png", ".gif", ".jpg", ".svg")}
    made = {p.name for p in out.iterdir()}
    assert shipped <= made, f"in docs/ but made by no script: {sorted(shipped - made)}"
    assert all((out / name).stat().st_size > 0 for name in made)


@pytest.mark.parametrize(
    "script", ["mca_figures.py", "formation_figure.py", "pelc_figures.py", "env_gifs.py", "make_docs.py", "dense_failures.py"]
)
def test_example_scripts_answer_help(script):
    run = subprocess.run([sys.executable, str(ROOT / "examples" / script), "--help"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "usage" in run.stdout
