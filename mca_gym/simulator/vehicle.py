"""The tricycle (car-like) vehicle of the paper, eq. 6-7, with actuator limits.

Kinematics at the point O_m (paper, eq. 6)::

    x' = v cos(theta),   y' = v sin(theta),   theta' = v tan(gamma) / l_b

and the radius of curvature r_c = l_b / tan(gamma) (eq. 7). For inputs held constant over a
substep the vehicle moves on a circular arc, which :func:`integrate_arc` computes exactly.

The policy's action ``[-1, 1]^2`` is mapped to the commanded speed and steering angle in one
place (:func:`action_to_command`); the actual inputs then follow the command under the
actuator rate limits (:func:`rate_limit`), the same for every policy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mca_gym.validation import require_positive


@dataclass(frozen=True)
class VehicleParams:
    """Geometry and actuator limits of the vehicle, sized like the VIPALAB urban shuttle."""

    wheelbase: float = 1.28
    """l_b, distance between the rear axle (O_m) and the front wheel, in m."""
    radius: float = 1.2
    """R_R, radius of the circle that bounds the vehicle, centred on O_m, in m."""
    v_min: float = 0.0
    """Lowest speed, in m/s (0: the vehicle does not reverse)."""
    v_max: float = 2.0
    """Highest speed, in m/s."""
    gamma_max: float = 0.5
    """Largest steering angle |gamma| of the equivalent front wheel, in rad."""
    accel_max: float = 1.0
    """Largest |dv/dt|, in m/s^2."""
    steer_rate_max: float = 1.0
    """Largest |dgamma/dt|, in rad/s."""

    def __post_init__(self) -> None:
        require_positive("VehicleParams", self, ("wheelbase", "radius", "v_max", "gamma_max", "accel_max", "steer_rate_max"))
        if not (math.isfinite(self.v_min) and self.v_min < self.v_max):
            raise ValueError(f"VehicleParams.v_min must be finite and below v_max, got {self.v_min!r}")
        if self.gamma_max >= math.pi / 2:
            raise ValueError(f"VehicleParams.gamma_max must be below pi/2 rad, got {self.gamma_max!r}")

    @property
    def min_turning_radius(self) -> float:
        """Smallest radius of curvature l_b / tan(gamma_max) (eq. 7), in m."""
        return self.wheelbase / math.tan(self.gamma_max)


def curvature(gamma: float, wheelbase: float) -> float:
    """Path curvature c_c = tan(gamma) / l_b = 1 / r_c (eq. 7), in 1/m."""
    return math.tan(gamma) / wheelbase


def integrate_arc(
    x: float, y: float, theta: float, v: float, gamma: float, wheelbase: float, dt: float
) -> tuple[float, float, float]:
    """Exact solution of eq. 6 over ``dt`` seconds for constant (v, gamma): a circular arc.

    The chord of an arc of heading change d_theta has length v dt sinc(d_theta / 2) and the
    direction theta + d_theta / 2, which stays exact and well conditioned as gamma -> 0.
    The returned heading is not wrapped.
    """
    d_theta = v * math.tan(gamma) / wheelbase * dt
    half = 0.5 * d_theta
    if abs(half) < 1e-6:
        chord = v * dt * (1.0 - half * half / 6.0)
    else:
        chord = v * dt * math.sin(half) / half
    mid = theta + half
    return x + chord * math.cos(mid), y + chord * math.sin(mid), theta + d_theta


def rate_limit(current: float, command: float, max_rate: float, dt: float) -> float:
    """Move ``current`` toward ``command`` by at most ``max_rate * dt``."""
    step = max_rate * dt
    delta = command - current
    if delta > step:
        return current + step
    if delta < -step:
        return current - step
    return command


_FAST_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def validate_action(action: object) -> np.ndarray:
    """Return the action as a float array of shape (2,), clipped to [-1, 1].

    Raises:
        ValueError: if the action does not have two elements or holds NaN or inf.
    """
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype in _FAST_DTYPES:
        a0, a1 = action.tolist()  # the common case, without numpy's per-call overhead (same values)
        if math.isfinite(a0) and math.isfinite(a1):
            return np.array((min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)))
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"action must be numeric with shape (2,), got {action!r}") from exc
    if arr.shape != (2,):
        raise ValueError(f"action must have shape (2,) = (speed, steering), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action must be finite, got {arr.tolist()}")
    return np.clip(arr, -1.0, 1.0)


def action_to_command(a_speed: float, a_steer: float, params: VehicleParams) -> tuple[float, float]:
    """Map a normalized action in [-1, 1]^2 to the commanded (v in m/s, gamma in rad).

    -1 gives v_min and +1 gives v_max (linearly); the steering maps to gamma_max * a_steer.
    """
    v = params.v_min + 0.5 * (a_speed + 1.0) * (params.v_max - params.v_min)
    return v, a_steer * params.gamma_max


def command_to_action(v: float, gamma: float, params: VehicleParams) -> tuple[float, float]:
    """Inverse of :func:`action_to_command`, saturating (v, gamma) to the vehicle's ranges."""
    v = min(max(v, params.v_min), params.v_max)
    gamma = min(max(gamma, -params.gamma_max), params.gamma_max)
    a_speed = 2.0 * (v - params.v_min) / (params.v_max - params.v_min) - 1.0
    return a_speed, gamma / params.gamma_max
