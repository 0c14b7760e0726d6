"""Platoon following along the leader's own path (paper, sec. III-B).

In the paper's urban experiment a follower tracks, as a dynamic target, the point of the
leader's trajectory a curvilinear distance of 5 m behind the leader. :class:`PathHistory`
records the leader's pose and speed every control step and returns the pose, speed and path
curvature at any arc length behind the current position.

Between two recorded samples the path is modelled as the circular arc whose chord joins the
two positions and whose tangent turns by the (wrapped) heading change between them. This is
exact on straight lines and circles, passes through every sample, and gives the arc length of
a segment as ``chord / sinc(dtheta / 2)``. It assumes the heading turns by less than pi per
step. Inside a segment the heading and the speed are interpolated linearly in arc length and
the curvature is the segment's ``dtheta / length``.

Memory is bounded: samples closer than ``min_spacing`` (m) to the previous one replace the
newest sample instead of being appended (a stopped or creeping leader adds nothing), and
samples no longer needed to reach ``max_distance`` behind the leader are dropped, so at most
``floor(max_distance / min_spacing) + 5`` samples are kept.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mca_gym.simulator.geometry import wrap_angle

PLATOON_DISTANCE: float = 5.0
"""Curvilinear distance between the leader and the point its follower tracks, in m (sec. III-B)."""

MAX_DISTANCE_DEFAULT: float = 20.0
"""Largest distance behind the leader that :meth:`PathHistory.pose_behind` serves, in m."""

MIN_SPACING_DEFAULT: float = 0.01
"""Smallest arc length between two kept samples, in m."""

_SINC_SERIES_BELOW: float = 1e-4
"""|x| (rad) under which sin(x)/x is evaluated by its series 1 - x^2/6."""

_DEGENERATE_LENGTH: float = 1e-12
"""Segments shorter than this (m) carry the previous segment's curvature instead of dividing."""


class PathPoint(NamedTuple):
    """A point of the leader's path: pose (m, m, rad), recorded speed (m/s), curvature (1/m)."""

    x: float
    y: float
    theta: float
    speed: float
    curvature: float


def _sinc(x: float) -> float:
    """sin(x) / x, 1 at x = 0."""
    if abs(x) < _SINC_SERIES_BELOW:
        return 1.0 - x * x / 6.0
    return math.sin(x) / x


def arc_point(x0: float, y0: float, start_tangent: float, turn: float, length: float, u: float) -> tuple[float, float]:
    """(x, y) at the fraction u (0 to 1) of a circular arc of ``length`` (m) from (x0, y0) (m).

    The arc leaves (x0, y0) along ``start_tangent`` and its tangent turns by ``turn`` (rad, a
    straight line for 0): the partial chord is ``u length sinc(u turn / 2)``, along
    ``start_tangent + u turn / 2``.
    """
    phi = u * turn
    partial_chord = u * length * _sinc(0.5 * phi)
    direction = start_tangent + 0.5 * phi
    return x0 + partial_chord * math.cos(direction), y0 + partial_chord * math.sin(direction)


class PathHistory:
    """The leader's recent path, indexed by arc length behind its current position."""

    def __init__(
        self, max_distance: float = MAX_DISTANCE_DEFAULT, min_spacing: float = MIN_SPACING_DEFAULT
    ) -> None:
        """``max_distance``: the largest s ever asked of :meth:`pose_behind` (m);
        ``min_spacing``: the smallest arc length between kept samples (m)."""
        for name, value in (("max_distance", max_distance), ("min_spacing", min_spacing)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        self._max_distance = float(max_distance)
        self._min_spacing = float(min_spacing)
        self._capacity = int(math.floor(self._max_distance / self._min_spacing)) + 5
        self._x = np.empty(self._capacity)
        self._y = np.empty(self._capacity)
        self._theta = np.empty(self._capacity)  # unwrapped heading, rad
        self._speed = np.empty(self._capacity)
        self._s = np.empty(self._capacity)  # cumulative arc length at the sample, m
        self._kappa = np.empty(self._capacity)  # curvature of the segment ending at the sample
        self._n = 0

    @property
    def max_distance(self) -> float:
        """Largest distance behind the leader that :meth:`pose_behind` serves, in m."""
        return self._max_distance

    @property
    def capacity(self) -> int:
        """Most samples ever kept."""
        return self._capacity

    def __len__(self) -> int:
        """Number of samples kept."""
        return self._n

    @property
    def travelled(self) -> float:
        """Arc length the leader has covered since the first record, in m."""
        return float(self._s[self._n - 1]) if self._n else 0.0

    @property
    def current_speed(self) -> float:
        """The leader's latest recorded speed, in m/s.

        A point kept at a fixed distance behind the leader moves along the path at this speed,
        not at the speed the leader had when it drove there (:attr:`PathPoint.speed`).
        """
        if not self._n:
            raise RuntimeError("no pose recorded yet")
        return float(self._speed[self._n - 1])

    def reset(self) -> None:
        """Forget the whole path."""
        self._n = 0

    def record(self, x: float, y: float, theta: float, speed: float) -> None:
        """Append the leader's pose (m, m, rad) and speed (m/s) of this control step."""
        values = (float(x), float(y), float(theta), float(speed))
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"pose and speed must be finite, got {values!r}")
        x, y, theta, speed = values
        n = self._n
        if n == 0:
            self._store(0, x, y, theta, speed, 0.0, 0.0)
            self._n = 1
            return
        # The newest segment is replaced while it is shorter than min_spacing.
        replace = n >= 2 and self._s[n - 1] - self._s[n - 2] < self._min_spacing
        base = n - 2 if replace else n - 1
        theta_u = self._theta[base] + wrap_angle(theta - self._theta[base])
        turn = theta_u - self._theta[base]
        chord = math.hypot(x - self._x[base], y - self._y[base])
        length = chord / _sinc(0.5 * turn)  # |turn| <= pi, so sinc >= 2/pi
        if length < _DEGENERATE_LENGTH:
            kappa = float(self._kappa[base])
        else:
            kappa = turn / length
        s_new = float(self._s[base]) + length
        index = base + 1
        if index == self._capacity:
            index -= self._drop_unneeded(index, s_new)
        self._store(index, x, y, theta_u, speed, s_new, kappa)
        self._n = index + 1

    def _store(
        self, i: int, x: float, y: float, theta: float, speed: float, s: float, kappa: float
    ) -> None:
        self._x[i], self._y[i], self._theta[i] = x, y, theta
        self._speed[i], self._s[i], self._kappa[i] = speed, s, kappa

    def _drop_unneeded(self, count: int, s_new: float) -> int:
        """Drop the samples before the last one at least max_distance behind s_new; return how many."""
        first = int(np.searchsorted(self._s[:count], s_new - self._max_distance, side="right")) - 1
        first = max(first, 0)
        if count - first >= self._capacity:  # excluded by the capacity bound; kept as a check
            raise RuntimeError("PathHistory capacity exceeded")
        for array in (self._x, self._y, self._theta, self._speed, self._s, self._kappa):
            array[: count - first] = array[first:count]
        return first

    def pose_behind(self, s: float) -> PathPoint:
        """The leader's path at arc length s (m, 0 <= s <= max_distance) behind its current position.

        Before the leader has driven s, the path is extended straight backwards from the first
        recorded pose along its heading (speed: the first recorded one, curvature 0).
        ``speed`` is the leader's speed when it passed there; a target held at fixed s moves at
        :attr:`current_speed` instead.
        """
        s = float(s)
        if not (math.isfinite(s) and 0.0 <= s <= self._max_distance):
            raise ValueError(f"s must lie in [0, {self._max_distance}] m, got {s!r}")
        n = self._n
        if n == 0:
            raise RuntimeError("no pose recorded yet")
        target = float(self._s[n - 1]) - s
        if n == 1 or target < self._s[0]:
            back = float(self._s[0]) - target
            theta0 = float(self._theta[0])
            return PathPoint(
                float(self._x[0]) - back * math.cos(theta0),
                float(self._y[0]) - back * math.sin(theta0),
                wrap_angle(theta0),
                float(self._speed[0]),
                0.0,
            )
        # Segment (k-1, k) with s[k-1] <= target <= s[k], the later one on ties, so that a
        # zero-length newest segment (a stopped leader) yields the newest sample.
        k = int(np.searchsorted(self._s[:n], target, side="right"))
        k = min(max(k, 1), n - 1)
        length = float(self._s[k] - self._s[k - 1])
        u = (target - float(self._s[k - 1])) / length if length >= _DEGENERATE_LENGTH else 1.0
        u = min(max(u, 0.0), 1.0)
        x0, y0 = float(self._x[k - 1]), float(self._y[k - 1])
        turn = float(self._theta[k] - self._theta[k - 1])
        chord_direction = math.atan2(float(self._y[k]) - y0, float(self._x[k]) - x0)
        x, y = arc_point(x0, y0, chord_direction - 0.5 * turn, turn, length, u)
        return PathPoint(
            x,
            y,
            wrap_angle(float(self._theta[k - 1]) + u * turn),
            float(self._speed[k - 1] + u * (self._speed[k] - self._speed[k - 1])),
            float(self._kappa[k]),
        )
