"""Artificial potential field (O. Khatib, "Real-time obstacle avoidance for manipulators and
mobile robots", IJRR 5(1), 1986), with a steering and speed conversion for the car-like vehicle.

In the ego frame (vehicle at the origin heading along +x):

- **Attraction** (:func:`attractive_force`): the conic well of gain ``k_att`` toward the
  waypoint, F = k_att p_T / |p_T| (a unit pull whatever the distance, so far waypoints do not
  swamp the repulsion; Khatib's quadratic well is its gradient near the goal).
- **Repulsion** (:func:`repulsive_force`), Khatib's FIRAS term for each obstacle within the
  influence distance rho_0: F = k_rep (1/rho - 1/rho_0) / rho^2 grad(rho), with rho the
  clearance of the vehicle's circle (distance from the ego point to the ellipse, exact,
  :mod:`~baselines.classical.clearance`, minus R_R) and grad(rho) the unit vector away from the
  ellipse (central differences of that distance). Lidar returns farther than
  ``lidar_match`` from every ellipse (walls) repel too, through the nearest one only, so that
  a wall of many returns weighs as one obstacle.
- **Conversion** (:func:`force_command`): the force's heading phi is steered to with the
  pure-pursuit law gamma = atan(2 l_b sin(phi) / L_d) (:mod:`~baselines.classical.pure_pursuit`,
  full lock for a force pointing behind), and the speed is the waypoint's reference speed
  scaled by min(1, rho / rho_0) and by max(cos phi, 0), floored at ``v_floor``: slow near
  obstacles and while turning toward the force.

The command is then saturated and rate-limited like the MCA's
(:func:`baselines.mca_analytic.selection.saturate_and_rate_limit`, in the policy). The known
defeats of potential fields apply (Koren & Borenstein 1991): local minima where attraction and
repulsion cancel (an obstacle straight ahead of the waypoint), no passage through gaps narrower
than twice the influence distance, oscillation between close obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from baselines.classical.clearance import ellipse_distances
from baselines.classical.pure_pursuit import pursuit_steering
from baselines.classical.speed import reference_speed
from baselines.classical.view import EgoView
from mca_gym.simulator.vehicle import VehicleParams

#: Step in m of the central differences giving grad(rho).
GRADIENT_STEP = 1e-4


@dataclass(frozen=True)
class APFConfig:
    """Parameters of the potential field (chosen on the ``validation`` layouts only)."""

    k_att: float = 1.0
    """Pull of the waypoint (the unit of force)."""
    k_rep: float = 10.0
    """Repulsion gain in m^3 (force per unit pull): with rho_0 = 5 m the push equals the pull at
    about 1.9 m clearance. On the first 30 validation layouts of MCAWaypoint-v0 (rho_0, k_rep):
    (3, 2) 23% success, 77% collisions; (5, 5) 60%, 40%; (5, 10), (4, 15), (6, 15) 90%, 10%."""
    influence: float = 5.0
    """rho_0 in m: the clearance beyond which an obstacle does not repel (2.5 s at v_max, a
    turn of the minimum radius needs about 2.3 m of it)."""
    lookahead: float = 2.0
    """L_d in m of the force-to-steering conversion (about the minimum turning radius)."""
    v_floor: float = 0.3
    """Least speed in m/s, so the vehicle keeps steering (the model turns only while it moves)."""
    lidar_match: float = 0.3
    """A lidar return within this distance in m of an observed ellipse belongs to it."""
    min_clearance: float = 0.05
    """Clearance in m below which rho is clipped (the force stays finite in contact)."""


def attractive_force(wx: float, wy: float, config: APFConfig) -> tuple[float, float]:
    """Conic attraction k_att p / |p| toward the waypoint (0 at the waypoint)."""
    d = math.hypot(wx, wy)
    return (0.0, 0.0) if d <= 1e-9 else (config.k_att * wx / d, config.k_att * wy / d)


def firas_magnitude(rho: float, config: APFConfig) -> float:
    """Khatib's k_rep (1/rho - 1/rho_0) / rho^2 for rho <= rho_0, else 0 (rho clipped below)."""
    if rho >= config.influence:
        return 0.0
    rho = max(rho, config.min_clearance)
    return config.k_rep * (1.0 / rho - 1.0 / config.influence) / (rho * rho)


def repulsive_force(view: EgoView, params: VehicleParams, config: APFConfig) -> tuple[float, float, float]:
    """(Fx, Fy, rho_min): the summed FIRAS repulsion and the least clearance (capped at rho_0)."""
    fx = fy = 0.0
    rho_min = config.influence
    h = GRADIENT_STEP
    if len(view.ellipses):
        probe = np.array([[0.0, 0.0], [h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
        d = ellipse_distances(probe, view.ellipses)  # (5, n)
        for j in range(d.shape[1]):
            rho = float(d[0, j]) - params.radius
            gx, gy = (d[1, j] - d[2, j]) / (2 * h), (d[3, j] - d[4, j]) / (2 * h)
            norm = math.hypot(gx, gy)
            if norm < 1e-9:  # inside the ellipse: push away from its centre
                cx, cy = view.ellipses[j, 0], view.ellipses[j, 1]
                gx, gy, norm = -cx, -cy, math.hypot(cx, cy) or 1.0
            m = firas_magnitude(rho, config)
            fx += m * gx / norm
            fy += m * gy / norm
            rho_min = min(rho_min, rho)
    pts = view.lidar_points
    if len(pts):
        if len(view.ellipses):
            pts = pts[ellipse_distances(pts, view.ellipses).min(axis=1) > config.lidar_match]
        if len(pts):
            r = np.hypot(pts[:, 0], pts[:, 1])
            i = int(np.argmin(r))
            rho = float(r[i]) - params.radius
            m = firas_magnitude(rho, config)
            if r[i] > 1e-9:
                fx -= m * pts[i, 0] / r[i]
                fy -= m * pts[i, 1] / r[i]
            rho_min = min(rho_min, rho)
    return fx, fy, rho_min


def force_command(
    fx: float, fy: float, rho: float, v_ref: float, params: VehicleParams, config: APFConfig
) -> tuple[float, float]:
    """(v, gamma) from the total force: steer toward its heading, slow near obstacles and in turns."""
    if math.hypot(fx, fy) <= 1e-12:  # a minimum of the potential: no direction to follow
        return config.v_floor, 0.0
    phi = math.atan2(fy, fx)
    gamma = pursuit_steering(config.lookahead * math.cos(phi), config.lookahead * math.sin(phi), params)
    scale = min(1.0, max(rho, 0.0) / config.influence) * max(math.cos(phi), 0.0)
    return max(config.v_floor, v_ref * scale), gamma


def apf_command(view: EgoView, params: VehicleParams, config: APFConfig) -> tuple[float, float]:
    """(v, gamma) of the potential field for one observation (before saturation and rate limits)."""
    wx, wy, _, v_t = view.waypoint
    ax, ay = attractive_force(wx, wy, config)
    rx, ry, rho = repulsive_force(view, params, config)
    return force_command(ax + rx, ay + ry, rho, reference_speed(math.hypot(wx, wy), v_t, params), params, config)
