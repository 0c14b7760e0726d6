"""Set-points on a pre-planned path in a Frenet frame (sec. II-C.3.a), for the control law.

The paper's set-point of a global planned path is, at each sample time, the closest point of
the path to the vehicle (the origin of the Frenet frame X_F Y_F), the path's tangent there as
theta_T, and the planned speed as v_T. The control law of eq. 10-13 also takes the target's
path curvature c_T (its heading changes at theta_T' = v_T c_T: the "derivative terms" of a
target that moves along the path), so a path point gives the full target (x_T, y_T, theta_T,
v_T, c_T).

A path is any object with equally long 1-D arrays ``x, y, theta, speed, curvature, s`` (s the
arc length, non-decreasing), such as the planner's ``PlannedPath``; it is a polyline through
those samples, and the values between two samples are interpolated linearly (theta along the
shorter way round).

Projection (:func:`project`). The closest point is searched only on the segments from the
current one to ``search_length`` metres of arc length ahead, so it advances monotonically and
never jumps back to an earlier part of the path that passes near (a loop round an obstacle, a
path that comes back beside itself): :class:`FrenetFollower` keeps that segment from one call
to the next.

Set-point (:meth:`FrenetFollower.setpoint`). The paper's target is the closest point itself.
There the target lies square to the path from the vehicle: e_RT = +-pi/2, d is the distance
to the path and d_l = d sin e_RT its signed lateral offset, and the K_RT term is faded out as
the vehicle comes onto the path (d < d_fade). Near e_theta = 0, eq. 13 then reads
c = c_T / cos e_theta + K_theta tan e_theta - (K_d + K_l) d_l / K_o (exactly so at
e_theta = 0, where e_y = -d_l; tests/test_cognitive.py): curvature
feed-forward, heading and lateral feedback, the linearized lateral loop
s^2 + v K_theta s + v^2 (K_d + K_l) / K_o (damping 0.68 with the tracking gains), and eq. 10
gives v = v_T cos e_theta + (terms that vanish on the path). The half of condition (9) that
asks |e_RT| < pi/2 is about approaching a fixed target from behind its Y axis and does not
apply to the closest point; the follower needs only |e_theta| < pi/2.
Optionally the target is taken ``lookahead`` metres of arc length further on (as the
limit-cycle set-point is taken R_S away, sec. II-C.3.b). Eq. 10-12 then hold a steady speed of
v_T + K_x K_d rho(l) l on the path (e_x = l instead of 0); :func:`lookahead_speed` lowers the
target's speed by that much, so the vehicle drives at the planned speed. A look-ahead cuts the
inside of turns (the target's heading leads the vehicle's by about l c_T).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from baselines.mca_analytic.control_law import Gains, distance_weight
from mca_gym.simulator.geometry import portable_arctan, wrap_angle


class SampledPath(Protocol):
    """What the set-points read from a path (the planner's ``PlannedPath`` has it)."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    speed: np.ndarray
    curvature: np.ndarray
    s: np.ndarray


class PathPoint(NamedTuple):
    """A point of a path with the target values of the control law there."""

    segment: int
    """Index i of the segment (samples i, i + 1) that holds the point."""
    s: float
    """Arc length of the point, m."""
    x: float
    y: float
    theta: float
    """Tangent heading, rad, in (-pi, pi]."""
    speed: float
    """Planned speed, m/s."""
    curvature: float
    """Path curvature c_T = 1 / r_cT, 1/m (positive turning left)."""


class Projection(NamedTuple):
    """The closest point of a path to a query point and the query's Frenet coordinates."""

    point: PathPoint
    lateral: float
    """Signed distance of the query point from the path, m: positive on the left of the tangent."""
    distance: float
    """Distance from the query point to the closest point, m."""


def check_path(path: SampledPath) -> int:
    """Number of samples of a path; ValueError naming the field that is malformed."""
    n = None
    for name in ("x", "y", "theta", "speed", "curvature", "s"):
        arr = np.asarray(getattr(path, name))
        if arr.ndim != 1:
            raise ValueError(f"path.{name} must be 1-D, got shape {arr.shape}")
        if n is None:
            n = arr.shape[0]
        elif arr.shape[0] != n:
            raise ValueError(f"path.{name} has {arr.shape[0]} samples, path.x has {n}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"path.{name} must be finite")
    if n is None or n < 2:
        raise ValueError(f"a path needs at least 2 samples, got {n}")
    if np.any(np.diff(np.asarray(path.s, dtype=float)) < 0.0):
        raise ValueError("path.s must be non-decreasing")
    return n


def point_on_segment(path: SampledPath, segment: int, t: float) -> PathPoint:
    """The point at fraction t in [0, 1] of segment ``segment``, every value interpolated."""
    i, j = segment, segment + 1
    th0 = float(path.theta[i])
    theta = wrap_angle(th0 + t * wrap_angle(float(path.theta[j]) - th0))
    lerp = lambda arr: float(arr[i]) + t * (float(arr[j]) - float(arr[i]))  # noqa: E731
    return PathPoint(i, lerp(path.s), lerp(path.x), lerp(path.y), theta, lerp(path.speed), lerp(path.curvature))


def point_at(path: SampledPath, s: float) -> PathPoint:
    """The point at arc length s (clipped to the path's ends)."""
    arr = np.asarray(path.s, dtype=float)
    s = min(max(float(s), float(arr[0])), float(arr[-1]))
    i = int(np.searchsorted(arr, s, side="right")) - 1
    i = min(max(i, 0), len(arr) - 2)
    ds = float(arr[i + 1] - arr[i])
    t = 0.0 if ds <= 0.0 else min(max((s - float(arr[i])) / ds, 0.0), 1.0)
    return point_on_segment(path, i, t)


def project(
    path: SampledPath, xy: tuple[float, float], start: int = 0, search_length: float = math.inf
) -> Projection:
    """The closest point of the path to ``xy`` among the segments from ``start`` to
    ``search_length`` metres of arc length beyond its start (ties: the earliest segment).

    Closed form per segment: the projection p_i + t (p_{i+1} - p_i) with t clipped to [0, 1].
    """
    px, py = float(xy[0]), float(xy[1])
    s_arr = np.asarray(path.s, dtype=float)
    n = len(s_arr)
    start = min(max(int(start), 0), n - 2)
    stop = n - 1 if search_length == math.inf else int(np.searchsorted(s_arr, s_arr[start] + search_length, side="right"))
    stop = min(max(stop, start + 1), n - 1)  # segments start .. stop - 1
    x = np.asarray(path.x, dtype=float)[start : stop + 1]
    y = np.asarray(path.y, dtype=float)[start : stop + 1]
    ux, uy = np.diff(x), np.diff(y)
    den = ux * ux + uy * uy
    num = (px - x[:-1]) * ux + (py - y[:-1]) * uy
    t = np.clip(np.divide(num, den, out=np.zeros_like(num), where=den > 0.0), 0.0, 1.0)
    dist2 = (x[:-1] + t * ux - px) ** 2 + (y[:-1] + t * uy - py) ** 2
    k = int(np.argmin(dist2))
    point = point_on_segment(path, start + k, float(t[k]))
    c, s = math.cos(point.theta), math.sin(point.theta)
    lateral = -s * (px - point.x) + c * (py - point.y)
    return Projection(point, lateral, math.sqrt(float(dist2[k])))


@dataclass(frozen=True)
class PathSamples:
    """A path as plain arrays (the :class:`SampledPath` fields), e.g. a plan with other speeds."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    speed: np.ndarray
    curvature: np.ndarray
    s: np.ndarray


def steering_rate_speeds(
    path: SampledPath, wheelbase: float, rate_cap: float, accel: float, v_floor: float
) -> np.ndarray:
    """The path's speeds capped so that driving its steering profile asks at most ``rate_cap``.

    Along the path the steering is gamma(s) = atan(l_b c(s)) (eq. 7), so at speed v it turns at
    |dgamma/dt| = v |dgamma/ds|: the cap is v <= rate_cap / |dgamma/ds|, never below
    min(v_floor, planned speed). A backward pass v_i <= sqrt(v_{i+1}^2 + 2 accel ds_i) then lets
    the vehicle brake to each cap in time at ``accel`` m/s^2. A planner knows the turns ahead;
    this is how the cognitive mode spends that knowledge on smoothness.
    """
    s = np.asarray(path.s, dtype=float)
    planned = np.asarray(path.speed, dtype=float)
    gamma = portable_arctan(wheelbase * np.asarray(path.curvature, dtype=float))
    ds = np.diff(s)
    slope = np.zeros_like(s)
    steps = np.abs(np.diff(gamma)) / np.maximum(ds, 1e-9)  # |dgamma/ds| on each segment
    slope[:-1] = steps
    slope[1:] = np.maximum(slope[1:], steps)  # a sample takes the steeper of its two segments
    cap = np.where(slope > 0.0, rate_cap / np.maximum(slope, 1e-12), np.inf)
    v = np.minimum(planned, np.maximum(cap, np.minimum(v_floor, planned)))
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * accel * ds[i]))
    return v


def lookahead_speed(v_plan: float, lookahead: float, gains: Gains, distance_scale: float = math.inf) -> float:
    """v_T that makes eq. 10-12 hold v_plan with the target ``lookahead`` m ahead on the path:
    v_plan - K_x K_d rho(l) l, not below 0 (module docstring)."""
    return max(v_plan - gains.K_x * gains.K_d * distance_weight(lookahead, distance_scale) * lookahead, 0.0)


class FrenetFollower:
    """Set-points of sec. II-C.3.a along one path, the closest point advancing monotonically."""

    def __init__(self, path: SampledPath, lookahead: float = 0.0, search_length: float = 3.0) -> None:
        check_path(path)
        if not (math.isfinite(lookahead) and lookahead >= 0.0):
            raise ValueError(f"FrenetFollower.lookahead must be finite and non-negative, got {lookahead!r}")
        if not search_length > 0.0:
            raise ValueError(f"FrenetFollower.search_length must be positive, got {search_length!r}")
        self.path = path
        self.lookahead = float(lookahead)
        self.search_length = float(search_length)
        self.segment = 0
        """Segment of the last closest point; the next search starts there."""

    @property
    def length(self) -> float:
        """Arc length of the whole path, m."""
        return float(self.path.s[-1])

    def project(self, xy: tuple[float, float]) -> Projection:
        """The closest point to ``xy`` from the current segment on; advances the segment."""
        proj = project(self.path, xy, self.segment, self.search_length)
        self.segment = proj.point.segment
        return proj

    def setpoint(self, xy: tuple[float, float]) -> tuple[Projection, PathPoint]:
        """(closest point, target point ``lookahead`` m of arc length beyond it: the closest
        point itself for lookahead 0)."""
        proj = self.project(xy)
        if self.lookahead == 0.0:
            return proj, proj.point
        return proj, point_at(self.path, proj.point.s + self.lookahead)
