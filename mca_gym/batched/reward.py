"""The MCAWaypoint reward terms of N steps at once (:func:`mca_gym.config.waypoint_reward_terms`, batched)."""

from __future__ import annotations

import numpy as np

from mca_gym.config import RewardWeights
from mca_gym.simulator.vehicle import VehicleParams

TERMS = ("progress", "waypoint", "success", "collision", "steering_rate", "acceleration", "time")
"""The term names, in the order of :class:`RewardWeights` (and of the weighted sum)."""


def reward_terms(
    d_before: np.ndarray, d_after: np.ndarray, passed: np.ndarray, success: np.ndarray, collision: np.ndarray,
    dv: np.ndarray, dgamma: np.ndarray, params: VehicleParams, control_period: float,
) -> dict[str, np.ndarray]:
    """The unweighted terms, one (n,) float array each (see :class:`RewardWeights`)."""
    v_frac = dv / (params.accel_max * control_period)
    g_frac = dgamma / (params.steer_rate_max * control_period)
    return {
        "progress": d_before - d_after,
        "waypoint": (passed & ~success).astype(float),
        "success": success.astype(float),
        "collision": collision.astype(float),
        "steering_rate": g_frac * g_frac,
        "acceleration": v_frac * v_frac,
        "time": np.ones_like(d_before),
    }


def weighted_sum(terms: dict[str, np.ndarray], weights: RewardWeights) -> np.ndarray:
    """sum(weight * term), added in the order of :data:`TERMS` as the single env does."""
    total = getattr(weights, TERMS[0]) * terms[TERMS[0]]
    for name in TERMS[1:]:
        total = total + getattr(weights, name) * terms[name]
    return total
