"""An enclosing ellipse fitted to the lidar points of one obstacle by weighted least squares.

The paper (sec. II-C.1) fits its obstacles' ellipses to range data by a weighted least-squares
method (its ref. 25), which is not in hand; this is the method used here, documented so that it
can be judged on its own.

Weights. Each point stands for the stretch of surface its ray sampled, about ``r dphi`` at range
``r``, so a point is weighted by that length (the tracker passes it, capped by its grid cell):
close rays, which fall densely on a small patch, do not outweigh the far side of the shape.

Two estimates, by how much of the obstacle has been seen (:func:`angular_coverage`, the share of
``COVERAGE_SECTORS`` sectors round the centre that hold a point):

- **Seen from one side** (coverage below ``full_coverage``): the points are the front of the
  obstacle. Their weighted principal axes (weighted total least squares: the first axis is the
  line of least weighted squared distance) give the orientation; the side the points bulge
  towards is the front (the viewpoint's side when they are straight). The half-length ``L``
  along the first axis is the semi-axis ``a``; the unseen back is a prior: the obstacle is taken
  as deep as ``2 aspect_prior L`` behind its front (at least as deep as the points are), so
  ``b = max(T / 2, aspect_prior L)`` with ``T`` the points' spread across the axis, and the
  centre sits ``b`` behind the front-most point.
- **Seen round** (coverage at least ``full_coverage``): the direct least-squares ellipse of
  Fitzgibbon, Pilu and Fisher (1999), in the numerically stable form of Halir and Flusser
  (1998), weighted (six points or more, and a conic that is an ellipse of a size near the
  points'), and the ellipse of the weighted second moments (a uniform ellipse outline has
  variance a^2 / 2 along its major axis) are candidates beside the one-sided estimate.

Enclosing. Every estimate is scaled about its centre until every point lies inside it
(:func:`enclose`), so the fitted ellipse always contains what was seen; of the candidates of
an obstacle seen round, the smallest (least a b) is kept: all contain the points, and the
tightest is the one that fits them (on half an outline, the direct fit's usual bias to a
flatter ellipse, or the moments' bias of the centre toward the seen side, make the enclosed
ellipse larger). The tracker adds its margin on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mca_gym.simulator.geometry import portable_atan2

COVERAGE_SECTORS = 12
"""Sectors (30 degrees each) of :func:`angular_coverage`."""


@dataclass(frozen=True)
class Ellipse:
    """An ellipse: centre (x, y) in m, semi-axes a >= b in m, angle of the a axis in rad."""

    x: float
    y: float
    a: float
    b: float
    angle: float

    def normalized_radius(self, points: np.ndarray) -> np.ndarray:
        """sqrt((u / a)^2 + (v / b)^2) of each point (n, 2) in the ellipse's frame: <= 1 inside."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        dx, dy = points[:, 0] - self.x, points[:, 1] - self.y
        u, v = c * dx + s * dy, -s * dx + c * dy
        return np.sqrt((u / self.a) ** 2 + (v / self.b) ** 2)

    def grown(self, margin: float) -> "Ellipse":
        """The same ellipse with both semi-axes longer by ``margin`` (m)."""
        return Ellipse(self.x, self.y, self.a + margin, self.b + margin, self.angle)


def ordered(x: float, y: float, a: float, b: float, angle: float) -> Ellipse:
    """An :class:`Ellipse` with a >= b (the axes swapped and the angle turned by pi/2 if needed)
    and the angle wrapped into [0, pi)."""
    if b > a:
        a, b, angle = b, a, angle + 0.5 * math.pi
    return Ellipse(float(x), float(y), float(a), float(b), float(angle % math.pi))


def weighted_axes(points: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted mean (2,), variances along the principal axes (2,), largest first, and the axes
    as the columns of a (2, 2) rotation."""
    w = weights / weights.sum()
    mean = w @ points
    d = points - mean
    cov = (d * w[:, None]).T @ d
    var, vec = np.linalg.eigh(cov)
    return mean, var[::-1].clip(0.0), vec[:, ::-1]


def angular_coverage(points: np.ndarray, center: np.ndarray, sectors: int = COVERAGE_SECTORS) -> float:
    """Share of ``sectors`` equal sectors round ``center`` that hold at least one point, in [0, 1]."""
    phi = portable_atan2(points[:, 1] - center[1], points[:, 0] - center[0])
    k = np.floor((phi + math.pi) / (2.0 * math.pi) * sectors).astype(int) % sectors
    return len(np.unique(k)) / sectors


def enclose(ellipse: Ellipse, points: np.ndarray) -> Ellipse:
    """``ellipse`` scaled about its centre just enough that every point lies inside it (<= 1 + 1e-9)."""
    s = float(ellipse.normalized_radius(points).max(initial=0.0))
    if s <= 1.0:
        return ellipse
    s *= 1.0 + 1e-9
    return Ellipse(ellipse.x, ellipse.y, ellipse.a * s, ellipse.b * s, ellipse.angle)


def one_sided_fit(
    points: np.ndarray, weights: np.ndarray, viewpoint: np.ndarray, aspect_prior: float, min_axis: float
) -> Ellipse:
    """The estimate from the front of an obstacle, with the prior on its unseen back (module docstring)."""
    mean, _, axes = weighted_axes(points, weights)
    q = (points - mean) @ axes  # (u, v) along the principal axes
    u, v = q[:, 0], q[:, 1]
    lo, hi = int(u.argmin()), int(u.argmax())
    # Points on a convex outline lie on the viewer's side of the chord between its ends.
    if u[hi] - u[lo] > 1e-9:
        chord = v[lo] + (v[hi] - v[lo]) * (u - u[lo]) / (u[hi] - u[lo])
        bulge = float(np.dot(weights, v - chord) / weights.sum())
    else:
        bulge = 0.0
    away = axes[:, 1] if abs(bulge) < 1e-3 else -math.copysign(1.0, bulge) * axes[:, 1]
    if abs(bulge) < 1e-3 and np.dot(away, mean - viewpoint) < 0.0:
        away = -away
    depth = (points - mean) @ away
    half_length = max(0.5 * (u[hi] - u[lo]), min_axis)
    spread = float(depth.max() - depth.min())
    b = max(0.5 * spread, aspect_prior * half_length, min_axis)
    center = mean + 0.5 * (u[hi] + u[lo]) * axes[:, 0] + (float(depth.min()) + b) * away
    angle = math.atan2(axes[1, 0], axes[0, 0])
    return ordered(center[0], center[1], half_length, b, angle)


def direct_fit(points: np.ndarray, weights: np.ndarray) -> Ellipse | None:
    """Weighted direct least-squares ellipse (Fitzgibbon et al. 1999; Halir and Flusser 1998), or None."""
    if len(points) < 6:
        return None
    mean = weights @ points / weights.sum()
    scale = float(np.sqrt(((points - mean) ** 2).sum(axis=1).mean())) or 1.0
    x, y = ((points - mean) / scale).T
    d1 = np.column_stack((x * x, x * y, y * y))
    d2 = np.column_stack((x, y, np.ones_like(x)))
    w = weights[:, None]
    s1, s2, s3 = d1.T @ (w * d1), d1.T @ (w * d2), d2.T @ (w * d2)
    try:
        t = -np.linalg.solve(s3, s2.T)
    except np.linalg.LinAlgError:
        return None
    m = s1 + s2 @ t
    m = np.array([m[2] / 2.0, -m[1], m[0] / 2.0])  # C1^-1 M, C1 the constraint 4 A C - B^2 = 1
    _, vec = np.linalg.eig(m)
    vec = np.real(vec)
    cond = 4.0 * vec[0] * vec[2] - vec[1] ** 2
    if not (cond > 0).any():
        return None
    a1 = vec[:, int(np.argmax(cond))]
    A, B, C = a1
    D, E, F = t @ a1
    det = 4.0 * A * C - B * B
    if det <= 0.0:
        return None
    x0 = (B * E - 2.0 * C * D) / det
    y0 = (B * D - 2.0 * A * E) / det
    f0 = F + 0.5 * (D * x0 + E * y0)  # the conic's value at its centre
    lam, evec = np.linalg.eigh(np.array([[A, B / 2.0], [B / 2.0, C]]))
    if f0 == 0.0 or not np.all(lam * -f0 > 0.0):
        return None
    semi = np.sqrt(-f0 / lam) * scale  # lam ascending: the major axis first
    angle = math.atan2(evec[1, 0], evec[0, 0])
    return ordered(mean[0] + scale * x0, mean[1] + scale * y0, semi[0], semi[1], angle)


def moment_fit(points: np.ndarray, weights: np.ndarray, min_axis: float) -> Ellipse:
    """The ellipse of the points' weighted second moments (variance a^2 / 2 along a uniform outline)."""
    mean, var, axes = weighted_axes(points, weights)
    a, b = np.maximum(np.sqrt(2.0 * var), min_axis)
    return ordered(mean[0], mean[1], a, b, math.atan2(axes[1, 0], axes[0, 0]))


def fit_enclosing_ellipse(
    points: np.ndarray,
    weights: np.ndarray,
    viewpoint: np.ndarray,
    aspect_prior: float = 0.7,
    min_axis: float = 0.2,
    full_coverage: float = 0.6,
) -> tuple[Ellipse, float]:
    """The enclosing ellipse of one obstacle's points and the angular coverage it was fitted at.

    Args:
        points: (n, 2) points on the obstacle's outline, n >= 1, in m.
        weights: (n,) positive weights (the surface length each point stands for, m).
        viewpoint: (2,) where the sensor saw them from (the front side when seen from one side).
        aspect_prior: b / a assumed for the unseen back of an obstacle seen from one side.
        min_axis: least semi-axis, in m.
        full_coverage: coverage from which the obstacle counts as seen round.
    """
    points = np.asarray(points, dtype=float)
    weights = np.asarray(weights, dtype=float)
    front = enclose(one_sided_fit(points, weights, np.asarray(viewpoint, dtype=float), aspect_prior, min_axis), points)
    coverage = angular_coverage(points, np.array([front.x, front.y]))
    if coverage < full_coverage:
        return front, coverage
    candidates = [front, enclose(moment_fit(points, weights, min_axis), points)]
    round_fit = direct_fit(points, weights)
    if round_fit is not None and round_fit.b >= min_axis and round_fit.a <= 2.0 * float(np.ptp(points, axis=0).max()):
        candidates.append(enclose(round_fit, points))
    best = min(candidates, key=lambda e: e.a * e.b)  # every candidate encloses the points: the tightest
    return best, max(coverage, angular_coverage(points, np.array([best.x, best.y])))
