"""Leader-follower formation: virtual targets (paper, eq. 15-19) and reconfiguration (eq. 20-21).

Conventions
-----------
* A node ``f_i = (h_i, l_i)`` is given in the leader's frame, in m: ``h`` along the leader's
  heading (negative = behind the leader), ``l`` to the leader's left (negative = right).
* The leader's curvature ``c_L = 1 / r_cL`` (1/m) is positive when the leader turns left, i.e.
  ``c_L = omega_L / v_L``; ``r_cL`` is the signed radius, ``+-inf`` on a straight line. The
  instantaneous centre of curvature is then at ``(0, r_cL)`` in the leader's frame.
* ``beta_i`` (eq. 16) is the node's heading relative to the leader's heading.

Branch of beta (eq. 16)
-----------------------
Read as written, ``beta = arctan(h / (r_cL - l))`` uses the principal arctan, which jumps by
pi when the node crosses the line through the centre of curvature (``r_cL = l``) and needs
``r_cL = inf`` on straights. Here it is computed in curvature form as::

    beta = atan2(h c_L, 1 - l c_L)

which is the direction of the node's velocity ``v_L (1 - l c_L, h c_L)`` in the leader's frame
(rigid-body kinematics of eq. 15). It equals the paper's arctan wherever ``1 - l c_L > 0`` (the
node on the leader's side of the centre of curvature, the usual case), is 0 on straights
(``c_L = 0``), and for ``h != 0`` is continuous for every finite curvature: ``(h c, 1 - l c)``
never touches the atan2 branch cut. With ``h = 0`` (a node abreast of the leader) beta is 0, or
pi once the node lies beyond the centre (``l c_L > 1``, the node then moves backwards); at
``l c_L = 1`` the node sits on the centre, does not move, and its heading is undefined (0 is
returned). Eq. 19 in curvature form is ``beta_dot = h c_dot / ((1 - l c)^2 + (h c)^2)``; its
denominator is at least ``h^2 / (h^2 + l^2)`` for ``h != 0``, and it is 0 for ``h = 0``.

What the finite differences of eq. 15 show (tests/test_formation_block.py)
--------------------------------------------------------------------------
For a fixed node and any leader motion (straight, constant turn, a curvature that changes sign):

* eq. 17 is exactly ``|d/dt (x_T, y_T)|``: the node's velocity is ``R(theta_L)(v_L - l omega_L,
  h omega_L)``, whatever ``r_cL`` does, given the leader's true yaw rate ``omega_L``;
* ``theta_T = theta_L + beta`` with the atan2 branch is the direction of that velocity (the
  tangent of the node's path) when ``c_L = omega_L / v_L`` and ``v_L > 0``; with the principal
  arctan it is off by pi once ``l c_L > 1``;
* eq. 18-19 are exactly ``d theta_T / dt`` (eq. 19 is the chain rule on eq. 16), but in ``r_cL``
  form eq. 19 is ``inf * 0`` when the curvature crosses zero (``r_dot = -c_dot / c^2``); the
  curvature form is finite there.

They stop describing the node while the node itself moves in the leader's frame (a
reconfiguration): the node's velocity then gains ``R(theta_L)(h_dot, l_dot)``, which neither
eq. 17 nor beta contains. :meth:`FormationSchedule.rates` gives ``(h_dot, l_dot)`` for a caller
that wants the full velocity.

Reading of eq. 21
-----------------
Eq. 20 defines ``e_f = f^n - f^f``. For ``e_h < 0`` (the new node behind the old one, where the
follower would have to go back) eq. 21 slides the node back smoothly,
``h = h^n - e_h exp(-k_r (t - t_r))``, and jumps ``l`` to ``l^n``. For ``e_h >= 0`` it writes
``(h^f, l^f)``, which read literally keeps the old node forever, so the new formation would
never be reached. The text says the new nodes must be *ahead* of the followers, and that only
when they are not must the old formation be adapted smoothly. The reading taken here:

* every coordinate follows the same exponential for both signs of ``e_h``::

      f(t) = f^n - e_f exp(-k_r (t - t_r))  =  f^f + (1 - exp(-k_r (t - t_r))) e_f,  t >= t_r

  and ``f(t) = f^f`` before ``t_r``. For ``h`` with ``e_h < 0`` this is eq. 21 verbatim; for
  ``e_h >= 0`` the ``(h^f, l^f)`` of eq. 21 is read as "start from the former node" (the follower
  reaches a node ahead of it by driving forward, so nothing has to be slowed down, but a jump
  would still be a step in its set-point);
* ``l`` moves by the same law instead of jumping to ``l^n`` at ``t_r``: a jump is a step input
  to the follower's lateral error (and to the target's pose), which the smooth reconfiguration
  was introduced to avoid. With one rate for ``h`` and ``l`` the node travels along the straight
  segment from ``f^f`` to ``f^n`` in the leader's frame, with no lateral overshoot.

Every target is continuous in time: ``f(t_r) = f^f`` exactly, ``f -> f^n`` at rate ``k_r``. The
node moves backwards relative to the leader at most at ``k_r |e_h|`` (at ``t = t_r``); on a
straight line the target keeps moving forward over the ground while ``k_r |e_h| <= v_L``, which
is how ``k_r`` is "designed according to the dynamic of the leader". Its speed over the ground
there is ``|(v_L + g e_h, g e_l)|``, ``g = k_r exp(-k_r (t - t_r))``: the formation env's default
k_r also keeps that within the followers' v_max (:func:`mca_gym.tasks.formation.default_k_r`).
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mca_gym.simulator.geometry import wrap_angle

FORMATIONS: dict[str, tuple[tuple[float, float], ...]] = {
    "triangle": ((-5.0, 4.0), (-5.0, -4.0)),
    "line": ((-5.0, 0.0), (-10.0, 0.0)),
    "abreast": ((0.0, 4.0), (0.0, -4.0)),
}
"""(h, l) of each follower's node, in m, leader frame, for two followers. 'triangle' is the
paper's default (Fig. 13: behind-left and behind-right), 'line' a column behind the leader,
'abreast' a rank level with the leader."""

DEFAULT_SPACING: tuple[float, float] = (5.0, 4.0)
"""(longitudinal, lateral) distance between neighbouring nodes, in m; reproduces FORMATIONS."""

K_R_DEFAULT: float = 0.2
"""Default reconfiguration rate k_r of eq. 21, in 1/s: with |e_h| <= 5 m and v_L >= 1 m/s the
node never moves backwards over the ground on a straight line (k_r |e_h| <= v_L)."""


class VirtualTarget(NamedTuple):
    """Set-point of one node (eq. 15-18): pose (m, m, rad), speed (m/s), yaw rate (rad/s)."""

    x: float
    y: float
    theta: float
    v: float
    omega: float


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def node_heading_offset(h: float, l: float, c_L: float) -> float:
    """beta of eq. 16 in curvature form, ``atan2(h c_L, 1 - l c_L)`` (rad); see module docstring."""
    if h == 0.0:
        # Node on the leader's lateral axis: it moves forward (beta = 0) unless it lies beyond
        # the centre of curvature; exactly on the centre it does not move and 0 is returned.
        return math.pi if 1.0 - l * c_L < 0.0 else 0.0
    return math.atan2(h * c_L, 1.0 - l * c_L)


def node_heading_rate(h: float, l: float, c_L: float, c_L_dot: float) -> float:
    """beta_dot of eq. 19 in curvature form, ``h c_dot / ((1 - l c)^2 + (h c)^2)`` (rad/s)."""
    if h == 0.0:
        return 0.0  # beta is piecewise constant (0 or pi) for a node abreast of the leader
    denominator = (1.0 - l * c_L) ** 2 + (h * c_L) ** 2
    if denominator <= 0.0:  # only reachable by underflow of a subnormal h
        return 0.0
    return h * c_L_dot / denominator


def virtual_target_from_curvature(
    leader_pose: Sequence[float],
    v_L: float,
    omega_L: float,
    c_L: float,
    c_L_dot: float,
    h: float,
    l: float,
) -> VirtualTarget:
    """Pose, speed and yaw rate of the node (h, l) of a leader with curvature c_L (eq. 15-19).

    ``leader_pose = (x_L, y_L, theta_L)`` in m, m, rad; ``v_L`` in m/s, ``omega_L`` in rad/s,
    ``c_L = omega_L / v_L`` in 1/m (0 on a straight line) and ``c_L_dot`` in 1/(m s). The speed
    is eq. 17; it is returned negative when the leader reverses (``v_L < 0``), the heading then
    staying the rigid-frame heading ``theta_L + beta``.
    """
    if len(leader_pose) != 3:
        raise ValueError(f"leader_pose must be (x_L, y_L, theta_L), got {leader_pose!r}")
    x_L, y_L, theta_L = (_finite(n, v) for n, v in zip(("x_L", "y_L", "theta_L"), leader_pose))
    v_L = _finite("v_L", v_L)
    omega_L = _finite("omega_L", omega_L)
    c_L = _finite("c_L", c_L)
    c_L_dot = _finite("c_L_dot", c_L_dot)
    h = _finite("h", h)
    l = _finite("l", l)

    cos_t, sin_t = math.cos(theta_L), math.sin(theta_L)
    x_T = x_L + h * cos_t - l * sin_t  # eq. 15
    y_T = y_L + h * sin_t + l * cos_t
    beta = node_heading_offset(h, l, c_L)  # eq. 16
    speed = math.hypot(v_L - l * omega_L, h * omega_L)  # eq. 17
    v_T = -speed if v_L < 0.0 else speed
    omega_T = omega_L + node_heading_rate(h, l, c_L, c_L_dot)  # eq. 18-19
    return VirtualTarget(x_T, y_T, wrap_angle(theta_L + beta), v_T, omega_T)


def virtual_target(
    leader_pose: Sequence[float],
    v_L: float,
    omega_L: float,
    r_cL: float,
    r_cL_dot: float,
    h: float,
    l: float,
) -> VirtualTarget:
    """Eq. 15-19 with the leader's signed radius of curvature r_cL (m, +-inf on a straight line).

    ``r_cL > 0`` when the leader turns left; ``r_cL_dot`` in m/s. Delegates to
    :func:`virtual_target_from_curvature` with ``c_L = 1 / r_cL`` and
    ``c_L_dot = -r_cL_dot / r_cL^2`` (0 on a straight line). ``r_cL = 0`` (a turn on the spot,
    infinite curvature, whose side cannot be told from the sign of 0) is rejected.
    """
    r_cL = float(r_cL)
    r_cL_dot = _finite("r_cL_dot", r_cL_dot)
    if math.isnan(r_cL):
        raise ValueError("r_cL must be a number or +-inf, got nan")
    if r_cL == 0.0:
        raise ValueError("r_cL = 0 is a turn on the spot (infinite curvature); not supported")
    if math.isinf(r_cL):
        c_L, c_L_dot = 0.0, 0.0
    else:
        c_L = 1.0 / r_cL
        c_L_dot = -(r_cL_dot / r_cL) / r_cL  # divided twice so that r_cL^2 cannot overflow
    return virtual_target_from_curvature(leader_pose, v_L, omega_L, c_L, c_L_dot, h, l)


def _spacing_pair(spacing: float | Sequence[float]) -> tuple[float, float]:
    if isinstance(spacing, numbers.Real):
        pair = (float(spacing), float(spacing))
    else:
        if len(spacing) != 2:
            raise ValueError(f"spacing must be a number or (longitudinal, lateral), got {spacing!r}")
        pair = (float(spacing[0]), float(spacing[1]))
    for value in pair:
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"spacing must be positive and finite, got {spacing!r}")
    return pair


def formation_nodes(
    name: str, n_followers: int, spacing: float | Sequence[float] = DEFAULT_SPACING
) -> NDArray[np.float64]:
    """(h, l) nodes, shape (n_followers, 2) in m, of the named shape for any number of followers.

    ``spacing`` is (longitudinal, lateral) in m, or one number for both. Follower k (0-based):

    * 'triangle' (a V/wedge): rank ``r = k // 2 + 1``, ``(-r dh, +r dl)`` for even k (left),
      ``(-r dh, -r dl)`` for odd k (right); an odd count leaves the extra follower on the left;
    * 'line' (a column): ``(-(k + 1) dh, 0)``;
    * 'abreast' (a rank level with the leader): ``(0, +-r dl)``, alternating left and right.

    With two followers and the default spacing this is ``FORMATIONS[name]``.
    """
    if name not in FORMATIONS:
        raise ValueError(f"unknown formation {name!r}; known: {sorted(FORMATIONS)}")
    if isinstance(n_followers, bool):
        raise ValueError(f"n_followers must be an integer >= 1, got {n_followers!r}")
    try:
        n = operator.index(n_followers)
    except TypeError:
        raise ValueError(f"n_followers must be an integer >= 1, got {n_followers!r}") from None
    if n < 1:
        raise ValueError(f"n_followers must be an integer >= 1, got {n_followers!r}")
    dh, dl = _spacing_pair(spacing)

    k = np.arange(n)
    rank = (k // 2 + 1).astype(float)
    side = np.where(k % 2 == 0, 1.0, -1.0)
    nodes = np.zeros((n, 2))
    if name == "triangle":
        nodes[:, 0] = -rank * dh
        nodes[:, 1] = side * rank * dl
    elif name == "line":
        nodes[:, 0] = -(k + 1.0) * dh
    else:  # abreast
        nodes[:, 1] = side * rank * dl
    return nodes


def _check_rate(k_r: float) -> float:
    k_r = float(k_r)
    if not (math.isfinite(k_r) and k_r > 0.0):
        raise ValueError(f"k_r must be positive and finite, got {k_r!r}")
    return k_r


def _blend(
    former: NDArray[np.float64], new: NDArray[np.float64], tau: float, k_r: float
) -> NDArray[np.float64]:
    """``f^f + (1 - exp(-k_r tau)) (f^n - f^f)`` for tau > 0, ``f^f`` otherwise (eq. 20-21)."""
    if tau <= 0.0:
        return former.copy()
    progress = -math.expm1(-k_r * tau)  # 1 - exp(-k_r tau), exact 0 at tau = 0
    return former + progress * (new - former)


def _node_pair(name: str, node: Sequence[float]) -> NDArray[np.float64]:
    array = np.asarray(node, dtype=float)
    if array.shape != (2,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a finite (h, l) pair, got {node!r}")
    return array


def reconfigure(
    former: Sequence[float], new: Sequence[float], t: float, t_r: float, k_r: float
) -> tuple[float, float]:
    """Current (h, l) of one node switching from ``former`` to ``new`` at time t_r (eq. 20-21).

    ``h = h^n - e_h exp(-k_r (t - t_r))`` and the same for ``l``, for both signs of ``e_h``
    (see the module docstring for why); ``former`` before t_r. Times in s, k_r in 1/s.
    """
    f_former = _node_pair("former", former)
    f_new = _node_pair("new", new)
    tau = _finite("t", t) - _finite("t_r", t_r)
    h, l = _blend(f_former, f_new, tau, _check_rate(k_r))
    return float(h), float(l)


class FormationSchedule:
    """Each follower's current node (h, l) while the formation switches between shapes.

    Holds the shape being reached, the nodes it is reached from and the switch time t_r.
    :meth:`switch_to` starts a new reconfiguration from wherever the nodes are at that instant,
    so a switch during another switch keeps every node continuous (its velocity is not).
    Follower i keeps its label: node i of one shape goes to node i of the next.
    """

    def __init__(
        self,
        shape: str | ArrayLike = "triangle",
        n_followers: int | None = None,
        *,
        k_r: float = K_R_DEFAULT,
        spacing: float | Sequence[float] = DEFAULT_SPACING,
    ) -> None:
        """``n_followers`` defaults to 2 for a named shape and to the row count of an array."""
        self._k_r = _check_rate(k_r)
        self._spacing = _spacing_pair(spacing)
        self._target, self._shape = self._resolve(shape, n_followers)
        self._n = len(self._target)
        self._former = self._target.copy()
        self._former_shape = self._shape
        self._t_r: float | None = None

    def _resolve(
        self, shape: str | ArrayLike, n_followers: int | None
    ) -> tuple[NDArray[np.float64], str]:
        if isinstance(shape, str):
            n = 2 if n_followers is None else n_followers
            return formation_nodes(shape, n, self._spacing), shape
        nodes = np.asarray(shape, dtype=float)
        if nodes.ndim != 2 or nodes.shape[1] != 2 or not np.all(np.isfinite(nodes)):
            raise ValueError(f"custom nodes must be a finite (n, 2) array, got shape {nodes.shape}")
        if len(nodes) < 1:
            raise ValueError("custom nodes must hold at least one follower")
        if n_followers is not None and len(nodes) != n_followers:
            raise ValueError(f"custom nodes hold {len(nodes)} followers, the formation has {n_followers}")
        return nodes.copy(), "custom"

    @property
    def n_followers(self) -> int:
        """Number of followers (nodes)."""
        return self._n

    @property
    def k_r(self) -> float:
        """Reconfiguration rate of eq. 21, in 1/s."""
        return self._k_r

    @property
    def shape(self) -> str:
        """Name of the shape being reached ('custom' for explicit nodes)."""
        return self._shape

    @property
    def former_shape(self) -> str:
        """Name of the shape the last switch started from (the nodes may have been between shapes)."""
        return self._former_shape

    @property
    def t_r(self) -> float | None:
        """Time of the last switch, in s; None before any switch."""
        return self._t_r

    @property
    def target_nodes(self) -> NDArray[np.float64]:
        """Nodes of the shape being reached, shape (n, 2), in m."""
        return self._target.copy()

    def nodes(self, t: float) -> NDArray[np.float64]:
        """Every follower's current (h, l) at time t (s), shape (n, 2), in m."""
        t = _finite("t", t)
        if self._t_r is None:
            return self._target.copy()
        return _blend(self._former, self._target, t - self._t_r, self._k_r)

    def rates(self, t: float) -> NDArray[np.float64]:
        """(h_dot, l_dot) of every node at time t, in m/s: ``k_r e_f exp(-k_r (t - t_r))``.

        0 before the switch; at t = t_r the rate just after the switch is returned.
        """
        t = _finite("t", t)
        if self._t_r is None or t < self._t_r:
            return np.zeros_like(self._target)
        return self._k_r * math.exp(-self._k_r * (t - self._t_r)) * (self._target - self._former)

    def switch_to(self, shape: str | ArrayLike, t: float) -> None:
        """Start reaching ``shape`` (a name of FORMATIONS or an (n, 2) array) from time t (s).

        Times of successive switches must not decrease.
        """
        t = _finite("t", t)
        if self._t_r is not None and t < self._t_r:
            raise ValueError(f"switch at t = {t} is before the previous switch at t_r = {self._t_r}")
        target, name = self._resolve(shape, self._n)
        self._former = self.nodes(t)
        self._former_shape = self._shape
        self._target, self._shape = target, name
        self._t_r = t
