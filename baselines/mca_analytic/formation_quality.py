"""Quality of the analytic formation MCA on a seeded suite of the formation env.

    python -m baselines.mca_analytic.formation_quality [--suite validation] [--episodes 200]
        [--difficulty narrow] [--n-followers 2] [--workers 1]

Plays one episode per layout seed (``reset(seed=s, options={"layout_seed": s})``, as the
leaderboard does) of ``formation_v0.parallel_env`` with its defaults (scripted leader, two
followers, initial shape ``triangle``, ``difficulty="narrow"``: the passage of Fig. 15), every
follower driven by its own :class:`MCAFormationPolicy` (its ``state`` passed back every step).
Only what the env publishes is read (infos and observations). Prints:

* success rate (the leader reached its final waypoint) and collisions (episodes that ended on a
  contact, any vehicle; and followers' own contacts);
* formation error (distance to the virtual target, m): RMS over the steps and the mean of the
  worst 50% of steps (:func:`mca_gym.evaluation.metrics.worst_fraction_mean`), per follower then averaged
  over followers and episodes (as the leaderboard's ``formation_error_rms_m`` and
  ``formation_error_worst50_m``), and the largest step error;
* the followers' RMS steering rate (rad/s) once the formation has settled on a straight stretch:
  steps at which the leader's heading and every node have not changed (|d theta_L| < 1e-4 rad
  and |d(h, l)| < 1e-6 m per step) for at least ``SETTLE_S`` s (a chattering follower shows
  here); and the RMS steering rate over all steps;
* the shape sequences read from the infos' ``"formation"`` key (narrow layouts: the share that
  went triangle -> line -> triangle without a collision);
* the smallest distance between two vehicles (m, centre to centre; contact at 2 R_R) and the
  smallest follower clearance to anything.

``--workers`` > 1 plays episodes in that many processes.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from baselines.mca_analytic.formation_policy import MCAFormationPolicy
from mca_gym.envs import formation_v0
from mca_gym.scenarios.generator import suite_seeds
from mca_gym.evaluation.metrics import worst_fraction_mean

#: How long (s) the leader must have driven straight with fixed nodes before a step counts as settled.
SETTLE_S = 10.0
#: Heading change per step (rad) below which the leader counts as driving straight.
STRAIGHT_DTHETA = 1e-4
#: Node change per step (m) below which the shape counts as fixed.
FIXED_NODE = 1e-6
#: The shape sequence of Fig. 15.
FIG15 = ["triangle", "line", "triangle"]


def play_episode(seed: int, env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """One episode of the layout seed with one fresh policy per follower; its raw measurements."""
    env = formation_v0.parallel_env(**(env_kwargs or {}))
    try:
        agents = list(env.possible_agents)
        policies = {a: MCAFormationPolicy.from_env(env) for a in agents}
        states: dict[str, Any] = dict.fromkeys(agents)
        obs, infos = env.reset(seed=seed, options={"layout_seed": seed})
        dt = env.control_period
        n = len(agents)
        errors, steering, nodes, leader, poses = [], [], [], [], []
        steering.append([infos[a]["steering"] for a in agents])
        nodes.append(np.concatenate([infos[a]["node"] for a in agents]))
        leader.append(np.asarray(infos[agents[0]]["leader_pose"], dtype=float))
        shapes = [infos[agents[0]]["formation"]]
        own_contacts = np.zeros(n, dtype=bool)
        min_clearance = math.inf
        min_separation = math.inf
        first = True
        terminated = success = False
        while env.agents:
            actions = {}
            for a in env.agents:
                actions[a], states[a] = policies[a].predict(
                    obs[a], state=states[a], episode_start=np.array([first]), deterministic=True
                )
            obs, _, terms, _, infos = env.step(actions)
            first = False
            errors.append([infos[a]["formation_error"] for a in agents])
            steering.append([infos[a]["steering"] for a in agents])
            nodes.append(np.concatenate([infos[a]["node"] for a in agents]))
            leader.append(np.asarray(infos[agents[0]]["leader_pose"], dtype=float))
            pts = np.array([leader[-1][:2]] + [infos[a]["pose"][:2] for a in agents])
            diff = pts[:, None, :] - pts[None, :, :]
            dist = np.hypot(diff[..., 0], diff[..., 1])[np.triu_indices(len(pts), 1)]
            min_separation = min(min_separation, float(dist.min()))
            own_contacts |= np.array([bool(infos[a]["collision"]) for a in agents])
            min_clearance = min(min_clearance, min(float(infos[a]["clearance"]) for a in agents))
            if infos[agents[0]]["formation"] != shapes[-1]:
                shapes.append(infos[agents[0]]["formation"])
            terminated = any(terms.values())
            success = bool(infos[agents[0]]["is_success"])
        e = np.array(errors)
        g = np.array(steering)
        rate = np.diff(g, axis=0) / dt  # (steps, n)
        lp = np.array(leader)
        dtheta = np.abs(np.angle(np.exp(1j * np.diff(lp[:, 2]))))
        dnode = np.abs(np.diff(np.array(nodes), axis=0)).max(axis=1)
        calm = (dtheta < STRAIGHT_DTHETA) & (dnode < FIXED_NODE)
        need = int(round(SETTLE_S / dt))
        run = np.zeros(len(calm), dtype=int)
        count = 0
        for k, c in enumerate(calm):
            count = count + 1 if c else 0
            run[k] = count
        settled = run >= need
        return {
            "seed": seed,
            "steps": len(e),
            "time": len(e) * dt,
            "success": success,
            "collision": terminated and not success,
            "own_contacts": own_contacts.tolist(),
            "rms": [float(np.sqrt(np.mean(e[:, k] ** 2))) for k in range(n)],
            "worst50": [worst_fraction_mean(e[:, k]) for k in range(n)],
            "max_error": float(e.max()),
            "settled_rate_sq": float(np.sum(rate[settled] ** 2)),
            "settled_samples": int(settled.sum() * n),
            "rate_rms_all": float(np.sqrt(np.mean(rate**2))),
            "shapes": shapes,
            "min_separation": min_separation,
            "min_clearance": min_clearance,
        }
    finally:
        env.close()


def _play(args: tuple[int, dict[str, Any]]) -> dict[str, Any]:
    return play_episode(*args)


def run_suite(seeds: list[int], env_kwargs: dict[str, Any] | None = None, workers: int = 1) -> list[dict[str, Any]]:
    """Every seed's measurements (in seed order), in ``workers`` processes."""
    jobs = [(s, dict(env_kwargs or {})) for s in seeds]
    if workers <= 1:
        return [_play(j) for j in jobs]
    from multiprocessing import Pool

    with Pool(workers) as pool:
        return pool.map(_play, jobs, chunksize=1)


def summarize(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Suite-level numbers of :func:`run_suite` results (see the module docstring)."""
    n = len(results)
    settled_n = sum(r["settled_samples"] for r in results)
    settled_sq = sum(r["settled_rate_sq"] for r in results)
    per_ep_settled = [
        math.sqrt(r["settled_rate_sq"] / r["settled_samples"]) for r in results if r["settled_samples"]
    ]
    sequences: dict[str, int] = {}
    for r in results:
        key = " -> ".join(r["shapes"])
        sequences[key] = sequences.get(key, 0) + 1
    return {
        "episodes": n,
        "success_rate": sum(r["success"] for r in results) / n,
        "collision_episodes": sum(r["collision"] for r in results),
        "follower_contacts": sum(sum(r["own_contacts"]) for r in results),
        "formation_error_rms_m": float(np.mean([np.mean(r["rms"]) for r in results])),
        "formation_error_worst50_m": float(np.mean([np.mean(r["worst50"]) for r in results])),
        "formation_error_max_m": max(r["max_error"] for r in results),
        "settled_steering_rate_rms_rad_s": math.sqrt(settled_sq / settled_n) if settled_n else float("nan"),
        "settled_steering_rate_worst_episode_rad_s": max(per_ep_settled) if per_ep_settled else float("nan"),
        "settled_share": settled_n / sum(r["steps"] * len(r["rms"]) for r in results),
        "steering_rate_rms_all_rad_s": float(np.sqrt(np.mean([r["rate_rms_all"] ** 2 for r in results]))),
        "fig15_share": sum(r["shapes"] == FIG15 and not r["collision"] for r in results) / n,
        "sequences": sequences,
        "min_separation_m": min(r["min_separation"] for r in results),
        "min_clearance_m": min(r["min_clearance"] for r in results),
        "failures": [(r["seed"], "collision" if r["collision"] else "time limit", round(r["time"], 1))
                     for r in results if not r["success"]],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", default="validation", help="layout-seed suite (validation, test, train)")
    parser.add_argument("--episodes", type=int, default=None, help="first N seeds of the suite (default: all)")
    parser.add_argument("--difficulty", default="narrow", help="env difficulty (default: narrow, the env's default)")
    parser.add_argument("--n-followers", type=int, default=2)
    parser.add_argument("--workers", type=int, default=1, help="processes playing episodes")
    args = parser.parse_args()
    seeds = suite_seeds(args.suite)[: args.episodes]
    kwargs = {"difficulty": args.difficulty, "n_followers": args.n_followers}
    s = summarize(run_suite(seeds, kwargs, args.workers))
    print(f"formation_v0 {args.difficulty}, {args.n_followers} followers, {args.suite} ({s['episodes']} episodes)")
    print(f"  success {s['success_rate']:.1%}; collision episodes {s['collision_episodes']}, "
          f"follower contacts {s['follower_contacts']}")
    print(f"  formation error: RMS {s['formation_error_rms_m']:.3f} m, worst 50% {s['formation_error_worst50_m']:.3f} m, "
          f"max {s['formation_error_max_m']:.2f} m")
    print(f"  steering rate settled on straights: RMS {s['settled_steering_rate_rms_rad_s']:.4f} rad/s "
          f"(worst episode {s['settled_steering_rate_worst_episode_rad_s']:.4f}, {s['settled_share']:.0%} of steps); "
          f"all steps {s['steering_rate_rms_all_rad_s']:.3f} rad/s")
    print(f"  shapes: {' -> '.join(FIG15)} without collision in {s['fig15_share']:.1%}; "
          + "; ".join(f"{k}: {v}" for k, v in sorted(s["sequences"].items(), key=lambda kv: -kv[1])))
    print(f"  closest vehicles {s['min_separation_m']:.2f} m apart (contact at 2 R_R); "
          f"smallest follower clearance {s['min_clearance_m']:.2f} m")
    for seed, how, time in s["failures"]:
        print(f"  failed: layout seed {seed}, {how}, t = {time} s")


if __name__ == "__main__":
    main()
