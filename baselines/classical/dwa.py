"""Dynamic window approach (D. Fox, W. Burgard, S. Thrun, "The dynamic window approach to
collision avoidance", IEEE Robotics & Automation Magazine 4(1), 1997), for the car-like vehicle.

Fox et al. search the velocities (v, omega) of a unicycle; here the search space is
(v, gamma), which the tricycle model (eq. 6) maps to omega = v tan(gamma) / l_b. At every
control step, in the ego frame:

1. **Dynamic window** (:func:`dynamic_window`): the commands the actuators reach within one
   control period T_s, v in [v - a_max T_s, v + a_max T_s] and gamma in
   [gamma - gammadot_max T_s, gamma + gammadot_max T_s], cut to [v_min, v_max] and
   [-gamma_max, gamma_max], sampled on a regular grid.
2. **Arcs** (:func:`arc`): each gamma held, the path is a circular arc of curvature
   tan(gamma) / l_b whatever the speed; its poses every ``arc_step`` m up to ``arc_length`` m
   come from the exact solution of eq. 6 (:func:`mca_gym.simulator.vehicle.integrate_arc`).
3. **Distance to collision** (Fox's dist(v, omega), :func:`free_distance`): the arc length
   before the first pose whose clearance (distance to the obstacle ellipses and the lidar
   returns, :mod:`~baselines.classical.clearance`) is at most R_R + ``margin`` (or, with the
   vehicle already inside that, at most its clearance now, so it can back away); ``arc_length``
   if none.
4. **Admissibility** (Fox's V_a): the vehicle can still brake at a_max within that distance,
   v <= sqrt(2 a_max dist).
5. **Cost** (:func:`trajectory_cost`, Fox's objective turned into a cost to minimize):
   ``w_heading`` times the bearing error to the waypoint at the arc's pose nearest it (over
   pi), plus ``w_clearance`` times 1 - dist / ``arc_length``, plus ``w_speed`` times
   |v - v_ref| / v_max, with v_ref = min(v_max, sqrt(v_T^2 + 2 a_max d)) the speed from which
   the vehicle can still slow to the waypoint's v_T over its distance d
   (:func:`~baselines.classical.speed.reference_speed`).

The least cost admissible command wins; with none admissible the vehicle brakes, steering held.
Its weakness, which the leaderboard numbers show, is Fox's: the window is one control period
wide and each rollout holds its command, so a turn that must start later is not seen, and
concave layouts (two obstacles with a gap narrower than the car) trap it in local minima.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from baselines.classical.clearance import obstacle_clearance
from baselines.classical.speed import reference_speed
from baselines.classical.view import EgoView
from mca_gym.simulator.geometry import wrap_angle
from mca_gym.simulator.vehicle import VehicleParams, integrate_arc


@dataclass(frozen=True)
class DWAConfig:
    """Parameters of the DWA (chosen on the ``validation`` layouts only; see each field)."""

    n_speeds: int = 5
    """Speed samples across the window (its width is 2 a_max T_s = 0.2 m/s by default: 5
    samples 0.05 m/s apart)."""
    n_steerings: int = 9
    """Steering samples across the window (0.2 rad wide by default: 0.025 rad apart)."""
    arc_length: float = 6.0
    """Arc length in m looked along: 3 s at v_max, beyond the 2 m braking distance
    v_max^2 / (2 a_max), so an obstacle is seen before braking must begin."""
    arc_step: float = 0.3
    """Arc length in m between the poses checked (a quarter of R_R)."""
    margin: float = 0.3
    """Clearance in m added to R_R before a pose counts as blocked."""
    w_heading: float = 1.0
    """Weight of the bearing error to the waypoint (Fox's alpha)."""
    w_clearance: float = 2.0
    """Weight of the distance-to-collision term (Fox's beta). On the first 30 validation
    layouts of MCAWaypoint-v0: 0.4 let the heading term drive the vehicle up to an obstacle
    straight ahead and stop there (13% success); 1.0 83%, 2.0 and 3.0 97%, no collision."""
    w_speed: float = 0.3
    """Weight of the speed term (Fox's gamma)."""
    through_radius: float = 0.3
    """An arc passing within this distance in m of the waypoint has no heading cost."""
    control_period: float = 0.1
    """T_s in s: the window's width and the rate limits."""


def dynamic_window(v: float, gamma: float, params: VehicleParams, config: DWAConfig) -> tuple[np.ndarray, np.ndarray]:
    """(speeds, steerings): the grids of step 1, within the ranges and one period's rate limits."""
    dt = config.control_period
    v_lo = min(max(v - params.accel_max * dt, params.v_min), params.v_max)
    v_hi = min(max(v + params.accel_max * dt, params.v_min), params.v_max)
    g_lo = min(max(gamma - params.steer_rate_max * dt, -params.gamma_max), params.gamma_max)
    g_hi = min(max(gamma + params.steer_rate_max * dt, -params.gamma_max), params.gamma_max)
    return np.linspace(v_lo, v_hi, config.n_speeds), np.linspace(g_lo, g_hi, config.n_steerings)


def arc(gamma: float, params: VehicleParams, config: DWAConfig) -> np.ndarray:
    """(H, 3) poses (x, y, theta) at arc lengths arc_step, 2 arc_step, ..., arc_length under steering gamma."""
    n = max(1, int(round(config.arc_length / config.arc_step)))
    return np.array([integrate_arc(0.0, 0.0, 0.0, 1.0, gamma, params.wheelbase, (i + 1) * config.arc_step) for i in range(n)])


def free_distance(clearances: np.ndarray, config: DWAConfig) -> float:
    """Arc length in m before the first pose of ``clearances`` (distance minus R_R + margin) at or below 0.

    The poses lie at arc_step, 2 arc_step, ...; the origin is taken as free, so a first pose
    blocked gives 0 m.
    """
    blocked = np.nonzero(clearances <= 0.0)[0]
    return config.arc_length if not len(blocked) else float(blocked[0]) * config.arc_step


def admissible(v: float, dist: float, params: VehicleParams) -> bool:
    """Fox's V_a: the vehicle brakes, at a_max, within ``dist`` m: v <= sqrt(2 a_max dist)."""
    return v <= math.sqrt(2.0 * params.accel_max * max(dist, 0.0))


def trajectory_cost(
    poses: np.ndarray, v: float, dist: float, waypoint: tuple[float, float, float, float],
    params: VehicleParams, config: DWAConfig,
) -> float:
    """Cost of step 5 of one (v, arc): heading + distance-to-collision + speed terms."""
    wx, wy, _, v_t = waypoint
    d = np.hypot(wx - poses[:, 0], wy - poses[:, 1])
    i = int(np.argmin(d))
    if min(float(d[i]), math.hypot(wx, wy)) <= config.through_radius:
        heading = 0.0
    else:
        x, y, th = poses[i]
        heading = abs(wrap_angle(math.atan2(wy - y, wx - x) - th)) / math.pi
    clear = 1.0 - min(max(dist, 0.0), config.arc_length) / config.arc_length
    speed = abs(v - reference_speed(math.hypot(wx, wy), v_t, params)) / params.v_max
    return config.w_heading * heading + config.w_clearance * clear + config.w_speed * speed


def dwa_command(view: EgoView, params: VehicleParams, config: DWAConfig) -> tuple[float, float]:
    """(v, gamma) the DWA commands for one observation (module docstring, steps 1-5)."""
    speeds, steerings = dynamic_window(view.speed, view.steering, params, config)
    arcs = [arc(g, params, config) for g in steerings.tolist()]
    points = np.concatenate([np.zeros((1, 2))] + [poses[:, :2] for poses in arcs])
    far = config.arc_length + params.radius + config.margin
    clear = obstacle_clearance(points, view.ellipses, view.lidar_points, far)
    # Blocked: within R_R + margin, or, already inside that, closer than the vehicle is now.
    level = min(params.radius + config.margin, float(clear[0]))
    dists = [free_distance(c - level, config) for c in clear[1:].reshape(len(arcs), -1)]
    best, best_cost = None, math.inf
    for gamma, poses, dist in zip(steerings.tolist(), arcs, dists):
        for v in speeds.tolist():
            if not admissible(v, dist, params):
                continue
            cost = trajectory_cost(poses, v, dist, view.waypoint, params, config)
            if cost < best_cost:
                best, best_cost = (v, gamma), cost
    if best is None:
        return params.v_min, view.steering
    return best
