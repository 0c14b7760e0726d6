"""Gymnasium registration of the mca_gym environments (lazy string entry points)."""

from __future__ import annotations

import gymnasium as gym

_ENTRY = "mca_gym.envs.waypoint:MCAWaypointEnv"
_VECTOR_ENTRY = "mca_gym.batched.vector_env:MCAWaypointVectorEnv"
"""The native batched core (``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``)."""

#: id -> keyword arguments of every registered single-vehicle variant.
WAYPOINT_VARIANTS: dict[str, dict] = {
    "MCAWaypoint-v0": {"difficulty": "cluttered"},
    "MCAWaypointDynamic-v0": {"difficulty": "dynamic"},
    "MCAWaypointOpen-v0": {"difficulty": "open"},
    "MCAWaypointCorridor-v0": {"difficulty": "corridor"},
}


def register_envs() -> None:
    """Register every mca_gym environment; calling it again changes nothing."""
    for env_id, kwargs in WAYPOINT_VARIANTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=_ENTRY, vector_entry_point=_VECTOR_ENTRY, kwargs=dict(kwargs))
