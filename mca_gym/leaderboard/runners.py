"""Runners: play one seeded episode of an env with a policy, return its metrics and trajectory.

A :class:`Runner` knows one family of envs: how to build the env for a policy, which analytic
policy the ``mca`` alias stands for, and how to play one episode. Each episode is fully
determined by its layout seed: ``reset(seed=s, options={"layout_seed": s})`` on a fresh env
with a fresh policy, and deterministic policy actions. Adding an env family (the PettingZoo
formation env, :data:`FORMATION`) is one more :class:`Runner` in :func:`runner_for`.
"""

from __future__ import annotations

import contextlib
import importlib
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import mca_gym  # noqa: F401  (registers the envs)
from mca_gym.leaderboard.env_kwargs import make_env, merged_with
from mca_gym.leaderboard.errors import LeaderboardError, PolicyError
from mca_gym.leaderboard.specs import PolicySource

#: Trajectories kept in an entry are subsampled to at most this many points per path.
TRAJECTORY_POINTS = 200
#: Decimals of the stored trajectory and layout coordinates (1 mm).
COORD_DECIMALS = 3

WAYPOINT_ENTRY_POINT = "mca_gym.envs.waypoint:MCAWaypointEnv"
#: PettingZoo formation envs: leaderboard env id -> module with ``parallel_env(**kwargs)``.
FORMATION_ENVS: dict[str, str] = {
    "formation_v0": "mca_gym.envs.formation_v0",
    "formation_noisy_v0": "mca_gym.envs.formation_noisy_v0",
}


@dataclass(frozen=True)
class EpisodeResult:
    """What one episode gives an entry."""

    seed: int
    metrics: dict[str, float | None]
    """:func:`mca_gym.evaluation.metrics.episode_metrics`, JSON-safe (NaN as None)."""
    trajectory: dict[str, Any] | None
    """Subsampled paths and the layout, when asked for (see :func:`trajectory_record`)."""


@dataclass(frozen=True)
class Runner:
    """One env family's way of building and playing episodes."""

    name: str
    reference: str
    """Import path of the analytic reference, the target of the ``mca`` alias."""
    describe: Callable[..., dict[str, Any]]
    """(env_id, observation_format, env_kwargs=None) -> env details stored in the entry."""
    check: Callable[..., None]
    """(env_id, source, seed, env_kwargs=None): build everything and take one step; raise on misfit."""
    play: Callable[..., EpisodeResult]
    """(env_id, source, seed, keep_trajectory, env_kwargs=None) -> the episode's result.

    ``env_kwargs`` are passed to the env constructor on top of the id
    (:mod:`mca_gym.leaderboard.env_kwargs`); None or empty plays the registered env."""


# ------------------------------------------------------------------------- helpers


def check_action(action: Any, space: gym.spaces.Box, where: str) -> np.ndarray:
    """The action as a float array inside ``space``; PolicyError if it does not fit.

    A batch of one (shape ``(1, *space.shape)``) is accepted. Values beyond the bounds by
    more than 1e-6 are an error (the leaderboard does not clip a policy's output silently);
    smaller excursions are clipped.
    """
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise PolicyError(f"policy action {action!r} is not numeric ({where})") from None
    if a.shape == (1,) + space.shape:
        a = a[0]
    if a.shape != space.shape:
        raise PolicyError(f"policy action of shape {a.shape} does not fit the action space {space} ({where})")
    if not np.all(np.isfinite(a)):
        raise PolicyError(f"policy action {a.tolist()} is not finite ({where})")
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    tol = 1e-6 * np.maximum(1.0, np.maximum(np.abs(low), np.abs(high)))
    if np.any(a < low - tol) or np.any(a > high + tol):
        raise PolicyError(f"policy action {a.tolist()} is outside the action space {space} ({where})")
    return np.clip(a, low, high)


def call_predict(policy: Any, obs: Any, state: Any, first: bool, where: str) -> tuple[Any, Any]:
    """``policy.predict(obs, state=..., episode_start=[first], deterministic=True)``."""
    try:
        out = policy.predict(obs, state=state, episode_start=np.array([first]), deterministic=True)
    except LeaderboardError:
        raise
    except Exception as exc:
        raise PolicyError(f"policy predict() raised {type(exc).__name__}: {exc} ({where})") from None
    if not isinstance(out, tuple) or len(out) != 2:
        raise PolicyError(f"policy predict() must return (action, state), got {type(out).__name__} ({where})")
    return out


def _round(values: Any, decimals: int = COORD_DECIMALS) -> list:
    return [round(float(v), decimals) for v in np.asarray(values, dtype=np.float64).reshape(-1)]


def subsample(n: int, points: int = TRAJECTORY_POINTS) -> tuple[int, np.ndarray]:
    """(stride, row indices) of at most ``points`` + 1 rows out of n, the last one included."""
    stride = max(1, math.ceil(n / points))
    rows = np.arange(0, n, stride)
    if rows[-1] != n - 1:
        rows = np.append(rows, n - 1)
    return stride, rows


def trajectory_record(seed: int, paths: dict[str, tuple[np.ndarray, np.ndarray]], layout: dict[str, Any]) -> dict:
    """Entry form of an episode's paths: ``{seed, stride, paths: {name: {x, y}}, layout}``."""
    n = max(len(x) for x, _ in paths.values())
    stride, rows = subsample(n)
    out_paths = {}
    for name, (x, y) in paths.items():
        r = rows[rows < len(x)]
        out_paths[name] = {"x": _round(np.asarray(x)[r]), "y": _round(np.asarray(y)[r])}
    return {"seed": int(seed), "stride": int(stride), "paths": out_paths, "layout": layout}


def layout_record(scenario: Any) -> dict[str, Any]:
    """Compact, rounded layout of a :class:`mca_gym.scenarios.schema.Scenario`, for the plots."""
    return {
        "start": _round(scenario.start, 4),
        "waypoints": [_round(w[:2]) for w in scenario.waypoints],
        "obstacles": [
            _round([*o.center, *o.axes, o.angle, *o.velocity], 4) for o in scenario.obstacles
        ],
        "walls": [_round([*p, *q]) for p, q in scenario.walls],
    }


# ------------------------------------------------------------------------- MCAWaypoint


def _make_waypoint(env_id: str, observation_format: str, env_kwargs: Mapping[str, Any] | None = None) -> gym.Env:
    from mca_gym.evaluation.recording import RecordEpisode

    kwargs = merged_with(gym.spec(env_id).kwargs, env_kwargs) if env_kwargs else None
    env = make_env(gym.make, env_id, kwargs, id=env_id, observation_format=observation_format, disable_env_checker=True)
    return RecordEpisode(env)


def _fit_spaces(obs_space: gym.Space, act_space: gym.Space, source: PolicySource) -> None:
    """LeaderboardError when a checkpoint's spaces do not fit the env's (an agent's) spaces."""
    spaces_ = source.model_spaces
    if spaces_ is None:
        return
    m_obs, m_act = spaces_

    def shapes(space: gym.Space):
        if isinstance(space, gym.spaces.Dict):
            return {k: s.shape for k, s in space.spaces.items()}
        return getattr(space, "shape", None)

    if shapes(m_obs) != shapes(obs_space):
        raise LeaderboardError(
            f"checkpoint {source.spec.path} was trained on observations {m_obs}, which do not fit the env's {obs_space}"
        )
    if getattr(m_act, "shape", None) != act_space.shape:
        raise LeaderboardError(f"checkpoint {source.spec.path} acts in {m_act}, which does not fit the env's {act_space}")


def _drive(env: gym.Env, source: PolicySource, seed: int, max_steps: int | None) -> int:
    _fit_spaces(env.observation_space, env.action_space, source)
    policy = source.build(env)
    obs, _ = env.reset(seed=seed, options={"layout_seed": seed})
    state, first, steps = None, True, 0
    while max_steps is None or steps < max_steps:
        where = f"seed {seed}, step {steps}"
        action, state = call_predict(policy, obs, state, first, where)
        action = check_action(action, env.action_space, where)
        obs, _, terminated, truncated, _ = env.step(action)
        first, steps = False, steps + 1
        if terminated or truncated:
            break
    return steps


def _waypoint_describe(env_id: str, observation_format: str, env_kwargs: Mapping[str, Any] | None = None) -> dict[str, Any]:
    with contextlib.closing(_make_waypoint(env_id, observation_format, env_kwargs)) as env:
        u = env.unwrapped
        return {
            "kind": "waypoint",
            "difficulty": u.difficulty,
            "observation_format": observation_format,
            "control_period_s": u.control_period,
            "safety_margin_m": u.safety_margin,
            "wheelbase_m": u.vehicle_params.wheelbase,
            **_disturbance_record(u),
        }


def _disturbance_record(env: Any) -> dict[str, Any]:
    """``{"disturbances": {key: value}}`` of an env's non-default disturbances; {} when all are off
    (entries of undisturbed envs keep their form)."""
    disturbances = getattr(env, "disturbances", None)
    return {"disturbances": disturbances.changed()} if disturbances is not None and disturbances.active else {}


def _waypoint_check(env_id: str, source: PolicySource, seed: int, env_kwargs: Mapping[str, Any] | None = None) -> None:
    with contextlib.closing(_make_waypoint(env_id, source.observation_format, env_kwargs)) as env:
        _drive(env, source, seed, max_steps=1)


@contextlib.contextmanager
def waypoint_episode(
    env_id: str, source: PolicySource, seed: int, env_kwargs: Mapping[str, Any] | None = None
) -> Iterator[gym.Env]:
    """The recording env after the leaderboard's episode of ``source`` on layout ``seed``; closed on exit."""
    with contextlib.closing(_make_waypoint(env_id, source.observation_format, env_kwargs)) as env:
        _drive(env, source, seed, max_steps=None)
        yield env


def _waypoint_play(
    env_id: str, source: PolicySource, seed: int, keep_trajectory: bool, env_kwargs: Mapping[str, Any] | None = None
) -> EpisodeResult:
    from mca_gym.evaluation.metrics import episode_metrics, to_json_safe

    with waypoint_episode(env_id, source, seed, env_kwargs) as env:
        trace = env.trace
        u = env.unwrapped
        metrics = to_json_safe(episode_metrics(
            trace, u.control_period, u.vehicle_params.wheelbase, u.safety_margin,
            steer_rate_max=u.vehicle_params.steer_rate_max,
        ))
        trajectory = None
        if keep_trajectory:
            trajectory = trajectory_record(seed, {"ego": (trace.x, trace.y)}, layout_record(u.scenario))
        return EpisodeResult(int(seed), metrics, trajectory)


WAYPOINT = Runner(
    name="waypoint",
    reference="baselines.mca_analytic:MCAPolicy",
    describe=_waypoint_describe,
    check=_waypoint_check,
    play=_waypoint_play,
)


# ------------------------------------------------------------------------- formation
#
# The PettingZoo formation env (mca_gym.envs.formation_v0, parallel API): the leader is the
# env's scripted one; every follower is driven by its own fresh instance of the policy, fed
# that follower's observation. Each follower's episode is recorded as an EpisodeTrace and
# scored by episode_metrics; the episode's metrics are the followers' combined: the worst
# for the safety and success flags (max of ``collision``; min of ``min_clearance_m``,
# ``min_ttc_s`` and ``success``), the mean over followers for every other metric.

_WORST = {"collision": max, "min_clearance_m": min, "min_ttc_s": min, "success": min}


def _make_formation(env_id: str, observation_format: str, env_kwargs: Mapping[str, Any] | None = None) -> Any:
    module = importlib.import_module(FORMATION_ENVS[env_id])
    return make_env(module.parallel_env, env_id, env_kwargs, observation_format=observation_format)


def _formation_info(info: Mapping[str, Any], waypoint_index: int) -> dict[str, Any]:
    # The formation env's infos carry no waypoint_index, which trace_from_steps requires:
    # the leader's current waypoint index is recorded in its place.
    out = dict(info)
    out.setdefault("waypoint_index", waypoint_index)
    return out


def _formation_drive(env: Any, source: PolicySource, seed: int, max_steps: int | None) -> dict[str, Any]:
    agents = list(env.possible_agents)
    for a in agents:
        _fit_spaces(env.observation_space(a), env.action_space(a), source)
    policies = {a: source.build(env) for a in agents}
    obs, infos = env.reset(seed=seed, options={"layout_seed": seed})
    index = int(getattr(env.task, "index", 0))
    rec: dict[str, Any] = {
        "reset": {a: _formation_info(infos[a], index) for a in agents},
        "actions": {a: [] for a in agents},
        "infos": {a: [] for a in agents},
        "rewards": {a: [] for a in agents},
        "terminated": dict.fromkeys(agents, False),
        "truncated": dict.fromkeys(agents, False),
    }
    states: dict[str, Any] = dict.fromkeys(agents)
    first, steps = True, 0
    while env.agents and (max_steps is None or steps < max_steps):
        actions = {}
        for a in env.agents:
            where = f"seed {seed}, step {steps}, {a}"
            action, states[a] = call_predict(policies[a], obs[a], states[a], first, where)
            actions[a] = check_action(action, env.action_space(a), where)
        obs, rewards, terms, truncs, infos = env.step(actions)
        index = int(getattr(env.task, "index", 0))
        for a in actions:
            rec["actions"][a].append(actions[a])
            rec["infos"][a].append(_formation_info(infos[a], index))
            rec["rewards"][a].append(float(rewards[a]))
            rec["terminated"][a] = bool(terms[a])
            rec["truncated"][a] = bool(truncs[a])
        first, steps = False, steps + 1
    return rec


def _formation_describe(env_id: str, observation_format: str, env_kwargs: Mapping[str, Any] | None = None) -> dict[str, Any]:
    with contextlib.closing(_make_formation(env_id, observation_format, env_kwargs)) as env:
        return {
            "kind": "formation",
            "difficulty": env.difficulty,
            "mode": env.mode,
            "n_followers": env.n_followers,
            "leader": env.leader_mode,
            "observation_format": observation_format,
            "control_period_s": env.control_period,
            "safety_margin_m": env.safety_margin,
            "wheelbase_m": env.vehicle_params.wheelbase,
            **_disturbance_record(env),
        }


def _formation_check(env_id: str, source: PolicySource, seed: int, env_kwargs: Mapping[str, Any] | None = None) -> None:
    with contextlib.closing(_make_formation(env_id, source.observation_format, env_kwargs)) as env:
        _formation_drive(env, source, seed, max_steps=1)


def _formation_play(
    env_id: str, source: PolicySource, seed: int, keep_trajectory: bool, env_kwargs: Mapping[str, Any] | None = None
) -> EpisodeResult:
    from mca_gym.evaluation.metrics import episode_metrics, to_json_safe
    from mca_gym.evaluation.recording import trace_from_steps

    with contextlib.closing(_make_formation(env_id, source.observation_format, env_kwargs)) as env:
        rec = _formation_drive(env, source, seed, max_steps=None)
        per_agent, traces = [], {}
        for a in env.possible_agents:
            trace = trace_from_steps(
                rec["reset"][a], rec["actions"][a], rec["infos"][a], rec["rewards"][a],
                terminated=rec["terminated"][a], truncated=rec["truncated"][a],
            )
            traces[a] = trace
            per_agent.append(episode_metrics(
                trace, env.control_period, env.vehicle_params.wheelbase, env.safety_margin,
                steer_rate_max=env.vehicle_params.steer_rate_max,
            ))
        metrics: dict[str, float] = {}
        for name in per_agent[0]:
            values = [m[name] for m in per_agent]
            metrics[name] = float(_WORST[name](values)) if name in _WORST else math.fsum(values) / len(values)
        trajectory = None
        if keep_trajectory:
            first = env.possible_agents[0]
            leader = np.array(
                [rec["reset"][first]["leader_pose"], *(i["leader_pose"] for i in rec["infos"][first])], dtype=np.float64
            )
            paths = {"leader": (leader[:, 0], leader[:, 1])}
            paths.update({a: (t.x, t.y) for a, t in traces.items()})
            trajectory = trajectory_record(seed, paths, layout_record(env.scenario.leader))
        return EpisodeResult(int(seed), to_json_safe(metrics), trajectory)


FORMATION = Runner(
    name="formation",
    reference="baselines.mca_analytic:MCAFormationPolicy",
    describe=_formation_describe,
    check=_formation_check,
    play=_formation_play,
)


# ------------------------------------------------------------------------- lookup


def waypoint_env_ids() -> list[str]:
    """Registered Gymnasium ids whose entry point is the MCAWaypoint env."""
    return sorted(k for k, s in gym.registry.items() if s.entry_point == WAYPOINT_ENTRY_POINT)


def formation_env_ids() -> list[str]:
    """Formation env ids whose module can be imported here."""
    out = []
    for env_id, module in FORMATION_ENVS.items():
        try:
            if callable(getattr(importlib.import_module(module), "parallel_env", None)):
                out.append(env_id)
        except ImportError:
            continue
    return sorted(out)


def known_env_ids() -> list[str]:
    """Every env id the leaderboard can evaluate here."""
    return waypoint_env_ids() + formation_env_ids()


def runner_for(env_id: str) -> Runner:
    """The runner of an env id; LeaderboardError for an env the leaderboard does not know."""
    if env_id in waypoint_env_ids():
        return WAYPOINT
    if env_id in FORMATION_ENVS and env_id in formation_env_ids():
        return FORMATION
    raise LeaderboardError(f"unknown env {env_id!r}; known: {', '.join(known_env_ids())}")
