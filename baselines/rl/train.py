"""Train a stable-baselines3 agent on an mca_gym environment (resumable).

    python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --seed 1
    python -m baselines.rl.train --env MCAWaypoint-v0 --algo sac --seed 1 --timesteps 300000
    python -m baselines.rl.train --env formation_v0 --algo ppo --seed 1        # shared-parameter PPO
    python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --seed 1 --resume   # continue a run

Hyperparameters come from ``baselines/rl/hyperparams/<algo>.yml`` (``default:`` block, then the
env's block, then ``--hyperparams KEY=VALUE`` overrides). Training envs draw layouts from the
``train`` seed suite; the EvalCallback evaluates on the first ``--n-eval-episodes`` layouts of
the ``validation`` suite. The ``test`` suite is never used.

A run writes ``<out>/<env>__<algo>__s<seed>/``:

- ``model.zip`` and ``vecnormalize.pkl``: the final policy and its observation statistics (the
  leaderboard's ``--policy sb3:ALGO:RUN/model.zip`` picks the statistics up beside the model);
- ``best/model.zip``, ``best/vecnormalize.pkl``, ``best/best.json``: the best on validation;
- ``training.json``: algorithm, env, seed, timesteps, wall time, hyperparameters, versions;
- ``checkpoints/``: the resumable state (``latest.json`` names the last complete checkpoint);
- ``logs/segment_<k>/progress.csv`` (and TensorBoard files with ``--tensorboard``),
  ``monitor/*.monitor.csv``, ``evaluations.npz``.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Sequence

from baselines.rl import config as cfg
from baselines.rl.config import TrainArgs

SEGMENT_SEED_STRIDE = 100_003
"""Segment k of a resumed run seeds its envs and RNGs with ``seed + k * SEGMENT_SEED_STRIDE`` (new layouts, not a replay)."""

TRAINING_JSON = "training.json"


# ------------------------------------------------------------------------ CLI
def build_parser() -> argparse.ArgumentParser:
    """An argparse parser with one ``--kebab-case`` flag per field of :class:`TrainArgs` (help from its docstrings)."""
    parser = argparse.ArgumentParser(
        prog="python -m baselines.rl.train",
        description="Train a stable-baselines3 agent (PPO, SAC, TD3) on an mca_gym environment.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    helps = cfg.field_help(TrainArgs)
    for f in dataclasses.fields(TrainArgs):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        kwargs: dict[str, Any] = {"dest": f.name, "default": default, "help": helps.get(f.name, "")}
        if f.name == "algo":
            kwargs["choices"] = [*cfg.ALGO_NAMES, "fast-ppo"]
        flags = [flag]
        if f.name == "vec_env":
            kwargs["choices"] = ["dummy", "subproc", "native"]
            flags.append("--vec")
        if f.type in ("bool", bool):
            if default:
                kwargs["action"] = argparse.BooleanOptionalAction
            else:
                kwargs["action"] = "store_true"
        elif f.name == "hyperparams":
            kwargs["nargs"] = "*"
            kwargs["metavar"] = "KEY=VALUE"
        elif f.type in ("int", int, "int | None"):
            kwargs["type"] = int
        elif f.type in ("float | None",):
            kwargs["type"] = float
        else:
            kwargs["type"] = str
        parser.add_argument(*flags, **kwargs)
    return parser


def parse_args(argv: Sequence[str] | None = None) -> TrainArgs:
    """Parse command-line flags into :class:`TrainArgs`."""
    return TrainArgs(**vars(build_parser().parse_args(argv)))


def run_name(args: TrainArgs) -> str:
    """``<env>__<algo>__s<seed>`` unless ``--run-name`` is given."""
    return args.run_name or f"{args.env}__{args.algo}__s{args.seed}"


# ------------------------------------------------------------------- records
def package_versions() -> dict[str, str | None]:
    """Versions of Python and of the packages that shape a result."""
    from importlib import metadata

    out: dict[str, str | None] = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in ("mca-gym", "stable-baselines3", "sb3-contrib", "torch", "gymnasium", "numpy", "pettingzoo", "supersuit", "pymunk", "PyYAML"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    if out["mca-gym"] is None:
        import mca_gym

        out["mca-gym"] = getattr(mca_gym, "__version__", None)
    return out


def git_commit() -> str | None:
    """The checked-out commit of the repository (read only), or None."""
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def read_training_json(run_dir: Path) -> dict[str, Any] | None:
    path = run_dir / TRAINING_JSON
    if not path.is_file():
        return None
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def tensorboard_available() -> bool:
    return importlib.util.find_spec("tensorboard") is not None


# ---------------------------------------------------------------------- train
def _check_args(args: TrainArgs) -> None:
    from baselines.rl.envs import check_env_id

    cfg.algo_class(args.algo)
    check_env_id(args.env)
    if args.vec_env not in ("dummy", "subproc", "native"):
        raise cfg.ConfigError(f"--vec-env must be dummy, subproc or native, got {args.vec_env!r}")
    from baselines.rl.envs import has_native_vector_env

    if args.vec_env == "native" and not has_native_vector_env(args.env):
        raise cfg.ConfigError(f"--vec native: {args.env} has no native vector env (the MCAWaypoint ids have)")
    for name in ("timesteps", "n_envs"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise cfg.ConfigError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    if args.torch_threads < 1:
        raise cfg.ConfigError(f"--torch-threads must be >= 1, got {args.torch_threads}")
    for name in ("eval_freq", "n_eval_episodes", "checkpoint_freq"):
        if getattr(args, name) < 0:
            raise cfg.ConfigError(f"--{name.replace('_', '-')} must be >= 0")
    from baselines.rl.envs import is_parallel_env

    if is_parallel_env(args.env) and args.algo != "ppo":
        raise cfg.ConfigError(f"--env {args.env} is trained with shared-parameter PPO only (--algo ppo), got --algo {args.algo}")
    if args.init_from is not None:
        from baselines.rl.warm_start import check_init

        check_init(args.init_from, args.init_log_std)
    elif args.init_log_std is not None:
        raise cfg.ConfigError("--init-log-std needs --init-from")


def train(args: TrainArgs) -> Path:
    """Run (or resume) one training run; returns the run folder."""
    _check_args(args)
    import torch

    from baselines.rl import envs as envs_mod
    from baselines.rl.imitation import hardware
    from baselines.rl.callbacks import (
        ResumableCheckpoint,
        SaveBestModel,
        ValidationEvalCallback,
        latest_checkpoint,
        save_model_and_stats,
        write_json,
    )
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    torch.set_num_threads(args.torch_threads)
    from baselines.rl.features import set_lookahead_backend

    try:
        set_lookahead_backend(args.lookahead_backend)
    except ValueError as exc:
        raise cfg.ConfigError(f"--lookahead-backend: {exc}") from exc
    algo_cls = cfg.algo_class(args.algo)
    run_dir = Path(args.out) / run_name(args)
    ckpt_dir = run_dir / "checkpoints"
    found = latest_checkpoint(ckpt_dir) if ckpt_dir.exists() else None
    record = read_training_json(run_dir)

    if found is None and (record is not None or (run_dir / "model.zip").exists()):
        if not args.resume:
            raise cfg.ConfigError(f"{run_dir} already exists; pass --resume to continue it or choose another --out/--run-name")
        # Killed before its first checkpoint: nothing to resume, start over.
        print(f"{run_dir}: no checkpoint to resume from; starting the run over", file=sys.stderr)
        for stale in ("monitor", "logs", "best"):
            shutil.rmtree(run_dir / stale, ignore_errors=True)
        (run_dir / "evaluations.npz").unlink(missing_ok=True)
        record = None
    if found is not None and not args.resume:
        raise cfg.ConfigError(f"{run_dir} already has checkpoints; pass --resume to continue it or choose another --out/--run-name")
    resuming = found is not None

    # ---------------------------------------------------------------- settings
    if resuming:
        assert record is not None, f"{run_dir}: checkpoints without training.json"
        if record["algorithm"] != args.algo or record["env_id"] != args.env or record["seed"] != args.seed:
            raise cfg.ConfigError(f"{run_dir} was trained as {record['env_id']}/{record['algorithm']}/s{record['seed']}")
        params = record["hyperparameters"]
        first = record.get("segments", [{}])[0].get("args", {})
        if (args.hyperparams, args.hyperparams_file) != (first.get("hyperparams", []), first.get("hyperparams_file")):
            warnings.warn("--resume keeps the run's saved hyperparameters; changed --hyperparams/--hyperparams-file are ignored")
        n_envs = int(record["n_envs"])
        if args.n_envs is not None and args.n_envs != n_envs:
            warnings.warn(f"--resume keeps the run's n_envs={n_envs} (got --n-envs {args.n_envs})")
        total = int(args.timesteps or record["total_timesteps"])
        segment = len(record.get("segments", []))
        wall_before = float(record.get("wall_time_s", 0.0))
        segments = list(record.get("segments", []))
    else:
        params = cfg.load_hyperparams(args.algo, args.env, args.hyperparams_file, args.hyperparams)
        n_envs = int(args.n_envs or params.get("n_envs", 1))
        total = int(args.timesteps or params.get("n_timesteps", 1_000_000))
        segment, wall_before, segments = 0, 0.0, []
    if resuming and total <= int(found[1]["num_timesteps"]):
        print(f"{run_dir}: {found[1]['num_timesteps']} steps done, target {total}: nothing to train")
        return run_dir
    env_kwargs = params.get("env_kwargs") or {}
    norm = cfg.normalize_settings(params)
    run_seed = args.seed + segment * SEGMENT_SEED_STRIDE
    run_dir.mkdir(parents=True, exist_ok=True)

    # -------------------------------------------------------------------- envs
    venv = envs_mod.make_vec_env(
        args.env, n_envs, run_seed, envs_mod.TRAIN_SEED_SET, cfg.training_env_kwargs(params, args.env), args.vec_env,
        monitor_dir=str(run_dir / "monitor"),
    )
    eval_env = None
    has_layouts = envs_mod.is_mca_env(args.env) or envs_mod.is_parallel_env(args.env)  # the project's envs
    if args.eval_freq > 0 and args.n_eval_episodes > 0:
        layouts = envs_mod.validation_layouts(args.n_eval_episodes) if has_layouts else None
        eval_env = envs_mod.make_vec_env(args.env, 1, 0, envs_mod.EVAL_SEED_SET, env_kwargs, "dummy", layout_seeds=layouts)
    from baselines.rl.shaping import wrap_for_training

    venv, eval_env = wrap_for_training(
        venv, eval_env, params.get("approach_shaping"), float(params.get("gamma", 0.99)),
        params.get("final_leg_progress", "distance"), cfg.progress_weight(params), params.get("clearance_cost"),
    )
    from baselines.rl.residual import reference_path, residual_spec, wrap_residual

    venv, eval_env = wrap_residual(venv, eval_env, params.get("residual"), args.env, env_kwargs)
    ckpt_norm = None
    if resuming and (found[0] / "vecnormalize.pkl").is_file():
        ckpt_norm = str(found[0] / "vecnormalize.pkl")
    venv = envs_mod.normalize(venv, norm, training=True, load_path=ckpt_norm)
    if eval_env is not None:
        eval_env = envs_mod.normalize(eval_env, norm, training=False)

    # ------------------------------------------------------------------- model
    warm_started = (record or {}).get("warm_start") if resuming else None
    if resuming:
        model = algo_cls.load(found[0] / "model.zip", env=venv, device=args.device)
        if isinstance(model, OffPolicyAlgorithm) and (found[0] / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(found[0] / "replay_buffer.pkl")
        model.set_random_seed(run_seed)
        model.verbose = args.verbose
    else:
        kwargs = cfg.algo_kwargs(params, venv.action_space)
        model = algo_cls(env=venv, seed=args.seed, verbose=args.verbose, device=args.device, **kwargs)
        if args.init_from is not None:
            from baselines.rl.warm_start import warm_start

            warm_started = warm_start(model, args.init_from, args.init_log_std)
    done_before = int(model.num_timesteps)

    formats = (["stdout"] if args.verbose else []) + ["csv"]
    if args.tensorboard:
        if tensorboard_available():
            formats.append("tensorboard")
        else:
            warnings.warn("--tensorboard: the tensorboard package is not installed; TensorBoard logging skipped")
    model.set_logger(configure(str(run_dir / "logs" / f"segment_{segment}"), formats))

    # --------------------------------------------------------------- records
    started = time.time()
    seg = {
        "index": segment,
        "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "start_timesteps": done_before,
        "seed": run_seed,
        "args": cfg.args_to_dict(args),
    }
    base_record = {
        "algorithm": args.algo,
        "warm_start": warm_started,
        "sb3_class": algo_cls.__name__,
        "env_id": args.env,
        "seed": args.seed,
        "run_name": run_name(args),
        "policy_spec": f"sb3:{args.algo}:{run_dir / 'model.zip'}"
        if params.get("residual") is None
        else residual_spec(args.algo, params["residual"]["bound"], str(run_dir / "model.zip")),
        "model": "model.zip",
        "vecnormalize": "vecnormalize.pkl" if norm is not None else None,
        "best_model": "best/model.zip",
        "observation_format": "flat" if envs_mod.is_mca_env(args.env) else None,
        "train_seed_set": envs_mod.TRAIN_SEED_SET,
        "eval_seed_set": envs_mod.EVAL_SEED_SET,
        "eval_layouts": None if eval_env is None or not has_layouts else envs_mod.validation_layouts(args.n_eval_episodes),
        "total_timesteps": total,
        "n_envs": n_envs,
        "num_envs_vectorized": int(venv.num_envs),
        "vec_env": args.vec_env,
        "normalize": norm,
        "hyperparameters": params,
        "args": cfg.args_to_dict(args),
        "torch_threads": args.torch_threads,
        "device": args.device,
        "package_versions": package_versions(),
        "hardware": dict(hardware(), device=args.device),
        "git_commit": git_commit(),
        "pid": os.getpid(),
        "host": platform.node(),
    }

    eval_cb = None

    def current_record(status: str, timesteps: int) -> dict[str, Any]:
        wall = time.time() - started
        this = dict(seg, end_timesteps=timesteps, wall_time_s=round(wall, 2))
        rec = dict(base_record)
        if params.get("residual") is not None:  # the reference is queried once per training step
            rec.update(method=f"residual-{args.algo}", expert=reference_path(args.env), expert_queries=timesteps, env_steps=timesteps)
        elif warm_started and warm_started.get("expert"):  # fine-tuning an imitation learner: dagger-ppo
            rec.update(
                method=f"{warm_started['source_method']}-{args.algo}", expert=warm_started["expert"],
                expert_queries=warm_started["expert_queries"], env_steps=warm_started["source_env_steps"] + timesteps,
            )
        elif warm_started and "source_env_steps" in warm_started:  # fine-tuning an RL learner: its whole cost
            rec.update(env_steps=warm_started["source_env_steps"] + timesteps)
        rec.update(
            status=status,
            timesteps=timesteps,
            wall_time_s=round(wall_before + wall, 2),
            steps_per_second=round((timesteps - done_before) / wall, 1) if wall > 0 else None,
            segments=segments + [this],
        )
        if eval_cb is not None:
            state = eval_cb.state()
            rec["round_history"] = state.pop("history")  # one row per evaluation: baselines.rl.plot_curves draws it
            rec["eval"] = dict(state, last_success_rate=eval_cb.last_success_rate)
        return rec

    def state_fn() -> dict[str, Any]:
        out = {"wall_time_s": round(wall_before + time.time() - started, 2), "segment": segment}
        if eval_cb is not None:
            out["eval"] = eval_cb.state()
        return out

    write_json(run_dir / TRAINING_JSON, current_record("running", done_before))

    # ------------------------------------------------------------- callbacks
    callbacks = []
    checkpoint = ResumableCheckpoint(
        ckpt_dir,
        args.checkpoint_freq,
        save_replay_buffer=args.save_replay_buffer,
        state_fn=state_fn,
        on_save=lambda state: write_json(run_dir / TRAINING_JSON, current_record("running", state["num_timesteps"])),
        verbose=args.verbose,
    )
    callbacks.append(checkpoint)
    if params.get("e_dis_schedule") is not None:
        from baselines.rl.curriculum import EDisSchedule, EDisScheduleCallback

        callbacks.append(EDisScheduleCallback(EDisSchedule.from_mapping(params["e_dis_schedule"]), total))
    if eval_env is not None:
        # A formation's followers are several entries of one episode (the eval env holds one formation).
        entries = eval_env.num_envs if envs_mod.is_parallel_env(args.env) else 1
        eval_cb = ValidationEvalCallback(
            eval_env,
            eval_seed=0,
            clock=(lambda: wall_before + time.time() - started) if has_layouts else None,
            entries_per_episode=entries,
            n_eval_episodes=args.n_eval_episodes * entries,
            eval_freq=max(1, args.eval_freq // venv.num_envs),
            log_path=str(run_dir),  # -> RUN/evaluations.npz
            deterministic=True,
            callback_on_new_best=SaveBestModel(run_dir / "best"),
            verbose=args.verbose,
        )
        if resuming:
            eval_cb.restore(found[1].get("eval", {}), run_dir / "evaluations.npz")
        callbacks.append(eval_cb)

    # ------------------------------------------------------------------ learn
    remaining = total - done_before
    planned = planned_timesteps(model, done_before, total)
    if remaining > 0 and planned != total:
        print(f"note: {timesteps_note(model, total, planned)}", file=sys.stderr)
    status = "finished"
    previous_handler = None
    if remaining > 0:
        if sys.platform != "win32" and _in_main_thread():
            previous_handler = signal.signal(signal.SIGTERM, _raise_interrupt)
        try:
            model.learn(
                total_timesteps=remaining,
                callback=callbacks,
                reset_num_timesteps=not resuming,
                progress_bar=args.progress_bar,
                tb_log_name="tb",
            )
        except KeyboardInterrupt:
            status = "interrupted"
            buffer = getattr(model, "rollout_buffer", None)
            if buffer is not None and not buffer.full:
                # PPO: the half-collected rollout was never trained on; do not count it.
                model.num_timesteps -= buffer.pos * model.n_envs
            print(f"interrupted at {model.num_timesteps} steps; saving a checkpoint (resume with --resume)", file=sys.stderr)
        finally:
            if previous_handler is not None:
                signal.signal(signal.SIGTERM, previous_handler)

    # ------------------------------------------------------------------- save
    steps = int(model.num_timesteps)
    if found is None or steps != done_before:
        checkpoint.save()
    save_model_and_stats(model, run_dir)
    write_json(run_dir / TRAINING_JSON, current_record(status, steps))
    venv.close()
    if eval_env is not None:
        eval_env.close()
    if status == "interrupted":
        raise KeyboardInterrupt
    return run_dir


def collection_chunk(model: Any) -> int | None:
    """Env steps SB3 collects between two checks of the step budget, or None when not fixed.

    On-policy (PPO): one rollout, ``n_steps * n_envs``. Off-policy (SAC, TD3): one round of
    ``train_freq`` steps of every env, ``train_freq * n_envs`` (None for a frequency in episodes).
    """
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
    from stable_baselines3.common.type_aliases import TrainFrequencyUnit

    if isinstance(model, OnPolicyAlgorithm):
        return int(model.n_steps) * int(model.n_envs)
    freq = getattr(model, "train_freq", None)
    if freq is None or freq.unit != TrainFrequencyUnit.STEP:
        return None
    return int(freq.frequency) * int(model.n_envs)


def planned_timesteps(model: Any, start: int, total: int) -> int:
    """The step count SB3 will stop at when asked for ``total`` from ``start``: it finishes
    every collection chunk it begins, so ``total`` rounds up to ``start`` plus whole chunks."""
    chunk = collection_chunk(model)
    if chunk is None or total <= start:
        return total
    return start + -(-(total - start) // chunk) * chunk


def timesteps_note(model: Any, total: int, planned: int) -> str:
    """One line saying that ``--timesteps total`` trains ``planned`` steps, and why."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    chunk = collection_chunk(model)
    if isinstance(model, OnPolicyAlgorithm):
        unit = f"rollouts of {chunk} steps (n_steps {model.n_steps} x n_envs {model.n_envs})"
    else:
        unit = f"rounds of {chunk} steps (train_freq {model.train_freq.frequency} x n_envs {model.n_envs})"
    name = type(model).__name__
    return f"--timesteps {total} trains {planned} steps: {name} collects whole {unit}; ask for a multiple of {chunk} to get exactly that"


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _raise_interrupt(signum, frame) -> None:  # noqa: ARG001
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; configuration errors exit with status 2 and a one-line message."""
    parser = build_parser()
    args = TrainArgs(**vars(parser.parse_args(argv)))
    try:
        if args.algo == "fast-ppo":  # large-batch PPO on the native batched env (baselines.rl.fast_ppo)
            from baselines.rl.fast_ppo import train_fast

            run_dir = train_fast(args)
        else:
            run_dir = train(args)
    except cfg.ConfigError as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:
        return 130
    print(f"run folder: {run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
