"""Where the reference MCA breaks on the dense tier: every failure of a suite, classified.

    python examples/dense_failures.py [--suite validation] [--episodes N] [--pictures DIR]
    python examples/dense_failures.py --draw SEED,SEED --pictures docs

Plays :class:`baselines.mca_analytic.policy.MCAPolicy` (as shipped) on the layouts of
``MCAWaypointDense-v0`` one after the other, exactly as ``mca-leaderboard evaluate`` plays them,
and sorts each failed episode into the first class that fits:

- ``timeout``: no collision, the time limit ran out (trapped in a local minimum or circling);
- ``fast mover`` / ``slow mover``: it hit a moving obstacle of at least 0.8 m/s / a slower one;
- ``behind a waypoint``: it hit a static obstacle placed just behind a waypoint on the next leg,
  or any static obstacle within 4 s of leaving a waypoint;
- ``gap below the influence margin``: it hit a static ellipse whose gap to another static one
  is below 2 (R_R + margin), so that their ellipses of influence (sec. II-B) overlap and the
  limit cycle of one leads into the other;
- ``dodging a mover``: it hit a static ellipse while a mover was within 6 m (its avoidance of
  the mover took it there);
- ``other static``.

The obstacle hit is the one nearest the vehicle when the episode ends. The script prints the
counts, whether the obstacle hit was among the K ellipse rows of the last observation, and
(with ``--pictures``) draws the first failure of the two most frequent classes, framed on the
place of the collision, with the moving obstacles where they were then and the route that
proves the layout feasible. ``--draw`` plays only the given layout seeds and draws them (the
pictures of docs/, made by ``examples/make_docs.py``).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import math
import os

import gymnasium as gym
import numpy as np

import mca_gym  # noqa: F401  (registers the envs)
from baselines.mca_analytic.policy import MCAPolicy
from mca_gym.envs.rendering import save_trajectory_png
from mca_gym.scenarios.dense import _ellipse_gap_at_least
from mca_gym.scenarios.generator import dense_layout, suite_seeds
from mca_gym.simulator.geometry import point_ellipse_distance

ENV_ID = "MCAWaypointDense-v0"
FAST = 0.8
"""Speed from which a mover counts as fast, in m/s."""


@dataclasses.dataclass
class Episode:
    seed: int
    outcome: str
    """success, collision or timeout."""
    kind: str = ""
    """Failure class (see the module docstring); empty on success."""
    hit: int = -1
    hit_role: str = ""
    """Why the obstacle hit is in the layout (:attr:`~mca_gym.scenarios.dense.DenseLayout.kinds`)."""
    hit_seen: bool = True
    trajectory: np.ndarray | None = None
    centres: np.ndarray | None = None
    """Obstacle centres at the end of the episode."""


def classify(seed: int, env: gym.Env, policy: MCAPolicy) -> Episode:
    """Play the layout ``seed`` and classify its outcome."""
    layout = dense_layout(seed)
    sc = layout.scenario
    obs, info = env.reset(options={"layout_seed": seed})
    poses, switched_at, seen = [info["pose"]], -math.inf, []
    while True:
        seen = [i for i, m in enumerate(obs["obstacle_mask"]) if m > 0.5]
        rows = obs["obstacles"][seen, :2]
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        poses.append(info["pose"])
        if "switch_error" in info:
            switched_at = info["time"]
        if terminated or truncated:
            break
    world = env.unwrapped.world
    episode = Episode(seed, "success" if info["is_success"] else "collision" if info["collision"] else "timeout")
    episode.trajectory, episode.centres = np.array(poses), world.obstacle_centers.copy()
    if episode.outcome != "collision":
        episode.kind = "" if episode.outcome == "success" else "timeout"
        return episode
    x, y, theta = info["pose"]
    dist = [point_ellipse_distance(x, y, tuple(c), tuple(ob.axes), ob.angle) for c, ob in zip(world.obstacle_centers, sc.obstacles)]
    hit = int(np.argmin(dist))
    episode.hit, episode.hit_role = hit, layout.kinds[hit]
    # Was it among the K rows? Its centre in the ego frame of the last observation (before the step).
    px, py, pth = poses[-2]
    c, s = math.cos(pth), math.sin(pth)
    rel = world.obstacle_centers[hit] - np.array(sc.obstacles[hit].velocity) * env.unwrapped.control_period - (px, py)
    ego = (c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1])
    episode.hit_seen = bool(len(rows)) and float(np.min(np.hypot(*(rows - ego).T))) < 1e-3
    ob = sc.obstacles[hit]
    margin = policy.config.margin + env.unwrapped.vehicle_params.radius
    if ob.moving:
        episode.kind = "fast mover" if math.hypot(*ob.velocity) >= FAST else "slow mover"
    elif layout.kinds[hit] == "behind_waypoint" or info["time"] - switched_at <= 4.0:
        episode.kind = "behind a waypoint"
    elif any(not o.moving and o is not ob and not _ellipse_gap_at_least(ob, o, 2 * margin) for o in sc.obstacles):
        episode.kind = "gap below the influence margin"
    elif any(o.moving and math.dist(cen, (x, y)) < 6.0 for o, cen in zip(sc.obstacles, world.obstacle_centers)):
        episode.kind = "dodging a mover"
    else:
        episode.kind = "other static"
    return episode


def draw(episode: Episode, path: str, radius: float) -> None:
    """The failure framed on where it ended, obstacles where they were then."""
    layout = dense_layout(episode.seed)
    sc = layout.scenario
    moved = tuple(dataclasses.replace(o, center=tuple(map(float, c))) for o, c in zip(sc.obstacles, episode.centres))
    end = episode.trajectory[-1, :2]
    extent = ((end[0] - 14, end[0] + 14), (end[1] - 14, end[1] + 14))
    title = f"{sc.name}: {episode.outcome} ({episode.kind}) at t = {0.1 * (len(episode.trajectory) - 1):.1f} s"
    lines, labels = [episode.trajectory, layout.route], ["MCA", "guaranteed route"]
    for o, c in zip(sc.obstacles, episode.centres):  # where each mover came from
        if o.moving:
            lines.append(np.array([o.center, c]))
            labels.append(f"mover's path ({math.hypot(*o.velocity):.1f} m/s)")
    save_trajectory_png(dataclasses.replace(sc, obstacles=moved), lines, path,
                        labels=labels, vehicle_radius=radius, title=title, extent=extent)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", default="validation", choices=["train", "validation"])
    parser.add_argument("--episodes", type=int, default=None, help="the first N seeds of the suite")
    parser.add_argument("--pictures", default=None, help="folder for the pictures of two failures")
    parser.add_argument("--draw", default=None, help="comma-separated layout seeds: play and draw only these")
    args = parser.parse_args(argv)
    env = gym.make(ENV_ID)
    policy = MCAPolicy.from_env(env)
    radius = env.unwrapped.vehicle_params.radius
    if args.draw:
        os.makedirs(args.pictures or ".", exist_ok=True)
        for n, seed in enumerate(args.draw.split(","), start=1):
            episode = classify(int(seed), env, policy)
            path = os.path.join(args.pictures or ".", f"dense_failure_{n}.png")
            draw(episode, path, radius)
            print(f"{path}: layout {seed}, {episode.outcome} ({episode.kind or 'no failure'})")
        return 0
    seeds = suite_seeds(args.suite)[: args.episodes]
    episodes = [classify(seed, env, policy) for seed in seeds]
    outcomes = collections.Counter(e.outcome for e in episodes)
    kinds = collections.Counter(e.kind for e in episodes if e.kind)
    print(f"{ENV_ID}, {args.suite} suite, {len(episodes)} layouts: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    for kind, count in kinds.most_common():
        print(f"  {kind:32s} {count}")
    roles = collections.Counter(e.hit_role for e in episodes if e.hit_role)
    print("  obstacles hit, by their role in the layout: " + ", ".join(f"{k} {v}" for k, v in roles.most_common()))
    unseen = sum(1 for e in episodes if e.outcome == "collision" and not e.hit_seen)
    print(f"  collisions with an obstacle outside the K rows of the last observation: {unseen}")
    if args.pictures:
        os.makedirs(args.pictures, exist_ok=True)
        for n, (kind, _) in enumerate(kinds.most_common(2), start=1):
            first = next(e for e in episodes if e.kind == kind)
            path = os.path.join(args.pictures, f"dense_failure_{n}.png")
            draw(first, path, radius)
            print(f"  {path}: layout {first.seed} ({kind})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
