"""How a waypoint policy ends its collisions: the speed it hits an obstacle at, and whether it brakes.

    python -m baselines.rl.diagnose --env MCAWaypoint-v0 --suite validation --episodes 100 \\
        --policy sb3:ppo:baselines/rl/checkpoints/MCAWaypoint-v0__ppo-navigation__s1/model.zip

For each ``--policy`` (any leaderboard spec; ``mca`` for the reference) this plays the
leaderboard's episodes (same layouts, deterministic actions) and prints:

- the outcomes (success, collision, timeout);
- for each collision, the speed v at the step that made contact and, over the ``--window``
  steps up to it, the mean speed command (the action's first entry, clipped to [-1, 1]; +1 is
  v_max) and the share of those steps at full command (>= ``FULL_COMMAND``);
- over every step of every episode, the share commanding less than full speed: how often the
  policy brakes or cruises at all;
- for an SB3 checkpoint, the std of its Gaussian (the bounded one of ``BoundedStdMlpPolicy``).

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
WINDOW_STEPS = 15
"""Steps before a contact that :func:`collision_profile` looks at (1.5 s at T_s = 0.1 s)."""


def _check_window(window: int) -> int:
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise ValueError(f"window must be a positive integer (steps), got {window!r}")
    return window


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
    window = _check_window(window)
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


def below_full_share(traces: Sequence[Any]) -> float:
    """Share of all steps of ``traces`` whose speed command is below :data:`FULL_COMMAND`."""
    commands = np.concatenate([speed_commands(t) for t in traces]) if traces else np.zeros(0)
    return float(np.mean(commands < FULL_COMMAND)) if commands.size else float("nan")


def action_std(source: Any) -> list[float] | None:
    """The Gaussian's std per action dimension of an SB3 checkpoint's policy; None for others."""
    policy = getattr(source.model, "policy", None)
    if policy is None or not hasattr(policy, "log_std"):
        return None
    log_std = policy.bounded_log_std() if hasattr(policy, "bounded_log_std") else policy.log_std
    return [round(float(v), 4) for v in log_std.detach().exp().cpu().numpy()]


def diagnose(env_id: str, spec_text: str, seeds: Sequence[int], window: int = WINDOW_STEPS) -> dict[str, Any]:
    """Play ``seeds`` with the policy of ``spec_text`` and summarise how it collides (module docstring)."""
    from mca_gym.leaderboard.runners import runner_for, waypoint_trace
    from mca_gym.leaderboard.specs import parse_spec, policy_source

    window = _check_window(window)
    runner = runner_for(env_id)
    if runner.name != "waypoint":
        raise ValueError(f"env must be an MCAWaypoint id, got {env_id!r}")
    source = policy_source(parse_spec(spec_text, runner.reference))
    traces = [waypoint_trace(env_id, source, int(seed)) for seed in seeds]
    outcomes = [outcome(t) for t in traces]
    collisions = [
        {"seed": int(seed), **profile}
        for seed, t in zip(seeds, traces)
        if (profile := collision_profile(t, window)) is not None
    ]
    return {
        "env_id": env_id,
        "policy": spec_text,
        "episodes": len(traces),
        "window_steps": window,
        "outcomes": {name: outcomes.count(name) for name in ("success", "collision", "timeout")},
        "collisions": collisions,
        "below_full_share": below_full_share(traces),
        "action_std": action_std(source),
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
    for c in report["collisions"]:
        lines.append(
            f"  collision seed {c['seed']} step {c['step']}: v {c['speed_mps']:.2f} m/s, last {report['window_steps']} "
            f"steps mean speed command {c['mean_command']:+.2f}, {100 * c['full_share']:.0f}% at full"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from mca_gym.leaderboard.evaluation import select_seeds

    parser = argparse.ArgumentParser(prog="python -m baselines.rl.diagnose", description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="MCAWaypoint-v0", help="an MCAWaypoint env id")
    parser.add_argument("--policy", action="append", required=True, help="a leaderboard policy spec (repeatable)")
    parser.add_argument("--suite", default="validation", help="layout suite (default validation)")
    parser.add_argument("--episodes", type=int, default=100, help="the suite's first N layouts (default 100)")
    parser.add_argument("--window", type=int, default=WINDOW_STEPS, help=f"steps before a contact (default {WINDOW_STEPS})")
    parser.add_argument("--out", type=Path, help="also write the reports as JSON here")
    args = parser.parse_args(argv)
    seeds = select_seeds(args.suite, args.episodes)
    reports = []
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
