"""What the classical controllers read of one MCAWaypoint observation, decoded into plain numbers.

Only the observation is read (the Dict or the flat form, laid out by the env's
:class:`~mca_gym.tasks.observation.ObservationLayout`); everything is in the ego frame: the vehicle
at the origin heading along +x. The obstacle rows give the ellipses (x, y, a, b, Omega), with
Omega recovered from the doubled angle, and their velocities; padding rows (mask 0) are dropped. Lidar returns
shorter than the sensor's range become points (x, y) where a ray met something (an ellipse or
a wall); rays that saw nothing are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from mca_gym.simulator.geometry import portable_atan2
from mca_gym.tasks.observation import ObservationLayout

#: The fields a classical controller reads.
FIELDS = ("ego", "waypoint", "next_waypoint", "is_final", "obstacles", "obstacle_mask", "lidar")


@dataclass(frozen=True)
class EgoView:
    """One observation in the ego frame (m, rad, m/s)."""

    speed: float
    steering: float
    waypoint: tuple[float, float, float, float]
    """Current waypoint (x, y, theta_T - theta, v_T)."""
    next_waypoint: tuple[float, float, float, float]
    """The waypoint after it, same fields (a copy of the current one at the end)."""
    is_final: bool
    ellipses: np.ndarray
    """(n, 5) rows (x, y, a, b, Omega) of the real obstacles."""
    lidar_points: np.ndarray
    """(m, 2) points where a ray met something within the sensor's range."""
    ellipse_velocities: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(n, 2) velocities (vx, vy) in m/s of the rows of :attr:`ellipses`; empty: all static."""


def _waypoint(row: np.ndarray) -> tuple[float, float, float, float]:
    x, y, c, s, v = (float(u) for u in row[:5])
    return x, y, math.atan2(s, c), v


def decode_one(fields: Mapping[str, np.ndarray], layout: ObservationLayout) -> EgoView:
    """The :class:`EgoView` of one observation given as named fields (unbatched)."""
    ego = np.asarray(fields["ego"], dtype=float).ravel()
    rows = np.asarray(fields["obstacles"], dtype=float).reshape(-1, 8)
    mask = np.asarray(fields["obstacle_mask"], dtype=float).ravel() > 0.5
    real = rows[mask[: len(rows)]]
    ellipses = np.column_stack([real[:, 0], real[:, 1], real[:, 4], real[:, 5], 0.5 * portable_atan2(real[:, 3], real[:, 2])])
    ranges = np.asarray(fields["lidar"], dtype=float).ravel()
    n = len(ranges)
    angles = -math.pi + 2.0 * math.pi * np.arange(n) / max(n, 1)
    hit = ranges < layout.max_range * (1.0 - 1e-6)
    points = np.column_stack([ranges[hit] * np.cos(angles[hit]), ranges[hit] * np.sin(angles[hit])])
    return EgoView(
        speed=float(ego[0]),
        steering=float(ego[1]),
        waypoint=_waypoint(np.asarray(fields["waypoint"], dtype=float).ravel()),
        next_waypoint=_waypoint(np.asarray(fields["next_waypoint"], dtype=float).ravel()),
        is_final=bool(np.asarray(fields["is_final"]).ravel()[0] > 0.5),
        ellipses=ellipses,
        lidar_points=points,
        ellipse_velocities=real[:, 6:8].copy(),
    )


def decode(observation: Any, layout: ObservationLayout) -> tuple[list[EgoView], bool]:
    """(views, batched) of a Dict or flat observation, single or batched.

    Raises:
        ValueError: for a flat observation of the wrong length.
    """
    if isinstance(observation, Mapping):
        fields = {k: np.asarray(observation[k]) for k in FIELDS}
        if fields["ego"].ndim == 1:
            return [decode_one(fields, layout)], False
        n = len(fields["ego"])
        return [decode_one({k: v[i] for k, v in fields.items()}, layout) for i in range(n)], True
    flat = np.asarray(observation)
    if flat.ndim not in (1, 2) or flat.shape[-1] != layout.size:
        raise ValueError(f"flat observation must have shape ({layout.size},) or (n, {layout.size}), got {flat.shape}")
    fields = layout.unflatten(flat)
    if flat.ndim == 1:
        return [decode_one(fields, layout)], False
    return [decode_one({k: v[i] for k, v in fields.items()}, layout) for i in range(len(flat))], True
