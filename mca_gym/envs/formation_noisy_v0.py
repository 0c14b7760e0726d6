"""PettingZoo shim of the leader-follower formation with the default disturbances, version 0.

``formation_v0`` with ``disturbances=NOISY_FORMATION`` (:data:`mca_gym.disturbances.NOISY_FORMATION`:
MCAWaypointNoisy-v0's sensing, actuation and wheelbase errors on every vehicle, plus the
leader's state reaching the followers 2 control periods late, 10% of its messages lost) unless
``disturbances`` is given. ``parallel_env``, ``raw_env`` and ``env`` are those of
:mod:`mca_gym.envs.formation_v0`; the other keyword arguments are the same.
"""

from __future__ import annotations

from typing import Any

from mca_gym.disturbances import NOISY_FORMATION
from mca_gym.envs import formation_v0
from mca_gym.envs.formation import FormationParallelEnv

__all__ = ["FormationParallelEnv", "env", "parallel_env", "raw_env"]


def _noisy(kwargs: dict[str, Any]) -> dict[str, Any]:
    kwargs.setdefault("disturbances", NOISY_FORMATION)
    return kwargs


def parallel_env(**kwargs: Any) -> FormationParallelEnv:
    """The parallel environment (PettingZoo Parallel API) with the default disturbances."""
    return formation_v0.parallel_env(**_noisy(kwargs))


def raw_env(**kwargs: Any):
    """The AEC environment derived from the parallel one, with the default disturbances."""
    return formation_v0.raw_env(**_noisy(kwargs))


def env(**kwargs: Any):
    """``raw_env`` with order enforcement, as PettingZoo ships its own."""
    return formation_v0.env(**_noisy(kwargs))
