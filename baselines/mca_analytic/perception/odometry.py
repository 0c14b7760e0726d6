"""Ego motion by dead reckoning: the kinematic model (eq. 6) driven by the measured speed and steering.

The estimator keeps its obstacles in a world frame anchored at the vehicle's first pose of the
episode (origin at O_m, x along the heading). Between two observations the actuators moved the
speed and the steering from their previous measured values toward the current ones at most at
their rate limits (``accel_max``, ``steer_rate_max``), over ``substeps`` exact arcs
(:func:`mca_gym.simulator.vehicle.integrate_arc`). Each arc's inputs are therefore
``rate_limit(previous, current, rate, dt)`` stepped from the previous measurement: whether the
command was reached in the first substep, the second, or not at all, this is what the env's
physics did, so with the env's two substeps and the nominal vehicle the odometry is exact up to
the float32 rounding of the observation (tests/test_perception.py).
"""

from __future__ import annotations

import math

import numpy as np

from mca_gym.simulator.vehicle import VehicleParams, integrate_arc, rate_limit


def dead_reckon(
    pose: tuple[float, float, float],
    previous: tuple[float, float],
    current: tuple[float, float],
    params: VehicleParams,
    period: float,
    substeps: int = 2,
) -> tuple[float, float, float]:
    """The pose (x, y, theta) one control period after ``pose``.

    Args:
        pose: (x, y, theta) in m, m, rad.
        previous, current: measured (v, gamma) at the start and the end of the period (m/s, rad).
        params: the vehicle's nominal parameters (wheelbase and rate limits).
        period: the control period T_s, in s.
        substeps: arcs the period is split into (the env's ``n_substeps``, 2 by default).
    """
    x, y, theta = pose
    dt = period / substeps
    v, gamma = previous
    for _ in range(substeps):
        v = rate_limit(v, current[0], params.accel_max, dt)
        gamma = rate_limit(gamma, current[1], params.steer_rate_max, dt)
        x, y, theta = integrate_arc(x, y, theta, v, gamma, params.wheelbase, dt)
    return x, y, math.remainder(theta, 2.0 * math.pi)


def to_world(pose: tuple[float, float, float], points: np.ndarray) -> np.ndarray:
    """Points (n, 2) of the vehicle's frame at ``pose``, in the world frame."""
    x, y, theta = pose
    c, s = math.cos(theta), math.sin(theta)
    out = points @ np.array(((c, s), (-s, c)))
    out[:, 0] += x
    out[:, 1] += y
    return out
