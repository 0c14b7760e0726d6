"""Compute per control step of the analytic and classical controllers, one core.

    python -m benchmarks.bench_classical [--episodes N] [--suite validation|train] [--clock wall|cpu] [--only NAME ...]

Each controller (``mca``, ``dwa``, ``apf``, and ``mpc`` when CasADi is installed, the ``mpc``
extra) drives the first N layouts of the suite of MCAWaypoint-v0, MCAWaypointDynamic-v0 and
MCAWaypointCorridor-v0 itself; every ``predict`` call on one observation is timed. Printed
per controller and env: the median and the 99th percentile of the time per step in ms, the
steps timed, and the episodes completed. For the MPC also: the median and 99th percentile of
the IPOPT solve alone (:attr:`baselines.classical.nmpc.SolveInfo.solve_time`, process CPU
time), the share of steps that solved again from the swerve guesses, and the fallbacks to the
shifted plan. The ``test`` suite is refused: nothing is measured or tuned on it.

The machines these run on are shared and noisy: ``--clock cpu`` (process CPU time) leaves out
the waits for a core.
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from typing import Any, Callable

import gymnasium as gym
import numpy as np

import mca_gym  # noqa: F401  (registers the envs)

ENVS = ("MCAWaypoint-v0", "MCAWaypointDynamic-v0", "MCAWaypointCorridor-v0")
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def factories() -> dict[str, Callable[[Any], Any]]:
    """The controllers measured, by name (``mpc`` only with CasADi)."""
    from baselines import classical
    from baselines.mca_analytic import MCAPolicy

    out: dict[str, Callable[[Any], Any]] = {"mca": MCAPolicy.from_env, "dwa": classical.dwa, "apf": classical.apf}
    if importlib.util.find_spec("casadi") is not None:
        out["mpc"] = classical.mpc
    return out


def run_episodes(make: Callable[[Any], Any], env_id: str, seeds: list[int], clock: Callable[[], float]) -> dict[str, Any]:
    """Step times (s), MPC solve records and successes of ``make``'s policy over the layouts ``seeds``."""
    env = gym.make(env_id)
    steps, solves, successes = [], [], 0
    for seed in seeds:
        policy = make(env)
        obs, _ = env.reset(seed=0, options={"layout_seed": seed})
        done, info = False, {}
        while not done:
            start = clock()
            action, _ = policy.predict(obs, deterministic=True)
            steps.append(clock() - start)
            if hasattr(policy, "solvers"):
                last = policy.solvers[0].last
                solves.append((last.solve_time, last.solves, last.fallback))
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes += bool(info.get("is_success"))
    env.close()
    return {"steps": np.array(steps), "solves": solves, "successes": successes}


def ms(values: np.ndarray, q: float) -> str:
    """The q-th percentile of ``values`` (s) in ms."""
    return f"{1e3 * float(np.percentile(values, q)):.2f}" if len(values) else "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=2, help="layouts per env (the first N of the suite)")
    parser.add_argument("--suite", default="validation", help="seed suite: validation (default) or train")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu", help="time by process CPU time (default) or wall time")
    parser.add_argument("--only", nargs="*", help="controllers to measure (default: all)")
    args = parser.parse_args()
    if args.suite == "test":
        parser.error("the test suite is not used for measurements (use validation or train)")
    from mca_gym.scenarios.generator import suite_seeds

    seeds = suite_seeds(args.suite)[: args.episodes]
    makers = factories()
    names = args.only or list(makers)
    for name in names:
        if name not in makers:
            parser.error(f"unknown controller {name!r}; known here: {', '.join(makers)}")
    print(f"per-step compute, {args.clock} clock, first {len(seeds)} {args.suite} layouts per env (ms)")
    print(f"{'controller':<10} {'env':<24} {'median':>8} {'p99':>8} {'steps':>7} {'success':>8}   MPC solve: median, p99, re-solved, fallbacks")
    for name in names:
        for env_id in ENVS:
            out = run_episodes(makers[name], env_id, seeds, CLOCKS[args.clock])
            line = f"{name:<10} {env_id:<24} {ms(out['steps'], 50):>8} {ms(out['steps'], 99):>8} {len(out['steps']):>7} {out['successes']:>4}/{len(seeds):<3}"
            if out["solves"]:
                t = np.array([s[0] for s in out["solves"]])
                again = np.mean([s[1] > 1 for s in out["solves"]])
                fallbacks = sum(s[2] for s in out["solves"])
                line += f"   {ms(t, 50)}, {ms(t, 99)}, {100 * again:.1f}%, {fallbacks}"
            print(line, flush=True)


if __name__ == "__main__":
    main()
