"""An SB3 actor-critic policy whose Gaussian action std is held inside fixed bounds.

PPO's Gaussian samples are clipped to the Box's bounds before the env sees them, so the part of
the distribution beyond a bound acts like the bound itself. The entropy bonus rewards the
unclipped Gaussian's std all the same, and nothing in the clipped return pays it back: on
MCAWaypoint-v0 with ``ent_coef: 0.01`` the std grows from 0.6 to 1.4-1.9 within 2M steps
(``baselines/rl/README.md``), the policy is trained on noisy near-bang-bang actions, and the
deterministic policy that the leaderboard plays (the mean, clipped) is a different controller: it
keeps the speed command at full and never brakes before an obstacle. With ``ent_coef: 0.001`` the
std collapses instead (0.03 by 2.5M steps).

:class:`BoundedStdActorCriticPolicy` clamps the state-independent ``log_std`` parameter to
``log(action_std_bounds)`` where the distribution is built, so sampling, log-likelihoods and the
entropy all use the bounded std and the gradient beyond a bound is zero. It is ``MlpPolicy`` with
one more keyword, named in the hyperparameter YAML as ``policy: BoundedStdMlpPolicy`` with
``policy_kwargs: {action_std_bounds: [LOW, HIGH]}``; it is pickled with the model by reference,
so a checkpoint loads with ``sb3:PPO:PATH``.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.policies import ActorCriticPolicy


def check_action_std_bounds(value: Any) -> tuple[float, float]:
    """``(low, high)`` with 0 < low <= high, finite; ValueError naming ``action_std_bounds`` otherwise."""
    ok = isinstance(value, (list, tuple)) and len(value) == 2
    if ok:
        try:
            low, high = (float(v) for v in value)
        except (TypeError, ValueError):
            ok = False
        ok = ok and all(not isinstance(v, bool) for v in value) and math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high
    if not ok:
        raise ValueError(f"policy_kwargs.action_std_bounds must be [low, high] with 0 < low <= high, got {value!r}")
    return low, high


class BoundedStdActorCriticPolicy(ActorCriticPolicy):
    """``MlpPolicy`` with its diagonal Gaussian's std clamped to ``action_std_bounds = (low, high)``."""

    def __init__(self, *args: Any, action_std_bounds: tuple[float, float] = (1e-3, 1e3), **kwargs: Any) -> None:
        low, high = check_action_std_bounds(action_std_bounds)
        self.action_std_bounds = (low, high)
        self._log_std_bounds = (math.log(low), math.log(high))
        super().__init__(*args, **kwargs)
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError(
                "policy_kwargs.action_std_bounds needs a Box action space without gSDE (a diagonal Gaussian), "
                f"got {type(self.action_dist).__name__}"
            )

    def bounded_log_std(self) -> torch.Tensor:
        """The ``log_std`` parameter clamped to ``log(action_std_bounds)``: the one the distribution uses."""
        return self.log_std.clamp(*self._log_std_bounds)

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> Distribution:
        return self.action_dist.proba_distribution(self.action_net(latent_pi), self.bounded_log_std())

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["action_std_bounds"] = self.action_std_bounds
        return data


POLICIES = {"BoundedStdMlpPolicy": BoundedStdActorCriticPolicy}
"""Policy names the hyperparameter YAML may give besides the algorithm's own aliases (PPO, A2C);
``baselines.rl.config`` reads the keywords each takes from its constructor."""
