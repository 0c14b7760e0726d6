"""`LidarMCAPolicy`: the MCA driven by obstacles estimated from the lidar alone (no map).

For an env built with ``sensors={"map": False}``, whose obstacle rows are all zero, the policy
estimates the obstacles from each observation's lidar ranges and measured speed and steering
(:class:`~baselines.mca_analytic.perception.estimator.ObstacleEstimator`), writes the k nearest
estimates into the observation's ``obstacles`` and ``obstacle_mask`` fields, and hands the
observation to the same MCA (:class:`~baselines.mca_analytic.policy.MCAPolicy`).

It keeps state across the steps of an episode: pass ``episode_start`` (as SB3 and the
leaderboard do) or call :meth:`reset` between episodes. A batch of n observations is n
vehicles, each with its own estimator.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from baselines.mca_analytic.perception.estimator import ObstacleEstimator
from baselines.mca_analytic.perception.tracking import PerceptionConfig
from baselines.mca_analytic.policy import MCAPolicy
from baselines.mca_analytic.selection import MCAConfig
from mca_gym.simulator.vehicle import VehicleParams
from mca_gym.tasks.observation import ObservationLayout


class LidarMCAPolicy(MCAPolicy):
    """The MCA of :class:`MCAPolicy` with its obstacles estimated online from the lidar."""

    def __init__(
        self,
        layout: ObservationLayout,
        params: VehicleParams,
        config: MCAConfig | None = None,
        use_velocities: bool = True,
        perception: PerceptionConfig | None = None,
    ) -> None:
        super().__init__(layout, params, config, use_velocities)
        if perception is not None and not isinstance(perception, PerceptionConfig):
            raise ValueError(f"perception must be a PerceptionConfig, got {type(perception).__name__}")
        self.perception = perception or PerceptionConfig()
        self.estimators: list[ObstacleEstimator] = []

    def _estimator(self, i: int) -> ObstacleEstimator:
        while len(self.estimators) <= i:
            self.estimators.append(
                ObstacleEstimator(
                    self.layout.n_rays, self.layout.max_range, self.params,
                    self.config.control_period, self.perception,
                )
            )
        return self.estimators[i]

    def reset(self) -> None:
        """Forget every estimate (call between episodes when not passing ``episode_start``)."""
        self.estimators = []

    def predict(
        self,
        observation: np.ndarray | Mapping[str, np.ndarray],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's predict: actions (2,) for one observation, (n, 2) for a batch; ``state`` unchanged."""
        if isinstance(observation, Mapping):
            single = np.asarray(observation["ego"]).ndim == 1
            batch = {k: np.asarray(v, dtype=np.float64) for k, v in observation.items()}
            if single:
                batch = {k: v[None] for k, v in batch.items()}
        else:
            flat = np.asarray(observation, dtype=np.float64)
            if flat.ndim not in (1, 2) or flat.shape[-1] != self.layout.size:
                raise ValueError(
                    f"flat observation must have shape ({self.layout.size},) or (n, {self.layout.size}), got {flat.shape}"
                )
            single = flat.ndim == 1
            batch = self.layout.unflatten(flat[None] if single else flat)
        n = len(batch["ego"])
        starts = np.zeros(n, dtype=bool) if episode_start is None else np.broadcast_to(np.asarray(episode_start, dtype=bool).ravel(), (n,))
        self.last_modes = []
        k = self.layout.n_obstacles
        actions = np.empty((n, 2), dtype=np.float32)
        for i in range(n):
            est = self._estimator(i)
            if starts[i]:
                est.reset()
            est.observe(batch["ego"][i], batch["lidar"][i])
            rows, mask = est.obstacle_rows(k)
            fields = {name: batch[name][i] for name in ("ego", "waypoint")}
            fields["obstacles"], fields["obstacle_mask"] = rows, mask
            actions[i] = self.act(fields)
        return (actions[0] if single else actions), state
