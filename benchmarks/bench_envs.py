"""Throughput of the environments and of the analytic policy, printed as medians of several runs.

    python -m benchmarks.bench_envs [--steps N] [--repeats R] [--clock wall|cpu]

Figures:
- env steps per second with uniformly random actions, in one process, for every registered
  MCAWaypoint variant built by ``gym.make`` (with its default wrappers), and in a Gymnasium
  ``SyncVectorEnv`` of 4 copies (steps of all copies counted);
- CartPole-v1 in the same process, as the yardstick: every figure is also printed as CartPole's
  rate divided by it (how many CartPole steps one step costs);
- PettingZoo ``formation_v0`` parallel-env steps per second (one step moves every vehicle) with
  2, 5 and 10 followers, beside MPE2 ``simple_spread`` with as many agents as formation_v0 has
  vehicles (3, 6, 11), random actions, resets included. MPE2 is optional: ``pip install --no-deps
  mpe2`` (its ``pygame-ce`` requirement would overwrite the ``pygame`` that mca_gym renders with;
  scipy, its other requirement, is in the dev extra); without it that column reads "-";
- the analytic ``MCAPolicy.predict`` cost on one observation, in microseconds (median over
  observations recorded along MCAWaypoint-v0 episodes driven by the policy itself).

The machines these run on are shared and noisy: compare ratios measured in one run, not
figures across runs.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Callable

import gymnasium as gym
import numpy as np

import mca_gym
from mca_gym.registration import WAYPOINT_VARIANTS


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
clock = CLOCKS["wall"]
"""What the rates are timed with (``--clock``): wall time, or this process's CPU time (steadier
on a machine shared with other jobs, where wall time also counts the waits for a core)."""


def median_rate(run: Callable[[], int], repeats: int) -> float:
    """Median over ``repeats`` of (units done by ``run``) / (seconds it took, by :data:`clock`)."""
    rates = []
    for _ in range(repeats):
        start = clock()
        n = run()
        rates.append(n / (clock() - start))
    return statistics.median(rates)


def env_rate(env_id: str, steps: int, repeats: int, **kwargs) -> float:
    """Steps per second of one environment with random actions (resets included)."""
    env = gym.make(env_id, **kwargs)
    if isinstance(env.action_space, gym.spaces.Discrete):
        actions = np.random.default_rng(0).integers(0, env.action_space.n, steps).tolist()
    else:
        actions = np.random.default_rng(0).uniform(-1, 1, (steps, 2)).astype(np.float32)
    env.reset(seed=0)

    def run() -> int:
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return steps

    return median_rate(run, repeats)


def vector_rate(env_id: str, n_envs: int, steps: int, repeats: int) -> float:
    """Steps per second (all copies counted) of a SyncVectorEnv with autoreset."""
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(env_id) for _ in range(n_envs)])
    envs.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps // n_envs, n_envs, 2)).astype(np.float32)

    def run() -> int:
        for a in actions:
            envs.step(a)
        return len(actions) * n_envs

    return median_rate(run, repeats)


def simple_spread_rate(n_agents: int, steps: int, repeats: int) -> float | None:
    """Parallel-env steps per second of MPE2 ``simple_spread`` (continuous actions), None without mpe2."""
    try:
        from mpe2 import simple_spread_v4 as simple_spread
    except ImportError:
        try:
            from mpe2 import simple_spread_v3 as simple_spread
        except ImportError:
            return None
    env = simple_spread.parallel_env(N=n_agents, continuous_actions=True)
    env.reset(seed=0)
    space = env.action_space(env.possible_agents[0])
    actions = np.random.default_rng(0).uniform(space.low, space.high, (steps, n_agents) + space.shape).astype(np.float32)

    def run() -> int:
        for a in actions:
            env.step({agent: a[i] for i, agent in enumerate(env.agents)})
            if not env.agents:
                env.reset()
        return steps

    return median_rate(run, repeats)


def formation_rate(n_followers: int, steps: int, repeats: int) -> float:
    """Parallel-env steps per second of formation_v0 with random follower actions."""
    from mca_gym.envs import formation_v0

    env = formation_v0.parallel_env(n_followers=n_followers)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, n_followers, 2)).astype(np.float32)

    def run() -> int:
        for a in actions:
            _, _, terms, truncs, _ = env.step({agent: a[i] for i, agent in enumerate(env.agents)})
            if any(terms.values()) or any(truncs.values()) or not env.agents:
                env.reset()
        return steps

    return median_rate(run, repeats)


def predict_cost_us(n_obs: int, repeats: int) -> float:
    """Median microseconds per MCAPolicy.predict call on one recorded observation."""
    from baselines.mca_analytic import MCAPolicy

    env = gym.make("MCAWaypoint-v0")
    policy = MCAPolicy.from_env(env)
    observations = []
    seed = 0
    while len(observations) < n_obs:
        obs, _ = env.reset(seed=seed, options={"layout_seed": seed})
        seed += 1
        for _ in range(400):
            observations.append(obs)
            action, _ = policy.predict(obs)
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
    observations = observations[:n_obs]

    def run() -> int:
        for obs in observations:
            policy.predict(obs)
        return len(observations)

    return 1e6 / median_rate(run, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000, help="steps per run")
    parser.add_argument("--repeats", type=int, default=5, help="runs per figure (the median is printed)")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall", help="time rates by wall or process CPU time")
    args = parser.parse_args()
    global clock
    clock = CLOCKS[args.clock]
    print(f"mca_gym {mca_gym.__version__}: median of {args.repeats} runs of {args.steps} steps, {args.clock} time")
    cartpole = env_rate("CartPole-v1", 4 * args.steps, args.repeats)
    print(f"{'CartPole-v1':28s} {cartpole:10.0f} {'':18s} {'x1.0':>12s}")
    print(f"{'env':28s} {'steps/s':>10s} {'vector x4 steps/s':>18s} {'CartPole / it':>12s}")
    for env_id in sorted(WAYPOINT_VARIANTS):
        single = env_rate(env_id, args.steps, args.repeats)
        vec = vector_rate(env_id, 4, args.steps, args.repeats)
        print(f"{env_id:28s} {single:10.0f} {vec:18.0f} {f'x{cartpole / single:.1f}':>12s}")
    flat = env_rate("MCAWaypoint-v0", args.steps, args.repeats, observation_format="flat")
    print(f"{'MCAWaypoint-v0 (flat obs)':28s} {flat:10.0f} {'':18s} {f'x{cartpole / flat:.1f}':>12s}")
    print(f"{'parallel env':28s} {'steps/s':>10s} {'simple_spread':>18s} {'formation / it':>14s}")
    for n in (2, 5, 10):
        rate = formation_rate(n, args.steps, args.repeats)
        spread = simple_spread_rate(n + 1, args.steps, args.repeats)
        label = f"formation_v0, {n} followers"
        if spread is None:
            print(f"{label:28s} {rate:10.0f} {'-':>18s} {'-':>14s}")
        else:
            spread_label = f"{spread:.0f} (N={n + 1})"
            print(f"{label:28s} {rate:10.0f} {spread_label:>18s} {f'x{rate / spread:.2f}':>14s}")
    print(f"MCAPolicy.predict, one observation: {predict_cost_us(2000, args.repeats):.1f} us (median)")


if __name__ == "__main__":
    main()
