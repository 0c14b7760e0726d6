"""Quality of the analytic MCA on a seeded suite: success, safety, smoothness, where switches happen.

    python -m baselines.mca_analytic.quality [--env MCAWaypoint-v0] [--suite test] [--episodes 100]

Prints the success rate, the number of collisions, the worst minimal clearance, the RMS steering
rate (IQM over episodes) and the share of steps at the steering-rate limit, the mean distance of
the waypoint switches and the share made inside E_dis (Algorithm 1's first test) rather than on
crossing the Y_Tj axis, the mean time to complete, and each failed layout seed with how it
ended. The leaderboard entry of ``--policy mca`` holds every metric with confidence intervals.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import mca_gym  # noqa: F401
from baselines.mca_analytic import MCAPolicy
from mca_gym.evaluation.aggregate import aggregate_iqm
from mca_gym.scenarios.generator import suite_seeds
from mca_gym.evaluation.metrics import at_rate_limit, rms, steering_rate


def run_suite(env_id: str, seeds: list[int]) -> dict:
    """Play one episode per layout seed with MCAPolicy; return counts, figures and the failures."""
    env = gym.make(env_id)
    policy = MCAPolicy.from_env(env)
    base = env.unwrapped
    dt, rate_max = base.control_period, base.vehicle_params.steer_rate_max
    successes = collisions = inside = switches = 0
    failures, rates, limit_steps, steps, distances, clearances, times = [], [], 0, 0, [], [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed, options={"layout_seed": seed})
        steering, clearance = [info["steering"]], [info["clearance"]]
        while True:
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            steering.append(info["steering"])
            clearance.append(info["clearance"])
            if "switch_inside" in info:
                switches += 1
                inside += bool(info["switch_inside"])
                distances.append(float(info["switch_error"][0]))
            if terminated or truncated:
                break
        rates.append(rms(steering_rate(np.array(steering), dt)))
        limit_steps += int(np.sum(at_rate_limit(np.array(steering), rate_max, dt)))
        steps += len(steering) - 1
        clearances.append(min(clearance[1:]))
        successes += bool(info["is_success"])
        collisions += bool(info["collision"])
        if info["is_success"]:
            times.append(float(info["time"]))
        else:
            how = "collision" if info["collision"] else "time limit"
            failures.append((seed, how, int(info["waypoint_index"]), round(float(info["time"]), 1)))
    env.close()
    return {
        "episodes": len(seeds),
        "success_rate": successes / len(seeds),
        "collisions": collisions,
        "worst_min_clearance_m": min(clearances),
        "steering_rate_rms_iqm": aggregate_iqm(rates),
        "steering_at_limit_frac": limit_steps / steps,
        "switch_distance_mean_m": float(np.mean(distances)) if distances else float("nan"),
        "switches": switches,
        "inside_share": inside / switches if switches else float("nan"),
        "time_to_complete_mean_s": float(np.mean(times)) if times else float("nan"),
        "failures": failures,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MCAWaypoint-v0")
    parser.add_argument("--suite", default="test")
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    r = run_suite(args.env, suite_seeds(args.suite)[: args.episodes])
    print(
        f"{args.env} {args.suite} ({r['episodes']} episodes): success {r['success_rate']:.1%}, "
        f"collisions {r['collisions']}, worst min clearance {r['worst_min_clearance_m']:.3f} m\n"
        f"  steering rate RMS (IQM) {r['steering_rate_rms_iqm']:.3f} rad/s, "
        f"steps at the steering-rate limit {r['steering_at_limit_frac']:.1%}\n"
        f"  switch distance (mean) {r['switch_distance_mean_m']:.3f} m, "
        f"switches inside E_dis {r['inside_share']:.1%} of {r['switches']}, "
        f"time to complete (mean) {r['time_to_complete_mean_s']:.1f} s"
    )
    for seed, how, index, time in r["failures"]:
        print(f"  failed: layout seed {seed}, {how} at waypoint {index}, t = {time} s")


if __name__ == "__main__":
    main()
