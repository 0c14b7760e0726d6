"""Copy finished training runs into the repo as shipped baselines, with their training details.

    python -m baselines.rl.ship runs/MCAWaypoint-v0__ppo__s1 runs/MCAWaypoint-v0__ppo__s2 runs/MCAWaypoint-v0__ppo__s3

For each run folder this copies the policy chosen on the **validation** layouts during training
(``best/``, the EvalCallback's best mean reward; ``--which final`` takes the last model instead)
to ``baselines/rl/checkpoints/<run name>/`` as ``model.zip`` + ``vecnormalize.pkl`` +
``training.json``, and writes one training-details file for the method,
``baselines/rl/checkpoints/<env>__<algo>.training.json`` (a list, one object per run: algorithm,
env, seed, timesteps, wall time, steps/s, hyperparameters, which checkpoint and its validation
score), to pass to ``mca-leaderboard evaluate --training-info``. It prints that command.
The test suite plays no part in choosing what is shipped.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

DEFAULT_DEST = Path("baselines/rl/checkpoints")
KEEP_FIELDS = (
    "algorithm", "sb3_class", "env_id", "seed", "run_name", "observation_format", "train_seed_set", "eval_seed_set",
    "eval_layouts", "total_timesteps", "n_envs", "normalize", "hyperparameters", "torch_threads", "device",
    "package_versions", "git_commit", "status", "timesteps", "wall_time_s", "steps_per_second", "eval",
    "method", "expert", "loss", "expert_queries", "env_steps", "eval_env_steps", "rounds", "dataset_size",
    "best_round", "round_history", "resumed_from_round", "hardware", "warm_start",
)
"""The fields of a run's training.json that are shipped (machine paths and pids are dropped); the
second line holds those of the imitation runs (``baselines.rl.imitation``) and of a fine-tuning's
source (``warm_start``)."""
CURVES = "curves.csv"
"""Learning curves written beside a run's model (imitation runs); copied when present."""


def _read(path: Path) -> dict[str, Any]:
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def ship_run(run_dir: Path, dest: Path, which: str = "best", method: str | None = None) -> dict[str, Any]:
    """Copy one run's chosen model and statistics to ``dest/<run name>/``; returns its training details.

    ``method`` names the entry in both records (the shipped ``training.json`` and the details)
    when the run's own method (or algorithm) is not its name, e.g. ``ppo-curriculum``.

    Raises:
        FileNotFoundError: the run has no training.json or no such model.
    """
    record = _read(run_dir / "training.json")
    if record.get("status") != "finished":
        raise ValueError(f"{run_dir}: status {record.get('status')!r}; ship finished runs only")
    src = run_dir / "best" if which == "best" else run_dir
    model, stats = src / "model.zip", src / "vecnormalize.pkl"
    for path in (model, stats):
        if not path.is_file():
            raise FileNotFoundError(f"{path} not found")
    selected: dict[str, Any] = {"which": which}
    if which == "best" and (src / "best.json").is_file():
        selected.update(_read(src / "best.json"))
    out = dest / record["run_name"]
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model, out / "model.zip")
    shutil.copyfile(stats, out / "vecnormalize.pkl")
    if (run_dir / CURVES).is_file():
        shutil.copyfile(run_dir / CURVES, out / CURVES)
    shipped = {k: record[k] for k in KEEP_FIELDS if k in record}
    if method is not None:
        shipped["method"] = method
    shipped["shipped_checkpoint"] = selected
    (out / "training.json").write_text(json.dumps(shipped, indent=2) + "\n", encoding="utf-8")
    info = {
        "algorithm": record["algorithm"],
        "env_id": record["env_id"],
        "seed": record["seed"],
        "run_name": record["run_name"],
        "total_timesteps": record.get("timesteps", record.get("total_timesteps", record.get("env_steps"))),
        "n_envs": record.get("n_envs"),
        "wall_time_s": record.get("wall_time_s"),
        "steps_per_second": record.get("steps_per_second"),
        "hyperparameters": record.get("hyperparameters"),
        "checkpoint": selected,
        "git_commit": record.get("git_commit"),
    }
    if "method" in record:  # imitation: what it imitated, at what cost, where
        info.update({k: record.get(k) for k in ("method", "expert", "expert_queries", "env_steps", "rounds", "hardware")})
    if method is not None:
        info["method"] = method
    if record.get("warm_start"):  # a fine-tuning: where it started and what that cost
        info["warm_start"] = record["warm_start"]
        if record.get("env_steps") is not None:  # the source's steps and this run's
            info["env_steps"] = record["env_steps"]
    return info


def shipped_spec(info: dict[str, Any], dest: Path) -> str:
    """The leaderboard spec of a shipped run: ``sb3:ALGO:PATH``, or ``residual:ALGO:BOUND:PATH`` for residual RL."""
    path = f"{dest / info['run_name']}/model.zip"
    residual = (info.get("hyperparameters") or {}).get("residual")
    if residual is not None:
        from baselines.rl.residual import residual_spec

        return residual_spec(info["algorithm"], residual["bound"], path)
    return f"sb3:{info['algorithm']}:{path}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; exit 2 with one line on a bad run folder."""
    p = argparse.ArgumentParser(prog="python -m baselines.rl.ship", description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="finished run folders of one env and algorithm (one per seed)")
    p.add_argument("--which", choices=["best", "final"], default="best", help="best on validation (default) or the last model")
    p.add_argument("--dest", type=Path, default=DEFAULT_DEST, help="where shipped checkpoints go")
    p.add_argument(
        "--name", default=None,
        help="the entry's method name (default: the runs' method, else their algorithm), e.g. ppo-curriculum for a "
        "variant of the same algorithm; it names the training-details file and the evaluate command's --name",
    )
    args = p.parse_args(argv)
    if args.name is not None and (not args.name or any(c in args.name for c in "/\\ ")):
        print(f"error: --name must be a non-empty name without spaces or slashes, got {args.name!r}", file=sys.stderr)
        return 2
    try:
        infos = [ship_run(run, args.dest, args.which, args.name) for run in args.runs]
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    methods = {(i["env_id"], i.get("method", i["algorithm"])) for i in infos}
    if len(methods) != 1:
        print(f"error: the runs mix env/algorithm pairs {sorted(methods)}; ship one method at a time", file=sys.stderr)
        return 2
    env_id, algo = methods.pop()
    info_path = args.dest / f"{env_id}__{algo}.training.json"
    info_path.write_text(json.dumps(infos, indent=2) + "\n", encoding="utf-8")
    policies = " ".join(f"--policy {shipped_spec(i, args.dest)}" for i in infos)
    print(f"wrote {info_path}\nmca-leaderboard evaluate --env {env_id} {policies} --name {algo} --training-info {info_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
