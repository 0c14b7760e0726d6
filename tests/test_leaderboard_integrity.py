"""The leaderboard cannot be fooled: tampered and malformed entries, destinations, signals,
a clean checkout after the main job, and portable checkpoint paths (issue 12, items 1-6).

The policies below are importable as ``tests.test_leaderboard_integrity:NAME``, also from the
worker processes and from a command line started in a subprocess.
"""

from __future__ import annotations

import copy
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mca_gym.scenarios.generator import SUITES, seeds_hash
from mca_gym.leaderboard import cli, paths
from mca_gym.leaderboard.entry import compute_aggregates
from mca_gym.leaderboard.evaluation import evaluate
from mca_gym.leaderboard.paths import repo_root
from mca_gym.leaderboard.verify import verify_entry
from tests.test_leaderboard import GoalSeeker, files_under, run_main

ENV = "MCAWaypoint-v0"
HERE = "tests.test_leaderboard_integrity"
PID_DIR = "MCA_TEST_PID_DIR"


# ----------------------------------------------------------------------------- test policies


def make_policy(env):
    """Factory with the generic name ``make_policy`` (its entry is called make_policy)."""
    return GoalSeeker(env)


class Other:
    @staticmethod
    def make_policy(env):
        """Another policy whose default entry name is also ``make_policy``."""
        return _Straight()


class _Straight:
    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return np.zeros(2, dtype=np.float32), state


class _Sleeper(_Straight):
    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        time.sleep(0.02)
        return super().predict(obs, state, episode_start, deterministic)


def sleeper(env):
    """A slow policy that leaves its process id in $MCA_TEST_PID_DIR when built."""
    folder = os.environ.get(PID_DIR)
    if folder:
        Path(folder, str(os.getpid())).touch()
    return _Sleeper()


# ----------------------------------------------------------------------------- helpers


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """A GoalSeeker entry on the first 3 test seeds: (its path, its content)."""
    out = tmp_path_factory.mktemp("integrity")
    path, entry = evaluate(ENV, f"{HERE}:make_policy", episodes=3, workers=1, out=out, progress=False)
    return path, entry


def tampered(fresh, tmp_path, change) -> Path:
    """A copy of the fresh entry changed by ``change(entry)``, written beside a copy of its folder layout."""
    path, entry = fresh
    data = copy.deepcopy(entry)
    change(data)
    out = tmp_path / "lb" / ENV / path.name
    out.parent.mkdir(parents=True)
    out.write_text(json.dumps(data))
    return out


def recompute_aggregates(entry) -> None:
    """What a careful forger does: aggregates recomputed with the project's own function."""
    entry["aggregates"], entry["aggregation"] = compute_aggregates(entry["episodes"], len(entry["runs"]))


def verify(path, capsys, *extra):
    return run_main(["verify", path, "--workers", "1", "--no-progress", *extra], capsys)


# ----------------------------------------------------------------------------- 1. tampering


def test_the_fresh_entry_verifies_and_says_it_replayed_everything(fresh, capsys):
    code, out, err = verify(fresh[0], capsys)
    assert code == 0, err
    assert "reproduce exactly" in out and "replayed seeds 2000000-2000002: every episode" in out
    assert "within the tolerance" not in out  # the same machine, the same bits


def test_sampled_verify_names_the_replayed_episodes_and_what_was_only_checked(fresh, capsys):
    code, out, err = verify(fresh[0], capsys, "--episodes", "2")
    assert code == 0, err
    assert "replayed seeds 2000000-2000001 (the first 2 of 3 per run)" in out
    assert "the other 1 episode(s) per run were NOT replayed, only checked for consistency" in out
    report = verify_entry(fresh[0], episodes=2, workers=1, progress=False)
    assert report.ok and report.sampled and report.replayed == [2_000_000, 2_000_001]


def _extra_episode(e):
    e["episodes"].append({**copy.deepcopy(e["episodes"][0]), "seed": 2_000_003})
    recompute_aggregates(e)


def _duplicated_episode(e):
    e["episodes"].append(copy.deepcopy(e["episodes"][1]))
    recompute_aggregates(e)


def _last_removed(e):
    e["episodes"].pop()
    e["suite"]["seeds"].pop()
    e["suite"]["seeds_hash"] = seeds_hash(e["suite"]["seeds"])
    recompute_aggregates(e)


def _set(*keys, value):
    def change(e):
        target = e
        for k in keys[:-1]:
            target = target[k]
        target[keys[-1]] = value

    return change


def _scaled_metric(metric, factor, episode=0):
    def change(e):
        e["episodes"][episode]["metrics"][metric] *= factor
        recompute_aggregates(e)

    return change


def _success_flipped(e):
    m = e["episodes"][0]["metrics"]
    m["success"] = 1.0 - m["success"]
    recompute_aggregates(e)


def _episode_shortened(e):  # the last step cut off, its duration with it
    m = e["episodes"][2]["metrics"]
    m["num_steps"] -= 1.0
    m["duration_s"] = round(m["duration_s"] - 0.1, 10)
    recompute_aggregates(e)


def _trajectory_shortened(e):
    path = e["trajectories"][0]["paths"]["ego"]
    path["x"].pop()
    path["y"].pop()


def _trajectory_moved(e):  # 2 mm: more than one step of the stored rounding (1 mm)
    e["trajectories"][0]["paths"]["ego"]["x"][5] += 0.002


TAMPERINGS = {
    "a continuous metric moved by a relative 1e-6, aggregates recomputed": (
        _scaled_metric("path_length_m", 1 + 1e-6), "metric 'path_length_m'"),
    "success flag flipped, aggregates recomputed": (_success_flipped, "metric 'success'"),
    "episode shortened by a step, aggregates recomputed": (_episode_shortened, "metric 'num_steps'"),
    "trajectory shortened": (_trajectory_shortened, "trajectory ego.x has"),
    "trajectory point moved by 2 mm": (_trajectory_moved, "trajectory ego.x[5]"),
    "extra episode, aggregates recomputed": (_extra_episode, "episodes: not in the suite"),
    "duplicated episode, aggregates recomputed": (_duplicated_episode, "episodes: duplicated"),
    "suite.num_episodes changed": (_set("suite", "num_episodes", value=2), "suite.seeds"),
    "suite.complete flipped": (_set("suite", "complete", value=True), "suite.complete"),
    "env.difficulty changed": (_set("env", "difficulty", value="open"), "env.difficulty"),
    "top-level policy changed": (_set("policy", value="mca"), "policy is 'mca'"),
    "reference flipped": (_set("reference", value=True), "reference is True"),
    "last episode and seed removed, hash and aggregates recomputed": (_last_removed, "suite.seeds"),
    "suite renamed": (_set("suite", "name", value="validation"), "suite.seeds"),
    "run import path changed": (_set("runs", 0, "import_path", value="x:y"), "runs[0].import_path"),
    "nondeterministic evaluation": (_set("evaluation", "deterministic", value=False), "evaluation.deterministic"),
}


@pytest.mark.parametrize("case", sorted(TAMPERINGS))
def test_a_tampered_entry_fails_verify_with_the_field_named(case, fresh, tmp_path, capsys):
    change, expected = TAMPERINGS[case]
    path = tampered(fresh, tmp_path, change)
    code, out, err = verify(path, capsys)
    assert code == 1, (out, err)
    assert "verify failed" in err and expected in err, err
    assert "Traceback" not in err


def _last_bits_moved(e):
    """What another CPU's SIMD kernels do: continuous metrics moved by a few ulps, discrete ones kept."""
    for ep in e["episodes"]:
        m = ep["metrics"]
        m["target_line_distance_rms_m"] *= 1 + 4e-16
        m["lateral_jerk_rms_m_s3"] *= 1 - 2.2e-16
    recompute_aggregates(e)


def test_an_entry_whose_continuous_metrics_moved_in_their_last_bits_verifies_within_the_tolerance(fresh, tmp_path, capsys):
    code, out, err = verify(tampered(fresh, tmp_path, _last_bits_moved), capsys)
    assert code == 0, err
    assert "reproduce within the tolerance (relative 1e-09, absolute 1e-12; discrete outcomes exact; 6 differ" in out, out
    assert re.search(r"largest relative deviation [1-9](\.\d)?e-16\)", out), out


def test_a_recomputed_seeds_hash_is_checked_against_the_suite_definition(fresh, tmp_path, capsys):
    def forge(e):  # seeds of another suite with their own (correct) hash
        e["suite"]["seeds"] = list(SUITES["validation"][:3])
        e["suite"]["seeds_hash"] = seeds_hash(e["suite"]["seeds"])

    code, _, err = verify(tampered(fresh, tmp_path, forge), capsys)
    assert code == 1 and "suite.seeds" in err


# ----------------------------------------------------------------------------- 2. malformed


MALFORMED = {
    "run index out of range": (_set("episodes", 0, "run", value=5), "episodes[0].run"),
    "seed not an integer": (_set("episodes", 0, "seed", value="abc"), "episodes[0].seed"),
    "seed a float": (_set("episodes", 1, "seed", value=2_000_001.0), "episodes[1].seed"),
    "episodes not a list": (_set("episodes", value={}), "episodes"),
    "episode not an object": (_set("episodes", 2, value=3), "episodes[2]"),
    "metric not a number": (_set("episodes", 0, "metrics", "success", value="yes"), "episodes[0].metrics.success"),
    "num_episodes a string": (_set("suite", "num_episodes", value="3"), "suite.num_episodes"),
    "seeds missing": (lambda e: e["suite"].pop("seeds"), "suite.seeds"),
    "complete not a bool": (_set("suite", "complete", value=1), "suite.complete"),
    "runs an object": (_set("runs", value={"policy": "mca"}), "runs"),
    "run policy not a string": (_set("runs", 0, "policy", value=5), "runs[0].policy"),
    "trajectory point not a number": (_set("trajectories", 0, "paths", "ego", "x", value=["a"]), "trajectories[0].paths.ego.x[0]"),
    "aggregate not a number": (_set("aggregates", "success", "mean", value=[1]), "aggregates.success.mean"),
    "unknown suite": (_set("suite", "name", value="nope"), "suite.name"),
    "env not an object": (_set("env", value="waypoint"), "env"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_entry_is_one_line_exit_2_naming_the_field(case, fresh, tmp_path, capsys):
    change, field = MALFORMED[case]
    code, _, err = verify(tampered(fresh, tmp_path, change), capsys)
    assert code == 2, err
    assert err.startswith("mca-leaderboard: error:") and err.count("\n") == 1 and "Traceback" not in err, err
    assert field in err, err


def test_unreadable_entries_are_one_line_exit_2(tmp_path, capsys):
    for name, text, expected in (("deep.json", "[" * 100_000, "nested too deeply"),
                                 ("latin.json", b"{\"name\": \"\xe9\"}", "cannot read entry")):
        path = tmp_path / name
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        code, _, err = verify(path, capsys)
        assert code == 2 and err.count("\n") == 1 and expected in err and name in err, err


# ----------------------------------------------------------------------------- 3. destinations


def test_render_into_a_regular_file_is_one_line_exit_2(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("keep me")
    code, _, err = run_main(["render", "--out", target], capsys)
    assert code == 2 and err.count("\n") == 1 and "is not a folder" in err, err
    assert target.read_text() == "keep me"


@pytest.mark.parametrize("where", ["out is a file", "entry path is a folder"])
def test_evaluate_checks_its_destination_before_playing(where, tmp_path, capsys):
    # the policy's predict raises: had any step been played, that error would come first
    out = tmp_path / "out"
    if where == "out is a file":
        out.write_text("keep me")
    else:
        (out / ENV / "raises.json").mkdir(parents=True)
    code, _, err = run_main(["evaluate", "--env", ENV, "--policy", "tests.test_leaderboard:raises", "--episodes", "1",
                             "--workers", "1", "--out", out, "--no-progress"], capsys)
    assert code == 2 and err.count("\n") == 1 and "cannot write entry" in err, err
    assert "ZeroDivisionError" not in err


# ----------------------------------------------------------------------------- 4. signals


def _group_alive(pgid: int) -> list[int]:
    """Processes (not zombies) of process group ``pgid``, from /proc."""
    alive = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            stat = Path("/proc", name, "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[2]) == pgid and fields[0] != "Z":
            alive.append(int(name))
    return alive


def _wait_until(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


def _start_pool_run(tmp_path: Path) -> tuple[subprocess.Popen, Path, Path]:
    """``evaluate --workers 2`` of a slow policy in its own session; returns once both workers play."""
    pids, out = tmp_path / "pids", tmp_path / "lb"
    pids.mkdir()
    env = {**os.environ, PID_DIR: str(pids), "PYTHONPATH": str(repo_root())}
    proc = subprocess.Popen(
        [sys.executable, "-m", "mca_gym.leaderboard", "evaluate", "--env", ENV, "--policy", f"{HERE}:sleeper",
         "--episodes", "4", "--workers", "2", "--out", str(out), "--no-progress"],
        cwd=repo_root(), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )

    def workers_playing() -> bool:
        return len({p.name for p in pids.iterdir()} - {str(proc.pid)}) >= 2 or proc.poll() is not None

    assert _wait_until(workers_playing, 120) and proc.poll() is None, "the workers did not start"
    return proc, out, pids


def _kill_group(pgid: int) -> None:
    for pid in _group_alive(pgid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_sigterm_ends_the_pool_and_writes_nothing(tmp_path):
    proc, out, _ = _start_pool_run(tmp_path)
    try:
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 143 and "terminated" in err and "Traceback" not in err, err
        assert files_under(out) == []
        # workers, forkserver and resource tracker are all gone
        assert _wait_until(lambda: not _group_alive(proc.pid), 30), _group_alive(proc.pid)
    finally:
        _kill_group(proc.pid)
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_workers_exit_by_themselves_when_the_parent_is_killed(tmp_path):
    proc, out, _ = _start_pool_run(tmp_path)
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
        assert _wait_until(lambda: not _group_alive(proc.pid), 30), _group_alive(proc.pid)
        assert files_under(out) == []
    finally:
        _kill_group(proc.pid)


# ----------------------------------------------------------------------------- 5. clean checkout


def test_evaluate_writes_under_the_ignored_runs_folder_by_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_main(["evaluate", "--env", ENV, "--policy", f"{HERE}:make_policy", "--episodes", "1",
                               "--workers", "1", "--no-progress"], capsys)
    assert code == 0, err
    assert (tmp_path / "runs" / "leaderboard" / ENV / "make_policy.json").is_file()
    assert "no shipped entry leaderboards/MCAWaypoint-v0/make_policy.json" in out
    proc = subprocess.run(["git", "check-ignore", "-q", f"runs/leaderboard/{ENV}/mca.json"], cwd=repo_root())
    assert proc.returncode == 0, "the default --out is not ignored by git"


def test_readme_main_command_writes_nothing_tracked():
    readme = (repo_root() / "README.md").read_text()
    main = next(line for line in readme.splitlines() if line.startswith("bash scripts/setup.sh && .venv/bin/mca-leaderboard"))
    assert "--out" not in main and "evaluate --env MCAWaypoint-v0 --policy mca --suite test" in main


def _shipped(tmp_path, monkeypatch, entry, change=None) -> Path:
    """A shipped leaderboards/ folder holding ``entry`` (changed by ``change``), used by the command line."""
    shipped = tmp_path / "checkout" / "leaderboards"
    data = copy.deepcopy(entry)
    if change is not None:
        change(data)
    (shipped / ENV).mkdir(parents=True)
    (shipped / ENV / f"{data['name']}.json").write_text(json.dumps(data))
    monkeypatch.setattr(paths, "shipped_leaderboards", lambda: shipped)
    return shipped


def _evaluate_fresh_again(tmp_path, capsys, *extra):
    return run_main(["evaluate", "--env", ENV, "--policy", f"{HERE}:make_policy", "--episodes", "3", "--workers", "1",
                     "--out", tmp_path / "mine", "--no-progress", *extra], capsys)


def test_evaluate_says_it_matches_the_shipped_entry(fresh, tmp_path, monkeypatch, capsys):
    _shipped(tmp_path, monkeypatch, fresh[1])
    code, out, err = _evaluate_fresh_again(tmp_path, capsys)
    assert code == 0, err
    shipped = tmp_path / "checkout" / "leaderboards" / ENV / "make_policy.json"
    assert out.rstrip().endswith(
        f"matches the shipped entry {shipped} (3 episodes, within relative 1e-09, absolute 1e-12; discrete outcomes exact): "
        "every metric value identical, bit for bit"), out


def test_evaluate_on_another_cpu_says_it_matches_the_shipped_entry_within_the_tolerance(fresh, tmp_path, monkeypatch, capsys):
    _shipped(tmp_path, monkeypatch, fresh[1], _last_bits_moved)
    code, out, err = _evaluate_fresh_again(tmp_path, capsys)
    assert code == 0, err
    last = out.rstrip().splitlines()[-1]
    assert last.startswith("matches the shipped entry") and "(3 episodes, within relative 1e-09, absolute 1e-12; discrete" in last
    assert re.search(r": 6 of 75 metric values differ in their last bits, largest relative deviation [1-9](\.\d)?e-16$", last), last


def test_evaluate_names_the_episodes_and_metrics_that_differ_beyond_the_tolerance(fresh, tmp_path, monkeypatch, capsys):
    _shipped(tmp_path, monkeypatch, fresh[1], _success_flipped)
    code, out, err = _evaluate_fresh_again(tmp_path, capsys)
    assert code == 0, err
    assert "differs from the shipped entry" in out and "1 of 3 common episodes differ beyond the tolerance" in out, out
    success = fresh[1]["episodes"][0]["metrics"]["success"]
    assert f"  run 0, seed 2000000: success {1.0 - success!r} -> {success!r}" in out, out


def test_evaluate_prints_how_it_differs_from_the_shipped_entry_and_still_succeeds(fresh, tmp_path, monkeypatch, capsys):
    def retuned(e):  # the shipped entry was made before a controller change
        e["episodes"][1]["metrics"]["steering_rate_rms_rad_s"] *= 1.5
        recompute_aggregates(e)

    _shipped(tmp_path, monkeypatch, fresh[1], retuned)
    code, out, err = _evaluate_fresh_again(tmp_path, capsys)
    assert code == 0, err
    assert "differs from the shipped entry" in out and "1 of 3 common episodes differ" in out
    assert "steering_rate_rms_rad_s: mean" in out and "(shipped" in out


def test_evaluate_on_part_of_the_suite_compares_the_episodes_played(fresh, tmp_path, monkeypatch, capsys):
    _shipped(tmp_path, monkeypatch, fresh[1])
    code, out, err = run_main(["evaluate", "--env", ENV, "--policy", f"{HERE}:make_policy", "--episodes", "1",
                               "--workers", "1", "--out", tmp_path / "mine", "--no-progress"], capsys)
    assert code == 0, err
    assert "matches the shipped entry" in out and "(the 1 seeds played, 1 episodes; it holds 3" in out, out


def test_another_evaluation_under_the_same_name_is_refused_without_force(tmp_path, capsys):
    base = ["evaluate", "--env", ENV, "--episodes", "1", "--workers", "1", "--out", tmp_path, "--no-progress"]
    target = tmp_path / ENV / "make_policy.json"
    assert run_main([*base, "--policy", f"{HERE}:make_policy"], capsys)[0] == 0
    assert run_main([*base, "--policy", f"{HERE}:make_policy"], capsys)[0] == 0  # a re-run replaces its own entry
    first = target.read_text()
    code, _, err = run_main([*base, "--policy", f"{HERE}:Other.make_policy"], capsys)  # generic name, other policy
    assert code == 2 and "holds the entry of another evaluation" in err and "--force" in err, err
    assert target.read_text() == first
    code, _, err = run_main([*base[:4], "2", *base[5:], "--policy", f"{HERE}:make_policy"], capsys)  # other seeds
    assert code == 2 and "seeds" in err, err
    code, _, err = run_main([*base, "--policy", f"{HERE}:Other.make_policy", "--force"], capsys)
    assert code == 0, err
    assert json.loads(target.read_text())["policy"] == f"{HERE}:Other.make_policy"


# ----------------------------------------------------------------------------- 6. portable paths


def _tiny_ppo(folder: Path) -> Path:
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3 import PPO

    folder.mkdir(parents=True)
    model = PPO("MlpPolicy", gym.make(ENV, observation_format="flat"), n_steps=16, batch_size=16, device="cpu", seed=0)
    model.save(folder / "model.zip")
    return folder / "model.zip"


def test_an_entry_and_its_checkpoint_move_together(tmp_path, capsys):
    (tmp_path / "project" / ".git").mkdir(parents=True)  # a git work tree: the entries' root
    checkpoint = _tiny_ppo(tmp_path / "project" / "runs" / "ppo")
    out = tmp_path / "project" / "runs" / "leaderboard"
    path, entry = evaluate(ENV, f"sb3:PPO:{checkpoint}", episodes=1, workers=1, out=out, progress=False)
    assert entry["runs"][0]["checkpoint"]["path"] == "runs/ppo/model.zip" and entry["policy"] == "sb3:PPO:runs/ppo/model.zip"
    shutil.move(tmp_path / "project", tmp_path / "moved")
    code, _, err = verify(tmp_path / "moved" / "runs" / "leaderboard" / ENV / path.name, capsys)
    assert code == 0, err


def test_a_checkpoint_outside_the_entry_root_is_refused(tmp_path, capsys):
    checkpoint = _tiny_ppo(tmp_path / "elsewhere")
    code, _, err = run_main(["evaluate", "--env", ENV, "--policy", f"sb3:PPO:{checkpoint}", "--episodes", "1",
                             "--workers", "1", "--out", tmp_path / "project" / "lb", "--no-progress"], capsys)
    assert code == 2 and "is outside" in err and err.count("\n") == 1, err
    assert files_under(tmp_path / "project") == []


def test_shipped_checkpoints_resolve_against_the_checkout_not_site_packages(tmp_path, monkeypatch):
    site = tmp_path / "site-packages"  # a wheel install: the package lives outside the checkout
    (site / "mca_gym").mkdir(parents=True)
    monkeypatch.setattr(paths, "repo_root", lambda: site)
    monkeypatch.chdir(tmp_path)
    shipped = Path(__file__).resolve().parent.parent / "leaderboards" / ENV / "ppo.json"
    report = verify_entry(shipped, episodes=1, workers=1, progress=False)
    assert report.consistent, report.differences[:5]

