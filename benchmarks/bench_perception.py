"""Accuracy and cost of the lidar obstacle estimator (baselines.mca_analytic.perception).

    python -m benchmarks.bench_perception [--episodes N] [--env ID] [--clock wall|cpu]

The lidar-only MCA (``sensors={"map": False}``) drives the first N layouts of the validation
suite; the ``test`` suite is refused. Printed: success and collisions; the time per ``predict``
(median and 99th percentile, ms); and, at each episode's end, for every true obstacle that the
estimator has a track of (the track whose centre is nearest, within 3 m), the centre error and
the semi-axis errors (estimate minus truth, the margin included), and the share of the true
outline (64 points) inside the published ellipse. Only this script reads the true layout, to
score the estimates; the policy never does.
"""

from __future__ import annotations

import argparse
import math
import time

import gymnasium as gym
import numpy as np

import mca_gym  # noqa: F401  (registers the envs)
from baselines.mca_analytic import MCAPolicy
from mca_gym.scenarios.generator import suite_seeds


def _outline(o, n: int = 64) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    c, s = math.cos(o.angle), math.sin(o.angle)
    u, v = o.axes[0] * np.cos(t), o.axes[1] * np.sin(t)
    return np.column_stack((o.center[0] + c * u - s * v, o.center[1] + s * u + c * v))


def _score(policy, scenario) -> list[tuple[float, float, float, float]]:
    """(centre error, a error, b error, share of the outline inside) of each tracked true obstacle."""
    x0, y0, t0 = scenario.start
    c, s = math.cos(t0), math.sin(t0)
    estimates = policy.estimators[0].tracker.obstacles()
    out = []
    for o in scenario.obstacles:
        dx, dy = o.center[0] - x0, o.center[1] - y0
        ex, ey = c * dx + s * dy, -s * dx + c * dy  # in the estimator's frame (the first pose)
        if not estimates:
            continue
        e = min(estimates, key=lambda e: math.hypot(e.x - ex, e.y - ey))
        err = math.hypot(e.x - ex, e.y - ey)
        if err > 3.0:
            continue
        pts = _outline(o) - (x0, y0)
        pts = pts @ np.array(((c, -s), (s, c)))
        out.append((err, e.a - o.axes[0], e.b - o.axes[1], float((e.normalized_radius(pts) <= 1.0).mean())))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--env", default="MCAWaypoint-v0")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="cpu")
    args = ap.parse_args()
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    env = gym.make(args.env, sensors={"map": False})
    times, scores, success, collisions = [], [], 0, 0
    for seed in suite_seeds("validation")[: args.episodes]:
        policy = MCAPolicy.from_env(env)
        obs, info = env.reset(seed=seed, options={"layout_seed": seed})
        first = True
        while True:
            t = clock()
            action, _ = policy.predict(obs, episode_start=np.array([first]))
            times.append(clock() - t)
            first = False
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        success += bool(info["is_success"])
        collisions += bool(info["collision"])
        scores += _score(policy, env.unwrapped.scenario)
    ms = 1e3 * np.array(times)
    sc = np.array(scores)
    print(f"{args.env}, {args.episodes} validation layouts: success {success}, collisions {collisions}")
    print(f"predict: median {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms ({len(ms)} steps, {args.clock} clock)")
    print(f"tracked obstacles: {len(sc)}")
    for j, name in enumerate(("centre error (m)", "a error (m)", "b error (m)", "outline inside")):
        q = np.percentile(sc[:, j], [5, 50, 95])
        print(f"  {name:18s} median {q[1]:+.3f}, 5-95%: {q[0]:+.3f} to {q[2]:+.3f}")
    print(f"  obstacles wholly inside their estimate: {np.mean(sc[:, 3] == 1.0):.1%}")


if __name__ == "__main__":
    main()
