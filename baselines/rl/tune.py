"""Hyperparameter search with Optuna on validation layouts (rl-zoo style), for PPO and SAC.

Each trial trains from the YAML's hyperparameters (``baselines/rl/hyperparams/<algo>.yml``)
with a sampled subset replaced, for a fixed budget of env steps, and is scored every
``--eval-every`` steps on the first ``--n-eval-episodes`` validation layouts (the test suite is
never used) by :func:`validation_score`: 1 per success, else a tenth of the fraction of waypoints
passed.
The TPE sampler is seeded; the median pruner stops a trial whose intermediate score is below the
median of earlier trials at the same step. The study lives in an SQLite file, so a rerun with
the same ``--study-dir`` continues it (``load_if_exists``) until ``--trials`` trials are complete.

Results: ``<study-dir>/trials.csv`` (every trial: its parameters, state, value) and the best
trial's hyperparameters as a YAML file usable with ``python -m baselines.rl.train
--hyperparams-file``, by default ``baselines/rl/hyperparams/tuned/<algo>_<env>.yml``, with a
copy of the table beside it (``<algo>_<env>.trials.csv``).

    python -m baselines.rl.tune --algo ppo --env MCAWaypoint-v0 --trials 20 --budget 200000
    python -m baselines.rl.tune --algo sac --hyperparams-file baselines/rl/hyperparams/sac_lookahead.yml \
        --lookahead-backend numba --hyperparams 'approach_shaping={weight: 10.0, scale: 1.0, final_heading_weight: 1.0}'

With ``--hyperparams-file`` the trials start from that YAML instead, and the defaults of
``--study-dir`` and ``--best-out`` take its name (``runs/tune/sac_lookahead_<env>``,
``hyperparams/tuned/sac_lookahead_<env>.yml``). Fixed ``--hyperparams`` keep a sampled key at the
file's value (above: the recipe's shaping, which ``sample_sac`` would otherwise draw).

Needs the ``tune`` extra (``pip install -e .[tune]``: optuna).
"""

from __future__ import annotations

import argparse
import copy
import csv
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import yaml

from baselines.rl import config as cfg
from baselines.rl import envs as envs_mod
from baselines.rl.shaping import wrap_for_training

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
FAILURE_CREDIT = 0.1
"""Score of a failed validation episode per unit fraction of waypoints passed (a success scores 1)."""
ALGOS = ("ppo", "sac")


# ------------------------------------------------------------------ search spaces
def sample_ppo(trial: Any) -> dict[str, Any]:
    """PPO's search space (rl-zoo's, narrowed to what a 2-core budget can explore), with the final-leg devices."""
    n_steps = trial.suggest_categorical("n_steps", [256, 512, 1024])
    params = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "n_steps": n_steps,
        "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256]),
        "n_epochs": trial.suggest_categorical("n_epochs", [5, 10]),
        "gamma": trial.suggest_categorical("gamma", [0.98, 0.99, 0.995]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-6, 1e-2, log=True),
        "policy_kwargs": {
            "net_arch": {"small": {"pi": [64, 64], "vf": [64, 64]}, "medium": {"pi": [256, 256], "vf": [256, 256]}}[
                trial.suggest_categorical("net_arch", ["small", "medium"])
            ],
            "log_std_init": trial.suggest_float("log_std_init", -2.0, 0.0),
        },
        "approach_shaping": _sample_shaping(trial),
    }
    params["approach_shaping"]["final_heading_weight"] = trial.suggest_categorical("approach_shaping_final_heading_weight", [0.0, 1.0])
    params["final_leg_progress"] = trial.suggest_categorical("final_leg_progress", ["distance", "best"])
    params["env_kwargs"] = {"reward_weights": {"success": trial.suggest_categorical("success_weight", [10.0, 50.0])}}
    return params


def _sample_shaping(trial: Any) -> dict[str, float]:
    """The shaping's two weights (baselines/rl/shaping.py); sigma and R stay at their defaults."""
    return {
        "weight": trial.suggest_categorical("approach_shaping_weight", [0.0, 2.0]),
        "heading_weight": trial.suggest_categorical("approach_shaping_heading_weight", [0.0, 0.5, 1.0]),
    }


def sample_sac(trial: Any) -> dict[str, Any]:
    """SAC's search space."""
    train_freq = trial.suggest_categorical("train_freq", [1, 4, 8])
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [128, 256]),
        "gamma": trial.suggest_categorical("gamma", [0.98, 0.99]),
        "tau": trial.suggest_categorical("tau", [0.005, 0.01, 0.02]),
        "train_freq": train_freq,
        "gradient_steps": train_freq,
        "learning_starts": trial.suggest_categorical("learning_starts", [1000, 5000]),
        "policy_kwargs": {"net_arch": {"medium": [256, 256], "big": [400, 300]}[trial.suggest_categorical("net_arch", ["medium", "big"])]},
        "approach_shaping": _sample_shaping(trial),
    }


SAMPLERS: dict[str, Callable[[Any], dict[str, Any]]] = {"ppo": sample_ppo, "sac": sample_sac}


# ------------------------------------------------------------------ one trial
def waypoint_counts(env_id: str, layouts: Sequence[int]) -> list[int]:
    """How many waypoints each validation layout has (from the generator, as the env draws them)."""
    import gymnasium as gym

    from mca_gym.scenarios.generator import generate_scenario

    difficulty = gym.spec(env_id).kwargs.get("difficulty", "cluttered")
    return [len(generate_scenario(seed, difficulty).waypoints) for seed in layouts]


def validation_score(model: Any, eval_env: Any, counts: Sequence[int]) -> float:
    """Mean over the validation layouts of 1 for a success, else FAILURE_CREDIT times the fraction of waypoints passed.

    Success alone is 0 for every trial early in training, which leaves the sampler and the pruner
    blind; the passed fraction ranks such trials. It is scaled down because PPO's usual failure
    passes every intermediate waypoint and misses the final one: at full weight such a trial
    scored 0.78 (study of 2026-12-16, trial 4) while 1M steps of it reached 3-30% validation
    success. With a tenth, success dominates and the fraction only breaks ties between failures.
    """
    from stable_baselines3.common.evaluation import evaluate_policy

    eval_env.seed(0)  # a seeded reset restarts LayoutCycle: every evaluation plays the same layouts
    scores: list[float] = []

    def on_step(locals_: dict[str, Any], _globals: dict[str, Any]) -> None:
        if locals_["done"]:
            info = locals_["info"]
            n = counts[len(scores) % len(counts)]
            scores.append(1.0 if info.get("is_success", False) else FAILURE_CREDIT * float(info.get("waypoint_index", 0)) / n)

    evaluate_policy(model, eval_env, n_eval_episodes=len(counts), deterministic=True, callback=on_step, warn=False)
    return float(np.mean(scores)) if scores else 0.0


def build_trial(algo: str, env_id: str, params: dict[str, Any], seed: int, n_eval_episodes: int, vec_env: str):
    """(model, eval_env) of one trial: the training stack of ``baselines.rl.train`` without checkpoints."""
    from stable_baselines3.common.vec_env import sync_envs_normalization

    env_kwargs = params.get("env_kwargs") or {}
    norm = cfg.normalize_settings(params)
    gamma = float(params.get("gamma", 0.99))
    n_envs = int(params.get("n_envs", 1))
    if params.get("e_dis_schedule") is not None:
        raise cfg.ConfigError("tune: e_dis_schedule is not supported in a study (a trial's budget is not the run's); use train_env_kwargs.e_dis")
    venv = envs_mod.make_vec_env(env_id, n_envs, seed, envs_mod.TRAIN_SEED_SET, cfg.training_env_kwargs(params, env_id), vec_env)
    layouts = envs_mod.validation_layouts(n_eval_episodes)
    eval_env = envs_mod.make_vec_env(env_id, 1, 0, envs_mod.EVAL_SEED_SET, env_kwargs, "dummy", layout_seeds=layouts)
    venv, eval_env = wrap_for_training(
        venv, eval_env, params.get("approach_shaping"), gamma, params.get("final_leg_progress", "distance"), cfg.progress_weight(params),
        params.get("clearance_cost"),
    )
    venv = envs_mod.normalize(venv, norm, training=True)
    eval_env = envs_mod.normalize(eval_env, norm, training=False)
    algo_cls = cfg.algo_class(algo)
    model = algo_cls(env=venv, seed=seed, verbose=0, **cfg.algo_kwargs(params, venv.action_space))
    sync = (lambda: sync_envs_normalization(venv, eval_env)) if norm is not None else (lambda: None)
    return model, eval_env, sync


def make_objective(args: argparse.Namespace) -> Callable[[Any], float]:
    """The trial function: sample, train ``--budget`` steps, report the validation score every ``--eval-every``."""
    import optuna

    base = cfg.load_hyperparams(args.algo, args.env, args.hyperparams_file)

    def objective(trial: Any) -> float:
        params = cfg.merge(copy.deepcopy(base), SAMPLERS[args.algo](trial))
        params = cfg.apply_overrides(params, args.hyperparams)  # fixed by the caller, never sampled
        if args.algo == "ppo":
            n_envs = int(params.get("n_envs", 1))
            if (params["n_steps"] * n_envs) % params["batch_size"]:
                raise optuna.TrialPruned("batch_size does not divide n_steps * n_envs")
        cfg.validate_hyperparams(args.algo, params, f"trial {trial.number}")
        model, eval_env, sync = build_trial(args.algo, args.env, params, args.seed, args.n_eval_episodes, args.vec_env)
        counts = waypoint_counts(args.env, envs_mod.validation_layouts(args.n_eval_episodes))
        start, value, done = time.time(), 0.0, 0
        try:
            while done < args.budget:
                chunk = min(args.eval_every, args.budget - done)
                model.learn(chunk, reset_num_timesteps=False)
                done = model.num_timesteps
                sync()
                value = validation_score(model, eval_env, counts)
                trial.report(value, done)
                if trial.should_prune():
                    raise optuna.TrialPruned(f"validation score {value:.2f} at {done} steps")
        finally:
            trial.set_user_attr("env_steps", int(model.num_timesteps))
            trial.set_user_attr("wall_time_s", round(time.time() - start, 1))
            model.env.close()
            eval_env.close()
        return value

    return objective


# ------------------------------------------------------------------ results
def write_trials_csv(study: Any, path: Path) -> None:
    """One row per trial: number, state, value, env steps, wall time and every sampled parameter."""
    names = sorted({k for t in study.trials for k in t.params})
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["number", "state", "value", "env_steps", "wall_time_s", *names])
        for t in study.trials:
            w.writerow([t.number, t.state.name, t.value, t.user_attrs.get("env_steps"), t.user_attrs.get("wall_time_s"), *(t.params.get(n) for n in names)])


def best_yaml(study: Any, algo: str, env_id: str, args: argparse.Namespace) -> str:
    """The best trial's complete hyperparameters (YAML defaults, sampled values, fixed overrides) as an env block."""
    from optuna.trial import FixedTrial

    best = study.best_trial
    params = cfg.merge(cfg.load_hyperparams(algo, env_id, args.hyperparams_file), SAMPLERS[algo](FixedTrial(best.params)))
    params = cfg.apply_overrides(params, args.hyperparams)
    fixed = " ".join(args.hyperparams) or "none"
    base = f"{Path(args.hyperparams_file).name}'s" if args.hyperparams_file else f"hyperparams/{algo}.yml's default and {env_id}"
    source = f" --hyperparams-file {Path(args.hyperparams_file).as_posix()}" if args.hyperparams_file else ""
    header = (
        f"# Found by python -m baselines.rl.tune --algo {algo} --env {env_id}{source} --trials {args.trials} "
        f"--budget {args.budget} --eval-every {args.eval_every} --n-eval-episodes {args.n_eval_episodes} --seed {args.seed}\n"
        f"# (fixed overrides: {fixed}), on validation layouts only: best trial {best.number}, validation score "
        f"{best.value:.3f} after {best.user_attrs.get('env_steps')} steps; {len(study.trials)} trials in the study.\n"
        f"# A complete block ({base} blocks with the tuned values):\n"
        f"#   python -m baselines.rl.train --algo {algo} --env {env_id} --hyperparams-file THIS_FILE\n"
    )
    return header + yaml.safe_dump({env_id: params}, sort_keys=True)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m baselines.rl.tune", description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", choices=ALGOS, default="ppo")
    p.add_argument("--env", default="MCAWaypoint-v0")
    p.add_argument("--trials", type=int, default=20, help="complete (finished or pruned) trials to reach")
    p.add_argument("--budget", type=int, default=200_000, help="env steps per trial")
    p.add_argument("--eval-every", type=int, default=50_000, help="env steps between validation evaluations (pruning points)")
    p.add_argument("--n-eval-episodes", type=int, default=20, help="validation layouts per evaluation")
    p.add_argument("--seed", type=int, default=1, help="seed of the sampler and of every trial's training")
    p.add_argument("--vec-env", choices=envs_mod.VEC_ENVS, default="native", help="vectorization of the training envs")
    p.add_argument("--study-dir", default=None, help="folder of the study (SQLite) and trials.csv (default: runs/tune/<algo>_<env>)")
    p.add_argument("--best-out", default=None, help="YAML of the best trial (default: baselines/rl/hyperparams/tuned/<algo>_<env>.yml)")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE", help="fixed overrides applied after sampling (as in train)")
    p.add_argument("--hyperparams-file", default=None, help="the YAML the trials start from (default: hyperparams/ALGO.yml)")
    p.add_argument("--lookahead-backend", default="numpy", help="the navigation_lookahead extractor's look-ahead: numpy or numba")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for name in ("trials", "budget", "eval_every", "n_eval_episodes", "torch_threads"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} must be a positive integer, got {getattr(args, name)}")
    try:
        import optuna
    except ImportError as exc:
        raise SystemExit("baselines.rl.tune needs optuna: pip install -e '.[tune]'") from exc
    import torch

    from baselines.rl.features import set_lookahead_backend

    try:
        set_lookahead_backend(args.lookahead_backend)
        cfg.load_hyperparams(args.algo, args.env, args.hyperparams_file)
    except (OSError, ValueError) as exc:  # ConfigError is a ValueError
        raise SystemExit(f"baselines.rl.tune: {exc}") from exc
    torch.set_num_threads(args.torch_threads)
    stem = Path(args.hyperparams_file).stem if args.hyperparams_file else args.algo
    study_dir = Path(args.study_dir or Path("runs") / "tune" / f"{stem}_{args.env}")
    study_dir.mkdir(parents=True, exist_ok=True)
    study = optuna.create_study(
        study_name=f"{stem}_{args.env}",
        storage=f"sqlite:///{study_dir / 'study.db'}",
        load_if_exists=True,
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=args.seed, n_startup_trials=5),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=1),
    )
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    left = args.trials - sum(t.state in finished for t in study.trials)
    if left > 0:
        study.optimize(make_objective(args), n_trials=left, catch=(ValueError,))
    write_trials_csv(study, study_dir / "trials.csv")
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        print(f"no complete trial yet; see {study_dir / 'trials.csv'}")
        return 1
    out = Path(args.best_out or HYPERPARAMS_DIR / "tuned" / f"{stem}_{args.env}.yml")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(best_yaml(study, args.algo, args.env, args), encoding="utf-8")
    write_trials_csv(study, out.with_suffix(".trials.csv"))  # the study's table beside the YAML
    best = study.best_trial
    print(f"best trial {best.number}: validation score {best.value:.3f} ({len(complete)} complete trials); wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
