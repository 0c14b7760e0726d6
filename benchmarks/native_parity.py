"""Parity of the native vector env with the pymunk env, measured over many steps (not a test).

    python -m benchmarks.native_parity [--steps 100000] [--n-envs 32] [--episodes 100]

Part 1, for random actions and for MCAPolicy's actions: the native env and ``n_envs`` pymunk
envs are stepped side by side on the same train layouts with the same actions. An env pair
is compared while it is in sync (same episode, every earlier step agreed on the contact flag);
when either ends its episode, or their contact flags differ, both are restarted on a new
layout. Printed: steps compared, contacts, steps whose ``collision`` flag (and ``cost`` flag)
differ, how close to contact (the native clearance) the collision flags differed, and the
largest observation difference before a contact.

Part 2: MCAPolicy on the first ``--episodes`` validation layouts in both envs: successes,
collisions and episode lengths.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import mca_gym  # noqa: F401
from mca_gym.scenarios.generator import suite_seeds

MAX_EPISODE_STEPS = 20_000
"""Bound of an episode's loop, in steps (the generated layouts truncate after a few thousand)."""


def side_by_side(env_id: str, n_envs: int, steps: int, policy, seed: int = 0) -> dict[str, float]:
    """Step both envs ``steps`` env-steps in all; see the module docstring."""
    rng = np.random.default_rng(seed)
    native = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", autoreset_mode="Disabled")
    singles = [gym.make(env_id, observation_format="flat") for _ in range(n_envs)]
    layouts = rng.integers(0, 1_000_000, n_envs)
    obs_a, _ = native.reset(seed=seed, options={"layout_seed": layouts})
    obs_b = np.stack([e.reset(seed=seed, options={"layout_seed": int(s)})[0] for e, s in zip(singles, layouts)])
    counts = {"steps": 0, "contacts": 0, "collision_disagree": 0, "cost_disagree": 0, "episodes": 0}
    worst = 0.0
    band = 0.0  # largest |native clearance| where the collision flags differ
    for _ in range(steps // n_envs):
        if policy is None:
            action = rng.uniform(-1, 1, (n_envs, 2)).astype(np.float32)
        else:
            action = policy.predict(obs_b)[0]
        obs_a, _, term_a, trunc_a, info_a = native.step(action)
        out = [e.step(a) for e, a in zip(singles, action)]
        obs_b = np.stack([o[0] for o in out])
        coll_b = np.array([o[4]["collision"] for o in out])
        cost_b = np.array([o[4]["cost"] for o in out])
        done_b = np.array([o[2] or o[3] for o in out])
        contact = info_a["collision"] | coll_b
        free = ~contact
        if free.any():
            worst = max(worst, float(np.abs(obs_a[free] - obs_b[free]).max()))
        counts["steps"] += n_envs
        counts["contacts"] += int(contact.sum())
        differ = info_a["collision"] != coll_b
        counts["collision_disagree"] += int(differ.sum())
        if differ.any():
            band = max(band, float(np.abs(info_a["clearance"][differ]).max()))
        counts["cost_disagree"] += int((info_a["cost"] != cost_b).sum())
        restart = term_a | trunc_a | done_b | differ
        if restart.any():
            rows = np.flatnonzero(restart)
            counts["episodes"] += len(rows)
            layouts = np.zeros(n_envs, dtype=np.int64)
            layouts[rows] = rng.integers(0, 1_000_000, len(rows))
            obs_a, _ = native.reset(options={"layout_seed": layouts, "reset_mask": restart})
            for i in rows:
                obs_b[i] = singles[i].reset(options={"layout_seed": int(layouts[i])})[0]
    counts["max_obs_diff_before_contact"] = worst
    counts["disagreement_band_m"] = band
    return counts


def mca_suite(env_id: str, seeds: list[int], policy) -> dict[str, object]:
    """Successes, collisions and lengths of MCAPolicy episodes on ``seeds`` in both envs."""
    n = len(seeds)
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode="Disabled")
    obs, _ = native.reset(seed=0, options={"layout_seed": np.array(seeds)})
    done = np.zeros(n, dtype=bool)
    success, collision = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    length = np.zeros(n, dtype=int)
    for _ in range(MAX_EPISODE_STEPS):  # every layout truncates well before
        obs, _, term, trunc, info = native.step(policy.predict(obs)[0])
        live = ~done
        success |= live & info["is_success"]
        collision |= live & info["collision"]
        length += live
        done |= term | trunc
        if done.all():
            break
    ref = []
    for s in seeds:
        env = gym.make(env_id, observation_format="flat")
        o, _ = env.reset(seed=0, options={"layout_seed": int(s)})
        for k in range(1, MAX_EPISODE_STEPS + 1):
            o, _, term, trunc, info = env.step(policy.predict(o)[0])
            if term or trunc:
                break
        ref.append((bool(info["is_success"]), bool(info["collision"]), k))
    return {
        "native": (int(success.sum()), int(collision.sum())),
        "pymunk": (sum(r[0] for r in ref), sum(r[1] for r in ref)),
        "same_lengths": bool(np.array_equal(length, [r[2] for r in ref])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MCAWaypoint-v0")
    parser.add_argument("--steps", type=int, default=100_000, help="env-steps per action source")
    parser.add_argument("--n-envs", type=int, default=32)
    parser.add_argument("--episodes", type=int, default=100, help="validation layouts for part 2")
    args = parser.parse_args()
    from baselines.mca_analytic import MCAPolicy

    policy = MCAPolicy.from_env(gym.make(args.env))
    print(f"{args.env}: native vector env against the pymunk env")
    for name, pol in (("random actions", None), ("MCA actions", policy)):
        t0 = time.perf_counter()
        c = side_by_side(args.env, args.n_envs, args.steps, pol)
        rate = c["collision_disagree"] / c["steps"]
        print(
            f"  {name:15s} {c['steps']} steps, {c['episodes']} episodes, {c['contacts']} contact steps;"
            f" collision flags differ on {c['collision_disagree']} steps ({rate:.2e} per step, all within"
            f" {1000 * c['disagreement_band_m']:.2f} mm of contact),"
            f" cost flags on {c['cost_disagree']}; max |obs diff| before contact {c['max_obs_diff_before_contact']:.1e}"
            f" ({time.perf_counter() - t0:.0f} s)"
        )
    seeds = suite_seeds("validation")[: args.episodes]
    r = mca_suite(args.env, seeds, policy)
    print(f"  MCAPolicy on {len(seeds)} validation layouts: (successes, collisions) native {r['native']},"
          f" pymunk {r['pymunk']}; same episode lengths: {r['same_lengths']}")


if __name__ == "__main__":
    main()
