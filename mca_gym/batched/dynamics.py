"""The tricycle of eq. 6-7 for N vehicles at once: :mod:`mca_gym.simulator.vehicle`'s formulas on arrays.

:func:`rate_limit` and :func:`integrate_arc` are the elementwise forms of
:func:`mca_gym.simulator.vehicle.rate_limit` and :func:`mca_gym.simulator.vehicle.integrate_arc` (same branches, same
operations, so the results agree to the last bits), and :func:`advance` is
:meth:`mca_gym.simulator.world.World.step`'s vehicle update: commands saturated to the vehicle's ranges,
then per substep the rate limits followed by the exact arc, then the heading wrapped.
"""

from __future__ import annotations

import numpy as np

from mca_gym.batched.state import BatchState
from mca_gym.simulator.vehicle import VehicleParams


def rate_limit(current: np.ndarray, command: np.ndarray, max_rate: float, dt: float) -> np.ndarray:
    """Move ``current`` toward ``command`` by at most ``max_rate * dt``, elementwise."""
    step = max_rate * dt
    delta = command - current
    return np.where(delta > step, current + step, np.where(delta < -step, current - step, command))


def integrate_arc(
    x: np.ndarray, y: np.ndarray, theta: np.ndarray, v: np.ndarray, gamma: np.ndarray, wheelbase: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact solution of eq. 6 over ``dt`` for constant (v, gamma), elementwise (heading not wrapped).

    The chord is v dt sinc(d_theta / 2) along theta + d_theta / 2, with the series form for
    |d_theta / 2| < 1e-6, as in :func:`mca_gym.simulator.vehicle.integrate_arc`.
    """
    d_theta = v * np.tan(gamma) / wheelbase * dt
    half = 0.5 * d_theta
    small = np.abs(half) < 1e-6
    vdt = v * dt
    with np.errstate(divide="ignore", invalid="ignore"):
        chord = np.where(small, vdt * (1.0 - half * half / 6.0), vdt * np.sin(half) / half)
    mid = theta + half
    return x + chord * np.cos(mid), y + chord * np.sin(mid), theta + d_theta


def advance(state: BatchState, v_cmd: np.ndarray, gamma_cmd: np.ndarray, params: VehicleParams, control_period: float, n_substeps: int) -> None:
    """One control period for every vehicle of ``state`` (in place), as World.step does."""
    dt = control_period / n_substeps
    v_cmd = np.minimum(np.maximum(v_cmd, params.v_min), params.v_max)
    gamma_cmd = np.minimum(np.maximum(gamma_cmd, -params.gamma_max), params.gamma_max)
    x, y, theta, v, gamma = state.x, state.y, state.theta, state.v, state.gamma
    for _ in range(n_substeps):
        v = rate_limit(v, v_cmd, params.accel_max, dt)
        gamma = rate_limit(gamma, gamma_cmd, params.steer_rate_max, dt)
        x, y, theta = integrate_arc(x, y, theta, v, gamma, params.wheelbase, dt)
    state.x, state.y, state.v, state.gamma = x, y, v, gamma
    state.theta = np.arctan2(np.sin(theta), np.cos(theta))
    state.time += control_period
