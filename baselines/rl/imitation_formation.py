"""DAgger (and BC) of the formation followers of ``formation_v0`` from :class:`MCAFormationPolicy`.

    python -m baselines.rl.imitation_formation --method dagger --seed 1   # BC, then DAgger rounds

The round loop, the loss, the dataset, the resume, ``curves.csv``, ``best/`` and
``training.json`` are :mod:`baselines.rl.imitation`'s (:func:`baselines.rl.imitation.train` with
the :data:`FORMATION` family); this module holds what differs for the followers:

- Collection: the followers of ``--n-envs`` formations on ``train`` layouts, one SuperSuit
  vector entry per follower (:func:`baselines.rl.envs.make_parallel_vec_env`, flat
  observations), so one shared-parameter policy is learned for every follower (the one-hot
  ``label`` of the observation says which node it tracks). The leader is the env's scripted one.
  ``--demos`` and ``--round-episodes`` count formation episodes; env steps and expert queries
  count follower steps (two per formation step with two followers), as PPO's timesteps do.
- The expert: :class:`baselines.mca_analytic.MCAFormationPolicy` with its defaults except
  ``curvature_time_constant = 0`` (:func:`memoryless_expert`). The default expert keeps one
  value between steps (SB3's ``state``): the leader's curvature through a first-order filter
  (its item 1, time constant 0.25 s). Everything else it computes from the current follower
  observation (the leader's position and velocity are row 0 of ``neighbours``, the target's
  velocity is ``target_velocity``). Without the filter the observation alone determines the
  expert's action, so the memoryless learner (an MLP on one observation) can represent it
  exactly and DAgger's labels are a function of what the learner sees; the filter's gain on
  validation is measured and reported in the README.
- Validation: each round plays the first ``--n-eval-episodes`` ``validation`` layouts through
  the leaderboard's own formation runner (:data:`mca_gym.leaderboard.runners.FORMATION`: every
  follower driven by the learner, the episode scored as the leaderboard scores it), so the
  success, collision, RMS formation error and RMS steering rate of the curves are the
  leaderboard's definitions. The ``test`` suite is never used.

The saved model loads in the leaderboard as ``sb3:ppo:RUN/model.zip`` (the formation runner
gives every follower its own copy of the policy and the flat observation).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.rl import imitation as im
from baselines.rl.config import ConfigError

ENV = "formation_v0"
EXPERT = "baselines.mca_analytic:MCAFormationPolicy"
"""Import path of the expert, recorded in ``training.json``."""
EXPERT_CONFIG = {"curvature_time_constant": 0.0}
"""The expert's settings that differ from :class:`FormationConfig`'s defaults (module docstring)."""
VEC_ENVS = ("dummy",)


@dataclass
class FormationImitationArgs(im.ImitationArgs):
    """Arguments of ``python -m baselines.rl.imitation_formation`` (those of :class:`ImitationArgs`, other defaults)."""

    env: str = ENV
    """The PettingZoo formation env (only formation_v0)."""
    demos: int = 40
    """Expert formation episodes on train layouts (BC's dataset; DAgger's round 0)."""
    round_episodes: int = 12
    """Learner formation episodes per DAgger round."""
    n_envs: int = 4
    """Formations stepped together during collection (one vector entry per follower)."""


def check_args(args: im.ImitationArgs) -> None:
    """ValueError (ConfigError) naming the first bad field."""
    if args.env != ENV:
        raise ConfigError(f"--env must be {ENV!r} (the expert reads its follower observation), got {args.env!r}")
    if args.vec_env not in VEC_ENVS:
        raise ConfigError(f"--vec-env must be one of {list(VEC_ENVS)} for {ENV} (it has no native vector env), got {args.vec_env!r}")
    im.check_args(dataclasses.replace(args, env="MCAWaypoint-v0"))  # the env-independent fields


def memoryless_expert(env: Any):
    """The expert: :class:`MCAFormationPolicy` of ``env`` with :data:`EXPERT_CONFIG` (no memory between steps).

    Also a leaderboard ``module:factory`` spec (``baselines.rl.imitation_formation:memoryless_expert``).
    """
    from baselines.mca_analytic.formation_policy import FormationConfig, MCAFormationPolicy, follower_mca_config

    base = getattr(env, "unwrapped", env)
    config = FormationConfig(mca=follower_mca_config(base.control_period), **EXPERT_CONFIG)
    return MCAFormationPolicy.from_env(env, config)


memoryless_expert.observation_format = "flat"  # type: ignore[attr-defined]


def _venv(args: im.ImitationArgs, env_kwargs: dict):
    from baselines.rl import envs as envs_mod

    return envs_mod.make_parallel_vec_env(args.env, args.n_envs, args.seed, envs_mod.TRAIN_SEED_SET, env_kwargs, "dummy")


def _expert(args: im.ImitationArgs, env_kwargs: dict):
    from baselines.rl import envs as envs_mod

    env = envs_mod.make_parallel_env(args.env, envs_mod.TRAIN_SEED_SET, env_kwargs)
    expert = memoryless_expert(env)
    env.close()
    return expert


def n_followers(env_kwargs: dict) -> int:
    """Followers of one formation built with ``env_kwargs`` (vector entries per episode)."""
    from baselines.rl import envs as envs_mod

    env = envs_mod.make_parallel_env(ENV, envs_mod.TRAIN_SEED_SET, env_kwargs)
    n = len(env.possible_agents)
    env.close()
    return n


class _ActPolicy:
    """SB3-style ``predict`` of a batched ``act(obs) -> actions`` for one observation."""

    def __init__(self, act: Callable[[np.ndarray], np.ndarray]) -> None:
        self.act = act

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.asarray(self.act(np.asarray(observation)[None]))[0], None


@dataclass(frozen=True)
class _ActSource:
    """What the leaderboard runner asks of a policy source, for an ``act`` function on flat observations."""

    act: Callable[[np.ndarray], np.ndarray]
    observation_format: str = "flat"
    model_spaces: Any = None

    def build(self, env: Any) -> _ActPolicy:
        return _ActPolicy(self.act)


def validate(
    act: Callable[[np.ndarray], np.ndarray], env_id: str, layouts: Sequence[int], env_kwargs: dict | None = None,
    source: Any = None,
) -> dict[str, Any]:
    """Play one episode per validation layout with the leaderboard's formation runner, every follower on ``act``.

    Returns the rates of :func:`baselines.rl.imitation.validate` (success, collision, timeout,
    the mean RMS steering rate), the mean RMS formation error ``formation_error_rms_m``, the
    follower steps played (``env_steps``) and the per-episode values (``episode_success``,
    ``episode_collision``, ``episode_steering_rate_rms_rad_s``, ``episode_formation_error_rms_m``)
    in layout order. ``source`` (a leaderboard policy source) replaces ``act``. The env is the
    leaderboard's (registered defaults); ``env_kwargs`` (training reward weights) are not used.
    """
    from mca_gym.leaderboard.runners import FORMATION

    source = source if source is not None else _ActSource(act)
    episodes = [FORMATION.play(env_id, source, int(s), False).metrics for s in layouts]
    agents = n_followers({})
    success = [bool(m["success"]) for m in episodes]
    collision = [bool(m["collision"]) for m in episodes]
    steering = [float(m["steering_rate_rms_rad_s"]) for m in episodes]
    error = [float(m["formation_error_rms_m"]) for m in episodes]
    out = im.validation_summary(success, collision, steering, int(round(sum(m["num_steps"] for m in episodes) * agents)))
    out.update(formation_error_rms_m=float(np.mean(error)), episode_formation_error_rms_m=error)
    return out


def expert_validation(layouts: Sequence[int]) -> dict[str, Any]:
    """:func:`validate` of the expert (:func:`memoryless_expert`) on ``layouts``."""
    from mca_gym.leaderboard.specs import parse_spec, policy_source
    from mca_gym.leaderboard.runners import FORMATION

    source = policy_source(parse_spec(f"{__name__}:memoryless_expert", reference=FORMATION.reference))
    return validate(None, ENV, layouts, source=source)  # type: ignore[arg-type]


FORMATION = im.Family(
    expert=EXPERT, check=check_args, make_venv=_venv, make_expert=_expert, validate=validate,
    agents_per_episode=n_followers, record={"expert_config": EXPERT_CONFIG, "collection": "supersuit followers, scripted leader"},
)
"""The formation followers' family for :func:`baselines.rl.imitation.train`."""


def train(args: im.ImitationArgs) -> Any:
    """:func:`baselines.rl.imitation.train` of the followers; returns the run folder."""
    return im.train(args, FORMATION)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; exit 2 with one line on a bad argument."""
    parser = im.build_parser(FormationImitationArgs, "python -m baselines.rl.imitation_formation",
                             "DAgger of the analytic MCA's formation followers on an SB3 PPO policy.")
    return im.main(argv, FORMATION, parser, FormationImitationArgs)


if __name__ == "__main__":
    raise SystemExit(main())
