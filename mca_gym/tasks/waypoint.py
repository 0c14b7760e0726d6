"""Sequential target reaching (paper sec. III-A): waypoints, eq. 14 and Algorithm 1.

Each waypoint T_j = (x_Tj, y_Tj, theta_Tj, v_Tj). theta_Tj points toward T_j+1 (eq. 14,
written with atan2 so that every direction is covered); the last waypoint keeps the direction
of the leg that arrives at it. The frame X_Tj Y_Tj has its X axis along theta_Tj.

Algorithm 1 switches from T_j to T_j+1 when (d <= E_dis and |e_theta| <= E_angle) or when the
vehicle has crossed the Y_Tj axis (x^Tj >= 0). The final waypoint ends the task with success
when d <= E_dis (the final target's circle of sec. II-A); crossing its Y axis does not end it.
One switch at most is made per control step; the next step tests the new waypoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mca_gym.simulator.geometry import to_frame, wrap_angle


def waypoint_headings(start_xy: tuple[float, float], xy: np.ndarray) -> np.ndarray:
    """theta_Tj of every waypoint by eq. 14 (rad); the last one takes its incoming leg's direction."""
    n = len(xy)
    headings = np.empty(n)
    for j in range(n - 1):
        headings[j] = math.atan2(xy[j + 1, 1] - xy[j, 1], xy[j + 1, 0] - xy[j, 0])
    prev = xy[n - 2] if n >= 2 else np.asarray(start_xy, dtype=float)
    headings[n - 1] = math.atan2(xy[n - 1, 1] - prev[1], xy[n - 1, 0] - prev[0])
    return headings


@dataclass
class SwitchEvent:
    """What Algorithm 1 records when it leaves a waypoint."""

    index: int
    """Index j of the waypoint that was left."""
    distance: float
    """d at the switch, in m."""
    heading_error: float
    """e_theta = theta_Tj - theta at the switch, in rad."""
    inside: bool
    """True when the switch came from the E_dis / E_angle test, False when from crossing Y_Tj."""


class WaypointTask:
    """The current waypoint and its advance by Algorithm 1."""

    def __init__(
        self,
        start_xy: tuple[float, float],
        waypoints: np.ndarray,
        e_dis: float,
        e_angle: float,
    ) -> None:
        """Args: waypoints as an (N, 3) array of (x, y, v_T); tolerances E_dis (m) and E_angle (rad)."""
        wp = np.asarray(waypoints, dtype=float)
        self.targets = np.column_stack([wp[:, 0], wp[:, 1], waypoint_headings(start_xy, wp[:, :2]), wp[:, 2]])
        """(N, 4) array of (x_T, y_T, theta_T, v_T)."""
        self._rows = [tuple(float(v) for v in row) for row in self.targets]
        self._last = len(self._rows) - 1
        self.e_dis = e_dis
        self.e_angle = e_angle
        self.index = 0
        self.done = False

    @property
    def n_waypoints(self) -> int:
        """N, the number of waypoints."""
        return len(self._rows)

    @property
    def is_final(self) -> bool:
        """Whether the current waypoint is the last one."""
        return self.index == self._last

    def target(self, offset: int = 0) -> tuple[float, float, float, float]:
        """(x_T, y_T, theta_T, v_T) of waypoint index + offset, clamped to the last one."""
        i = self.index + offset
        return self._rows[i if i < self._last else self._last]

    def errors(self, x: float, y: float, theta: float) -> tuple[float, float, float]:
        """(d, e_theta, x^Tj) of the vehicle with respect to the current waypoint."""
        tx, ty, ttheta, _ = self._rows[self.index]
        d = math.hypot(tx - x, ty - y)
        x_t, _ = to_frame(x, y, tx, ty, ttheta)
        return d, wrap_angle(ttheta - theta), x_t

    def update(self, x: float, y: float, theta: float) -> SwitchEvent | None:
        """Apply Algorithm 1 once at the pose (x, y, theta); return the switch made, if any.

        At the final waypoint a switch means success and sets :attr:`done`.
        """
        if self.done:
            return None
        d, e_theta, x_t = self.errors(x, y, theta)
        if self.is_final:
            if d <= self.e_dis:
                self.done = True
                return SwitchEvent(self.index, d, e_theta, True)
            return None
        inside = d <= self.e_dis and abs(e_theta) <= self.e_angle
        if inside or x_t >= 0.0:
            event = SwitchEvent(self.index, d, e_theta, inside)
            self.index += 1
            return event
        return None
