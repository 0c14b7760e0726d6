"""Animated GIFs of each environment driven by the analytic reference, for the README's top.

    python examples/env_gifs.py [--out docs] [--only waypoint dynamic ... still] [--fast]

Writes ``waypoint.gif``, ``dynamic.gif``, ``corridor.gif`` (:class:`MCAPolicy` on
``MCAWaypoint-v0``, ``MCAWaypointDynamic-v0`` and ``MCAWaypointCorridor-v0``) and
``formation.gif`` (``formation_v0``, narrow passage, the scripted leader and
:class:`MCAFormationPolicy` followers, with the camera following the leader), and
``mcawaypoint_render.png``, one full-size ``rgb_array`` frame of the waypoint episode. Each plays the
first layout of the ``validation`` suite at a few hundred frames (``EVERY``). The pictures come from the environments' own ``rgb_array`` renderer and
:func:`mca_gym.envs.rendering.save_gif`. Rerun it whenever the policies' gains change.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

import gymnasium as gym
import numpy as np

import mca_gym  # noqa: F401  (registers the environments)
from baselines.mca_analytic import MCAPolicy
from baselines.mca_analytic.formation_policy import MCAFormationPolicy
from mca_gym.envs import formation_v0
from mca_gym.scenarios.generator import suite_seeds
from mca_gym.envs.rendering import RenderConfig, layout_extent, save_gif

EVERY = {"waypoint": 2, "dynamic": 2, "corridor": 2, "formation": 4}
"""Control periods (0.1 s each) between two frames: the formation episodes are twice as long."""
FPS = 10.0
"""Frames per second of the GIF: twice real time at 2 periods a frame, four times at 4."""
LONG_EDGE = 480
"""Pixels along the longer side of a GIF."""
FOLLOW_VIEW = 48.0
"""Width of the formation GIF's view, in m (its camera follows the leader)."""

WAYPOINT_ENVS = {"waypoint": "MCAWaypoint-v0", "dynamic": "MCAWaypointDynamic-v0", "corridor": "MCAWaypointCorridor-v0"}
NAMES = (*WAYPOINT_ENVS, "formation", "still")
STILL_STEPS = 250
"""Control periods played before the still picture is taken (25 s: around the middle of the course)."""


def _fit_to_layout(env: Any, long_edge: int) -> RenderConfig:
    """A picture with the layout's aspect ratio (within 1:2 and 2:1), its longer side ``long_edge``."""
    lo, hi = layout_extent(env)
    margin = RenderConfig.margin
    w, h = hi - lo + 2 * margin
    aspect = float(np.clip(h / w, 0.5, 2.0))
    if aspect <= 1.0:
        return RenderConfig(width=long_edge, height=max(16, int(round(long_edge * aspect))))
    return RenderConfig(width=max(16, int(round(long_edge / aspect))), height=long_edge)


def waypoint_frames(env_id: str, seed: int, max_steps: int | None, long_edge: int, every: int) -> list[np.ndarray]:
    """One MCAPolicy episode on a single-vehicle env, one frame every ``every`` steps."""
    env = gym.make(env_id, render_mode="rgb_array")
    policy = MCAPolicy.from_env(env)
    obs, _ = env.reset(seed=seed, options={"layout_seed": seed})
    env.unwrapped.render_config = _fit_to_layout(env.unwrapped, long_edge)
    frames, done, step = [env.render()], False, 0
    while not done and (max_steps is None or step < max_steps):
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        done, step = terminated or truncated, step + 1
        if step % every == 0 or done:
            frames.append(env.render())
    env.close()
    return frames


def formation_frames(seed: int, max_steps: int | None, size: int, every: int) -> list[np.ndarray]:
    """One narrow-passage formation episode, MCAFormationPolicy followers, camera on the leader."""
    env = formation_v0.parallel_env(
        difficulty="narrow", render_mode="rgb_array", render_config={"camera": "follow", "view": FOLLOW_VIEW, "width": size, "height": size}
    )
    policies = {a: MCAFormationPolicy.from_env(env) for a in env.possible_agents}
    states: dict[str, Any] = dict.fromkeys(env.possible_agents)
    obs, _ = env.reset(seed=seed, options={"layout_seed": seed})
    frames, first, step = [env.render()], True, 0
    while env.agents and (max_steps is None or step < max_steps):
        actions = {}
        for a in env.agents:
            actions[a], states[a] = policies[a].predict(obs[a], state=states[a], episode_start=np.array([first]))
        obs, *_ = env.step(actions)
        first, step = False, step + 1
        if step % every == 0 or not env.agents:
            frames.append(env.render())
    env.close()
    return frames


def still(path: str, seed: int, steps: int) -> None:
    """The default 720 x 720 ``rgb_array`` frame of MCAWaypoint-v0 after ``steps`` MCAPolicy steps, as a PNG."""
    from PIL import Image

    env = gym.make("MCAWaypoint-v0", render_mode="rgb_array")
    policy = MCAPolicy.from_env(env)
    obs, _ = env.reset(seed=seed, options={"layout_seed": seed})
    for _ in range(steps):
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    Image.fromarray(env.render()).save(path, optimize=True)
    env.close()


def make(name: str, out: str, seed: int, max_steps: int | None = None, long_edge: int = LONG_EDGE) -> str:
    """Play and write ``<out>/<name>.gif`` (``<out>/mcawaypoint_render.png`` for ``still``); returns its path."""
    if name == "still":
        path = os.path.join(out, "mcawaypoint_render.png")
        still(path, seed, STILL_STEPS if max_steps is None else max_steps)
        return path
    if name == "formation":
        frames = formation_frames(seed, max_steps, long_edge, EVERY[name])
    else:
        frames = waypoint_frames(WAYPOINT_ENVS[name], seed, max_steps, long_edge, EVERY[name])
    path = os.path.join(out, f"{name}.gif")
    save_gif(frames, path, fps=FPS)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs", help="folder for the GIFs")
    parser.add_argument("--only", nargs="+", choices=NAMES, default=list(NAMES), help="which GIFs to make")
    parser.add_argument("--seed", type=int, default=int(suite_seeds("validation")[0]), help="layout seed")
    parser.add_argument("--fast", action="store_true", help="a few frames at a small size, to check the script runs")
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    for name in args.only:
        path = make(name, args.out, args.seed, max_steps=8 if args.fast else None, long_edge=96 if args.fast else LONG_EDGE)
        print(f"wrote {path} ({os.path.getsize(path) / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
