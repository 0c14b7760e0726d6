"""Gymnasium registration of the mca_gym environments (lazy string entry points)."""

from __future__ import annotations

import gymnasium as gym

from mca_gym.disturbances import NOISY_WAYPOINT

_ENTRY = "mca_gym.envs.waypoint:MCAWaypointEnv"
_VECTOR_ENTRY = "mca_gym.batched.vector_env:MCAWaypointVectorEnv"
"""The native batched core (``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``)."""

#: id -> keyword arguments of every registered single-vehicle variant.
WAYPOINT_VARIANTS: dict[str, dict] = {
    "MCAWaypoint-v0": {"difficulty": "cluttered"},
    "MCAWaypointDynamic-v0": {"difficulty": "dynamic"},
    "MCAWaypointOpen-v0": {"difficulty": "open"},
    "MCAWaypointCorridor-v0": {"difficulty": "corridor"},
    "MCAWaypointDense-v0": {"difficulty": "dense"},
}

#: id -> keyword arguments of the variants with disturbances (:mod:`mca_gym.disturbances`). They
#: have no vector entry point (the native vector env has no disturbances): ``gym.make_vec`` builds
#: them as a SyncVectorEnv of pymunk envs.
DISTURBED_VARIANTS: dict[str, dict] = {
    "MCAWaypointNoisy-v0": {"difficulty": "cluttered", "disturbances": NOISY_WAYPOINT.changed()},
}


def register_envs() -> None:
    """Register every mca_gym environment; calling it again changes nothing."""
    for env_id, kwargs in WAYPOINT_VARIANTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=_ENTRY, vector_entry_point=_VECTOR_ENTRY, kwargs=dict(kwargs))
    for env_id, kwargs in DISTURBED_VARIANTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=_ENTRY, kwargs=dict(kwargs))
