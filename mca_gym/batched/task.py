"""Algorithm 1 (sequential target reaching, sec. III-A) for N episodes at once.

The elementwise form of :meth:`mca_gym.tasks.waypoint.WaypointTask.update`: an intermediate waypoint T_j
is left when (d <= E_dis and |e_theta| <= E_angle) or when the vehicle has crossed the Y_Tj
axis (x^Tj >= 0); the final one ends the task with success when d <= E_dis. At most one switch
per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mca_gym.batched.state import BatchState
from mca_gym.simulator.geometry import wrap_angle_array


@dataclass
class Switches:
    """What Algorithm 1 did in one step, per episode."""

    switched: np.ndarray
    """(n,) bool: a waypoint was left (or, at the final one, reached)."""
    success: np.ndarray
    """(n,) bool: the final waypoint was reached."""
    distance: np.ndarray
    """(n,) d at the test, in m."""
    heading_error: np.ndarray
    """(n,) e_theta = theta_Tj - theta at the test, in rad."""
    inside: np.ndarray
    """(n,) bool: the switch came from the E_dis / E_angle test (True at a success)."""


def target_distance(state: BatchState) -> np.ndarray:
    """d, the distance from O_m to the current waypoint, in m, (n,)."""
    r = np.arange(state.n)
    return np.hypot(state.tx[r, state.wp] - state.x, state.ty[r, state.wp] - state.y)


def update(state: BatchState) -> Switches:
    """Apply Algorithm 1 once at the current poses (advances ``state.wp`` and ``state.done``)."""
    r = np.arange(state.n)
    j = state.wp
    tx, ty = state.tx[r, j], state.ty[r, j]
    d = np.hypot(tx - state.x, ty - state.y)
    e_theta = wrap_angle_array(state.tth[r, j] - state.theta)
    x_t = state.tcos[r, j] * (state.x - tx) + state.tsin[r, j] * (state.y - ty)
    final = j == state.n_wp - 1
    near = d <= state.e_dis
    inside = near & (np.abs(e_theta) <= state.e_angle)
    success = ~state.done & final & near
    advance = ~state.done & ~final & (inside | (x_t >= 0.0))
    state.wp += advance
    state.done |= success
    return Switches(advance | success, success, d, e_theta, inside | success)
