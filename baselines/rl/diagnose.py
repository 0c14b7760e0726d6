"""How a waypoint policy ends its episodes: the speed it hits an obstacle at, whether it brakes, whether it crawls.

    python -m baselines.rl.diagnose --env MCAWaypoint-v0 --suite validation --episodes 100 \\
        --policy sb3:ppo:baselines/rl/checkpoints/MCAWaypoint-v0__ppo-navigation__s1/model.zip

For each ``--policy`` (any leaderboard spec; ``mca`` for the reference) this plays the
leaderboard's episodes (same layouts, deterministic actions) and prints:

- the outcomes (success, collision, timeout);
- for each collision, the speed v at the step that made contact and, over the ``--window``
  steps up to it, the mean speed command (the action's first entry, clipped to [-1, 1]; +1 is
  v_max) and the share of those steps at full command (>= ``FULL_COMMAND``);
- for each collision, where the thing it touched lies (:func:`contact_geometry`): an ellipse or a
  wall, the ellipse's rank among the observation's obstacle rows (did the policy see it), the
  gap, and the bearings of its nearest boundary point and of the current waypoint in the
  vehicle's frame (a side contact with the waypoint on the same side is a cut corner: the
  vehicle turned toward the waypoint before it had passed the obstacle);
- over every step of every episode, the share commanding less than full speed: how often the
  policy brakes or cruises at all;
- for an SB3 checkpoint, the std of its Gaussian (the bounded one of ``BoundedStdMlpPolicy``);
- the speed it drives at (:func:`speed_profile`): the mean v over the states it acted in and the
  share of them with v below :data:`STOPPED_MPS`, over all episodes and per outcome (a policy that
  times out crawling, or stopped beside an obstacle, shows here);
- for an off-policy checkpoint (SAC, TD3: a ``critic`` beside the actor), what its critic says of
  speed (:func:`critic_speed_preference`): on every state of the episodes, Q of the actor's action
  with the speed command replaced by each value of :data:`SPEED_GRID`, against Q of the actor's
  own action. A critic that ranks braking best has learned that moving does not pay; an actor that
  brakes against its critic's ranking has an optimization problem instead;
- with ``--replay-buffer FILE`` (a SAC/TD3 run's ``replay_buffer.pkl``, one env), what the
  learner's own experience says of speed (:func:`replay_speed_risk`): per speed band, its share
  of the transitions and how often they were followed by a collision within ``--horizon`` steps.

``--out FILE`` also writes all of it as JSON. It reads the policy; it never trains or ranks one,
and it uses the validation layouts by default, like every choice made about a learned entry.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

FULL_COMMAND = 0.99
"""A speed command at or above this (in the action's [-1, 1] scale) counts as full speed."""
STOPPED_MPS = 0.1
"""A state with v below this (m/s, 5% of the nominal v_max) counts as stopped."""
SPEED_GRID = tuple(np.linspace(-1.0, 1.0, 9).tolist())
"""Speed commands (the action's [-1, 1] scale) at which :func:`critic_speed_preference` reads Q."""
BRAKING_COMMAND = -0.9
"""An actor's speed command at or below this counts as braking (-1 is v = 0)."""
WINDOW_STEPS = 15
"""Steps before a contact that :func:`collision_profile` looks at (1.5 s at T_s = 0.1 s)."""


def _check_steps(value: int, name: str) -> int:
    """``value`` when it is a positive integer (a count of steps); else ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer (steps), got {value!r}")
    return value


def outcome(trace: Any) -> str:
    """``"success"``, ``"collision"`` (any step with contact) or ``"timeout"`` of an EpisodeTrace."""
    if bool(np.any(trace.collision)):
        return "collision"
    return "success" if trace.success else "timeout"


def speed_commands(trace: Any) -> np.ndarray:
    """(N,) the speed entry of each action, clipped to [-1, 1] as the env does."""
    return np.clip(np.asarray(trace.action, dtype=np.float64)[:, 0], -1.0, 1.0)


def collision_profile(trace: Any, window: int = WINDOW_STEPS) -> dict[str, float | int] | None:
    """What the policy did in the ``window`` steps up to its first contact; None without one.

    Returns ``step`` (index of the step that made contact), ``speed_mps`` (v in the state that
    step started from), ``mean_command`` and ``full_share`` (mean speed command and the share at
    >= :data:`FULL_COMMAND` over steps ``step - window + 1 .. step``, fewer at an episode's start).
    """
    window = _check_steps(window, "window")
    hits = np.flatnonzero(np.asarray(trace.collision, dtype=bool))
    if hits.size == 0:
        return None
    k = int(hits[0])
    commands = speed_commands(trace)[max(0, k - window + 1) : k + 1]
    return {
        "step": k,
        "speed_mps": float(trace.speed[k]),
        "mean_command": float(commands.mean()),
        "full_share": float(np.mean(commands >= FULL_COMMAND)),
    }


SIDE_CONTACT_DEG = 45.0
"""A contact whose nearest point lies more than this off the heading counts as on the side."""


def _segment_points(walls: np.ndarray, x: float, y: float) -> np.ndarray:
    """(M, 2) the point of each wall segment (M, 2, 2) nearest to (x, y)."""
    p, e = walls[:, 0, :], walls[:, 1, :] - walls[:, 0, :]
    t = np.clip(np.einsum("ij,ij->i", np.array([x, y]) - p, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
    return p + t[:, None] * e


def contact_geometry(env: Any) -> dict[str, Any]:
    """Where the nearest obstacle or wall lies from the vehicle of an MCAWaypoint env, now (after a contact).

    Returns ``kind`` (``"ellipse"`` or ``"wall"``; None in a world with neither), ``rank`` (for an ellipse, its place among the
    observation's obstacle rows, ranked as the sensor ranks them; None when it was not in them),
    ``gap_m`` (its distance from the vehicle's centre minus the bounding radius R_R; <= 0 in
    contact), ``bearing_deg`` (of its nearest point, in the vehicle's frame, left positive),
    ``waypoint_bearing_deg`` and ``waypoint_distance_m`` (the current waypoint), ``side``
    (|bearing| > :data:`SIDE_CONTACT_DEG`) and ``waypoint_same_side`` (both bearings of one sign).
    """
    from baselines.rl.features import ellipse_geometry
    from mca_gym.simulator.geometry import to_frame
    from mca_gym.simulator.sensors import obstacle_offsets, rank_obstacles

    u = env.unwrapped
    world, state = u.world, u.world.vehicles[0]

    def ego(x, y):  # world point(s) in the vehicle's frame
        return to_frame(x, y, state.x, state.y, state.theta)

    best: tuple[str | None, int | None, float, float] = (None, None, float("inf"), 0.0)
    if world.n_obstacles:
        centres = np.asarray(world.obstacle_centers, dtype=np.float64)
        axes = np.asarray(world.obstacle_rows, dtype=np.float64)[:, 2:4]
        phi = 2.0 * (np.asarray(world.obstacle_angles, dtype=np.float64) - state.theta)
        distance, bearing = ellipse_geometry(np.column_stack([*ego(centres[:, 0], centres[:, 1]), np.cos(phi), np.sin(phi), axes]))
        j = int(np.argmin(distance))
        observed = rank_obstacles(obstacle_offsets(world, state.x, state.y)[1], u.sensor_config.n_obstacles).tolist()
        best = ("ellipse", observed.index(j) if j in observed else None, float(distance[j]), float(bearing[j]))
    if len(world.walls):
        points = _segment_points(np.asarray(world.walls, dtype=np.float64), state.x, state.y)
        gaps = np.hypot(points[:, 0] - state.x, points[:, 1] - state.y)
        k = int(np.argmin(gaps))
        if gaps[k] < best[2]:
            wx, wy = ego(points[k, 0], points[k, 1])
            best = ("wall", None, float(gaps[k]), float(np.arctan2(wy, wx)))
    kind, rank, distance, bearing = best
    tx, ty = u.task.target()[:2]
    px, py = ego(tx, ty)
    bearing_deg, waypoint_deg = float(np.degrees(bearing)), float(np.degrees(np.arctan2(py, px)))
    return {
        "kind": kind,
        "rank": rank,
        "gap_m": distance - float(u.vehicle_params.radius),
        "bearing_deg": bearing_deg,
        "waypoint_bearing_deg": waypoint_deg,
        "waypoint_distance_m": float(np.hypot(px, py)),
        "side": abs(bearing_deg) > SIDE_CONTACT_DEG,
        "waypoint_same_side": bool(np.sign(bearing_deg) == np.sign(waypoint_deg) != 0),
    }


def below_full_share(traces: Sequence[Any]) -> float:
    """Share of all steps of ``traces`` whose speed command is below :data:`FULL_COMMAND`."""
    commands = np.concatenate([speed_commands(t) for t in traces]) if traces else np.zeros(0)
    return float(np.mean(commands < FULL_COMMAND)) if commands.size else float("nan")


def speed_profile(traces: Sequence[Any]) -> dict[str, Any]:
    """Mean speed and stopped share of the states the policy acted in, over all ``traces`` and per outcome.

    Each trace contributes its N states before a step (``speed[:-1]``), so a long episode weighs as
    many steps as it has. Returns ``mean_speed_mps``, ``stopped_share`` (v < :data:`STOPPED_MPS`)
    and ``by_outcome``: ``{outcome: {"episodes", "mean_speed_mps", "stopped_share"}}`` for the
    outcomes that occur.
    """

    def summary(group: Sequence[Any]) -> dict[str, Any]:
        v = np.concatenate([np.asarray(t.speed, dtype=np.float64)[:-1] for t in group]) if group else np.zeros(0)
        if v.size == 0:
            return {"episodes": len(group), "mean_speed_mps": float("nan"), "stopped_share": float("nan")}
        return {"episodes": len(group), "mean_speed_mps": float(v.mean()), "stopped_share": float(np.mean(v < STOPPED_MPS))}

    everything = summary(traces)
    by_outcome = {}
    for name in ("success", "collision", "timeout"):
        group = [t for t in traces if outcome(t) == name]
        if group:
            by_outcome[name] = summary(group)
    return {"mean_speed_mps": everything["mean_speed_mps"], "stopped_share": everything["stopped_share"], "by_outcome": by_outcome}


def has_critic(model: Any) -> bool:
    """Whether an SB3 model is an off-policy actor-critic (SAC, TD3) whose ``policy.critic`` reads (obs, action)."""
    policy = getattr(model, "policy", None)
    return policy is not None and hasattr(policy, "critic") and hasattr(policy, "actor")


def critic_speed_preference(
    model: Any, observations: np.ndarray, grid: Sequence[float] = SPEED_GRID, chunk: int = 4096
) -> dict[str, Any]:
    """What an off-policy critic says of the speed command on ``observations`` (as the model reads them).

    For each state s, a* = the actor's deterministic action (``model.predict``) and, for each c of
    ``grid``, a_c = a* with its speed entry (0) set to c, the steering kept; Q is the minimum over
    the critic's heads (the value SAC and TD3 bootstrap on). Returns ``states``, ``grid``,
    ``mean_gap`` (per c, the mean over states of Q(s, a_c) - Q(s, a*)), ``argmax_share`` (per c,
    the share of states where a_c has the largest Q of the grid), ``actor_mean_command`` and
    ``actor_braking_share`` (the share of a* with a speed command <= :data:`BRAKING_COMMAND`),
    and ``median_q`` (of Q(s, a*)). ValueError when the model has no critic or there are no states.
    """
    import torch

    if not has_critic(model):
        raise ValueError(f"model must be an off-policy SB3 model with a critic (SAC, TD3), got {type(model).__name__}")
    obs = np.asarray(observations, dtype=np.float32)
    if obs.ndim != 2 or len(obs) == 0:
        raise ValueError(f"observations must be a non-empty (states, features) array, got shape {obs.shape}")
    grid = [float(c) for c in grid]
    if not grid or any(not -1.0 <= c <= 1.0 for c in grid):
        raise ValueError(f"grid must be speed commands in [-1, 1], got {grid}")
    policy = model.policy
    gaps, best, q_star, commands = [], [], [], []
    with torch.no_grad():
        for start in range(0, len(obs), chunk):
            batch = obs[start : start + chunk]
            actions, _ = model.predict(batch, deterministic=True)
            scaled = np.asarray(policy.scale_action(np.asarray(actions)), dtype=np.float32)
            obs_t = torch.as_tensor(batch)

            def q_of(a: np.ndarray) -> np.ndarray:
                heads = policy.critic(obs_t, torch.as_tensor(a))
                return torch.min(torch.cat(heads, dim=1), dim=1).values.cpu().numpy().astype(np.float64)

            own = q_of(scaled)
            on_grid = []
            for c in grid:
                a = scaled.copy()
                a[:, 0] = c
                on_grid.append(q_of(a))
            table = np.stack(on_grid, axis=1)
            gaps.append(table - own[:, None])
            best.append(table.argmax(axis=1))
            q_star.append(own)
            commands.append(scaled[:, 0].astype(np.float64))
    gap, argmax, command = np.concatenate(gaps), np.concatenate(best), np.concatenate(commands)
    return {
        "states": int(len(obs)),
        "grid": grid,
        "mean_gap": [float(g) for g in gap.mean(axis=0)],
        "argmax_share": [float(v) for v in np.bincount(argmax, minlength=len(grid)) / len(argmax)],
        "actor_mean_command": float(command.mean()),
        "actor_braking_share": float(np.mean(command <= BRAKING_COMMAND)),
        "median_q": float(np.median(np.concatenate(q_star))),
    }


SPEED_BANDS = (0.0, 0.1, 0.5, 1.0, 1.5, float("inf"))
"""Edges (m/s) of the speed bands of :func:`replay_speed_risk`; the first band is 'stopped'."""
HORIZON_STEPS = 30
"""Steps after a transition within which :func:`replay_speed_risk` counts a collision (3 s)."""


def replay_speed_risk(
    speeds: np.ndarray,
    rewards: np.ndarray,
    dones: np.ndarray,
    timeouts: np.ndarray,
    horizon: int = HORIZON_STEPS,
    bands: Sequence[float] = SPEED_BANDS,
) -> dict[str, Any]:
    """Per speed band, the share of transitions and how many of them a collision followed within ``horizon`` steps.

    The arrays are one env's transitions in time order (oldest first): the speed v (m/s) of the
    state each started from, its reward, and its done and timeout flags. A collision is a done
    step that is not a timeout and has a negative reward (the env's terminal steps are a success,
    paid positively, or a contact); the transition at t counts as followed by one when the first
    done step e >= t of its episode is a collision with e - t < ``horizon``. The last transitions,
    after the last done step, have no outcome yet and count as not followed. Returns
    ``transitions``, ``collisions``, ``horizon`` and ``bands``: a list of ``{"low", "high",
    "share", "collision_soon"}`` (``collision_soon`` NaN for an empty band).
    """
    v = np.asarray(speeds, dtype=np.float64).reshape(-1)
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    d = np.asarray(dones, dtype=bool).reshape(-1)
    to = np.asarray(timeouts, dtype=bool).reshape(-1)
    if not (len(v) == len(r) == len(d) == len(to)) or len(v) == 0:
        raise ValueError(f"speeds, rewards, dones and timeouts must be non-empty and of one length, got {len(v)}, {len(r)}, {len(d)}, {len(to)}")
    horizon = _check_steps(horizon, "horizon")
    edges = [float(b) for b in bands]
    if len(edges) < 2 or any(b >= a for a, b in zip(edges[1:], edges[:-1])):
        raise ValueError(f"bands must be at least two increasing speed edges, got {edges}")
    collided = d & ~to & (r < 0.0)
    ends = np.flatnonzero(d)
    t = np.arange(len(v))
    soon = np.zeros(len(v), dtype=bool)
    if len(ends):
        k = np.searchsorted(ends, t)  # the first done step at or after t
        end = ends[np.minimum(k, len(ends) - 1)]
        soon = (k < len(ends)) & collided[end] & (end - t < horizon)
    out = []
    for low, high in zip(edges[:-1], edges[1:]):
        m = (v >= low) & (v < high)
        out.append({
            "low": low, "high": high, "share": float(m.mean()),
            "collision_soon": float(soon[m].mean()) if m.any() else float("nan"),
        })
    return {"transitions": int(len(v)), "collisions": int(collided.sum()), "horizon": horizon, "bands": out}


def read_replay_buffer(path: str | Path) -> dict[str, np.ndarray]:
    """Speeds, rewards, dones and timeouts of an SB3 replay buffer's pickle (one env, flat observations), oldest first.

    SB3 stores the unnormalized observation, so the speed is the flat observation's first column
    (the ego row's v). ValueError for a buffer of several envs or of dict observations.
    """
    import pickle

    with open(path, "rb") as f:
        buffer = pickle.load(f)
    observations = getattr(buffer, "observations", None)
    if not isinstance(observations, np.ndarray) or observations.ndim != 3:
        raise ValueError(f"replay buffer {path} must hold flat observations (a ReplayBuffer), got {type(buffer).__name__}")
    if observations.shape[1] != 1:
        raise ValueError(f"replay buffer {path} must be of one env, got {observations.shape[1]}")
    n = buffer.buffer_size if buffer.full else buffer.pos
    order = np.roll(np.arange(n), -buffer.pos) if buffer.full else np.arange(n)  # oldest first
    timeouts = getattr(buffer, "timeouts", np.zeros_like(buffer.dones))
    return {
        "speeds": observations[order, 0, 0],
        "rewards": buffer.rewards[order, 0],
        "dones": buffer.dones[order, 0],
        "timeouts": timeouts[order, 0],
    }


def format_replay_risk(path: str, risk: dict[str, Any]) -> str:
    """The printed form of :func:`replay_speed_risk`."""
    lines = [f"replay buffer {path}: {risk['transitions']} transitions, {risk['collisions']} collisions"]
    for band in risk["bands"]:
        lines.append(
            f"  v in [{band['low']:.1f}, {band['high']:.1f}) m/s: {100 * band['share']:5.1f}% of transitions, "
            f"a collision within {risk['horizon']} steps after {100 * band['collision_soon']:4.1f}%"
        )
    return "\n".join(lines)


class _RecordingSource:
    """A :class:`~mca_gym.leaderboard.specs.PolicySource` whose built policies keep each observation, as the model reads it."""

    def __init__(self, source: Any) -> None:
        self._source = source
        self.observations: list[np.ndarray] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._source, name)

    def build(self, env: Any) -> Any:
        policy = self._source.build(env)
        normalizer = getattr(policy, "vecnormalize", None)
        kept = self.observations

        class Recording:
            def predict(self, observation, state=None, episode_start=None, deterministic=False):
                seen = normalizer.normalize_obs(observation) if normalizer is not None else observation
                kept.append(np.array(seen, dtype=np.float32, copy=True))
                return policy.predict(observation, state=state, episode_start=episode_start, deterministic=deterministic)

        return Recording()


def action_std(source: Any) -> list[float] | None:
    """The Gaussian's std per action dimension of an SB3 checkpoint's policy; None for others."""
    policy = getattr(source.model, "policy", None)
    if policy is None or not hasattr(policy, "log_std"):
        return None
    log_std = policy.bounded_log_std() if hasattr(policy, "bounded_log_std") else policy.log_std
    return [round(float(v), 4) for v in log_std.detach().exp().cpu().numpy()]


def diagnose(env_id: str, spec_text: str, seeds: Sequence[int], window: int = WINDOW_STEPS) -> dict[str, Any]:
    """Play ``seeds`` with the policy of ``spec_text`` and summarise how it collides (module docstring)."""
    from mca_gym.leaderboard.runners import runner_for, waypoint_episode
    from mca_gym.leaderboard.specs import parse_spec, policy_source

    window = _check_steps(window, "window")
    runner = runner_for(env_id)
    if runner.name != "waypoint":
        raise ValueError(f"env must be an MCAWaypoint id, got {env_id!r}")
    source = policy_source(parse_spec(spec_text, runner.reference))
    probe = has_critic(source.model)
    if probe:
        source = _RecordingSource(source)
    traces, collisions = [], []
    for seed in seeds:
        with waypoint_episode(env_id, source, int(seed)) as env:
            trace = env.trace
            profile = collision_profile(trace, window)
            if profile is not None:  # the episode ended on that contact: the env still holds its state
                collisions.append({"seed": int(seed), **profile, "contact": contact_geometry(env)})
        traces.append(trace)
    outcomes = [outcome(t) for t in traces]
    return {
        "env_id": env_id,
        "policy": spec_text,
        "episodes": len(traces),
        "window_steps": window,
        "outcomes": {name: outcomes.count(name) for name in ("success", "collision", "timeout")},
        "collisions": collisions,
        "side_contacts": sum(c["contact"]["side"] for c in collisions),
        "cut_corners": sum(c["contact"]["side"] and c["contact"]["waypoint_same_side"] for c in collisions),
        "below_full_share": below_full_share(traces),
        "action_std": action_std(source),
        "speed": speed_profile(traces),
        "critic_speed_preference": critic_speed_preference(source.model, np.stack(source.observations)) if probe else None,
    }


def format_report(report: dict[str, Any]) -> str:
    """The printed form of one :func:`diagnose` report."""
    o = report["outcomes"]
    lines = [
        f"{report['policy']}: {report['episodes']} episodes, {o['success']} successes, "
        f"{o['collision']} collisions, {o['timeout']} timeouts",
        f"  steps commanding below full speed: {100 * report['below_full_share']:.1f}%"
        + (f"; action std {report['action_std']}" if report["action_std"] is not None else ""),
    ]
    speed = report["speed"]
    plural = {"success": "successes", "collision": "collisions", "timeout": "timeouts"}
    per = "; ".join(
        f"{plural[name]} {g['mean_speed_mps']:.2f} m/s, {100 * g['stopped_share']:.0f}%" for name, g in speed["by_outcome"].items()
    )
    lines.append(
        f"  mean speed {speed['mean_speed_mps']:.2f} m/s, stopped (v < {STOPPED_MPS} m/s) on "
        f"{100 * speed['stopped_share']:.1f}% of steps ({per})"
    )
    critic = report.get("critic_speed_preference")
    if critic is not None:
        lines.append(
            f"  critic on {critic['states']} states, actor's steering held; speed command "
            + " ".join(f"{c:+.2f}" for c in critic["grid"])
        )
        lines.append("    mean Q - Q(actor): " + " ".join(f"{g:+.2f}" for g in critic["mean_gap"]))
        lines.append("    best in share:     " + " ".join(f"{v:5.2f}" for v in critic["argmax_share"]))
        lines.append(
            f"    actor's speed command mean {critic['actor_mean_command']:+.2f}, braking (<= {BRAKING_COMMAND}) "
            f"in {100 * critic['actor_braking_share']:.0f}% of states; median Q(actor) {critic['median_q']:.1f}"
        )
    if report["collisions"]:
        lines.append(
            f"  contacts on the side (> {SIDE_CONTACT_DEG:.0f} deg off the heading): {report['side_contacts']}; "
            f"of them with the waypoint on the same side (a cut corner): {report['cut_corners']}"
        )
    for c in report["collisions"]:
        g = c["contact"]
        seen = "" if g["kind"] == "wall" else (", not in the observed rows" if g["rank"] is None else f" (observed row {g['rank']})")
        lines.append(
            f"  collision seed {c['seed']} step {c['step']}: v {c['speed_mps']:.2f} m/s, last {report['window_steps']} "
            f"steps mean speed command {c['mean_command']:+.2f}, {100 * c['full_share']:.0f}% at full; "
            f"{g['kind']}{seen} at {g['bearing_deg']:+.0f} deg, waypoint at {g['waypoint_bearing_deg']:+.0f} deg "
            f"{g['waypoint_distance_m']:.1f} m"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from mca_gym.leaderboard.evaluation import select_seeds

    parser = argparse.ArgumentParser(prog="python -m baselines.rl.diagnose", description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="MCAWaypoint-v0", help="an MCAWaypoint env id")
    parser.add_argument("--policy", action="append", default=[], help="a leaderboard policy spec (repeatable)")
    parser.add_argument("--suite", default="validation", help="layout suite (default validation)")
    parser.add_argument("--episodes", type=int, default=100, help="the suite's first N layouts (default 100)")
    parser.add_argument("--window", type=int, default=WINDOW_STEPS, help=f"steps before a contact (default {WINDOW_STEPS})")
    parser.add_argument("--out", type=Path, help="also write the reports as JSON here")
    parser.add_argument("--replay-buffer", action="append", default=[], help="a SAC/TD3 replay_buffer.pkl (repeatable)")
    parser.add_argument("--horizon", type=int, default=HORIZON_STEPS, help=f"steps after a transition (default {HORIZON_STEPS})")
    args = parser.parse_args(argv)
    if not args.policy and not args.replay_buffer:
        parser.error("give at least one --policy or --replay-buffer")
    seeds = select_seeds(args.suite, args.episodes)
    reports = []
    for path in args.replay_buffer:
        risk = replay_speed_risk(**read_replay_buffer(path), horizon=args.horizon)
        print(format_replay_risk(path, risk), flush=True)
        reports.append({"replay_buffer": path, **risk})
    for spec in args.policy:
        report = diagnose(args.env, spec, seeds, args.window)
        print(format_report(report), flush=True)
        reports.append(report)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(reports, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
