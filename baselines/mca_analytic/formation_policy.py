"""`MCAFormationPolicy`: the multi-controller architecture of one follower in formation (Fig. 14).

Each follower runs the same MCA as a single vehicle (paper sec. IV-B, Fig. 14): its set-point is
its virtual dynamic target (the node of the current shape, eq. 15-21, computed by the env and read
from the observation), tracked by the common control law (eq. 10-13 with the target's v_T and
c_T); obstacles are avoided by elliptic limit cycles under the hierarchical action selection. Both
are :func:`baselines.mca_analytic.selection.mca_command`, called unchanged. This module is the
"Dynamic target reaching set-point" block of Fig. 14 and a speed supervisor: what a *follower*
needs that a single vehicle reaching waypoints does not. The filter of item 1 uses the previous
step (SB3's recurrent ``state``: pass it back); without it the filter is off.

1. The leader's curvature, read from its state (formation mode).
   The observed ``c_T = omega_T / v_T`` contains ``beta_dot = h c_L_dot / (...)`` (eq. 18-19),
   with ``c_L_dot`` a one-step finite difference of the leader's curvature: any roughness of the
   leader's steering reaches ``omega_T`` and ``c_T`` amplified by |h| / T_s, and
   ``theta_T = theta_L + beta`` (eq. 16) moves with every change of ``c_L``. Eq. 13 turns both
   into steering. (With a former scripted leader whose pure pursuit aimed at path *samples*,
   a staircase steering, c_T was -0.2 1/m and +0.008 1/m on consecutive steps for a node 5 m
   behind; fed that raw target the law banged the steering between its rate limits in every
   turn: with items 1-2 off 0.47 rad/s RMS over the first 100 validation layouts, 0.096 rad/s
   settled on straights; with them 0.15 and 0.0017 rad/s.) Here the leader's
   heading is the direction of its velocity (row 0 of ``neighbours``: the tricycle's reference
   point moves along its heading), the node (h, l) is the target's position in the leader's
   frame, and ``beta = theta_T - theta_L`` gives ``c_L = sin(beta) / (h cos(beta) + l sin(beta))``
   (eq. 16 solved for c_L; ``omega_T / v_L`` for a node abreast of the leader, where beta_dot =
   0). A
   first-order filter (``curvature_time_constant``) smooths what roughness is left, and the target's
   heading, speed and path curvature are re-derived from eq. 15-17 with the filtered curvature:
   velocity ``v_L (1 - l c_L, h c_L)`` in the leader's frame, ``c_T = c_L / |(1 - l c_L, h c_L)|``.
   While the leader (nearly) stands still its heading is unknown: the observed target is used.

2. The target's true velocity during a reconfiguration (formation mode).
   Eq. 16-17 give the velocity of a *fixed* node; while the shape switches the node also moves in
   the leader's frame at ``(h_dot, l_dot)`` (eq. 21 as read in :mod:`mca_gym.tasks.virtual_targets`:
   ``k_r e_f exp(-k_r (t - t_r))``, up to 1 m/s backwards and 0.8 m/s sideways with the
   defaults), which the observed ``v_T`` and ``theta_T`` leave out. The observation's
   ``target_velocity`` is the target's full velocity (d/dt of eq. 15); turned into the leader's
   frame, less the fixed node's ``v_L (1 - l c_L, h c_L)`` (the unfiltered c_L of item 1), it
   gives ``(h_dot, l_dot)``, which is added to the node's velocity of item 1; the set-point's
   heading and speed are that velocity's direction and norm. Without it the follower whose node
   slides back (triangle -> line) keeps the leader's speed, overtakes its target and must wait
   for it (first 100 validation layouts, when the node's motion was differenced over one step:
   worst-50% formation error 0.40 m without, 0.165 m with it).

3. A target near, beside or behind the follower (condition (9) and the stopped car).
   In the target's frame the follower is at (xi, eta) (xi > 0: ahead of it). Condition (9) holds
   for e_RT only while xi < 0; beyond it ``mca_command`` turns the car toward the target's bearing
   (its recovery): a follower that overtook its moving target would circle. Here the set-point
   is moved forward along the target's path (the arc of curvature c_T) by
   ``Delta = max(0, xi + L)``, ``L = max(lead, lead_per_lateral |eta|)``: the follower stays at
   least L behind its set-point, so e_RT stays within (9) (within atan(1 / lead_per_lateral) of
   the target line once |eta| dominates) and the law steers onto the target's path instead of
   turning back. The set-point is continuous in time (Delta is continuous, and 0 whenever the
   follower is L or more behind: the set-point is then the target itself). The speed is capped
   by ``v_T - K_s xi`` (K_s = K_x K_d, the law's own longitudinal gain, so the cap is what eq.
   10-12 ask at small errors), at least 0: a follower ahead of its target slows down, stops if
   more than v_T / K_s ahead, and moves on as the target comes back; it never circles. A
   follower behind its target is not capped below what the law asks (v_T cos e_theta +
   K_x K_d e_x + ..., saturated at v_max): it catches up at up to v_max. A heading more than
   90 deg off the target's (e_theta outside (9), e.g. a follower started backwards) is left to
   ``mca_command``'s recovery: a slow turn at full lock toward the set-point (no reversing).

4. Other vehicles (the ``neighbours`` rows: positions and velocities).
   * Right of way: the leader (which does not look at its followers) always has it; between two
     followers, the one ahead along the leader's heading (ties broken by the lateral offset, the
     left one first: ``priority_lateral``). The order is antisymmetric, so of two followers that
     meet exactly one gives way; two that both go round or both wait for each other deadlock or
     circle (a first version that avoided every neighbour did both in crossing tests).
   * Hindering test: a vehicle one gives way to is a circular obstacle of semi-axes
     ``neighbour_size`` (2 R_R; ``mca_command`` grows it by R_R + margin into a circle of
     influence of radius 3 R_R + margin, R_R more than contact: room for its own motion). When it
     *stands* (speed below ``stationary_speed``) and hinders the straight way to the set-point
     (x_RO < 0 and that way crosses the circle of influence, the set-point itself outside it),
     it joins the obstacles and is gone round by its limit cycle, like an obstacle. A *moving*
     vehicle one gives way to is not gone round (a limit cycle is a static field; going round a
     vehicle that drives on makes the two ride side by side): the follower lets it pass by speed.
   * Speed check: the largest speed (of 9 candidates from the commanded one down to 0) that,
     held on the arc of the commanded steering with every vehicle keeping its velocity, keeps
     2 R_R + ``gap`` from the vehicles one gives way to over ``yield_horizon`` and
     2 R_R + ``emergency_gap`` from the others over ``emergency_horizon`` (a vehicle already
     closer may not come closer). This is the car following in a column, the waiting for a
     crossing vehicle to pass, and the last-resort braking of the one with the right of way.

5. The hindering test of the map's obstacles looks ahead along the target's path.
   A follower that tracks its target closely has a straight way to it a few centimetres long,
   which meets an obstacle's ellipse of influence only once the follower is inside it (the
   limit cycle then starts too late: a follower whose node ran through an obstacle hit it). The
   obstacles' hindering test therefore uses the goal ``hinder_horizon`` m further along the
   target's path; when an obstacle hinders the way to that goal, ``mca_command`` gets that goal
   (its limit cycle and the cut guard then work as for a waypoint), otherwise the set-point of 3.
   Neighbours are tested against the set-point itself, so that a follower does not go round the
   vehicle ahead of it in a column.

The final command is saturated and rate-limited like ``mca_command``'s own, from the measured
speed and steering (:func:`baselines.mca_analytic.selection.saturate_and_rate_limit`). The map's
obstacles go to ``mca_command`` with their observed velocities (and a standing neighbour with
its own) where ``mca_command`` takes them (its moving-obstacle extension), else as static.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from baselines.mca_analytic.limit_cycle import influence_ellipse, is_hindering
from baselines.mca_analytic.selection import (
    TRACKING_GAINS,
    MCAConfig,
    closest_hindering,
    mca_command,
    saturate_and_rate_limit,
)
from mca_gym.simulator.geometry import wrap_angle
from mca_gym.validation import require_non_negative, require_positive
from mca_gym.simulator.vehicle import VehicleParams, command_to_action

#: Whether :func:`mca_command` takes the obstacles' velocities (the moving-obstacle extension).
_TAKES_VELOCITIES = "obstacle_velocities" in inspect.signature(mca_command).parameters

#: Columns of the per-observation memory kept in ``state``: valid flag and the filtered leader
#: curvature (1/m) of the previous step (item 1).
STATE_SIZE = 2
_STATE_VALID, _STATE_C = 0, 1


def follower_mca_config(control_period: float = 0.1) -> MCAConfig:
    """The MCA of a follower: moving virtual targets are tracked with :data:`TRACKING_GAINS`
    and the distance term as printed (the waypoint gains are for static targets far ahead), and
    a 0.5 m safety margin and mu = 0.2 (the narrow passages were laid out and tuned for them)."""
    return MCAConfig(
        control_period=control_period, waypoint_gains=TRACKING_GAINS, distance_scale=math.inf, margin=0.5, mu=0.2
    )


@dataclass(frozen=True)
class FormationConfig:
    """Parameters of the follower's set-point block and speed supervisor (module docstring)."""

    mca: MCAConfig = field(default_factory=lambda: follower_mca_config())
    """The single-vehicle MCA (gains, regularization, recovery, limit cycles, T_s)."""
    leader_state: bool = True
    """Items 1-2: re-derive the target's velocity from the leader's state (formation mode only);
    False: the observed theta_T, v_T and c_T are tracked as they are."""
    curvature_time_constant: float = 0.25
    """Item 1: time constant in s of the first-order filter on the leader's curvature; 0: none.
    On the first 100 validation layouts 0 / 0.25 / 0.5 s gave a worst-50% formation error of
    0.158 / 0.165 / 0.175 m and a settled steering rate of 0.0046 / 0.0017 / 0.0011 rad/s (with
    the former stair-stepping scripted leader and the node's motion differenced over a step)."""
    node_rate: bool = True
    """Item 2: add the node's own motion (h_dot, l_dot) to the target's velocity."""
    lead: float = 1.0
    """L's floor in item 3: least distance in m the follower keeps behind its set-point."""
    lead_per_lateral: float = 1.0
    """L per m of lateral offset |eta| from the target's path (item 3)."""
    speed_gain: float | None = None
    """K_s of item 3 in 1/s; None: K_x K_d of the MCA gains."""
    neighbour_size: float | None = None
    """Semi-axes a = b in m of a neighbour seen as an obstacle (item 4); None: 2 R_R."""
    priority_lateral: float = 0.1
    """Weight of the lateral offset (m per m, leftwards) in the right-of-way order of item 4."""
    stationary_speed: float = 0.3
    """Speed in m/s below which a neighbour one gives way to is avoided like an obstacle (item 4)."""
    gap: float = 1.0
    """Free distance in m (beyond contact) kept to a vehicle this one gives way to (item 4)."""
    emergency_gap: float = 0.3
    """Free distance in m (beyond contact) kept to the other vehicles: those that give way to
    this one and a standing one it goes round (item 4)."""
    yield_horizon: float = 3.0
    """Look-ahead in s of the speed check toward a vehicle this one gives way to (item 4)."""
    emergency_horizon: float = 1.5
    """Look-ahead in s of the speed check toward the other vehicles (item 4)."""
    hinder_horizon: float = 8.0
    """Arc length in m along the target's path to the goal of the map obstacles' hindering test (item 5)."""
    min_leader_speed: float = 0.05
    """Leader speed in m/s below which its heading is not read from its velocity (items 1-2)."""
    max_node_rate: float = 5.0
    """Node rates above this (m/s) are discarded, as no node motion (item 2: c_L clipped by its guard)."""

    def __post_init__(self) -> None:
        require_positive("FormationConfig", self, ("lead", "yield_horizon", "emergency_horizon", "min_leader_speed", "max_node_rate"))
        require_non_negative(
            "FormationConfig", self,
            ("lead_per_lateral", "gap", "emergency_gap", "priority_lateral", "stationary_speed", "curvature_time_constant"),
        )
        for name in ("speed_gain", "neighbour_size"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"FormationConfig.{name} must be None or positive and finite, got {value!r}")


def advance_on_arc(x: float, y: float, theta: float, curvature: float, s: float) -> tuple[float, float, float]:
    """Pose reached after the arc length s (m) from (x, y, theta) on a path of constant curvature."""
    k = curvature * s
    if abs(k) < 1e-6:
        fx, fy = s, 0.5 * k * s
    else:
        fx, fy = math.sin(k) / curvature, (1.0 - math.cos(k)) / curvature
    c, n = math.cos(theta), math.sin(theta)
    return x + c * fx - n * fy, y + n * fx + c * fy, theta + k


def _finite(value: float, fallback: float = 0.0) -> float:
    return value if math.isfinite(value) else fallback


class MCAFormationPolicy:
    """The paper's MCA for one follower of the formation env (see the module docstring).

    ``predict`` takes one follower's observation (or a batch of them), Dict or flat, in the
    layout of :class:`mca_gym.tasks.formation.FollowerObservationLayout`, and returns SB3-style
    ``(action, state)``: ``state`` holds each observation's filtered leader curvature of the
    previous call (item 1); pass it back with the next observation of the same follower (None
    starts afresh; ``episode_start`` True for a row discards its memory).
    """

    observation_format = "dict"
    """The observation form the leaderboard builds the env with (the policy reads both)."""

    def __init__(
        self,
        layout: Any,
        params: VehicleParams,
        config: FormationConfig | None = None,
        formation_mode: bool = True,
    ) -> None:
        self.layout = layout
        self.params = params
        self.config = config or FormationConfig()
        self.formation_mode = bool(formation_mode)
        """True: targets are rigid nodes of the leader (items 1-2 apply); False (platoon): they are not."""
        cfg = self.config
        self._k_s = cfg.speed_gain if cfg.speed_gain is not None else cfg.mca.gains.K_x * cfg.mca.gains.K_d
        self._nb_size = cfg.neighbour_size if cfg.neighbour_size is not None else 2.0 * params.radius
        self.last_modes: list[str] = []
        """Controller chosen for each observation of the last ``predict`` call ('target', 'avoid', 'recover')."""

    @classmethod
    def from_env(cls, env: Any, config: FormationConfig | None = None) -> "MCAFormationPolicy":
        """Build from the formation env (parallel or AEC, wrapped or not): its vehicle, layout and T_s."""
        base = getattr(env, "unwrapped", env)
        for attr in ("follower_layout", "vehicle_params", "control_period"):
            if not hasattr(base, attr):
                raise ValueError(
                    f"MCAFormationPolicy.from_env needs the formation env (mca_gym.envs.formation_v0); "
                    f"{type(base).__name__} has no {attr}"
                )
        if config is None:
            config = FormationConfig(mca=follower_mca_config(base.control_period))
        return cls(base.follower_layout, base.vehicle_params, config, getattr(base, "mode", "formation") == "formation")

    # ------------------------------------------------------------------ one observation
    def _leader_frame(self, nb: np.ndarray) -> tuple[float, float, float, float] | None:
        """(x_L, y_L, theta_L, v_L) of the leader in the ego frame, None while it (nearly) stands still."""
        if len(nb) == 0:
            return None
        x_l, y_l, vx, vy = (float(q) for q in nb[0])
        if not math.hypot(vx, vy) > self.config.min_leader_speed:
            return None
        return x_l, y_l, math.atan2(vy, vx), math.hypot(vx, vy)

    def act(self, fields: Mapping[str, np.ndarray], memory: np.ndarray) -> tuple[float, float]:
        """Normalized action (speed, steering) for one decoded observation; updates ``memory`` in place."""
        cfg, p = self.config, self.params
        dt = cfg.mca.control_period
        speed, steering = (_finite(float(q)) for q in fields["ego"])
        x_t, y_t, cos_t, sin_t, v_t, omega_t, c_t = (_finite(float(q)) for q in fields["target"])
        theta_t = math.atan2(sin_t, cos_t)
        nb = np.nan_to_num(np.asarray(fields["neighbours"], dtype=np.float64).reshape(-1, 4))

        # Items 1-2: the node (h, l) in the leader's frame, the leader's curvature, the node's motion.
        leader = self._leader_frame(nb)
        was_valid = memory[_STATE_VALID] > 0.5
        if leader is None or not (self.formation_mode and cfg.leader_state):
            memory[:] = 0.0
        else:
            x_l, y_l, th_l, v_l = leader
            cl, sl = math.cos(th_l), math.sin(th_l)
            dx, dy = x_t - x_l, y_t - y_l
            h, l = cl * dx + sl * dy, -sl * dx + cl * dy
            beta = wrap_angle(theta_t - th_l)
            den = h * math.cos(beta) + l * math.sin(beta)  # eq. 16 solved for c_L
            c_raw = math.sin(beta) / den if abs(den) > 0.5 else omega_t / v_l
            c_max = 2.0 / p.min_turning_radius  # a guard only: twice what a vehicle can turn
            c_raw = min(max(c_raw, -c_max), c_max)
            c_f = c_raw
            if was_valid and cfg.curvature_time_constant > 0.0:
                c_f = memory[_STATE_C] + dt / (cfg.curvature_time_constant + dt) * (c_raw - memory[_STATE_C])
            h_dot = l_dot = 0.0
            if cfg.node_rate:
                # The target's observed velocity in the leader's frame, less the rigid node's
                # (eq. 17 with the unfiltered curvature), is the node's own motion (eq. 20-21).
                vx_t, vy_t = (_finite(float(q)) for q in fields["target_velocity"])
                h_dot = cl * vx_t + sl * vy_t - v_l * (1.0 - l * c_raw)
                l_dot = -sl * vx_t + cl * vy_t - v_l * h * c_raw
                if math.hypot(h_dot, l_dot) > cfg.max_node_rate:  # not a node's motion: ignore
                    h_dot = l_dot = 0.0
            # eq. 15-17 of the node with the filtered curvature, plus the node's own motion
            ux = v_l * (1.0 - l * c_f) + h_dot
            uy = v_l * h * c_f + l_dot
            v_node = math.hypot(ux, uy)
            if v_node > 1e-3:
                theta_t = wrap_angle(th_l + math.atan2(uy, ux))
                cos_t, sin_t = math.cos(theta_t), math.sin(theta_t)
                v_t = v_node
            c_t = c_f / max(math.hypot(1.0 - l * c_f, h * c_f), 1e-6)
            memory[_STATE_VALID], memory[_STATE_C] = 1.0, c_f

        # Item 3: the follower in the target's frame; the set-point moved ahead of it if needed.
        xi = -(cos_t * x_t + sin_t * y_t)  # the ego (origin) relative to the target, along theta_T
        eta = sin_t * x_t - cos_t * y_t
        lead = max(cfg.lead, cfg.lead_per_lateral * abs(eta))
        shift = max(0.0, xi + lead)
        sx, sy, sth = (x_t, y_t, theta_t) if shift == 0.0 else advance_on_arc(x_t, y_t, theta_t, c_t, shift)
        setpoint = (sx, sy, wrap_angle(sth), v_t, c_t)

        # Obstacles of the map, and the neighbours that hinder the way to the set-point (item 4).
        rows = np.nan_to_num(np.asarray(fields["obstacles"], dtype=np.float64).reshape(-1, 8))
        rows = rows[np.asarray(fields["obstacle_mask"]).reshape(-1) > 0.5]
        obstacles = [
            (float(r[0]), float(r[1]), float(r[4]), float(r[5]), 0.5 * math.atan2(float(r[3]), float(r[2])))
            for r in rows
        ]
        velocities = [(float(r[6]), float(r[7])) for r in rows]
        # Item 5: the hindering test of the map's obstacles looks ahead along the target's path.
        fx, fy, fth = advance_on_arc(sx, sy, sth, c_t, cfg.hinder_horizon)
        ahead = bool(obstacles) and closest_hindering(
            np.array(obstacles).reshape(-1, 5), (fx, fy), p.radius, cfg.mca.margin) is not None
        a_lc, b_lc = influence_ellipse(self._nb_size, self._nb_size, p.radius, cfg.mca.margin)
        ux, uy = (math.cos(leader[2]), math.sin(leader[2])) if leader is not None else (1.0, 0.0)
        contact = 2.0 * p.radius
        watch = []  # (x, y, vx, vy, distance kept, horizon) of every other vehicle, for the speed check
        for j, (x_n, y_n, vx_n, vy_n) in enumerate(nb):
            gives_way = j == 0 or (x_n * ux + y_n * uy) + cfg.priority_lateral * (y_n * ux - x_n * uy) > 0.0
            standing = math.hypot(vx_n, vy_n) < cfg.stationary_speed
            if gives_way and standing and math.hypot(sx - x_n, sy - y_n) >= a_lc and is_hindering(
                (0.0, 0.0), (sx, sy), (x_n, y_n), a_lc, b_lc, 0.0
            ):  # a standing vehicle in the way: go round it (limit cycle), as round an obstacle
                obstacles.append((float(x_n), float(y_n), self._nb_size, self._nb_size, 0.0))
                velocities.append((float(vx_n), float(vy_n)))
                gives_way = False
            if gives_way:
                watch.append((x_n, y_n, vx_n, vy_n, contact + cfg.gap, cfg.yield_horizon))
            else:
                watch.append((x_n, y_n, vx_n, vy_n, contact + cfg.emergency_gap, cfg.emergency_horizon))
        obs = np.array(obstacles, dtype=np.float64).reshape(-1, 5)
        goal = (fx, fy, wrap_angle(fth), v_t, c_t) if ahead else setpoint
        if _TAKES_VELOCITIES:  # moving obstacles: mca_command predicts them (when it can)
            v_cmd, gamma_cmd, mode = mca_command(
                speed, steering, goal, obs, p, cfg.mca, obstacle_velocities=np.array(velocities).reshape(-1, 2)
            )
        else:
            v_cmd, gamma_cmd, mode = mca_command(speed, steering, goal, obs, p, cfg.mca)

        # Speed supervisor: slow down ahead of the target (item 3), keep the gap (item 4).
        v_cap = max(0.0, v_t - self._k_s * xi)
        v_cap = min(v_cap, self._conflict_speed(watch, min(v_cmd, v_cap), gamma_cmd))
        v_cmd, gamma_cmd = saturate_and_rate_limit(min(v_cmd, v_cap), gamma_cmd, speed, steering, p, dt)
        self.last_modes.append(mode)
        return command_to_action(v_cmd, gamma_cmd, p)

    def _conflict_speed(self, watch: list[tuple[float, ...]], v_top: float, gamma: float) -> float:
        """The largest speed in [0, v_top] that keeps every watched vehicle at its distance (item 4).

        Candidates are v_top * (1, 7/8, ..., 0); each is held along the arc of the commanded
        steering, every vehicle keeps its velocity, and the candidate is kept if over the vehicle's
        horizon the distance never drops below min(kept distance, present distance - 0.1 m) (a
        vehicle already too close may not come closer). When none is kept, the candidate that
        comes least close is returned.
        """
        if not watch or v_top <= 0.0:
            return math.inf if not watch else v_top
        p = self.params
        w = np.array(watch, dtype=np.float64)
        dt = 0.25
        t = np.arange(1, int(math.ceil(float(w[:, 5].max()) / dt)) + 1) * dt  # (T,)
        speeds = v_top * np.linspace(1.0, 0.0, 9)  # (S,)
        arc = speeds[:, None] * t[None, :]  # (S, T)
        kappa = math.tan(gamma) / p.wheelbase
        if abs(kappa) > 1e-6:
            ex, ey = np.sin(kappa * arc) / kappa, (1.0 - np.cos(kappa * arc)) / kappa
        else:
            ex, ey = arc, 0.5 * kappa * arc * arc
        nx = w[:, 0, None] + w[:, 2, None] * t[None, :]  # (N, T)
        ny = w[:, 1, None] + w[:, 3, None] * t[None, :]
        dist = np.hypot(ex[:, None, :] - nx[None], ey[:, None, :] - ny[None])  # (S, N, T)
        dist = np.where(t[None, None, :] <= w[None, :, 5, None], dist, np.inf)
        floor = np.minimum(w[:, 4], np.hypot(w[:, 0], w[:, 1]) - 0.1)  # (N,)
        margin = (dist.min(axis=2) - floor[None, :]).min(axis=1)  # (S,)
        ok = np.flatnonzero(margin >= 0.0)
        return float(speeds[ok[0]] if len(ok) else speeds[int(np.argmax(margin))])

    # ------------------------------------------------------------------ SB3 interface
    def initial_state(self, n: int = 1) -> np.ndarray:
        """A fresh memory for n observations, shape (n, STATE_SIZE)."""
        return np.zeros((n, STATE_SIZE))

    def predict(
        self,
        observation: np.ndarray | Mapping[str, np.ndarray],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's predict: actions of shape (2,) for one observation, (n, 2) for a batch.

        The policy is deterministic. ``state`` is the memory of item 1: (STATE_SIZE,) for one
        observation, (n, STATE_SIZE) for a batch, or None; the updated memory is returned.
        """
        if isinstance(observation, Mapping):
            fields = {k: np.asarray(v) for k, v in observation.items()}
            batched = fields["ego"].ndim == 2
            if not batched:
                fields = {k: v[None] for k, v in fields.items()}
        else:
            flat = np.asarray(observation)
            batched = flat.ndim == 2
            fields = self.layout.unflatten(flat if batched else flat[None])
        n = len(fields["ego"])
        memory = self.initial_state(n)
        if state is not None:
            given = np.asarray(state, dtype=np.float64)
            if given.size != n * STATE_SIZE:
                raise ValueError(
                    f"state must have {STATE_SIZE} values per observation ({n} observations), got shape {given.shape}"
                )
            memory[:] = given.reshape(n, STATE_SIZE)
            memory[~np.isfinite(memory).all(axis=1)] = 0.0
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (n,))
            memory[starts] = 0.0
        self.last_modes = []
        actions = np.empty((n, 2), dtype=np.float32)
        for i in range(n):
            actions[i] = self.act({k: v[i] for k, v in fields.items()}, memory[i])
        return (actions if batched else actions[0]), (memory if batched else memory[0])
