"""Tests of the RL baselines (baselines/rl): tiny-budget runs, resume, hyperparameter checks, CLI errors.

Every training run here is a few hundred steps with 16-unit networks; they check the plumbing
(files written, counts carried over, errors raised), not learning.
"""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

import gymnasium as gym  # noqa: E402

from baselines.rl import config as cfg  # noqa: E402
from baselines.rl import envs as rl_envs  # noqa: E402
from baselines.rl import train as rl_train  # noqa: E402

ENV = "MCAWaypoint-v0"

TINY = {
    "ppo": ["n_steps=64", "batch_size=64", "n_epochs=1", "policy_kwargs.net_arch=[16]"],
    "sac": ["learning_starts=64", "batch_size=32", "buffer_size=2000", "train_freq=8", "gradient_steps=1", "policy_kwargs.net_arch=[16]"],
    "td3": ["learning_starts=64", "batch_size=32", "buffer_size=2000", "train_freq=8", "gradient_steps=1", "policy_kwargs.net_arch=[16]"],
}
N_ENVS = {"ppo": 2, "sac": 1, "td3": 1}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def run(tmp_path, algo: str, timesteps: int, *extra: str, env: str = ENV, n_envs: int | None = None, tiny: list[str] | None = None):
    argv = [
        "--env", env, "--algo", algo, "--seed", "3", "--timesteps", str(timesteps),
        "--n-envs", str(n_envs or N_ENVS[algo]), "--out", str(tmp_path), "--eval-freq", "128",
        "--n-eval-episodes", "1", "--checkpoint-freq", "128", "--verbose", "0", "--no-progress-bar",
        *extra, "--hyperparams", *(TINY[algo] if tiny is None else tiny),
    ]  # fmt: skip
    assert rl_train.main(argv) == 0
    return tmp_path / f"{env}__{algo}__s3"


def read_json(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def check_run_files(run_dir, algo: str, env_id: str, timesteps: int) -> dict:
    for name in ("model.zip", "vecnormalize.pkl", "training.json", "checkpoints/latest.json"):
        assert (run_dir / name).is_file(), name
    record = read_json(run_dir / "training.json")
    assert record["algorithm"] == algo and record["env_id"] == env_id and record["seed"] == 3
    assert record["status"] == "finished" and record["timesteps"] >= timesteps
    assert record["wall_time_s"] > 0
    assert record["train_seed_set"] == "train" and record["eval_seed_set"] == "validation"
    assert record["model"] == "model.zip" and record["vecnormalize"] == "vecnormalize.pkl"
    assert "learning_rate" in record["hyperparameters"] or algo == "ppo"
    for package in ("stable-baselines3", "torch", "gymnasium", "numpy"):
        assert record["package_versions"][package]
    return record


# ------------------------------------------------------------------ training
@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_tiny_training_run_writes_model_stats_and_record(tmp_path, algo):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    extra = ["--progress-bar"] if algo == "sac" else []
    run_dir = run(tmp_path, algo, 256, *extra)
    assert run_dir.name == f"{ENV}__{algo}__s3"
    record = check_run_files(run_dir, algo, ENV, 256)
    assert record["hyperparameters"]["policy_kwargs"]["net_arch"] == [16]
    assert record["eval_layouts"] == [1_000_000]  # the first validation layout
    assert (run_dir / "best" / "model.zip").is_file() and (run_dir / "best" / "vecnormalize.pkl").is_file()
    assert (run_dir / "evaluations.npz").is_file()

    # What the leaderboard does: model + statistics beside it, on a flat-observation env.
    model = cfg.algo_class(algo).load(run_dir / "model.zip", device="cpu")
    venv = VecNormalize.load(str(run_dir / "vecnormalize.pkl"), DummyVecEnv([lambda: gym.make(ENV, observation_format="flat", seed_set="validation")]))
    venv.training, venv.norm_reward = False, False
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (1, 2) and np.all(np.abs(action) <= 1.0)
    venv.close()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_resume_continues_the_timestep_count(tmp_path, algo):
    run_dir = run(tmp_path, algo, 256, "--tensorboard")
    assert read_json(run_dir / "checkpoints" / "latest.json")["num_timesteps"] == 256
    if algo == "sac":
        assert (run_dir / "checkpoints" / "step_0000000256" / "replay_buffer.pkl").is_file()
    with pytest.raises(SystemExit) as exc:  # a second start without --resume is refused
        run(tmp_path, algo, 512)
    assert exc.value.code == 2

    run(tmp_path, algo, 512, "--resume")
    record = check_run_files(run_dir, algo, ENV, 512)
    assert record["timesteps"] == 512
    assert [s["start_timesteps"] for s in record["segments"]] == [0, 256]
    assert record["segments"][1]["end_timesteps"] == 512
    model = cfg.algo_class(algo).load(run_dir / "model.zip", device="cpu")
    assert model.num_timesteps == 512
    assert read_json(run_dir / "checkpoints" / "latest.json")["num_timesteps"] == 512
    with np.load(run_dir / "evaluations.npz") as data:
        assert list(data["timesteps"])[0] <= 256 < list(data["timesteps"])[-1]  # history kept across the resume
    run(tmp_path, algo, 512, "--resume")  # target reached: nothing to do, nothing rewritten
    assert len(read_json(run_dir / "training.json")["segments"]) == 2


def test_a_linear_schedule_falls_to_zero_at_the_runs_total(tmp_path):
    """learning_rate: lin_1e-3: 1e-3 x (1 - steps done / the run's total) at each update."""
    from stable_baselines3 import PPO

    params = cfg.load_hyperparams("ppo", ENV, overrides=["learning_rate=lin_1e-3", "clip_range=lin_0.2"])
    kwargs = cfg.algo_kwargs(params, gym.spaces.Box(-1.0, 1.0, (2,)))
    assert [kwargs["learning_rate"](p) for p in (1.0, 0.25, 0.0)] == pytest.approx([1e-3, 2.5e-4, 0.0])
    assert kwargs["clip_range"](0.5) == pytest.approx(0.1)

    def learning_rates(run_dir, segment):
        with open(run_dir / "logs" / f"segment_{segment}" / "progress.csv", encoding="utf-8") as f:
            return [float(row["train/learning_rate"]) for row in csv.DictReader(f) if row.get("train/learning_rate")]

    # 2 envs x 64 steps: an update every 128 steps, after the progress is taken at 128 k steps
    # (SB3 writes an update's row at the next rollout, so the last update has none).
    run_dir = run(tmp_path, "ppo", 256, tiny=[*TINY["ppo"], "learning_rate=lin_1e-3"])
    assert learning_rates(run_dir, 0) == pytest.approx([1e-3 * (1 - 128 / 256)])
    # Extending the run to 512 steps stretches the schedule to the new total.
    run(tmp_path, "ppo", 512, "--resume", tiny=[*TINY["ppo"], "learning_rate=lin_1e-3"])
    assert learning_rates(run_dir, 1) == pytest.approx([1e-3 * (1 - 384 / 512)])
    assert read_json(run_dir / "training.json")["hyperparameters"]["learning_rate"] == "lin_1e-3"


def test_resume_without_checkpoint_starts_the_run(tmp_path):
    run_dir = run(tmp_path, "ppo", 128, "--resume")
    assert read_json(run_dir / "training.json")["timesteps"] == 128


def test_tensorboard_is_optional(tmp_path):
    import importlib.util

    if importlib.util.find_spec("tensorboard") is not None:
        pytest.skip("tensorboard is installed; the fallback is not exercised")
    with pytest.warns(UserWarning, match="tensorboard"):
        run(tmp_path, "ppo", 128, "--tensorboard", "--eval-freq", "0")


# ----------------------------------------------------------------- formation
class StubFormation:
    """A two-follower PettingZoo parallel env shaped like formation_v0 (flat Box observations)."""

    metadata = {"name": "stub_formation_v0", "render_modes": []}

    def __init__(self, seed_set: str = "train", observation_format: str = "dict", n_followers: int = 2) -> None:
        from gymnasium import spaces

        assert observation_format == "flat" and seed_set in ("train", "validation")
        self.seed_set = seed_set
        self.possible_agents = [f"follower_{i}" for i in range(n_followers)]
        self.agents: list[str] = []
        self.render_mode = None
        self._obs = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self._act = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.rng = np.random.default_rng()

    def observation_space(self, agent):
        return self._obs

    def action_space(self, agent):
        return self._act

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.agents, self.t = list(self.possible_agents), 0
        return {a: self.rng.uniform(-1, 1, 6).astype(np.float32) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self.t += 1
        done = self.t >= 40
        obs = {a: self.rng.uniform(-1, 1, 6).astype(np.float32) for a in self.agents}
        rewards = {a: -float(np.sum(np.square(actions[a]))) for a in self.agents}
        terms = dict.fromkeys(self.agents, False)
        truncs = dict.fromkeys(self.agents, done)
        infos = {a: {"is_success": False} for a in self.agents}
        if done:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def close(self):
        pass


def stub_parallel_env(**kwargs):
    from pettingzoo import ParallelEnv

    cls = type("StubFormationEnv", (StubFormation, ParallelEnv), {})
    return cls(**kwargs)


def test_supersuit_shared_ppo_path_with_a_stub_env(tmp_path, monkeypatch):
    pytest.importorskip("supersuit")
    pytest.importorskip("pettingzoo")
    monkeypatch.setitem(rl_envs.PARALLEL_ENVS, "stub_formation_v0", stub_parallel_env)
    venv = rl_envs.make_vec_env("stub_formation_v0", 2, seed=5)
    assert venv.num_envs == 4  # 2 copies x 2 followers share one policy
    obs_a = venv.reset()
    venv.seed(5)
    np.testing.assert_array_equal(obs_a, venv.reset())  # seeding reaches the PettingZoo env
    for t in range(40):
        _, _, dones, infos = venv.step(np.zeros((4, 2), np.float32))
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)  # truncation is kept
    venv.close()
    run_dir = run(tmp_path, "ppo", 256, env="stub_formation_v0")
    record = check_run_files(run_dir, "ppo", "stub_formation_v0", 256)
    assert record["num_envs_vectorized"] == 4


def test_formation_v0_shared_ppo(tmp_path):
    pytest.importorskip("supersuit")
    pytest.importorskip("mca_gym.envs.formation_v0")
    run_dir = run(tmp_path, "ppo", 256, "--eval-freq", "256", env="formation_v0", n_envs=1,
                  tiny=["n_steps=64", "batch_size=64", "n_epochs=1", "policy_kwargs.net_arch=[16]"])
    record = check_run_files(run_dir, "ppo", "formation_v0", 256)
    assert record["num_envs_vectorized"] >= 1
    # Validation plays whole formations on the first validation layouts, one history row per evaluation.
    assert record["eval_layouts"] == [1_000_000]
    rows = record["round_history"]
    assert rows and all(row["validation"]["episodes"] == 1 for row in rows)
    assert rows[0]["validation"]["steering_rate_rms_rad_s"] > 0.0  # the followers steered
    # The one evaluation saved its model as best/: the leaderboard's formation runner agrees with its row.
    from baselines.rl.imitation_formation import validate
    from mca_gym.leaderboard.runners import FORMATION
    from mca_gym.leaderboard.specs import parse_spec, policy_source

    assert len(rows) == 1 and rows[0]["cumulative_env_steps"] == 256
    source = policy_source(parse_spec(f"sb3:ppo:{run_dir / 'best' / 'model.zip'}", reference=FORMATION.reference, root=tmp_path))
    runner = validate(None, "formation_v0", [1_000_000], source=source)
    last = rows[-1]["validation"]
    for key in ("episode_success", "episode_collision"):
        assert last[key] == runner[key], key
    for key in ("steering_rate_rms_rad_s", "formation_error_rms_m"):
        assert last[key] == pytest.approx(runner[key], rel=1e-6), key


# ------------------------------------------------------------- hyperparameters
def test_shipped_yaml_blocks_are_valid():
    from torch import nn

    for algo in cfg.ALGO_NAMES:
        import yaml

        with open(cfg.HYPERPARAMS_DIR / f"{algo}.yml", encoding="utf-8") as f:
            table = yaml.safe_load(f)
        assert "default" in table
        for env_id in table:
            params = cfg.load_hyperparams(algo, env_id)
            kwargs = cfg.algo_kwargs(params, gym.spaces.Box(-1, 1, (2,)))
            assert not set(kwargs) & set(cfg.META_KEYS)
            if algo == "ppo":
                assert kwargs["policy_kwargs"]["activation_fn"] is nn.Tanh
            if algo == "td3":
                assert kwargs["action_noise"] is not None


def test_env_block_overrides_default_and_cli_overrides_both(tmp_path):
    path = tmp_path / "ppo.yml"
    path.write_text(
        "default:\n  n_steps: 128\n  learning_rate: 3e-4\n  policy_kwargs: {net_arch: [32], activation_fn: relu}\n"
        "MCAWaypoint-v0:\n  n_steps: 256\n  policy_kwargs: {net_arch: [64]}\n"
    )
    params = cfg.load_hyperparams("ppo", ENV, path, ["batch_size=32", "policy_kwargs.log_std_init=-1.0"])
    assert params["n_steps"] == 256 and params["batch_size"] == 32
    assert params["learning_rate"] == pytest.approx(3e-4)  # '3e-4' is a string to YAML 1.1; read as a float
    assert params["policy_kwargs"] == {"net_arch": [64], "activation_fn": "relu", "log_std_init": -1.0}
    assert cfg.load_hyperparams("ppo", "MCAWaypointOpen-v0", path)["n_steps"] == 128


@pytest.mark.parametrize(
    "override, match",
    [
        ("not_a_key=1", r"unknown ppo hyperparameter\(s\) \['not_a_key'\]"),
        ("policy_kwargs.no_such_arg=1", r"unknown policy_kwargs key\(s\) \['no_such_arg'\]"),
        ("policy_kwargs.activation_fn=swish", "activation_fn must be one of"),
        ("seed=4", "use --seed"),
        ("env_kwargs.seed_set=test", "env_kwargs.seed_set may not be set"),
        ("normalize.norm_everything=true", r"unknown normalize key"),
        ("policy=CnnPolicyX", "policy must be one of"),
        ("nokeyvalue", "is not KEY=VALUE"),
        ("learning_rate=lin_", r"learning_rate must be a number or lin_<start> with start > 0, got 'lin_'"),
        ("learning_rate=lin_-3e-4", r"learning_rate must be a number or lin_<start>"),
        ("clip_range=cosine_0.2", r"clip_range must be a number or lin_<start> with start > 0, got 'cosine_0.2'"),
        ("learning_rate=fast", r"learning_rate must be a number or lin_<start>"),
    ],
)
def test_bad_hyperparameters_are_rejected(override, match):
    with pytest.raises(ValueError, match=match):
        cfg.load_hyperparams("ppo", ENV, overrides=[override])


def test_unknown_key_in_a_yaml_file_is_rejected(tmp_path, capsys):
    path = tmp_path / "sac.yml"
    path.write_text("default:\n  learning_rate: 1.0e-3\n  gae_lambda: 0.95\n")  # gae_lambda is PPO's, not SAC's
    with pytest.raises(cfg.ConfigError, match=r"unknown sac hyperparameter\(s\) \['gae_lambda'\].*SAC"):
        cfg.load_hyperparams("sac", ENV, path)
    with pytest.raises(SystemExit) as exc:
        rl_train.main(["--algo", "sac", "--hyperparams-file", str(path), "--out", str(tmp_path)])
    assert exc.value.code == 2 and "gae_lambda" in capsys.readouterr().err
    assert not (tmp_path / f"{ENV}__sac__s1").exists()


# --------------------------------------------------------------------- CLI
def test_bad_env_and_algo_give_clear_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        rl_train.main(["--env", "NoSuchEnv-v9", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "unknown --env 'NoSuchEnv-v9'" in err and "MCAWaypoint-v0" in err
    with pytest.raises(SystemExit) as exc:
        rl_train.main(["--algo", "dqn", "--out", str(tmp_path)])
    assert exc.value.code == 2 and "invalid choice: 'dqn'" in capsys.readouterr().err
    with pytest.raises(cfg.ConfigError, match=r"unknown --algo 'dqn'"):
        rl_train.train(cfg.TrainArgs(algo="dqn", out=str(tmp_path)))
    with pytest.raises(cfg.ConfigError, match="shared-parameter PPO only"):
        rl_train.train(cfg.TrainArgs(env="formation_v0", algo="sac", out=str(tmp_path)))
    assert not list(tmp_path.iterdir())


def test_parser_flags_follow_the_dataclass():
    args = rl_train.parse_args(["--env", ENV, "--algo", "td3", "--seed", "7", "--n-envs", "4", "--resume", "--no-progress-bar"])
    assert (args.env, args.algo, args.seed, args.n_envs, args.resume, args.progress_bar) == (ENV, "td3", 7, 4, True, False)
    assert rl_train.run_name(args) == "MCAWaypoint-v0__td3__s7"
    assert "Total environment steps" in rl_train.build_parser().format_help()


# -------------------------------------------------------------------- seeds
def test_training_and_evaluation_seed_sets():
    train_env = rl_envs.make_vec_env(ENV, 2, seed=0)
    assert train_env.get_attr("seed_set") == ["train", "train"]
    layouts = rl_envs.validation_layouts(3)
    eval_env = rl_envs.make_vec_env(ENV, 1, seed=0, seed_set="validation", layout_seeds=layouts)
    assert eval_env.get_attr("seed_set") == ["validation"]
    seen = []
    for _ in range(2):  # every (re)seeded evaluation starts the same layout cycle
        eval_env.seed(0)
        eval_env.reset()
        seen.append(np.array(eval_env.get_attr("scenario")[0].waypoints))
    np.testing.assert_array_equal(seen[0], seen[1])
    assert layouts == [1_000_000, 1_000_001, 1_000_002]
    with pytest.raises(ValueError, match="test suite"):
        rl_envs.make_env(ENV, seed_set="test")
    train_env.close()
    eval_env.close()


def test_layout_cycle_order():
    env = rl_envs.LayoutCycle(gym.make(ENV, observation_format="flat"), [1_000_005, 1_000_007])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wp = []
        env.reset(seed=0)
        wp.append(np.array(env.unwrapped.scenario.waypoints))
        env.reset()
        wp.append(np.array(env.unwrapped.scenario.waypoints))
        env.reset(seed=1)
        wp.append(np.array(env.unwrapped.scenario.waypoints))
    reference = gym.make(ENV, observation_format="flat")
    reference.reset(options={"layout_seed": 1_000_007})
    np.testing.assert_array_equal(wp[1], np.array(reference.unwrapped.scenario.waypoints))
    np.testing.assert_array_equal(wp[0], wp[2])


class StubFormationThatEnds(StubFormation):
    """The stub with an outcome: after 5 steps it terminates, with success on even episodes and a
    contact on odd ones; its reset infos say neither (as formation_v0's)."""

    def reset(self, seed=None, options=None):
        self.episode = getattr(self, "episode", -1) + 1
        self.layout_seed = (options or {}).get("layout_seed")
        obs, _ = super().reset(seed, options)
        return obs, {a: {"is_success": False, "collision": False, "marker": "reset"} for a in self.agents}

    def step(self, actions):
        obs, rewards, _, truncs, _ = super().step(actions)
        done = self.t >= 5
        success = done and self.episode % 2 == 0
        terms = dict.fromkeys(truncs, done)
        infos = {a: {"is_success": success, "collision": False} for a in truncs}
        self.agents = [] if done else self.agents
        return obs, rewards, terms, dict.fromkeys(truncs, False), infos


def test_formation_stack_keeps_the_last_steps_infos_through_supersuits_autoreset(monkeypatch):
    pytest.importorskip("supersuit")
    from pettingzoo import ParallelEnv

    cls = type("StubEndsEnv", (StubFormationThatEnds, ParallelEnv), {})
    monkeypatch.setitem(rl_envs.PARALLEL_ENVS, "stub_ends_v0", lambda **kwargs: cls(**kwargs))
    venv = rl_envs.make_vec_env("stub_ends_v0", 1, seed=0, layout_seeds=[7, 8])
    venv.reset()
    assert [info["marker"] for info in venv.venv.reset_infos] == ["reset", "reset"]
    outcomes = []
    for _ in range(10):
        _, _, dones, infos = venv.step(np.zeros((2, 2), np.float32))
        if dones.all():
            assert all("reset_info" not in info for info in infos)
            assert venv.venv.reset_infos[0]["marker"] == "reset"
            outcomes.append([(info["is_success"], info["episode_contact"]) for info in infos])
    # Episode 0 succeeds, episode 1 ends on a contact the followers' own flags do not report.
    assert outcomes == [[(True, False)] * 2, [(False, True)] * 2]
    layout_cycle = venv.venv.venv.venv.vec_envs[0].par_env.env
    assert layout_cycle.layout_seeds == [7, 8] and layout_cycle.env.layout_seed == 7  # the third episode: the cycle again
    venv.close()
