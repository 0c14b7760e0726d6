"""The leaderboard end to end: evaluate, render, verify, aggregate, bad input, atomic writes.

The tiny policies below are importable as ``tests.test_leaderboard:NAME`` (``module:factory``
specs), also from the worker processes.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mca_gym.leaderboard import cli, entry as entry_mod, tables
from mca_gym.leaderboard.errors import LeaderboardError, PolicyError
from mca_gym.leaderboard.evaluation import evaluate
from mca_gym.leaderboard.paths import repo_root
from mca_gym.leaderboard.runners import check_action
from mca_gym.leaderboard.specs import parse_spec, vecnormalize_path

ENV = "MCAWaypoint-v0"
HERE = "tests.test_leaderboard"
REF = "baselines.mca_analytic:MCAPolicy"


# ----------------------------------------------------------------------------- test policies


class GoalSeeker:
    """Half speed, steering toward the current waypoint (no obstacle avoidance)."""

    def __init__(self, env):
        self.layout = env.unwrapped.observation_layout

    @classmethod
    def from_env(cls, env):
        return cls(env)

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        if not isinstance(obs, dict):
            obs = self.layout.unflatten(obs)
        x, y = float(obs["waypoint"][0]), float(obs["waypoint"][1])
        return np.array([0.0, np.clip(2.0 * math.atan2(y, x), -1.0, 1.0)], dtype=np.float32), state


class FlatGoalSeeker(GoalSeeker):
    """GoalSeeker reading the flat observation."""

    observation_format = "flat"

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        assert isinstance(obs, np.ndarray) and obs.ndim == 1
        return super().predict(obs, state, episode_start, deterministic)


class _Fixed:
    def __init__(self, action, after: int = 0, exc: type[BaseException] | None = None):
        self.action, self.after, self.exc, self.steps = action, after, exc, 0

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        self.steps += 1
        if self.steps > self.after:
            if self.exc is not None:
                raise self.exc("boom")
            return self.action, state
        return np.zeros(2, dtype=np.float32), state


class Follower:
    """Formation follower: steer toward its virtual target, speed from the distance ahead."""

    def __init__(self, env):
        self.layout = env.follower_layout

    @classmethod
    def from_env(cls, env):
        return cls(env)

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        x, y = float(obs["target"][0]), float(obs["target"][1])
        speed = np.clip(math.hypot(x, y) / 2.0 - 1.0, -1.0, 1.0) if x > 0 else -1.0
        return np.array([speed, np.clip(2.0 * math.atan2(y, x), -1.0, 1.0)], dtype=np.float32), state


def straight(env):
    """Factory: drive straight at half speed."""
    return _Fixed(np.zeros(2, dtype=np.float32))


def three_dims(env):
    return _Fixed(np.zeros(3))


def nan_action(env):
    return _Fixed(np.array([np.nan, 0.0]))


def too_large(env):
    return _Fixed(np.array([5.0, 0.0]))


def late_bad_shape(env):
    return _Fixed(np.zeros(3), after=5)


def raises(env):
    return _Fixed(None, exc=ZeroDivisionError)


def interrupts(env):
    return _Fixed(None, after=3, exc=KeyboardInterrupt)


def no_predict(env):
    return object()


# ----------------------------------------------------------------------------- helpers


def run_main(argv, capsys):
    """(exit status, stdout, stderr) of cli.main(argv)."""
    code = cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def strings(value) -> list[str]:
    """Every string in a JSON value."""
    if isinstance(value, dict):
        return [s for v in value.values() for s in strings(v)]
    if isinstance(value, list):
        return [s for v in value for s in strings(v)]
    return [value] if isinstance(value, str) else []


def files_under(path: Path) -> list[Path]:
    return [p for p in path.rglob("*") if p.is_file()] if path.exists() else []


def has_mca() -> bool:
    try:
        from baselines.mca_analytic import MCAPolicy  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.fixture(scope="module")
def seeker_entry(tmp_path_factory):
    """GoalSeeker on the first 2 test seeds (1 worker), written by the command line."""
    out = tmp_path_factory.mktemp("lb")
    info = out.parent / "training.json"
    info.write_text(json.dumps({"algorithm": "none", "total_timesteps": 0, "seed": 7, "log_dir": str(out / "logs")}))
    code = cli.main(["evaluate", "--env", ENV, "--policy", f"{HERE}:GoalSeeker", "--episodes", "2",
                     "--workers", "1", "--out", str(out), "--training-info", str(info), "--no-progress"])
    assert code == 0
    return out, out / ENV / "GoalSeeker.json"


# ----------------------------------------------------------------------------- end to end


def test_evaluate_writes_a_complete_entry(seeker_entry):
    out, path = seeker_entry
    text = path.read_text()
    data = json.loads(text)
    assert data["schema_version"] == 1 and set(entry_mod.REQUIRED_KEYS) <= set(data)
    assert data["env_id"] == ENV and data["name"] == "GoalSeeker" and data["policy"] == f"{HERE}:GoalSeeker"
    assert data["suite"]["seeds"] == [2_000_000, 2_000_001] and data["suite"]["complete"] is False
    from mca_gym.scenarios.generator import seeds_hash

    assert data["suite"]["seeds_hash"] == seeds_hash([2_000_000, 2_000_001])
    assert [(e["run"], e["seed"]) for e in data["episodes"]] == [(0, 2_000_000), (0, 2_000_001)]
    assert {"success", "collision", "steering_rate_rms_rad_s", "min_clearance_m"} <= set(data["episodes"][0]["metrics"])
    agg = data["aggregates"]["steering_rate_rms_rad_s"]
    assert set(agg) == {"n", "mean", "mean_ci_low", "mean_ci_high", "iqm", "iqm_ci_low", "iqm_ci_high"}
    assert agg["mean_ci_low"] <= agg["mean"] <= agg["mean_ci_high"]
    assert data["runs"][0]["training"]["seed"] == 7
    assert not os.path.isabs(data["runs"][0]["training"]["log_dir"])  # scrubbed
    assert {"mca_gym", "gymnasium", "numpy", "pymunk", "torch", "stable_baselines3"} <= set(data["versions"])
    assert data["git_commit"] is None or len(data["git_commit"]) >= 40
    assert len(data["trajectories"]) == 2 and data["trajectories"][0]["paths"]["ego"]["x"]
    assert data["trajectories"][0]["layout"]["waypoints"]
    assert str(repo_root()) not in text and not any(os.path.isabs(v) for v in strings(data))  # no machine paths
    assert not any(p.name.endswith(".tmp") for p in files_under(out))


def test_verify_passes_on_a_fresh_entry_and_on_a_prefix(seeker_entry, capsys):
    _, path = seeker_entry
    code, out, _ = run_main(["verify", path, "--workers", "1", "--no-progress"], capsys)
    assert code == 0 and "reproduce exactly" in out
    code, out, _ = run_main(["verify", path, "--episodes", "1", "--workers", "1", "--no-progress"], capsys)
    assert code == 0 and "1 episode" in out


def test_verify_fails_on_a_tampered_entry(seeker_entry, tmp_path, capsys):
    _, path = seeker_entry
    data = json.loads(path.read_text())
    stored = data["episodes"][1]["metrics"]["steering_rate_rms_rad_s"]
    data["episodes"][1]["metrics"]["steering_rate_rms_rad_s"] = stored * (1 + 1e-6)  # far above the tolerance
    tampered = tmp_path / "tampered.json"
    tampered.write_text(json.dumps(data))
    code, _, err = run_main(["verify", tampered, "--workers", "1", "--no-progress"], capsys)
    assert code == 1
    assert "steering_rate_rms_rad_s" in err and "seed 2000001" in err
    assert repr(stored * (1 + 1e-6)) in err and repr(stored) in err
    data = json.loads(path.read_text())
    data["aggregates"]["success"]["mean"] = 0.5
    tampered.write_text(json.dumps(data))
    code, _, err = run_main(["verify", tampered, "--episodes", "1", "--workers", "1", "--no-progress"], capsys)
    assert code == 1 and "aggregates: 'success'" in err


def test_training_details_lose_absolute_paths():
    from mca_gym.leaderboard.paths import scrub_paths

    out = scrub_paths({"dir": str(repo_root() / "runs" / "a"), "spec": f"sb3:PPO:{repo_root() / 'm.zip'}", "n": 3})
    assert out == {"dir": "runs/a", "spec": "sb3:PPO:m.zip", "n": 3}


def test_render_writes_readme_and_plots(seeker_entry, capsys):
    out, _ = seeker_entry
    code, _, _ = run_main(["render", "--out", out], capsys)
    assert code == 0
    readme = (out / "README.md").read_text()
    assert f"## {ENV}" in readme and "| GoalSeeker |" in readme and "Composite score" in readme
    for link in ("plots/MCAWaypoint-v0__test__metrics.png", "plots/MCAWaypoint-v0__test__GoalSeeker__trajectories.png"):
        assert link in readme and (out / link).stat().st_size > 1000


def test_results_do_not_depend_on_workers(tmp_path):
    kw = dict(episodes=3, out=tmp_path, progress=False)
    _, one = evaluate(ENV, f"{HERE}:GoalSeeker", workers=1, name="w1", **kw)
    _, two = evaluate(ENV, f"{HERE}:GoalSeeker", workers=2, name="w2", **kw)
    for key in ("episodes", "aggregates", "trajectories", "suite", "runs"):
        assert one[key] == two[key], key


def test_flat_policy_gets_flat_observations(tmp_path):
    _, e = evaluate(ENV, f"{HERE}:FlatGoalSeeker", episodes=1, workers=1, out=tmp_path, progress=False)
    assert e["env"]["observation_format"] == "flat" and e["runs"][0]["observation_format"] == "flat"


@pytest.mark.skipif(not has_mca(), reason="baselines.mca_analytic.MCAPolicy not available yet")
def test_mca_reference_ranks_and_ratios(tmp_path, capsys):
    kw = dict(episodes=2, workers=1, out=tmp_path, progress=False)
    _, ref = evaluate(ENV, "mca", **kw)
    _, seeker = evaluate(ENV, f"{HERE}:GoalSeeker", **kw)
    _, straight_ = evaluate(ENV, f"{HERE}:straight", **kw)
    assert ref["reference"] is True and ref["name"] == "mca" and seeker["reference"] is False
    assert tables.composite_score(ref, ref) == pytest.approx(ref["aggregates"]["success"]["mean"])
    assert tables.composite_score(seeker, ref) == 0.0  # never succeeds
    code, _, _ = run_main(["render", "--out", tmp_path], capsys)
    assert code == 0
    readme = (tmp_path / "README.md").read_text()
    rows = [line for line in readme.splitlines() if line.startswith("| 1 |") or line.startswith("| 2 |")]
    assert "**mca** (reference)" in rows[0] and "(×1.00)" in rows[0]
    code, out, _ = run_main(["verify", tmp_path / ENV / "mca.json", "--workers", "1", "--no-progress"], capsys)
    assert code == 0, out


def has_formation_env() -> bool:
    from mca_gym.leaderboard.runners import formation_env_ids

    return "formation_v0" in formation_env_ids()


@pytest.mark.skipif(not has_formation_env(), reason="mca_gym.envs.formation_v0 not available")
def test_formation_env_is_one_more_runner(tmp_path, capsys):
    path, e = evaluate("formation_v0", f"{HERE}:Follower", episodes=1, workers=1, out=tmp_path, progress=False)
    assert e["env"]["kind"] == "formation" and e["env"]["n_followers"] == 2
    assert {"formation_error_rms_m", "formation_error_worst50_m", "success"} <= set(e["episodes"][0]["metrics"])
    assert set(e["trajectories"][0]["paths"]) == {"leader", "follower_0", "follower_1"}
    code, out, _ = run_main(["verify", path, "--workers", "1", "--no-progress"], capsys)
    assert code == 0, out
    code, _, err = run_main(["evaluate", "--env", "formation_v0", "--policy", "mca", "--episodes", "1",
                             "--workers", "1", "--out", tmp_path, "--no-progress"], capsys)
    try:
        from baselines.mca_analytic import MCAFormationPolicy  # noqa: F401
    except ImportError:
        assert code == 2 and "MCAFormationPolicy" in err and err.count("\n") == 1
    else:
        assert code == 0, err
    assert run_main(["render", "--out", tmp_path], capsys)[0] == 0
    assert "## formation_v0" in (tmp_path / "README.md").read_text()


# ----------------------------------------------------------------------------- runs


def test_several_runs_and_aggregate(tmp_path, capsys):
    base = ["--env", ENV, "--episodes", "2", "--workers", "1", "--out", tmp_path, "--no-progress"]
    code, _, err = run_main(["evaluate", "--policy", f"{HERE}:GoalSeeker", "--policy", f"{HERE}:straight",
                             "--name", "two", *base], capsys)
    assert code == 0, err
    two = json.loads((tmp_path / ENV / "two.json").read_text())
    assert two["aggregation"]["num_runs"] == 2 and [e["run"] for e in two["episodes"]] == [0, 0, 1, 1]
    for policy, name in ((f"{HERE}:GoalSeeker", "s0"), (f"{HERE}:straight", "s1")):
        assert run_main(["evaluate", "--policy", policy, "--name", name, *base], capsys)[0] == 0
    code, _, err = run_main(["aggregate", tmp_path / ENV / "s0.json", tmp_path / ENV / "s1.json",
                             "--name", "combined", "--out", tmp_path], capsys)
    assert code == 0, err
    combined = json.loads((tmp_path / ENV / "combined.json").read_text())
    assert combined["episodes"] == two["episodes"] and combined["aggregates"] == two["aggregates"]
    assert combined["evaluation"]["combined_from"] == ["s0", "s1"]
    code, out, err = run_main(["verify", tmp_path / ENV / "combined.json", "--workers", "1", "--no-progress"], capsys)
    assert code == 0 and "2 run(s)" in out


# ----------------------------------------------------------------------------- bad input

BAD_INPUTS = {
    "unknown env": (["--env", "Nope-v0", "--policy", "mca"], "unknown env"),
    "unknown suite": (["--env", ENV, "--policy", "mca", "--suite", "nope"], "unknown suite"),
    "train suite without episodes": (["--env", ENV, "--policy", "mca", "--suite", "train"], "--episodes"),
    "too many episodes": (["--env", ENV, "--policy", "mca", "--episodes", "101"], "--episodes"),
    "zero workers": (["--env", ENV, "--policy", "mca", "--workers", "0"], "--workers"),
    "bad name": (["--env", ENV, "--policy", "mca", "--name", "../x"], "bad entry name"),
    "unknown spec": (["--env", ENV, "--policy", "nonsense"], "unknown policy spec"),
    "missing module": (["--env", ENV, "--policy", "no_such_module_xyz:make"], "cannot import"),
    "missing factory": (["--env", ENV, "--policy", f"{HERE}:no_such_factory"], "cannot find"),
    "missing checkpoint": (["--env", ENV, "--policy", "sb3:PPO:no/such/model.zip"], "checkpoint not found"),
    "unknown algorithm": (["--env", ENV, "--policy", "sb3:NOPE:pyproject.toml"], "unknown SB3 algorithm"),
    "action of wrong shape": (["--env", ENV, "--policy", f"{HERE}:three_dims"], "does not fit the action space"),
    "NaN action": (["--env", ENV, "--policy", f"{HERE}:nan_action"], "not finite"),
    "action out of bounds": (["--env", ENV, "--policy", f"{HERE}:too_large"], "outside the action space"),
    "predict raises": (["--env", ENV, "--policy", f"{HERE}:raises"], "ZeroDivisionError"),
    "no predict": (["--env", ENV, "--policy", f"{HERE}:no_predict"], "no predict()"),
    "missing training info": (["--env", ENV, "--policy", f"{HERE}:straight", "--training-info", "no/such.json"],
                              "training info file not found"),
    "missing argument": (["--env", ENV], "--policy"),
    "non-integer episodes": (["--env", ENV, "--policy", "mca", "--episodes", "two"], "invalid int"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, tmp_path, capsys):
    args, expected = BAD_INPUTS[case]
    out = tmp_path / "lb"
    extra = [] if "--workers" in args else ["--workers", "1"]
    code, _, err = run_main(["evaluate", *args, "--out", out, "--no-progress", *extra], capsys)
    assert code == 2
    assert err.endswith("\n") and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("mca-leaderboard: error:") and expected in err, err
    assert files_under(out) == []


def test_misfit_found_in_a_worker_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "lb"
    code, _, err = run_main(["evaluate", "--env", ENV, "--policy", f"{HERE}:late_bad_shape", "--episodes", "3",
                             "--workers", "2", "--out", out, "--no-progress"], capsys)
    assert code == 2 and err.count("\n") == 1 and "does not fit" in err and "step 5" in err, err
    assert files_under(out) == []


def test_interrupted_run_writes_nothing(tmp_path, capsys):
    out = tmp_path / "lb"
    code, _, err = run_main(["evaluate", "--env", ENV, "--policy", f"{HERE}:interrupts", "--episodes", "2",
                             "--workers", "1", "--out", out, "--no-progress"], capsys)
    assert code == 130 and "interrupted" in err
    assert files_under(out) == []


def test_command_line_module_reports_user_errors_without_traceback(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(repo_root())}
    proc = subprocess.run(
        [sys.executable, "-m", "mca_gym.leaderboard", "evaluate", "--env", ENV, "--policy", "sb3:PPO:missing.zip",
         "--out", str(tmp_path)],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=60,
    )
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0
    assert "checkpoint not found: missing.zip" in proc.stderr and "Traceback" not in proc.stderr
    assert files_under(tmp_path) == []


def test_verify_and_render_bad_input(tmp_path, capsys):
    code, _, err = run_main(["verify", tmp_path / "none.json"], capsys)
    assert code == 2 and "entry not found" in err and err.count("\n") == 1
    (tmp_path / "x.json").write_text('{"schema_version": 99}')
    code, _, err = run_main(["verify", tmp_path / "x.json"], capsys)
    assert code == 2 and "schema_version 99" in err
    (tmp_path / ENV).mkdir()
    (tmp_path / ENV / "broken.json").write_text("{not json")
    code, _, err = run_main(["render", "--out", tmp_path], capsys)
    assert code == 2 and "broken.json" in err and not (tmp_path / "README.md").exists()


# ----------------------------------------------------------------------------- atomic IO


def test_atomic_write_leaves_nothing_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "d" / "e.json"
    entry_mod.write_atomic(target, "old\n")

    def fail(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(entry_mod.os, "replace", fail)
    with pytest.raises(OSError):
        entry_mod.write_atomic(target, "new\n")
    monkeypatch.undo()
    assert target.read_text() == "old\n" and [p.name for p in target.parent.iterdir()] == ["e.json"]

    fresh = tmp_path / "f" / "g.json"
    monkeypatch.setattr(entry_mod.os, "fsync", lambda fd: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        entry_mod.write_atomic(fresh, "x")
    assert list(fresh.parent.iterdir()) == []


def test_write_entry_checks_before_writing(tmp_path):
    with pytest.raises(LeaderboardError):
        entry_mod.write_entry(tmp_path / "e.json", {"schema_version": 1})
    with pytest.raises(ValueError):  # NaN is not strict JSON: nothing written either
        entry_mod.write_atomic(tmp_path / "n.json", entry_mod.dumps({"x": float("nan")}))
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- units


def test_check_action():
    from gymnasium import spaces

    box = spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert check_action([[0.5, -1.0000001]], box, "t").tolist() == [0.5, -1.0]
    for bad, msg in (([0.0, 0.0, 0.0], "shape"), ([np.inf, 0.0], "finite"), ([1.1, 0.0], "outside"), ("ab", "numeric")):
        with pytest.raises(PolicyError, match=msg):
            check_action(bad, box, "t")


def test_spec_parsing(tmp_path):
    assert parse_spec("mca", REF).target == REF and parse_spec("mca", REF).is_reference
    assert parse_spec("pkg.mod:make.fn", REF).kind == "factory"
    ckpt = tmp_path / "rl_model_500_steps.zip"
    ckpt.write_bytes(b"zip")
    spec = parse_spec(f"sb3:ppo:{tmp_path / 'rl_model_500_steps'}", REF, tmp_path)  # .zip added, algo case-folded
    assert spec.text == "sb3:PPO:rl_model_500_steps.zip" and spec.path == "rl_model_500_steps.zip"
    with pytest.raises(LeaderboardError, match="outside"):  # no ../ paths: a checkpoint lies under the root
        parse_spec(f"sb3:ppo:{ckpt}", REF, tmp_path / "elsewhere")
    assert vecnormalize_path(ckpt) is None
    (tmp_path / "vecnormalize.pkl").write_bytes(b"")
    assert vecnormalize_path(ckpt).name == "vecnormalize.pkl"
    (tmp_path / "rl_model_vecnormalize_500_steps.pkl").write_bytes(b"")
    assert vecnormalize_path(ckpt).name == "rl_model_vecnormalize_500_steps.pkl"
    (tmp_path / "rl_model_500_steps_vecnormalize.pkl").write_bytes(b"")
    assert vecnormalize_path(ckpt).name == "rl_model_500_steps_vecnormalize.pkl"


def _fake_entry(seeds, episodes, reference=False, name="e"):
    return {"name": name, "reference": reference, "suite": {"seeds": seeds},
            "episodes": [{"run": 0, "seed": s, "metrics": m} for s, m in zip(seeds, episodes)]}


def test_composite_score_definition():
    keys = tables.COMPOSITE_METRICS
    ref_m = {k: 1.0 for k in keys} | {"success": 1.0}
    ref = _fake_entry([1, 2], [ref_m, ref_m], reference=True)
    assert tables.composite_score(ref, ref) == 1.0
    better = {k: 0.25 for k in keys} | {"min_clearance_m": 4.0, "success": 1.0}
    assert tables.composite_score(_fake_entry([1, 2], [better, better]), ref) == 2.0  # capped at 2
    half = dict(ref_m, success=0.0)
    assert tables.composite_score(_fake_entry([1, 2], [ref_m, half]), ref) == 0.5  # SR 0.5
    undefined = dict(ref_m, time_to_complete_s=None)
    n = len(keys)
    assert tables.composite_score(_fake_entry([1], [undefined]), ref) == pytest.approx((n - 1) / n)
    assert tables.composite_score(_fake_entry([3], [ref_m]), ref) is None  # reference lacks seed 3
    assert tables.normalized_term(0.0, 1.0, True) == 2.0 and tables.normalized_term(1.0, math.nan, True) is None


def test_sb3_checkpoint_with_vecnormalize(tmp_path):
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from mca_gym.leaderboard.specs import policy_source

    venv = VecNormalize(DummyVecEnv([lambda: gym.make(ENV, observation_format="flat")]))
    venv.reset()
    for _ in range(5):
        venv.step(np.zeros((1, 2), dtype=np.float32))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, device="cpu", seed=0)
    run = tmp_path / "run"
    run.mkdir()
    model.save(run / "model.zip")
    venv.save(str(run / "vecnormalize.pkl"))
    path, e = evaluate(ENV, f"sb3:PPO:{run / 'model.zip'}", episodes=1, workers=1, out=tmp_path / "lb",
                       progress=False, training={"algorithm": "PPO", "total_timesteps": 0, "seed": 0})
    ck = e["runs"][0]["checkpoint"]
    assert e["env"]["observation_format"] == "flat" and ck["algorithm"] == "PPO" and len(ck["sha256"]) == 64
    assert ck["path"] == "run/model.zip" and ck["vecnormalize"]["path"] == "run/vecnormalize.pkl"  # under <out>/..
    assert not any(os.path.isabs(v) for v in strings(json.loads(path.read_text())))
    source = policy_source(parse_spec(f"sb3:PPO:{run / 'model.zip'}", REF, tmp_path))
    obs = venv.get_original_obs()[0]
    policy = source.build(None)
    expected, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    assert np.array_equal(policy.predict(obs, deterministic=True)[0], expected)
    from mca_gym.leaderboard.verify import verify_entry

    assert verify_entry(path, workers=1, progress=False).ok


def test_smoothness_is_compared_on_paired_completed_episodes_so_standing_still_is_not_smooth():
    """A policy that completes one layout of two and stands still (steering rate 0) on the other
    is compared on the completed layout only: its cell and ratio show that layout, where it
    steers 1.5 times as hard as the reference."""
    ref_m = {k: 1.0 for k in tables.COMPOSITE_METRICS} | {"success": 1.0}
    ref = _fake_entry([1, 2], [dict(ref_m, steering_rate_rms_rad_s=0.4), dict(ref_m, steering_rate_rms_rad_s=0.6)], reference=True)
    drove = dict(ref_m, steering_rate_rms_rad_s=0.9)
    stood = dict(ref_m, steering_rate_rms_rad_s=0.0, success=0.0, time_to_complete_s=None)
    entry = _fake_entry([1, 2], [stood, drove])
    assert tables.paired_statistics(entry, ref, "steering_rate_rms_rad_s", "iqm") == (0.9, 0.6)
    column = next(c for c in tables.WAYPOINT_COLUMNS if c.metric == "steering_rate_rms_rad_s")
    assert tables.cell(entry, column, ref) == "0.9 (×1.50)"
    # over all episodes (the old rule) it would have looked smoother than the reference
    assert tables.statistic(entry, "steering_rate_rms_rad_s", "mean") < tables.statistic(ref, "steering_rate_rms_rad_s", "mean")
    # a policy that never completes gets q = 0 on every paired term
    never = _fake_entry([1, 2], [stood, stood])
    assert tables.paired_statistics(never, ref, "steering_rate_rms_rad_s", "iqm")[0] != tables.paired_statistics(never, ref, "steering_rate_rms_rad_s", "iqm")[0]  # NaN
    assert tables.composite_score(never, ref) == 0.0
    assert "steering_at_limit_frac" in tables.COMPOSITE_METRICS and "steering_at_limit_frac" in tables.COMPLETED_ONLY
