"""Obstacle tracks: lidar clusters associated over time, each ellipse smoothed by an extended Kalman filter.

The paper smooths its ellipses online with an extended Kalman filter as the vehicle discovers
the obstacles' shapes (sec. II-C.1, refs. 24 and 26, not in hand). The filter used here:

- **Frame.** Everything is in the world frame anchored at the first pose of the episode
  (:mod:`.odometry`), where a static obstacle does not move.
- **Points.** A track keeps every point it was given, on a grid of ``grid`` m (one point per
  cell, the first one kept; at most ``max_points``, the oldest dropped), weighted by the
  surface its ray sampled, ``min(r dphi, grid)``. As the vehicle drives round an obstacle, the
  track holds more of its outline.
- **Measurement.** Each step a track is seen, its points are fitted again
  (:func:`.ellipse_fit.fit_enclosing_ellipse`), giving z = (x, y, a, b, cos 2 Omega,
  sin 2 Omega): the doubled angle has no pi ambiguity, and makes h(state) nonlinear.
- **State** (x, y, a, b, Omega), static (the obstacles of MCAWaypoint-v0 do not move; the
  velocity is not estimated, and a track's rows carry zero velocity), with a random walk of
  ``process_std`` per step so that the estimate can still grow as more of the shape comes into
  view.
- **Noises.** With c the fit's angular coverage (:func:`.ellipse_fit.angular_coverage`, 1 when
  seen all round), the measurement std of the centre and of the semi-axes is
  ``position_std + unseen_std (1 - c)``, and that of each doubled-angle component the same plus
  ``(b / a)^4``: the angle of a round obstacle carries no information.
- **Association.** A cluster joins the track whose nearest point lies within the gate (the
  segmentation's jump threshold at the cluster's range, at most ``gate``), or whose published
  ellipse holds one of its points; the nearest such track wins. A cluster that gates with
  several tracks merges them (they were one obstacle, first seen in pieces), unless one of
  them is a wall. A cluster that gates with none starts a
  track, initialised at its fit with the fit's noise as covariance.
- **Walls.** A track whose points lie on a line (std across it below ``wall_std``, over more
  than 1 m) or stretch further than ``max_half_length`` is a wall: it keeps absorbing its
  points but is not an obstacle of the MCA, whose obstacles are ellipses (the map sensor, too,
  reports no walls).
- **Published ellipse.** The filtered ellipse, scaled about its centre until every point of the
  track lies inside (so a lagging filter never leaves a seen point outside), then grown by
  ``margin``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from baselines.mca_analytic.perception.clustering import WALL_SPAN, jump_threshold
from baselines.mca_analytic.perception.ellipse_fit import (
    Ellipse,
    enclose,
    fit_enclosing_ellipse,
    ordered,
    weighted_axes,
)
from mca_gym.validation import check_integer, check_number


@dataclass(frozen=True)
class PerceptionConfig:
    """Parameters of the lidar obstacle estimator (every length in m)."""

    margin: float = 0.15
    """Enclosing margin added to both semi-axes of every published ellipse."""
    gate: float = 2.0
    """Largest association gate: distance from a cluster to a track's nearest point."""
    miss_band: float = 0.1
    """A ray within this of the lidar's range returned nothing: range noise pulls the rays that
    returned nothing below the range, and 0.1 m is above 3 std of a 0.03 m noise (validation:
    with 1 mm, a 0.01 m noise made phantom obstacles all round, 4 successes in 20; with 0.1 m,
    20 in 20 at 0.01 and 0.03 m). Without noise, a return in the last 0.1 m is taken a step later."""
    aspect_prior: float = 0.7
    """b / a assumed for the unseen back of an obstacle seen from one side (the middle of the
    generator's 0.4-1 range)."""
    min_axis: float = 0.2
    """Least semi-axis of a fitted ellipse."""
    full_coverage: float = 0.6
    """Angular coverage from which an obstacle counts as seen round (direct ellipse fit)."""
    grid: float = 0.15
    """Cell of the grid a track keeps its points on."""
    max_points: int = 600
    """Most points a track keeps."""
    wall_std: float = 0.03
    """A track whose points deviate less than this from a line (std), over more than
    :data:`~.clustering.WALL_SPAN`, is a wall."""
    max_half_length: float = 4.0
    """A track longer than twice this is a wall (longer than any obstacle modelled as an ellipse)."""
    position_std: float = 0.05
    """Measurement std of the centre and semi-axes of an obstacle seen all round."""
    unseen_std: float = 0.5
    """Extra measurement std for an obstacle seen from one side only (times 1 - coverage)."""
    process_std: float = 0.02
    """Random walk of the centre and semi-axes (m) and of the angle (rad) per step."""

    def __post_init__(self) -> None:
        for name in ("margin", "gate", "miss_band", "min_axis", "grid", "wall_std", "max_half_length", "position_std", "unseen_std", "process_std"):
            check_number(getattr(self, name), f"PerceptionConfig.{name}", 0.0, 100.0, low_open=name not in ("margin", "wall_std"))
        check_number(self.aspect_prior, "PerceptionConfig.aspect_prior", 0.0, 1.0, low_open=True)
        check_number(self.full_coverage, "PerceptionConfig.full_coverage", 0.0, 1.0, low_open=True)
        check_integer(self.max_points, "PerceptionConfig.max_points", 10, 100_000)


def measurement(e: Ellipse) -> np.ndarray:
    """z = h(state) = (x, y, a, b, cos 2 Omega, sin 2 Omega) of an ellipse."""
    return np.array([e.x, e.y, e.a, e.b, math.cos(2.0 * e.angle), math.sin(2.0 * e.angle)])


def measurement_jacobian(state: np.ndarray) -> np.ndarray:
    """dh/dstate (6, 5) at state (x, y, a, b, Omega)."""
    h = np.zeros((6, 5))
    h[:4, :4] = np.eye(4)
    h[4, 4] = -2.0 * math.sin(2.0 * state[4])
    h[5, 4] = 2.0 * math.cos(2.0 * state[4])
    return h


def measurement_cov(e: Ellipse, coverage: float, cfg: PerceptionConfig) -> np.ndarray:
    """R (6, 6) of a fit at angular ``coverage`` (module docstring)."""
    std = cfg.position_std + cfg.unseen_std * (1.0 - coverage)
    angle_std = std + (e.b / e.a) ** 4
    return np.diag([std, std, std, std, angle_std, angle_std]) ** 2


def ekf_update(state: np.ndarray, cov: np.ndarray, z: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One EKF measurement update of (state, cov) with z = h(state) + noise of covariance r."""
    h = measurement_jacobian(state)
    innovation = z - np.array([*state[:4], math.cos(2.0 * state[4]), math.sin(2.0 * state[4])])
    s = h @ cov @ h.T + r
    gain = np.linalg.solve(s, h @ cov).T
    state = state + gain @ innovation
    cov = (np.eye(5) - gain @ h) @ cov
    return normalized(state, 0.5 * (cov + cov.T))


def normalized(state: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same ellipse with a >= b and Omega in [0, pi) (axes swapped, cov permuted, if needed)."""
    state = state.copy()
    if state[3] > state[2]:
        perm = [0, 1, 3, 2, 4]
        state = state[perm]
        cov = cov[np.ix_(perm, perm)]
        state[4] += 0.5 * math.pi
    state[4] %= math.pi
    return state, cov


@dataclass
class Track:
    """One obstacle (or wall) seen by the lidar."""

    cells: dict = field(default_factory=dict)
    """Grid cell -> (x, y, weight) of the kept points."""
    state: np.ndarray | None = None
    cov: np.ndarray | None = None
    wall: bool = False
    published: Ellipse | None = None
    _points: np.ndarray | None = None

    def add(self, points: np.ndarray, weights: np.ndarray, cfg: PerceptionConfig) -> None:
        """Keep the points of cells not yet held (the oldest dropped beyond ``max_points``)."""
        for (px, py), w in zip(points.tolist(), weights.tolist()):
            key = (math.floor(px / cfg.grid), math.floor(py / cfg.grid))
            if key not in self.cells:
                self.cells[key] = (px, py, w)
        while len(self.cells) > cfg.max_points:
            del self.cells[next(iter(self.cells))]
        self._points = None

    @property
    def points(self) -> np.ndarray:
        """(n, 3): x, y, weight of every kept point."""
        if self._points is None:
            self._points = np.array(list(self.cells.values()), dtype=float).reshape(-1, 3)
        return self._points

    def refit(self, viewpoint: np.ndarray, cfg: PerceptionConfig) -> None:
        """Classify, fit the points and update the filter (module docstring)."""
        pts = self.points
        xy, w = pts[:, :2], pts[:, 2]
        _, var, axes = weighted_axes(xy, w)
        length = float(np.ptp(xy @ axes[:, 0]))
        line = len(xy) >= 3 and length > WALL_SPAN and math.sqrt(var[1]) < cfg.wall_std
        self.wall = line or length > 2.0 * cfg.max_half_length
        if self.wall:
            self.state = self.cov = self.published = None
            return
        fit, coverage = fit_enclosing_ellipse(xy, w, viewpoint, cfg.aspect_prior, cfg.min_axis, cfg.full_coverage)
        r = measurement_cov(fit, coverage, cfg)
        if self.state is None:
            self.state = np.array([fit.x, fit.y, fit.a, fit.b, fit.angle])
            self.cov = r[:5, :5].copy()
            self.cov[4, 4] = (r[4, 4] / 4.0) if fit.a > fit.b else math.pi ** 2
        else:
            self.state, self.cov = ekf_update(self.state, self.cov, measurement(fit), r)
        self.publish(cfg)

    def predict(self, cfg: PerceptionConfig) -> None:
        """The filter's prediction step: a static state, its covariance grown by the random walk."""
        if self.cov is not None:
            self.cov = self.cov + np.eye(5) * cfg.process_std ** 2

    def publish(self, cfg: PerceptionConfig) -> None:
        """The filtered ellipse, enclosing every kept point, grown by the margin."""
        x, y, a, b, angle = self.state
        e = ordered(x, y, max(a, cfg.min_axis), max(b, cfg.min_axis), angle)
        self.published = enclose(e, self.points[:, :2]).grown(cfg.margin)

    def distance(self, points: np.ndarray) -> float:
        """Least distance (m) from ``points`` to the track's points; 0 if one lies in its published ellipse."""
        if self.published is not None and float(self.published.normalized_radius(points).min()) <= 1.0:
            return 0.0
        d = points[:, None, :] - self.points[None, :, :2]
        return float(np.sqrt((d * d).sum(axis=2).min()))


class ObstacleTracker:
    """Tracks of the obstacles seen so far, updated with the clusters of each scan."""

    def __init__(self, config: PerceptionConfig | None = None) -> None:
        self.config = config or PerceptionConfig()
        self.tracks: list[Track] = []

    def reset(self) -> None:
        """Forget every track (a new episode)."""
        self.tracks = []

    def update(self, clusters: list[np.ndarray], ranges: list[np.ndarray], viewpoint: np.ndarray, ray_spacing: float) -> None:
        """Associate each cluster (world-frame points, (n, 2)), with the ranges (n,) they were seen at.

        ``viewpoint`` is the sensor's world position; ``ray_spacing`` the angle between rays (rad).
        """
        cfg = self.config
        for t in self.tracks:
            t.predict(cfg)
        touched: list[Track] = []
        for pts, r in zip(clusters, ranges):
            gate = min(float(jump_threshold(float(r.min()), ray_spacing)), cfg.gate)
            near = [(d, t) for t in self.tracks if (d := t.distance(pts)) <= gate]
            near.sort(key=lambda item: item[0])
            weights = np.minimum(r * ray_spacing, cfg.grid)
            if not near:
                track = Track()
                self.tracks.append(track)
            else:
                track = near[0][1]
                for _, other in near[1:]:  # one obstacle seen in pieces: merge (never into or from a wall)
                    if other.wall or track.wall:
                        continue
                    merged = other.points
                    track.add(merged[:, :2], merged[:, 2], cfg)
                    track.state = track.cov = None
                    self.tracks.remove(other)
                    touched = [t for t in touched if t is not other]
            track.add(pts, weights, cfg)
            if all(t is not track for t in touched):
                touched.append(track)
        for t in touched:
            t.refit(viewpoint, cfg)

    def obstacles(self) -> list[Ellipse]:
        """The published ellipses of every obstacle track (walls left out), world frame."""
        return [t.published for t in self.tracks if not t.wall and t.published is not None]
