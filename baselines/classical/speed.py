"""The speed profile the classical controllers share: slow to the waypoint's v_T in time."""

from __future__ import annotations

import math

from mca_gym.simulator.vehicle import VehicleParams


def reference_speed(distance: float, v_target: float, params: VehicleParams) -> float:
    """v_ref = min(v_max, sqrt(v_T^2 + 2 a_max d)): the fastest speed that still slows to v_T over d m."""
    return min(params.v_max, math.sqrt(v_target * v_target + 2.0 * params.accel_max * max(distance, 0.0)))
