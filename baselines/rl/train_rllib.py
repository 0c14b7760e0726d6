"""Train a PPO agent with RLlib (new API stack) on an mca_gym environment, on Ray.

    python -m baselines.rl.train_rllib --env formation_v0 --seed 1                # shared-parameter followers
    python -m baselines.rl.train_rllib --env MCAWaypoint-v0 --seed 1
    python -m baselines.rl.train_rllib --env formation_v0 --address auto --num-env-runners 32
    python -m baselines.rl.train_rllib --env formation_v0 --seed 1 --resume          # continue a run

Without ``--address`` a local Ray instance is started (and stopped at the end); with
``--address ADDR`` (``auto``, ``ray://host:10001``, ...) the run joins an existing cluster, whose
nodes must have ``mca-gym[ray]`` installed. Sampling happens in ``--num-env-runners`` Ray actors
(0: in the driver, the default on small machines), ``--envs-per-runner`` env copies each.

The environments are the ones the stable-baselines3 baselines train on, built by the same
helpers of :mod:`baselines.rl.envs`: flat observations, layouts from the ``train`` seed suite,
the same actuator limits. ``formation_v0`` goes through RLlib's ``ParallelPettingZooEnv``; every
follower maps to one shared module (``"follower"``), as in the SuperSuit path.

Hyperparameters are read from ``baselines/rl/hyperparams/ppo.yml`` (the same block as SB3's PPO)
and translated by :func:`rllib_ppo_settings`; ``--train-batch-size``, ``--minibatch-size`` and
``--num-epochs`` override them (for smoke tests and clusters). Differences from the SB3 runs,
by design of RLlib's default module: no ``log_std_init`` (RLlib starts at std 1) and no reward
normalization (observations are normalized by RLlib's ``MeanStdFilter`` connector, clipped at
``clip_obs``).

A run writes ``<out>/<env>__rllib_ppo__s<seed>/``: ``checkpoint/`` (``Algorithm.save_to_path``,
replaced atomically every ``--checkpoint-every`` iterations and at the end) and
``training.json`` (settings, per-iteration history, timesteps, wall time, versions).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from baselines.rl.config import SCHEDULE_KEYS, ConfigError, linear_schedule_start, load_hyperparams

TRAINING_JSON = "training.json"
SHARED_MODULE_ID = "follower"
"""The module every formation follower maps to (parameter sharing)."""
ENV_NAME_PREFIX = "mca_gym/"
"""Registered RLlib env names are ``mca_gym/<env id>``."""


@dataclass
class RLlibArgs:
    """Arguments of ``python -m baselines.rl.train_rllib``."""

    env: str = "formation_v0"
    seed: int = 1
    timesteps: int | None = None
    iterations: int | None = None
    address: str | None = None
    num_cpus: int | None = None
    num_env_runners: int = 0
    envs_per_runner: int | None = None
    train_batch_size: int | None = None
    minibatch_size: int | None = None
    num_epochs: int | None = None
    checkpoint_every: int = 10
    out: str = "runs"
    run_name: str | None = None
    resume: bool = False
    progress_bar: bool = True


# ----------------------------------------------------------------- settings
def rllib_ppo_settings(params: Mapping[str, Any]) -> dict[str, Any]:
    """RLlib ``PPOConfig`` settings equivalent to SB3 PPO hyperparameters (``ppo.yml``).

    Returns a dict with ``training`` (keyword arguments of ``PPOConfig.training``), ``model``
    (of ``DefaultModelConfig``), ``num_envs`` (env copies per runner), ``clip_obs`` (None when
    observations are not normalized) and ``env_kwargs``. The batch of one iteration is SB3's
    rollout, ``n_steps * n_envs`` transitions, split into minibatches of ``batch_size``.
    """
    for key in SCHEDULE_KEYS:
        if linear_schedule_start(key, params.get(key), "RLlib") is not None:
            raise ConfigError(f"{key}: the RLlib runner takes a constant, got the schedule {params[key]!r}")
    n_envs = int(params.get("n_envs", 1))
    training = {
        "lr": float(params.get("learning_rate", 3e-4)),
        "gamma": float(params.get("gamma", 0.99)),
        "lambda_": float(params.get("gae_lambda", 0.95)),
        "clip_param": float(params.get("clip_range", 0.2)),
        "entropy_coeff": float(params.get("ent_coef", 0.0)),
        "vf_loss_coeff": float(params.get("vf_coef", 0.5)),
        "grad_clip": float(params.get("max_grad_norm", 0.5)),
        "grad_clip_by": "global_norm",
        "num_epochs": int(params.get("n_epochs", 10)),
        "minibatch_size": int(params.get("batch_size", 64)),
        "train_batch_size_per_learner": int(params.get("n_steps", 2048)) * n_envs,
        # RLlib clips the value loss at vf_clip_param (default 10); SB3 does not clip it, and
        # unnormalized returns here reach tens (a collision costs 20), so the clip is opened.
        "vf_clip_param": 1.0e6,
    }
    policy_kwargs = params.get("policy_kwargs") or {}
    net_arch = policy_kwargs.get("net_arch", [64, 64])
    if isinstance(net_arch, Mapping):
        hiddens = list(net_arch.get("pi", [64, 64]))
        vf_hiddens = list(net_arch.get("vf", hiddens))
        if vf_hiddens != hiddens:
            raise ConfigError(f"RLlib's default module uses one size for policy and value nets; got pi {hiddens}, vf {vf_hiddens}")
    else:
        hiddens = list(net_arch)
    model = {
        "fcnet_hiddens": [int(h) for h in hiddens],
        "fcnet_activation": str(policy_kwargs.get("activation_fn", "tanh")),
        "vf_share_layers": False,
    }
    norm = params.get("normalize", False)
    clip_obs: float | None = None
    if norm is True or (isinstance(norm, Mapping) and norm.get("norm_obs", True)):
        clip_obs = float(norm.get("clip_obs", 10.0)) if isinstance(norm, Mapping) else 10.0
    return {
        "training": training,
        "model": model,
        "num_envs": n_envs,
        "clip_obs": clip_obs,
        "env_kwargs": dict(params.get("env_kwargs") or {}),
    }


def check_args(args: RLlibArgs) -> None:
    """Raise ConfigError on an unknown env id or a non-positive count."""
    from baselines.rl.envs import check_env_id

    check_env_id(args.env)
    for name in ("timesteps", "iterations", "num_cpus", "envs_per_runner", "train_batch_size", "minibatch_size", "num_epochs"):
        value = getattr(args, name)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ConfigError(f"--{name.replace('_', '-')} must be a positive integer, got {value!r}")
    if args.num_env_runners < 0:
        raise ConfigError(f"--num-env-runners must be >= 0, got {args.num_env_runners}")
    if args.checkpoint_every < 1:
        raise ConfigError(f"--checkpoint-every must be >= 1, got {args.checkpoint_every}")


# --------------------------------------------------------------------- envs
def make_rllib_env(config: Mapping[str, Any]) -> Any:
    """RLlib env creator: ``config`` holds ``env_id``, ``seed_set`` and ``env_kwargs``.

    A Gymnasium id gives ``gym.make(...)`` with the SB3 baselines' keyword arguments; a PettingZoo
    id (``formation_v0``) gives its parallel env wrapped in ``ParallelPettingZooEnv``.
    """
    from baselines.rl import envs

    env_id = config["env_id"]
    seed_set = config.get("seed_set", envs.TRAIN_SEED_SET)
    env_kwargs = config.get("env_kwargs") or {}
    if envs.is_parallel_env(env_id):
        from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

        return ParallelPettingZooEnv(envs.make_parallel_env(env_id, seed_set, env_kwargs))
    import gymnasium as gym

    envs.check_training_seed_set(seed_set)
    return gym.make(env_id, **envs.env_kwargs_for(env_id, seed_set, env_kwargs))


def register(env_id: str) -> str:
    """Register :func:`make_rllib_env` with Ray Tune under ``mca_gym/<env_id>``; returns that name."""
    from ray.tune.registry import register_env

    name = ENV_NAME_PREFIX + env_id
    register_env(name, make_rllib_env)
    return name


def _shared_module(agent_id: Any, *args: Any, **kwargs: Any) -> str:
    return SHARED_MODULE_ID


def effective_training(args: RLlibArgs, settings: Mapping[str, Any]) -> dict[str, Any]:
    """``PPOConfig.training`` keyword arguments: the translated YAML with the command-line overrides."""
    training = dict(settings["training"])
    if args.train_batch_size is not None:
        training["train_batch_size_per_learner"] = args.train_batch_size
    if args.minibatch_size is not None:
        training["minibatch_size"] = args.minibatch_size
    if args.num_epochs is not None:
        training["num_epochs"] = args.num_epochs
    training["minibatch_size"] = min(training["minibatch_size"], training["train_batch_size_per_learner"])
    return training


def build_config(args: RLlibArgs, settings: Mapping[str, Any]) -> Any:
    """The ``PPOConfig`` of a run (new API stack)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    from baselines.rl.envs import TRAIN_SEED_SET, is_parallel_env

    multi_agent = is_parallel_env(args.env)
    training = effective_training(args, settings)
    num_envs = args.envs_per_runner or settings["num_envs"]
    clip_obs = settings["clip_obs"]

    def env_to_module(env: Any = None, spaces: Any = None, device: Any = None) -> list[Any]:
        from ray.rllib.connectors.env_to_module import MeanStdFilter

        return [] if clip_obs is None else [MeanStdFilter(multi_agent=multi_agent, clip_by_value=clip_obs)]

    config = (
        PPOConfig()
        .environment(
            register(args.env),
            env_config={"env_id": args.env, "seed_set": TRAIN_SEED_SET, "env_kwargs": settings["env_kwargs"]},
        )
        .env_runners(
            num_env_runners=args.num_env_runners,
            num_envs_per_env_runner=num_envs,
            env_to_module_connector=env_to_module,
        )
        .training(**training)
        .rl_module(model_config=DefaultModelConfig(**settings["model"]))
        .debugging(seed=args.seed)
    )
    if multi_agent:
        config = config.multi_agent(policies={SHARED_MODULE_ID}, policy_mapping_fn=_shared_module)
    return config


# -------------------------------------------------------------------- train
def run_name(args: RLlibArgs) -> str:
    """``<env>__rllib_ppo__s<seed>`` unless ``--run-name`` is given."""
    return args.run_name or f"{args.env}__rllib_ppo__s{args.seed}"


def _save(algo: Any, run_dir: Path) -> Path:
    final = run_dir / "checkpoint"
    tmp = run_dir / "checkpoint.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    algo.save_to_path(str(tmp.resolve()))
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    return final


def _write_json(path: Path, record: Mapping[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=2, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _finite_or_none(value: Any) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def train(args: RLlibArgs) -> Path:
    """Train (or resume) one run; returns its folder. Starts a local Ray unless one is running or ``address`` is given."""
    import ray
    from ray.rllib.utils.metrics import (
        ENV_RUNNER_RESULTS,
        EPISODE_RETURN_MEAN,
        NUM_ENV_STEPS_SAMPLED_LIFETIME,
        NUM_EPISODES_LIFETIME,
    )
    from tqdm.auto import tqdm

    from baselines.rl.train import git_commit, package_versions

    check_args(args)
    params = load_hyperparams("ppo", args.env)
    settings = rllib_ppo_settings(params)
    target = args.timesteps or int(params.get("n_timesteps", 1_000_000))
    run_dir = Path(args.out) / run_name(args)
    json_path = run_dir / TRAINING_JSON
    record: dict[str, Any] = {}
    if run_dir.exists() and not args.resume:
        raise ConfigError(f"{run_dir} exists; pass --resume to continue it or choose another --run-name")
    if args.resume and json_path.is_file():
        record = json.loads(json_path.read_text(encoding="utf-8"))
    run_dir.mkdir(parents=True, exist_ok=True)

    started_ray = False
    if not ray.is_initialized():
        ray.init(address=args.address, num_cpus=None if args.address else args.num_cpus, include_dashboard=False, log_to_driver=False)
        started_ray = True
    algo = build_config(args, settings).build_algo()
    try:
        if args.resume and (run_dir / "checkpoint").is_dir():
            algo.restore_from_path(str((run_dir / "checkpoint").resolve()))
        history: list[dict[str, Any]] = list(record.get("history", []))
        wall_before = float(record.get("wall_time_s", 0.0))
        timesteps = int(record.get("timesteps", 0))
        record.update(
            {
                "framework": "rllib",
                "algorithm": "ppo",
                "env_id": args.env,
                "seed": args.seed,
                "run_name": run_name(args),
                "args": asdict(args),
                "settings": settings,
                "training": effective_training(args, settings),
                "target_timesteps": target,
                "ray": {"address": args.address, "cluster_resources": ray.cluster_resources()},
                "package_versions": {**package_versions(), "ray": ray.__version__},
                "git_commit": git_commit(),
                "status": "running",
            }
        )
        start = time.perf_counter()
        done_iterations = 0
        with tqdm(total=target, initial=min(timesteps, target), unit="step", disable=None if args.progress_bar else True, file=sys.stderr) as bar:
            while timesteps < target and (args.iterations is None or done_iterations < args.iterations):
                result = algo.train()
                runner = result.get(ENV_RUNNER_RESULTS, {})
                new_timesteps = int(runner.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, timesteps))
                bar.update(max(0, min(new_timesteps, target) - min(timesteps, target)))
                timesteps = new_timesteps
                done_iterations += 1
                history.append(
                    {
                        "iteration": len(history) + 1,
                        "timesteps": timesteps,
                        "episodes": int(runner.get(NUM_EPISODES_LIFETIME, 0)),
                        "episode_return_mean": _finite_or_none(runner.get(EPISODE_RETURN_MEAN)),
                        "wall_time_s": wall_before + time.perf_counter() - start,
                    }
                )
                record.update({"history": history, "timesteps": timesteps, "wall_time_s": wall_before + time.perf_counter() - start})
                if done_iterations % args.checkpoint_every == 0:
                    _save(algo, run_dir)
                    _write_json(json_path, record)
        _save(algo, run_dir)
        wall = wall_before + time.perf_counter() - start
        record.update(
            {
                "status": "finished" if timesteps >= target else "stopped",
                "timesteps": timesteps,
                "wall_time_s": wall,
                "steps_per_second": timesteps / wall if wall > 0 else None,
                "checkpoint": "checkpoint",
            }
        )
        _write_json(json_path, record)
    finally:
        algo.stop()
        if started_ray:
            ray.shutdown()
    return run_dir


class _DefaultsOnceFormatter(argparse.HelpFormatter):
    """Appends "(default: X)" to an option's help only where it tells something: the option
    takes a value, its default is not None, and the help does not already state it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.nargs == 0 or action.default is None or action.default is argparse.SUPPRESS or "default" in text:
            return text
        return text + " (default: %(default)s)"


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    d = RLlibArgs()
    p = argparse.ArgumentParser(
        prog="python -m baselines.rl.train_rllib",
        description="Train PPO with RLlib (new API stack) on an mca_gym env, on a local Ray or an existing cluster.",
        formatter_class=_DefaultsOnceFormatter,
    )
    p.add_argument("--env", default=d.env, help="formation_v0 (shared-parameter followers) or a Gymnasium id such as MCAWaypoint-v0")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the run (RLlib's debugging seed); part of the run name")
    p.add_argument("--timesteps", type=int, default=d.timesteps, help="env steps to reach (default: ppo.yml's n_timesteps)")
    p.add_argument("--iterations", type=int, default=d.iterations, help="stop after this many training iterations of this invocation (default: when --timesteps is reached)")
    p.add_argument("--address", default=d.address, help="Ray cluster address (auto, ray://host:10001); default: start a local Ray")
    p.add_argument("--num-cpus", type=int, default=d.num_cpus, help="CPUs of the local Ray (default: all)")
    p.add_argument("--num-env-runners", type=int, default=d.num_env_runners, help="sampling actors (0: sample in the driver)")
    p.add_argument("--envs-per-runner", type=int, default=d.envs_per_runner, help="env copies per runner (default: ppo.yml's n_envs)")
    p.add_argument("--train-batch-size", type=int, default=d.train_batch_size, help="transitions per iteration (default: n_steps * n_envs of ppo.yml)")
    p.add_argument("--minibatch-size", type=int, default=d.minibatch_size, help="SGD minibatch (default: ppo.yml's batch_size)")
    p.add_argument("--num-epochs", type=int, default=d.num_epochs, help="SGD epochs per iteration (default: ppo.yml's n_epochs)")
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, help="iterations between checkpoints")
    p.add_argument("--out", default=d.out, help="folder under which the run folder is created")
    p.add_argument("--run-name", default=d.run_name, help="run folder name (default: ENV__rllib_ppo__sSEED)")
    p.add_argument("--resume", action="store_true", help="continue the run from its checkpoint")
    p.add_argument("--no-progress-bar", dest="progress_bar", action="store_false", help="hide the progress bar (shown by default)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; exit 2 with one line on a configuration error or a missing Ray."""
    args = RLlibArgs(**vars(build_parser().parse_args(argv)))
    try:
        import ray  # noqa: F401
    except ImportError:
        print("error: RLlib training needs Ray: pip install 'mca-gym[ray]'", file=sys.stderr)
        return 2
    try:
        run_dir = train(args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"run folder: {run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
