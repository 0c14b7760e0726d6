"""PettingZoo shim of the leader-follower formation environment, version 0.

``parallel_env(**kwargs)`` builds :class:`mca_gym.envs.formation.FormationParallelEnv` (the
native, parallel form); ``raw_env(**kwargs)`` turns it into the turn-based AEC form with
``pettingzoo.utils.parallel_to_aec`` (physics still advances once per cycle, when the last agent
has acted); ``env(**kwargs)`` is ``raw_env`` behind PettingZoo's ``OrderEnforcingWrapper``.
The keyword arguments are those of ``FormationParallelEnv`` (see its module docstring).

Actions are clipped to [-1, 1] and validated by the environment itself (a NaN or a wrongly
shaped action raises ValueError), so PettingZoo's ``ClipOutOfBoundsWrapper`` is not applied.
In the AEC form each action is validated by the ``step`` that passes it, before it is stored:
a bad action raises there and leaves the cycle as it was.

Example::

    from mca_gym.envs import formation_v0
    env = formation_v0.parallel_env(n_followers=2, observation_format="flat")
    observations, infos = env.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from mca_gym.envs.formation import FormationParallelEnv

__all__ = ["FormationParallelEnv", "env", "parallel_env", "raw_env"]


def parallel_env(**kwargs: Any) -> FormationParallelEnv:
    """The parallel environment (PettingZoo Parallel API)."""
    return FormationParallelEnv(**kwargs)


class _CheckedAEC(parallel_to_aec_wrapper):
    """PettingZoo's parallel-to-AEC conversion, with every action validated when it is given.

    The plain conversion stores each action and hands them to the parallel env only with the
    cycle's last one, so a bad action would raise at another agent's turn, and again at every
    later turn, until reset.
    """

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if not (self.terminations[agent] or self.truncations[agent]):
            self.env.check_action(agent, action)
        super().step(action)


def raw_env(**kwargs: Any):
    """The AEC environment derived from the parallel one (``pettingzoo.utils.parallel_to_aec``)."""
    return wrappers.OrderEnforcingWrapper(_CheckedAEC(parallel_env(**kwargs)))


def env(**kwargs: Any):
    """The AEC environment as PettingZoo ships its own: ``raw_env`` with order enforcement."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
