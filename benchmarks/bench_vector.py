"""Throughput of the native vector env (mca_gym.batched) beside its references, and of PPO
training on it, printed in one run as medians of several runs.

    python -m benchmarks.bench_vector [--steps N] [--repeats R] [--ppo-timesteps T]

Figures (random actions, resets included, steps of all envs counted):
- the native vector env at batch 1, 64, 256 and 1024, numpy backend (the default) and numba
  backend, each with fresh layouts (each episode draws a layout seed from the train set and
  generates it, as the single env does) and with a pool of 256 layouts (``layout_pool=256``:
  resets are array copies); numba's compilation is done in a warm-up run, not timed;
- references in the same process: the single pymunk env (flat observations), CartPole-v1, and
  Gymnasium's SyncVectorEnv of 8 pymunk envs;
- PPO (hyperparameters of baselines/rl/hyperparams/ppo.yml, one torch thread) with today's
  DummyVecEnv of 8 pymunk envs against ``--vec native`` (the numba backend when numba is
  installed) with the same 8 envs, and the native env with 64 envs x 64 steps (the same
  4,096-step rollouts): env steps per second and the share of the time spent inside the env
  (``baselines.rl.bench_throughput``).

numpy runs elementwise work on one core, so these are one-core figures. The machines these
run on are shared and noisy: compare ratios measured in one run, not figures across runs.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import time

import gymnasium as gym
import numpy as np

import mca_gym
from benchmarks.bench_envs import env_rate, median_rate

BATCHES = (1, 64, 256, 1024)
POOL = 256


def native_rate(env_id: str, n_envs: int, steps: int, repeats: int, **kwargs) -> tuple[float, float]:
    """Env-steps per second of the native vector env, of wall time and of this process's CPU
    time (one warm-up run, then the medians); on a busy machine the second shows the one-core rate."""
    env = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kwargs)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (max(20, steps // n_envs), n_envs, 2)).astype(np.float32)
    cpu_rates = []

    def run() -> int:
        start = time.process_time()
        for a in actions:
            env.step(a)
        cpu_rates.append(actions.shape[0] * n_envs / (time.process_time() - start))
        return actions.shape[0] * n_envs

    run()
    cpu_rates.clear()
    wall = median_rate(run, repeats)
    return wall, statistics.median(cpu_rates)


def sync_rate(env_id: str, n_envs: int, steps: int, repeats: int) -> float:
    """Env-steps per second of Gymnasium's SyncVectorEnv of pymunk envs (flat observations)."""
    env = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="sync", observation_format="flat")
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (max(20, steps // n_envs), n_envs, 2)).astype(np.float32)

    def run() -> int:
        for a in actions:
            env.step(a)
        return actions.shape[0] * n_envs

    return median_rate(run, repeats)


def ppo_rates(env_id: str, timesteps: int, repeats: int) -> list[tuple[str, dict[str, float]]]:
    """(label, median timings) of PPO training, today's path against the native env."""
    from baselines.rl.bench_throughput import measure

    setups = [
        ("dummy, 8 pymunk envs", 8, "dummy", []),
        ("native, 8 envs", 8, "native", []),
        ("native, 64 envs x 64 steps", 64, "native", ["n_steps=64"]),
    ]
    out = []
    for label, n_envs, vec, overrides in setups:
        runs = [measure("ppo", env_id, n_envs, timesteps, vec, overrides, threads=1) for _ in range(repeats)]
        med = {key: statistics.median(r[key] for r in runs) for key in ("steps_per_s", "total_s", "env_s")}
        med["env_share"] = statistics.median(r["env_s"] / r["total_s"] for r in runs)
        out.append((label, med))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MCAWaypoint-v0")
    parser.add_argument("--steps", type=int, default=100_000, help="most env-steps per run of the native env")
    parser.add_argument("--ref-steps", type=int, default=4000, help="steps per run of the single-env references")
    parser.add_argument("--repeats", type=int, default=5, help="runs per figure (the median is printed)")
    parser.add_argument("--ppo-timesteps", type=int, default=16_384, help="PPO steps per run (0: skip PPO)")
    parser.add_argument("--ppo-repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"mca_gym {mca_gym.__version__}, {args.env}: medians of {args.repeats} runs")
    single = env_rate(args.env, args.ref_steps, args.repeats, observation_format="flat")
    backends = ["numpy"] + (["numba"] if importlib.util.find_spec("numba") else [])
    print(f"native vector env, steps/s of all envs: wall time (x the single pymunk env) / CPU time;"
          f" layouts fresh or from a pool of {POOL}")
    print(f"{'batch':>6s} " + " ".join(f"{b + ' ' + p:>26s}" for b in backends for p in ("fresh", "pool")))
    for n in BATCHES:
        cells = []
        for backend in backends:
            for pool in (None, POOL):
                steps = max(args.ref_steps, min(args.steps, 200 * n))  # at least 200 vector steps
                wall, cpu = native_rate(args.env, n, steps, args.repeats, layout_pool=pool, backend=backend)
                cells.append(f"{wall:8.0f} (x{wall / single:5.1f}) / {cpu:7.0f}")
        print(f"{n:6d} " + " ".join(f"{c:>26s}" for c in cells))
    cartpole = env_rate("CartPole-v1", 20 * args.ref_steps, args.repeats)
    print(f"references: single pymunk env {single:.0f}, CartPole-v1 {cartpole:.0f},"
          f" SyncVectorEnv of 8 pymunk envs {sync_rate(args.env, 8, args.ref_steps, args.repeats):.0f} steps/s")
    if args.ppo_timesteps:
        print(f"PPO, {args.ppo_timesteps} steps per run, one torch thread, medians of {args.ppo_repeats}:")
        rows = ppo_rates(args.env, args.ppo_timesteps, args.ppo_repeats)
        base = rows[0][1]["steps_per_s"]
        for label, r in rows:
            print(f"  {label:28s} {r['steps_per_s']:7.0f} env-steps/s (x{r['steps_per_s'] / base:.2f}),"
                  f" {100 * r['env_share']:4.1f} % of the time in the env")


if __name__ == "__main__":
    main()
