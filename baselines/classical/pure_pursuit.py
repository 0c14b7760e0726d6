"""Pure pursuit (R. C. Coulter, "Implementation of the pure pursuit path tracking algorithm",
CMU-RI-TR-92-01, 1992) on the waypoint polyline, for the car-like vehicle.

**No obstacle avoidance**: it reads the current and next waypoints only and drives through
whatever lies on the polyline; it is meant for the open and corridor variants, whose
layouts leave the polyline free, and its leaderboard row says so.

In the ego frame, the goal point is where the circle of radius L_d = max(``lookahead_min``,
``lookahead_gain`` v) meets the polyline vehicle -> current waypoint -> next waypoint
(:func:`lookahead_point`). Coulter's arc through it has curvature kappa = 2 y / L_d^2
(:func:`pursuit_curvature`), so gamma = atan(l_b kappa); a goal point behind the vehicle
(x < 0) takes full lock toward its side, where the arc formula would weaken as the point goes
round behind. The speed is the fastest that still slows to the waypoint's v_T over its distance
(:func:`~baselines.classical.speed.reference_speed`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from baselines.classical.speed import reference_speed
from baselines.classical.view import EgoView
from mca_gym.simulator.vehicle import VehicleParams


@dataclass(frozen=True)
class PursuitConfig:
    """Parameters of pure pursuit (chosen on the ``validation`` layouts only)."""

    lookahead_min: float = 2.0
    """Least look-ahead distance in m: about the minimum turning radius (2.34 m), so the arc
    to the goal point stays drivable at low speed without weaving."""
    lookahead_gain: float = 1.0
    """Look-ahead growth with speed in s (2 m more at v_max): Coulter's speed-scheduled L_d."""


def lookahead_point(
    waypoint: tuple[float, float], next_waypoint: tuple[float, float], lookahead: float
) -> tuple[float, float]:
    """The goal point at distance ``lookahead`` along the polyline origin -> waypoint -> next.

    If the waypoint is farther than ``lookahead`` the point lies on the way to it; otherwise it
    is where the circle meets the leg to the next waypoint, or the leg's end if the circle does
    not reach it.
    """
    wx, wy = waypoint
    d = math.hypot(wx, wy)
    if d >= lookahead:
        return (wx * lookahead / d, wy * lookahead / d) if d > 0.0 else (0.0, 0.0)
    nx, ny = next_waypoint
    ex, ey = nx - wx, ny - wy
    # |w + s e| = lookahead with s in [0, 1]: s^2 |e|^2 + 2 s (w.e) + |w|^2 - L^2 = 0, the root s >= 0.
    a = ex * ex + ey * ey
    if a <= 1e-12:
        return wx, wy
    b = wx * ex + wy * ey
    c = d * d - lookahead * lookahead
    s = (-b + math.sqrt(max(b * b - a * c, 0.0))) / a
    s = min(max(s, 0.0), 1.0)
    return wx + s * ex, wy + s * ey


def pursuit_curvature(x: float, y: float) -> float:
    """Coulter's curvature 2 y / L^2 of the arc from the origin, tangent to +x, through (x, y)."""
    l2 = x * x + y * y
    return 0.0 if l2 <= 1e-12 else 2.0 * y / l2


def pursuit_steering(x: float, y: float, params: VehicleParams) -> float:
    """Steering angle toward the goal point (x, y): atan(l_b kappa), full lock for a point behind."""
    if x < 0.0:
        return math.copysign(params.gamma_max, y) if y != 0.0 else params.gamma_max
    return math.atan(params.wheelbase * pursuit_curvature(x, y))


def pursuit_command(view: EgoView, params: VehicleParams, config: PursuitConfig) -> tuple[float, float]:
    """(v, gamma) of pure pursuit for one observation (before saturation and rate limits)."""
    lookahead = max(config.lookahead_min, config.lookahead_gain * view.speed)
    wx, wy, _, v_t = view.waypoint
    nx, ny = view.next_waypoint[:2]
    gx, gy = (wx, wy) if view.is_final else lookahead_point((wx, wy), (nx, ny), lookahead)
    return reference_speed(math.hypot(wx, wy), v_t, params), pursuit_steering(gx, gy, params)
