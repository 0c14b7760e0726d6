"""Leader-follower navigation in formation (paper sec. IV) and in platoon (sec. III-B): the task.

This module is the *task* layer of the formation environment: what the leader drives along,
where every follower's virtual target is, when the shape switches, the observations and the
named reward terms. It reads and commands a :class:`mca_gym.simulator.world.World` (vehicle 0 is the
leader, vehicle k + 1 is follower k) and knows nothing of PettingZoo.

Leader
    The leader's reference is its waypoint polyline with every corner rounded by a circular arc
    (:class:`ReferencePath`, radius ``turn_radius``). The *scripted* leader tracks it with pure
    pursuit (:meth:`FormationTask.scripted_leader_command`: curvature ``2 y_l / L^2`` toward the
    path point ``lookahead`` metres of arc length ahead of the leader's own arc length) at
    ``leader_speed``, braking to stop on the final waypoint. Both arc lengths are continuous
    (:meth:`ReferencePath.locate`, :meth:`ReferencePath.point_at`): aiming at the nearest path
    *sample* instead made the steering a staircase, and ``c_L_dot`` below with it, which spiked
    every target's omega_T and c_T. Whoever drives it, the leader is a vehicle of the world
    like the others, and the formation reads its actual state: ``c_L = tan(gamma_L) / l_b``
    (eq. 7), ``omega_L = v_L c_L`` and ``c_L_dot`` the change of ``c_L`` over the last control
    period.

Virtual targets (``mode="formation"``)
    Follower k tracks the node ``f_k = (h_k, l_k)`` of the current shape, turned into a pose,
    speed, yaw rate by eq. 15-19 (:func:`mca_gym.tasks.virtual_targets.virtual_target_from_curvature`, the
    curvature form, finite on straight lines). The target's path curvature is
    ``c_T = omega_T / v_T`` (the rigid-body value ``c_L / |(1 - l c_L, h c_L)|`` when v_T ~ 0).

Shape switching (eq. 20-21)
    The leader knows the map (sec. II-A: the obstacles' ellipses and the walls). At reset the
    free lateral distance left and right of its reference path is measured every sample (a
    pymunk segment query against the static obstacles and walls). The initial shape *fits* at a
    sample when both free distances exceed its half-width on that side (the largest ``|l|``)
    plus R_R plus ``switch_margin``. The formation switches to ``narrow_formation`` as soon as
    the initial shape does not fit anywhere from its rearmost node to ``switch_lookahead``
    ahead of the leader, and back once the last follower is ``pass_margin`` past every such
    sample (and none lies ahead within ``switch_lookahead``): Fig. 15's "once the last follower
    detects the end of the obstacle". The look-ahead ends at the final waypoint: the path's
    straight extension beyond it (where pure pursuit aims at the end) is never driven. Moving
    obstacles are not part of the map.

    Nodes move by :class:`mca_gym.tasks.virtual_targets.FormationSchedule` (eq. 20-21 as read there: every
    node continuous in time). Its clock is the *leader's* clock ``tau``, which advances by
    ``|v_L| T_s / leader_speed`` per step: with the scripted leader at cruise it is the time;
    when the leader slows down the reconfiguration slows with it. On a straight path at the
    cruise speed ``v = leader_speed`` a node then moves over the ground at ``(v + g e_h, g e_l)``
    in the leader's frame, ``g = k_r exp(-k_r (tau - t_r))`` in (0, k_r], ``e_f = (e_h, e_l)``
    its switch (eq. 20). The default k_r (:func:`default_k_r`) is the largest value up to
    ``K_R_DEFAULT`` that gives, for every node of every switch between the shapes, the paper's
    condition and a reachable target: a node never moves backwards over the ground
    (``k_r e_h >= -v``), so a new target is always reached by driving forward and never comes
    back toward its follower; and its speed ``|(v + g e_h, g e_l)|``, longitudinal and lateral
    together, never exceeds v_max (the followers' top speed).

Platoon (``mode="platoon"``)
    The leader's path is recorded in a :class:`mca_gym.tasks.platoon.PathHistory`. With
    ``platoon_reference="predecessor"`` (default) follower k tracks the point of the leader's
    path a curvilinear distance ``platoon_distance`` behind the vehicle ahead of it (the leader
    for follower 0); the vehicle ahead's own curvilinear position is its target's plus its
    longitudinal offset from that target. With ``"leader"`` follower k tracks the point
    ``(k + 1) platoon_distance`` behind the leader. The target speed is the vehicle ahead's
    speed (the leader's for ``"leader"``), ``c_T`` the path's curvature.

Reward terms (per follower, unweighted, in ``info["reward_terms"]``)
    ``progress`` the decrease over the step of the distance to the virtual target (m, both
    measured at their own instant); ``formation_error`` the distance to the target after the
    step (m); ``heading`` ``1 - cos(theta_T - theta)``; ``success`` 1 when the leader reaches its
    final waypoint; ``collision`` 1 on the follower's own contact; ``steering_rate`` and
    ``acceleration`` as in MCAWaypoint (squared actual changes as fractions of the actuator
    limits); ``alive`` 1 every step (weight 0 by default). A learning leader gets MCAWaypoint's terms (:class:`mca_gym.config.RewardWeights`).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Sequence

import numpy as np
import pymunk

from mca_gym.config import RewardWeights, waypoint_reward_terms
from mca_gym.tasks.virtual_targets import K_R_DEFAULT, FormationSchedule, virtual_target_from_curvature
from mca_gym.scenarios.formation import FormationScenario
from mca_gym.simulator.geometry import portable_atan2, wrap_angle
from mca_gym.tasks.observation import AXIS_BOUND, POSITION_BOUND, SPEED_BOUND, ObservationLayout, fill_obstacles
from mca_gym.tasks.platoon import PathHistory, arc_point
from mca_gym.simulator.sensors import Lidar, nearest_obstacles
from mca_gym.tasks.waypoint import SwitchEvent, WaypointTask
from mca_gym.simulator.vehicle import VehicleParams
from mca_gym.simulator.world import World

MODES = ("formation", "platoon")
"""Ways the followers' targets are defined."""
PLATOON_REFERENCES = ("predecessor", "leader")
"""What a platoon follower keeps its curvilinear distance to."""

PATH_SPACING = 0.25
"""Largest arc length between two samples of the leader's reference path, in m."""
PATH_AHEAD = 10.0
"""Straight extension of the reference path beyond the final waypoint (pure pursuit aims there), in m."""
FREE_SPACE_CAP = 30.0
"""Longest lateral free distance measured from the reference path, in m."""
TURN_RADIUS_MIN = 10.0
"""Smallest default corner radius of the reference path, in m."""
CREEP_SPEED = 0.2
"""Lowest speed of the scripted leader short of its final waypoint, in m/s."""
OMEGA_BOUND = 10.0
"""Bound of target yaw rates in the observation space, in rad/s."""
CURVATURE_BOUND = 10.0
"""Bound of target path curvatures in the observation space, in 1/m."""


@dataclass(frozen=True)
class FormationTaskConfig:
    """Parameters of the leader's reference, the shape switching and the platoon."""

    leader_speed: float = 1.0
    """v_ref: cruise speed of the scripted leader; also the leader speed at which the
    reconfiguration clock runs at real time, in m/s."""
    leader_speed_limit: float | None = None
    """Cap on the speed commanded to a scripted or ``leader_policy`` leader, in m/s (a learning
    leader keeps MCAWaypoint's full range); None: 1.25 leader_speed. A leader as fast as its
    followers' top speed leaves them no speed to catch up, or to run the outside of a turn."""
    lookahead: float = 3.0
    """L_d, pure-pursuit look-ahead distance of the scripted leader, in m."""
    turn_radius: float | None = None
    """Radius of the arcs that round the reference path's corners, in m (smaller where legs are
    short); None: max(10 m, twice the largest |l| of the shapes), which keeps an outer node's
    speed v_L (1 + |l| c_L) within 1.5 v_L in the corners."""
    braking: float = 0.3
    """Deceleration with which the scripted leader stops on its final waypoint, in m/s^2."""
    k_r: float | None = None
    """k_r of eq. 21, in 1/s; None: the largest value that keeps the nodes reachable (module docstring)."""
    switch_lookahead: float = 20.0
    """How far ahead of the leader, along its path, the map is checked for a narrow passage, in m."""
    switch_margin: float = 0.5
    """Free lateral distance a shape needs beyond its half-width plus R_R, in m."""
    pass_margin: float = 3.0
    """How far past a narrow stretch the last follower must be before the shape widens again, in m."""
    platoon_distance: float = 5.0
    """Curvilinear distance between consecutive platoon vehicles, in m (sec. III-B: 5 m)."""
    platoon_reference: str = "predecessor"
    """'predecessor' (distance to the vehicle ahead) or 'leader' ((k + 1) times the distance to the leader)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "platoon_reference":
                if value not in PLATOON_REFERENCES:
                    raise ValueError(f"FormationTaskConfig.platoon_reference must be one of {PLATOON_REFERENCES}, got {value!r}")
                continue
            if f.name in ("k_r", "turn_radius", "leader_speed_limit") and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"FormationTaskConfig.{f.name} must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class FormationRewardWeights:
    """Weights of a follower's named reward terms; the reward is sum(weight * term).

    The terms are listed in :mod:`mca_gym.tasks.formation` ("Reward terms").
    """

    progress: float = 1.0
    """Per m of decrease of the distance to the virtual target."""
    formation_error: float = -0.05
    """Per m of distance to the virtual target, every step."""
    heading: float = -0.05
    """Per unit of 1 - cos(theta_T - theta), every step."""
    success: float = 10.0
    """When the leader reaches its final waypoint."""
    collision: float = -20.0
    """On the follower's own contact."""
    steering_rate: float = -0.2
    """Per unit of squared steering change as a fraction of what the actuator allows."""
    acceleration: float = -0.05
    """Per unit of squared speed change as a fraction of what the actuator allows."""
    alive: float = 0.0
    """Per step (the term is 1 every step). 0 by default; a positive weight is a survival bonus
    for training: any contact ends the episode for everyone, and with only the negative
    per-step terms an early crash can cost less than driving on."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"FormationRewardWeights.{f.name} must be a finite number, got {value!r}")


# ------------------------------------------------------------------------------ observation
@dataclass(frozen=True)
class FollowerObservationLayout(ObservationLayout):
    """Fields of a follower's observation (ego frame), their Dict space and the flat Box form.

    ===============  ==============  ==============================================================
    key              shape           content (units)
    ===============  ==============  ==============================================================
    ego              (2,)            actual speed v (m/s), actual steering angle gamma (rad)
    target           (7,)            virtual target: x, y (m), cos and sin of theta_T - theta,
                                     v_T (m/s), omega_T (rad/s), path curvature c_T (1/m)
    target_velocity  (2,)            the virtual target's velocity over the ground, vx, vy (m/s):
                                     d/dt of eq. 15, which during a shape switch includes the
                                     node's own motion (h_dot, l_dot) of eq. 20-21 (v_T and theta_T
                                     of eq. 16-17 leave it out); platoon: v_T along theta_T
    label            (n,)            one-hot of the follower's own label k (follower_k: node k of
                                     every shape, absent from the rows of ``neighbours``)
    neighbours       (n_nb, 4)       the other vehicles, leader first then the other followers in
                                     label order: x, y (m), velocity over the ground vx, vy (m/s)
    obstacles        (K, 8)          as MCAWaypoint: centre x, y (m), cos, sin 2(Omega - theta),
                                     semi-axes a, b (m), velocity vx, vy (m/s); zero padding
    obstacle_mask    (K,)            1.0 for a real obstacle row, 0.0 for padding
    lidar            (n_rays,)       ranges (m) in [0, max_range], other vehicles included
    ===============  ==============  ==============================================================

    ``n`` is the number of followers and ``n_nb = n`` (the leader and the n - 1 other followers).
    """

    n_neighbours: int = 2
    """Rows of ``neighbours``: every other vehicle."""
    v_min: float = 0.0
    """Lowest vehicle speed, in m/s (the ego speed's lower bound is min(0, v_min))."""

    @cached_property
    def _fields(self) -> list[tuple[str, tuple[int, ...], np.ndarray, np.ndarray]]:
        P, k, m = POSITION_BOUND, self.n_obstacles, self.n_neighbours
        tg_low = np.array([-P, -P, -1.0, -1.0, -SPEED_BOUND, -OMEGA_BOUND, -CURVATURE_BOUND], np.float32)
        nb_low = np.array([-P, -P, -SPEED_BOUND, -SPEED_BOUND], np.float32)
        ob_low = np.array([-P, -P, -1.0, -1.0, 0.0, 0.0, -SPEED_BOUND, -SPEED_BOUND], np.float32)
        ob_high = np.array([P, P, 1.0, 1.0, AXIS_BOUND, AXIS_BOUND, SPEED_BOUND, SPEED_BOUND], np.float32)
        v_low = min(0.0, self.v_min)
        return [
            ("ego", (2,), np.array([v_low, -self.gamma_max], np.float32), np.array([self.v_max, self.gamma_max], np.float32)),
            ("target", (7,), tg_low, -tg_low),
            ("target_velocity", (2,), np.full(2, -SPEED_BOUND, np.float32), np.full(2, SPEED_BOUND, np.float32)),
            ("label", (m,), np.zeros(m, np.float32), np.ones(m, np.float32)),
            ("neighbours", (m, 4), np.tile(nb_low, (m, 1)), np.tile(-nb_low, (m, 1))),
            ("obstacles", (k, 8), np.tile(ob_low, (k, 1)), np.tile(ob_high, (k, 1))),
            ("obstacle_mask", (k,), np.zeros(k, np.float32), np.ones(k, np.float32)),
            ("lidar", (self.n_rays,), np.zeros(self.n_rays, np.float32), np.full(self.n_rays, self.max_range, np.float32)),
        ]


def follower_observations(
    out: np.ndarray, sl: dict[str, slice], world: World, targets: np.ndarray, target_velocities: np.ndarray,
    lidar: Lidar, k: int, obstacle_map: Any = None,
) -> None:
    """Fill ``out`` (zeros, shape (n, size) of :class:`FollowerObservationLayout`) for vehicles 1..n.

    ``obstacle_map`` (e.g. :class:`mca_gym.disturbances.ObstacleMap`), when given, is what the map
    sensor reports instead of the world's ellipses; the lidar still sees the world.

    ``targets`` holds each follower's (x_T, y_T, theta_T, v_T, omega_T, c_T) and
    ``target_velocities`` its target's (vx, vy), in the world frame.
    Everything but the lidar is computed for all followers at once, in complex arithmetic (a
    planar vector is x + iy; into follower j's frame is a product by exp(-i theta_j)), so that
    the cost per follower stays flat as the fleet grows; each lidar is :meth:`Lidar.scan`.
    """
    vehicles = world.vehicles
    n = out.shape[0]
    state = np.array([(v.x, v.y, v.theta, v.v, v.gamma) for v in vehicles])
    unit = np.exp(1j * state[:, 2])  # heading of every vehicle
    z = state[:, 0] + 1j * state[:, 1]  # position of every vehicle
    rot = unit[1:].conj()[:, None]  # (n, 1): world -> follower frame
    zf = z[1:, None]
    out[:, sl["ego"]] = state[1:, 3:5]
    tg = out[:, sl["target"]]
    rel = ((targets[:, 0] + 1j * targets[:, 1])[:, None] - zf) * rot
    head = np.exp(1j * targets[:, 2:3]) * rot
    tg[:, 0:4] = np.concatenate([rel, head], axis=1).view(np.float64)
    tg[:, 4:7] = targets[:, 3:6]
    out[:, sl["target_velocity"]] = ((target_velocities[:, 0] + 1j * target_velocities[:, 1])[:, None] * rot).view(np.float64)
    out[:, sl["label"]] = np.eye(n)
    # Every vehicle in every follower's frame, then each follower's own row dropped.
    pair = np.empty((n, n + 1, 2), dtype=np.complex128)
    pair[..., 0] = (z[None, :] - zf) * rot
    pair[..., 1] = (state[:, 3] * unit)[None, :] * rot
    out[:, sl["neighbours"]] = pair[_others(n)].view(np.float64).reshape(n, -1)
    om = world if obstacle_map is None else obstacle_map
    m = om.n_obstacles
    if m and k > 0:
        # The ranking of :func:`mca_gym.simulator.sensors.nearest_obstacles`, for all followers at once.
        rel_o = om.obstacle_centers.view(np.complex128)[:, 0][None, :] - zf  # (n, m)
        score = np.abs(rel_o) - om.obstacle_axes.max(axis=1)[None, :]
        kk = min(k, m)
        idx = np.argsort(score, axis=1, kind="stable")[:, :kk]
        rows = np.empty((n, kk, 3), dtype=np.complex128)
        rows[..., 0] = rel_o[_others(n)[0], idx] * rot
        rows[..., 1] = np.exp(2j * om.obstacle_angles[idx]) * (rot * rot)  # orientation, doubled angle
        rows[..., 2] = om.obstacle_velocities.view(np.complex128)[idx, 0] * rot
        rows_f = rows.view(np.float64)  # (n, kk, 6): x, y, cos, sin, vx, vy
        ob = out[:, sl["obstacles"]].reshape(n, k, 8)
        ob[:, :kk, 0:4] = rows_f[..., 0:4]
        ob[:, :kk, 4:6] = om.obstacle_axes[idx]
        ob[:, :kk, 6:8] = rows_f[..., 4:6]
        out[:, sl["obstacle_mask"].start : sl["obstacle_mask"].start + kk] = 1.0
    lid = sl["lidar"]
    for j in range(n):
        out[j, lid] = lidar.scan(world, j + 1)


_OTHERS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _others(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays that pick, for follower j (vehicle j + 1), every vehicle but itself, in order."""
    if n not in _OTHERS:
        cols = np.array([[i for i in range(n + 1) if i != j + 1] for j in range(n)], dtype=np.intp)
        _OTHERS[n] = (np.arange(n)[:, None], cols)
    return _OTHERS[n]


# ---------------------------------------------------------------------------- leader's path
class ReferencePath:
    """The leader's reference: start -> waypoints polyline, corners rounded by circular arcs.

    Sampled every ``PATH_SPACING`` m at most; arrays ``x``, ``y`` (m), ``theta`` (rad),
    ``kappa`` (1/m) and the arc length ``s`` (m, 0 at the leader's start, negative on the
    straight extension behind it that reaches the followers' starts). ``s_end`` is the final
    waypoint's arc length; the path continues straight for ``PATH_AHEAD`` beyond it.
    """

    def __init__(self, start_xy: Sequence[float], start_theta: float, waypoints_xy: np.ndarray,
                 turn_radius: float, behind: float) -> None:
        pts = [np.asarray(start_xy, dtype=float)]
        for p in np.asarray(waypoints_xy, dtype=float):
            if np.hypot(*(p - pts[-1])) > 1e-9:
                pts.append(p)
        if len(pts) == 1:  # every waypoint on the start: a path along the start heading
            pts.append(pts[0] + 1e-3 * np.array([math.cos(start_theta), math.sin(start_theta)]))
        P = np.array(pts)
        legs = np.diff(P, axis=0)
        lengths = np.hypot(legs[:, 0], legs[:, 1])
        dirs = legs / lengths[:, None]
        xs: list[float] = []
        ys: list[float] = []
        ths: list[float] = []
        ks: list[float] = []

        def straight(a: np.ndarray, b: np.ndarray) -> None:
            d = b - a
            length = float(np.hypot(*d))
            if length < 1e-12:
                return
            th = math.atan2(d[1], d[0])
            m = max(1, int(math.ceil(length / PATH_SPACING)))
            for q in range(m):
                xs.append(float(a[0] + d[0] * q / m))
                ys.append(float(a[1] + d[1] * q / m))
                ths.append(th)
                ks.append(0.0)

        def arc(center: np.ndarray, radius: float, phi0: float, sweep: float) -> None:
            m = max(1, int(math.ceil(radius * abs(sweep) / PATH_SPACING)))
            sign = 1.0 if sweep > 0 else -1.0
            for q in range(m):
                phi = phi0 + sweep * q / m
                xs.append(float(center[0] + radius * math.cos(phi)))
                ys.append(float(center[1] + radius * math.sin(phi)))
                ths.append(wrap_angle(phi + sign * 0.5 * math.pi))
                ks.append(sign / radius)

        straight(P[0] - behind * dirs[0], P[0])
        n_start = len(xs)
        cursor = P[0]
        for j in range(1, len(P) - 1):
            u1, u2 = dirs[j - 1], dirs[j]
            turn = wrap_angle(math.atan2(u2[1], u2[0]) - math.atan2(u1[1], u1[0]))
            if abs(turn) < 1e-6:
                continue
            tangent = min(turn_radius * math.tan(0.5 * abs(turn)), 0.5 * min(lengths[j - 1], lengths[j]))
            radius = tangent / math.tan(0.5 * abs(turn))
            t1, t2 = P[j] - tangent * u1, P[j] + tangent * u2
            sign = 1.0 if turn > 0 else -1.0
            center = t1 + sign * radius * np.array([-u1[1], u1[0]])
            straight(cursor, t1)
            arc(center, radius, math.atan2(t1[1] - center[1], t1[0] - center[0]), turn)
            cursor = t2
        straight(cursor, P[-1])
        n_end = len(xs)
        straight(P[-1], P[-1] + PATH_AHEAD * dirs[-1])
        end = P[-1] + PATH_AHEAD * dirs[-1]
        xs.append(float(end[0]))
        ys.append(float(end[1]))
        ths.append(math.atan2(dirs[-1][1], dirs[-1][0]))
        ks.append(0.0)
        self._xy = list(zip(xs, ys))  # plain floats for the per-step projection
        self.x = np.array(xs)
        self.y = np.array(ys)
        self.theta = np.array(ths)
        self.kappa = np.array(ks)
        steps = np.hypot(np.diff(self.x), np.diff(self.y))
        s = np.concatenate([[0.0], np.cumsum(steps)])
        self.s = s - s[n_start]
        """Arc length of every sample, in m (0 at the leader's start)."""
        self.s_end = float(self.s[n_end])
        """Arc length of the final waypoint, in m."""
        self.start_index = n_start
        """Index of the sample at the leader's start."""
        self._s = self.s.tolist()  # plain floats for the per-step look-ups
        self._tangent = list(zip(np.cos(self.theta).tolist(), np.sin(self.theta).tolist()))
        unit_turn = np.exp(1j * np.diff(self.theta))
        turn = portable_atan2(unit_turn.imag, unit_turn.real)  # np.angle, the same bits on every CPU
        chord_direction = portable_atan2(np.diff(self.y), np.diff(self.x))
        half = 0.5 * turn
        sinc = np.where(np.abs(half) < 1e-4, 1.0 - half * half / 6.0, np.sin(half) / np.where(half == 0.0, 1.0, half))
        self._arcs = list(zip((chord_direction - half).tolist(), turn.tolist(), (steps / sinc).tolist()))
        """Per segment between samples: start tangent (rad), turn (rad) and length (m) of its arc."""

    def __len__(self) -> int:
        """Number of samples."""
        return len(self.x)

    def project(self, x: float, y: float, hint: int) -> int:
        """Index of the sample nearest to (x, y), by descent from ``hint`` (everywhere if that ends 3 m off).

        A vehicle moves less than a sample spacing per control period, so the descent takes a
        step or two; the global search catches a hint that no longer fits.
        """
        xy, last = self._xy, len(self._xy) - 1
        k = min(max(hint, 0), last)
        px, py = xy[k]
        best = (px - x) ** 2 + (py - y) ** 2
        for step in (1, -1):
            while 0 <= k + step <= last:
                px, py = xy[k + step]
                d2 = (px - x) ** 2 + (py - y) ** 2
                if d2 >= best:
                    break
                k, best = k + step, d2
        if best <= 9.0:
            return k
        return int(np.argmin((self.x - x) ** 2 + (self.y - y) ** 2))

    def locate(self, x: float, y: float, index: int) -> float:
        """Arc length (m) of (x, y) along the path, from its nearest sample ``index`` (:meth:`project`).

        The segment between samples a and b = a + 1 holds the points between the normals of the
        path at a and at b (through each sample, across its heading); along it the arc length is
        ``s_a + w (s_b - s_a)``, w the fraction of the way from a's normal to b's at which the
        point lies. With A and -B >= 0 the point's distances along the path's heading from a and
        back from b, and the heading turning by delta from a to b, that is the angle fraction
        ``w = atan2(A sin|delta|, -B + A cos delta) / |delta|`` about the normals' intersection
        (``A / (A - B)`` on a straight): exact on the straights and corner arcs (the inverse of
        :meth:`point_at` there, at any distance from the path), and continuous in (x, y) (w is 1
        on b's normal from either side), unlike ``s[index]``, which moves in steps of the sample
        spacing, or a projection onto the chords, which jumps where the nearest chord changes.
        """
        xy, s, tangent, last = self._xy, self._s, self._tangent, len(self._xy) - 1
        k = min(max(index, 0), last)
        (px, py), (tx, ty) = xy[k], tangent[k]
        a = k if (k < last and (x - px) * tx + (y - py) * ty >= 0.0) or k == 0 else k - 1
        (ax, ay), (atx, aty) = xy[a], tangent[a]
        (bx, by), (btx, bty) = xy[a + 1], tangent[a + 1]
        along_a = (x - ax) * atx + (y - ay) * aty
        back_b = (bx - x) * btx + (by - y) * bty
        turn = abs(self._arcs[a][1])
        if turn > 1e-9:
            w = math.atan2(along_a * math.sin(turn), back_b + along_a * math.cos(turn)) / turn
        else:
            span = along_a + back_b
            w = along_a / span if span > 0.0 else 0.0
        return s[a] + min(max(w, 0.0), 1.0) * (s[a + 1] - s[a])

    def point_at(self, s: float) -> tuple[float, float]:
        """(x, y) of the path at arc length s (m); an end of the path beyond it.

        Between two samples the path is the circular arc through both along which the heading
        turns from one sample's to the next's (:func:`mca_gym.tasks.platoon.arc_point`): exact on the
        straights and corner arcs, and continuous and smooth in s, where a chord between samples
        would wobble by its sagitta.
        """
        arc, last = self._s, len(self._s) - 1
        a = min(max(bisect.bisect_right(arc, s) - 1, 0), last - 1)
        span = arc[a + 1] - arc[a]
        u = min(max((s - arc[a]) / span, 0.0), 1.0) if span > 0.0 else 0.0
        ax, ay = self._xy[a]
        start, turn, length = self._arcs[a]
        return arc_point(ax, ay, start, turn, length, u)

    def free_space(self, obstacles: Sequence[Any], walls: Sequence[Any], params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
        """Free distance (m) to the left and to the right of every sample (static obstacles and walls).

        A pymunk segment query along each sample's normal, in a space that holds only the static
        obstacles and the walls; 0 for a sample inside an obstacle, capped at ``FREE_SPACE_CAP``.
        """
        static = World([o for o in obstacles if not o.moving], walls, [], params)
        space = static.space
        flt = pymunk.ShapeFilter()
        n = len(self.x)
        left = np.full(n, FREE_SPACE_CAP)
        right = np.full(n, FREE_SPACE_CAP)
        if not static.n_obstacles and not len(static.walls):
            return left, right
        for k in range(n):
            px, py = float(self.x[k]), float(self.y[k])
            inside = space.point_query_nearest((px, py), 0.0, flt)
            if inside is not None and inside.distance <= 0.0:
                left[k] = right[k] = 0.0
                continue
            nx, ny = -math.sin(self.theta[k]), math.cos(self.theta[k])
            for side, out in ((1.0, left), (-1.0, right)):
                end = (px + side * FREE_SPACE_CAP * nx, py + side * FREE_SPACE_CAP * ny)
                hit = space.segment_query_first((px, py), end, 0.0, flt)
                if hit is not None:
                    out[k] = hit.alpha * FREE_SPACE_CAP
        return left, right


def half_widths(nodes: np.ndarray) -> tuple[float, float]:
    """(left, right) lateral extent of a shape from the leader's path, in m (the leader counts: 0)."""
    return max(0.0, float(np.max(nodes[:, 1]))), max(0.0, float(np.max(-nodes[:, 1])))


def default_k_r(shapes: Sequence[np.ndarray], leader_speed: float, v_max: float) -> float:
    """The k_r of the module docstring (1/s): no node backwards over the ground, none faster than v_max.

    For each node's switch ``e = (e_h, e_l)`` between two of ``shapes`` and ``v = leader_speed``:
    ``k_r <= v / -e_h`` when ``e_h < 0``; and, as ``|(v + g e_h, g e_l)|^2`` is convex in g and
    below ``v_max^2`` at g = 0, it stays within v_max for every g in (0, k_r] iff it does at
    g = k_r, i.e. ``k_r <= (sqrt(v^2 e_h^2 + |e|^2 (v_max^2 - v^2)) - v e_h) / |e|^2`` (the
    positive root of ``|e|^2 k^2 + 2 v e_h k + v^2 - v_max^2``). No speed bound applies when
    v_max <= leader_speed (no k_r can give one).
    """
    k_r = K_R_DEFAULT
    v, top = float(leader_speed), float(v_max)
    for a in shapes:
        for b in shapes:
            for e_h, e_l in (np.asarray(b, dtype=float) - np.asarray(a, dtype=float)).tolist():
                norm2 = e_h * e_h + e_l * e_l
                if norm2 == 0.0:
                    continue
                if e_h < 0.0:
                    k_r = min(k_r, v / -e_h)
                if top > v:
                    k_r = min(k_r, (math.sqrt(v * v * e_h * e_h + norm2 * (top * top - v * v)) - v * e_h) / norm2)
    return k_r


def target_curvature(h: float, l: float, c_L: float, v_T: float, omega_T: float) -> float:
    """Path curvature c_T of a node, in 1/m: omega_T / v_T, or the rigid-body value when v_T ~ 0."""
    if abs(v_T) > 1e-3:
        return omega_T / v_T
    den = math.hypot(1.0 - l * c_L, h * c_L)
    return c_L / den if den > 1e-9 else c_L


# --------------------------------------------------------------------------------- the task
@dataclass
class ShapeSwitch:
    """A shape switch: when, from which shape to which."""

    time: float
    """World time of the switch, in s."""
    clock: float
    """Leader clock tau at the switch (t_r of eq. 21), in s."""
    former: str
    """Shape left."""
    new: str
    """Shape reached for."""


class FormationTask:
    """Targets, shape switching and reward terms of one episode (see the module docstring).

    Built on a fresh world; :meth:`update` is called once after every ``World.step``.
    """

    def __init__(self, scenario: FormationScenario, world: World, config: FormationTaskConfig, mode: str,
                 control_period: float) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.scenario = scenario
        self.config = config
        self.mode = mode
        self.control_period = control_period
        self.params = world.params
        self.n = scenario.n_followers
        leader = scenario.leader
        self.waypoints = WaypointTask(leader.start[:2], np.array(leader.waypoints), leader.e_dis, leader.e_angle)
        """The leader's waypoint sequence and Algorithm 1 (success: its final waypoint)."""
        depth = max(float(-scenario.nodes(name)[:, 0].min()) for name in scenario.formation_names)
        depth = max(depth, (self.n + 1) * config.platoon_distance) + 10.0
        wp = np.array(leader.waypoints)[:, :2]
        widest = max(float(np.max(np.abs(scenario.nodes(name)[:, 1]))) for name in scenario.formation_names)
        radius = config.turn_radius if config.turn_radius is not None else max(TURN_RADIUS_MIN, 2.0 * widest)
        self.path = ReferencePath(leader.start[:2], leader.start[2], wp, radius, depth)
        """The leader's reference path."""
        self.leader_index = self.path.project(leader.start[0], leader.start[1], self.path.start_index)
        self.leader_s = self.path.locate(leader.start[0], leader.start[1], self.leader_index)
        """Arc length of the leader's projection on its reference path, in m (continuous)."""
        self.waypoint_event: SwitchEvent | None = None
        s0 = world.vehicles[0]
        self.c_L = math.tan(s0.gamma) / self.params.wheelbase
        """Leader's path curvature c_L = tan(gamma_L) / l_b (eq. 7), in 1/m."""
        self.c_L_dot = 0.0
        """Change rate of c_L over the last control period, in 1/(m s)."""
        self.clock = 0.0
        """Leader clock tau (the t of eq. 21), in s."""
        self.switches: list[ShapeSwitch] = []
        self.targets = np.zeros((self.n, 6))
        """Each follower's target (x_T, y_T, theta_T, v_T, omega_T, c_T) in the world frame."""
        self.target_velocities = np.zeros((self.n, 2))
        """Each target's velocity over the ground (vx, vy), world frame, in m/s: in formation mode
        d/dt of eq. 15, the node's own motion of eq. 20-21 included (eq. 17 leaves it out)."""
        self.nodes = np.zeros((self.n, 2))
        """Each follower's current node (h, l), in m (platoon: (-s, 0), s behind the leader)."""
        self.wide = scenario.formation
        self.narrow = scenario.narrow_formation
        self.shape = self.wide if mode == "formation" else "platoon"
        """Name of the shape being reached ('platoon' in platoon mode)."""
        self._wide_nodes = scenario.nodes(self.wide)
        shapes = [self._wide_nodes]
        if self.narrow is not None:
            self._narrow_nodes = scenario.nodes(self.narrow)
            shapes.append(self._narrow_nodes)
        self.k_r = config.k_r if config.k_r is not None else default_k_r(shapes, config.leader_speed, self.params.v_max)
        """Reconfiguration rate of eq. 21 in use, in 1/s."""
        self.schedule = FormationSchedule(self._wide_nodes, k_r=self.k_r)
        self.history: PathHistory | None = None
        self._platoon_s = np.zeros(self.n)
        self._follower_hints = np.full(self.n, -1, dtype=np.intp)
        self._switching = mode == "formation" and self.narrow is not None
        if self._switching:
            left, right = self.path.free_space(leader.obstacles, leader.walls, self.params)
            need_l, need_r = half_widths(self._wide_nodes)
            grow = self.params.radius + config.switch_margin
            blocked = (left < need_l + grow) | (right < need_r + grow)
            self._blocked_count = np.concatenate([[0], np.cumsum(blocked)])
            self._wide_rear = float(min(0.0, self._wide_nodes[:, 0].min()))
        if mode == "platoon":
            reach = 3.0 * (self.n + 1) * config.platoon_distance + 20.0
            self.history = PathHistory(max_distance=reach)
            self.history.record(s0.x, s0.y, s0.theta, s0.v)
        self._compute_targets(world)

    # -------------------------------------------------------------------------- leader
    def scripted_leader_command(self, world: World) -> tuple[float, float]:
        """Pure-pursuit (v_cmd, gamma_cmd) of the scripted leader toward its reference path."""
        s = world.vehicles[0]
        path, cfg = self.path, self.config
        # The aim point moves continuously along the path (interpolated in arc length): aiming at
        # path samples would step the steering every few control periods, and c_L_dot with it.
        px, py = path.point_at(self.leader_s + cfg.lookahead)
        dx, dy = px - s.x, py - s.y
        lateral = -math.sin(s.theta) * dx + math.cos(s.theta) * dy
        kappa = 2.0 * lateral / max(dx * dx + dy * dy, 1e-6)
        gamma = math.atan(self.params.wheelbase * kappa)
        remaining = max(path.s_end - self.leader_s, 0.0)
        v = min(cfg.leader_speed, max(CREEP_SPEED, math.sqrt(2.0 * cfg.braking * remaining)))
        return v, gamma

    # ---------------------------------------------------------------------------- step
    def update(self, world: World) -> ShapeSwitch | None:
        """Read the leader after a world step: its curvature, waypoint, the shape, every target."""
        lead = world.vehicles[0]
        dt = self.control_period
        c = math.tan(lead.gamma) / self.params.wheelbase
        self.c_L_dot = (c - self.c_L) / dt
        self.c_L = c
        self.leader_index = self.path.project(lead.x, lead.y, self.leader_index)
        self.leader_s = self.path.locate(lead.x, lead.y, self.leader_index)
        self.waypoint_event = self.waypoints.update(lead.x, lead.y, lead.theta)
        self.clock += abs(lead.v) * dt / self.config.leader_speed
        switch = self._maybe_switch(world) if self._switching else None
        if self.history is not None:
            self.history.record(lead.x, lead.y, lead.theta, lead.v)
        self._compute_targets(world)
        return switch

    def _blocked(self, s_from: float, s_to: float) -> bool:
        s = self.path.s
        a = int(np.searchsorted(s, s_from))
        b = int(np.searchsorted(s, s_to, side="right"))
        return b > a and self._blocked_count[b] - self._blocked_count[a] > 0

    def _maybe_switch(self, world: World) -> ShapeSwitch | None:
        cfg = self.config
        s_lead = self.leader_s
        # The look-ahead covers the real path only: not its straight extension past the final
        # waypoint, which the formation never drives (the leader stops on the final waypoint).
        ahead = min(s_lead + cfg.switch_lookahead, self.path.s_end)
        if self.shape == self.wide:
            if not self._blocked(s_lead + self._wide_rear - cfg.pass_margin, ahead):
                return None
            new, nodes = self.narrow, self._narrow_nodes
            self._follower_hints[:] = -1
        else:
            s_last = math.inf
            for k in range(self.n):
                v = world.vehicles[k + 1]
                hint = int(self._follower_hints[k])
                if hint < 0:  # first projection since the narrowing: search everywhere
                    idx = int(np.argmin((self.path.x - v.x) ** 2 + (self.path.y - v.y) ** 2))
                else:
                    idx = self.path.project(v.x, v.y, hint)
                self._follower_hints[k] = idx
                s_last = min(s_last, float(self.path.s[idx]))
            if self._blocked(s_last - cfg.pass_margin, ahead):
                return None
            new, nodes = self.wide, self._wide_nodes
        event = ShapeSwitch(world.time, self.clock, self.shape, new)
        self.schedule.switch_to(nodes, self.clock)
        self.shape = new
        self.switches.append(event)
        return event

    def leader_record(self, world: World) -> "LeaderRecord":
        """What the followers' targets are built from (formation mode): the leader's state now."""
        lead = world.vehicles[0]
        # (h_dot, l_dot) of eq. 21 over real time: the schedule runs on the leader clock tau.
        rates = self.schedule.rates(self.clock) * (abs(lead.v) / self.config.leader_speed)
        return LeaderRecord(lead.x, lead.y, lead.theta, lead.v, self.c_L, self.c_L_dot,
                            self.schedule.nodes(self.clock), rates)

    def _compute_targets(self, world: World) -> None:
        lead = world.vehicles[0]
        out = self.targets
        velocity = self.target_velocities
        if self.mode == "formation":
            record = self.leader_record(world)
            self.nodes = record.nodes
            formation_targets(record, out, velocity)
            return
        history, cfg = self.history, self.config
        d = cfg.platoon_distance
        vehicles = world.vehicles
        for k in range(self.n):
            if cfg.platoon_reference == "leader":
                s = (k + 1) * d
                v_T = history.current_speed
            else:
                if k == 0:
                    s_ahead, v_T = 0.0, lead.v
                else:
                    ahead, tx, ty, tth = vehicles[k], out[k - 1, 0], out[k - 1, 1], out[k - 1, 2]
                    along = math.cos(tth) * (ahead.x - tx) + math.sin(tth) * (ahead.y - ty)
                    s_ahead, v_T = max(self._platoon_s[k - 1] - along, 0.0), ahead.v
                s = s_ahead + d
            s = min(s, history.max_distance)
            self._platoon_s[k] = s
            p = history.pose_behind(s)
            out[k] = (p.x, p.y, p.theta, v_T, v_T * p.curvature, p.curvature)
            velocity[k] = (v_T * math.cos(p.theta), v_T * math.sin(p.theta))
            self.nodes[k] = (-s, 0.0)

    # -------------------------------------------------------------------------- reward
    def follower_terms(self, k: int, world: World, d_before: float, v_before: float, gamma_before: float,
                       collision: bool, success: bool) -> tuple[dict[str, float], float]:
        """Follower k's unweighted reward terms of the step just made, and its distance to the target (m)."""
        s = world.vehicles[k + 1]
        t = self.targets[k]
        p = self.params
        d = math.hypot(t[0] - s.x, t[1] - s.y)
        dv = (s.v - v_before) / (p.accel_max * self.control_period)
        dg = (s.gamma - gamma_before) / (p.steer_rate_max * self.control_period)
        return {
            "progress": d_before - d,
            "formation_error": d,
            "heading": 1.0 - math.cos(t[2] - s.theta),
            "success": 1.0 if success else 0.0,
            "collision": 1.0 if collision else 0.0,
            "steering_rate": dg * dg,
            "acceleration": dv * dv,
            "alive": 1.0,
        }, d

    def leader_terms(self, world: World, d_before: float, d_after: float, v_before: float, gamma_before: float,
                     collision: bool, success: bool) -> dict[str, float]:
        """A learning leader's unweighted MCAWaypoint reward terms of the step just made."""
        s = world.vehicles[0]
        p = self.params
        return waypoint_reward_terms(
            d_before, d_after, self.waypoint_event is not None, success, collision,
            s.v - v_before, s.gamma - gamma_before, p, self.control_period,
        )


@dataclass(frozen=True)
class LeaderRecord:
    """The leader's state a formation's virtual targets are built from (what it sends its followers)."""

    x: float
    y: float
    theta: float
    """Pose of the leader, in m and rad."""
    v: float
    """Speed, in m/s."""
    c_L: float
    """Path curvature tan(gamma_L) / l_b (eq. 7), in 1/m."""
    c_L_dot: float
    """Its change rate over the last control period, in 1/(m s)."""
    nodes: np.ndarray
    """(n, 2) every follower's node (h, l), in m."""
    rates: np.ndarray
    """(n, 2) the nodes' (h_dot, l_dot) over real time (eq. 21), in m/s."""


def formation_targets(record: LeaderRecord, out: np.ndarray, velocity: np.ndarray) -> None:
    """Every follower's target (x_T, y_T, theta_T, v_T, omega_T, c_T) into ``out`` (n, 6) and its
    velocity over the ground into ``velocity`` (n, 2), world frame, from a leader record (eq. 15-19)."""
    lead, nodes, rates = record, record.nodes, record.rates
    omega = lead.v * lead.c_L
    pose = (lead.x, lead.y, lead.theta)
    cos_l, sin_l = math.cos(lead.theta), math.sin(lead.theta)
    for k in range(len(nodes)):
        h, l = float(nodes[k, 0]), float(nodes[k, 1])
        t = virtual_target_from_curvature(pose, lead.v, omega, lead.c_L, lead.c_L_dot, h, l)
        out[k] = (t.x, t.y, t.theta, t.v, t.omega, target_curvature(h, l, lead.c_L, t.v, t.omega))
        # d/dt of eq. 15: the rigid node's velocity plus the node's own motion in the frame.
        u_h = lead.v - l * omega + float(rates[k, 0])
        u_l = h * omega + float(rates[k, 1])
        velocity[k] = (cos_l * u_h - sin_l * u_l, sin_l * u_h + cos_l * u_l)


def weighted(terms: dict[str, float], weights: FormationRewardWeights | RewardWeights) -> float:
    """sum(weight * term) over the named terms."""
    total = 0.0
    for name, value in terms.items():
        total += getattr(weights, name) * value
    return total
