"""Training throughput of the RL baselines and the share of time spent inside the environment.

    python -m baselines.rl.bench_throughput --algo ppo --n-envs 8 --timesteps 49152
    python -m baselines.rl.bench_throughput --algo sac --timesteps 4000 --hyperparams learning_starts=1000
    python -m baselines.rl.bench_throughput --algo ppo --profile 25   # also print cProfile's top 25
    python -m baselines.rl.bench_throughput --vec native --hyperparams-file baselines/rl/hyperparams/ppo_lookahead.yml \
        --lookahead-backend numba   # the navigation_lookahead runs, with the compiled look-ahead

Not a test: run it by hand. It builds the same vectorized, normalized env and the same model
as ``baselines.rl.train`` (hyperparameters from the YAML), without evaluation or checkpoints,
and times with ``time.perf_counter``:

- ``env``: inside the vector env's ``step_wait``/``reset`` below VecNormalize (the copies'
  ``env.step`` plus Monitor and auto-resets), i.e. what a faster env would save;
- ``normalize``: VecNormalize on top of it;
- ``train``: the algorithm's ``train()`` (gradient steps);
- ``other``: the rest (policy forward passes during collection, buffers, SB3 bookkeeping).

It also gives the rate **once learning**: the env steps after the first ``train()`` call over the
time since it. For an off-policy learner that is the training run's rate (one update per
``train_freq``), where the overall rate also counts the cheap steps before ``learning_starts``.

The machines are shared and noisy: compare figures measured in one run.
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import io
import pstats
import time

from baselines.rl import config as cfg
from baselines.rl import envs as envs_mod


def _timed(obj, name: str, bucket: dict[str, float], key: str) -> None:
    method = getattr(obj, name)

    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return method(*args, **kwargs)
        finally:
            bucket[key] += time.perf_counter() - t0

    setattr(obj, name, wrapper)


def measure(
    algo: str, env_id: str, n_envs: int, timesteps: int, vec_env: str, overrides: list[str], threads: int,
    seed: int = 0, profile: int = 0, hyperparams_file: str | None = None, lookahead_backend: str = "numpy",
) -> dict[str, float]:
    """Train for ``timesteps`` and return the timings (seconds) and the throughput."""
    import torch

    from baselines.rl.features import set_lookahead_backend

    torch.set_num_threads(threads)
    set_lookahead_backend(lookahead_backend)
    params = cfg.load_hyperparams(algo, env_id, hyperparams_file, overrides=overrides)
    norm = cfg.normalize_settings(params)
    raw = envs_mod.make_vec_env(env_id, n_envs, seed, envs_mod.TRAIN_SEED_SET, params.get("env_kwargs"), vec_env)
    bucket = {"env": 0.0, "normalize_and_env": 0.0, "train": 0.0}
    _timed(raw, "step_wait", bucket, "env")
    _timed(raw, "reset", bucket, "env")
    venv = envs_mod.normalize(raw, norm, training=True)
    if venv is not raw:
        _timed(venv, "step_wait", bucket, "normalize_and_env")
        _timed(venv, "reset", bucket, "normalize_and_env")
    model = cfg.algo_class(algo)(env=venv, seed=seed, verbose=0, device="cpu", **cfg.algo_kwargs(params, venv.action_space))
    _timed(model, "train", bucket, "train")
    first_train: dict[str, float] = {}
    timed_train = model.train

    def train_noting_the_first(*args, **kwargs):
        if not first_train:
            first_train.update(step=float(model.num_timesteps), t=time.perf_counter())
        return timed_train(*args, **kwargs)

    model.train = train_noting_the_first
    profiler = cProfile.Profile() if profile else None
    t0 = time.perf_counter()
    if profiler:
        profiler.enable()
    model.learn(total_timesteps=timesteps, progress_bar=False)
    if profiler:
        profiler.disable()
    t_end = time.perf_counter()
    total = t_end - t0
    venv.close()
    steps = int(model.num_timesteps)
    learning_steps = steps - int(first_train["step"]) if first_train else 0
    learning_s = t_end - first_train["t"] if first_train else 0.0
    normalize = bucket["normalize_and_env"] - bucket["env"] if venv is not raw else 0.0
    out = {
        "steps": steps,
        "total_s": total,
        "steps_per_s": steps / total,
        "env_s": bucket["env"],
        "normalize_s": normalize,
        "train_s": bucket["train"],
        "other_s": total - bucket["env"] - normalize - bucket["train"],
        "learning_steps": learning_steps,
        "learning_steps_per_s": learning_steps / learning_s if learning_s > 0 else float("nan"),
    }
    if profiler:
        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats("cumulative").print_stats(profile)
        out["profile"] = text.getvalue()  # type: ignore[assignment]
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algo", default="ppo", choices=list(cfg.ALGO_NAMES))
    parser.add_argument("--env", default="MCAWaypoint-v0")
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--timesteps", type=int, default=49_152)
    parser.add_argument("--vec-env", "--vec", default="dummy", choices=list(envs_mod.VEC_ENVS))
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE")
    parser.add_argument("--profile", type=int, default=0, metavar="N", help="also print cProfile's top N functions (slower)")
    parser.add_argument("--hyperparams-file", default=None, help="a YAML file instead of the shipped hyperparams/ALGO.yml")
    parser.add_argument("--lookahead-backend", default="numpy", help="the navigation_lookahead extractor's look-ahead: numpy or numba")
    args = parser.parse_args(argv)
    r = measure(
        args.algo, args.env, args.n_envs, args.timesteps, args.vec_env, args.hyperparams, args.threads,
        profile=args.profile, hyperparams_file=args.hyperparams_file, lookahead_backend=args.lookahead_backend,
    )
    total = r["total_s"]
    print(
        f"{args.algo} on {args.env}, n_envs={args.n_envs}, {args.vec_env}, torch threads={args.threads}, "
        f"{args.hyperparams_file or 'shipped hyperparameters'}, look-ahead {args.lookahead_backend}"
    )
    print(f"  {r['steps']} steps in {total:.1f} s: {r['steps_per_s']:.0f} env-steps/s")
    print(f"  once learning (the last {r['learning_steps']} steps, from the first train()): {r['learning_steps_per_s']:.0f} env-steps/s")
    for key in ("env", "normalize", "train", "other"):
        print(f"  {key:<10} {r[key + '_s']:7.1f} s  {100 * r[key + '_s'] / total:5.1f} %")
    if "profile" in r:
        print(r["profile"])


if __name__ == "__main__":
    main()
