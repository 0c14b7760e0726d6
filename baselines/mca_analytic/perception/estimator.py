"""The online obstacle estimator of sec. II-C.1: from lidar scans and odometry to obstacle ellipses.

Each step: dead-reckon the pose from the measured speed and steering (:mod:`.odometry`), turn
the scan's returns into points and clusters (:mod:`.clustering`), put them in the world frame,
update the tracks (:mod:`.tracking`, with the enclosing fits of :mod:`.ellipse_fit`), and give
the tracked ellipses back in the vehicle's frame as the map sensor's rows would be.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.mca_analytic.perception.clustering import scan_points, segment, split_walls
from baselines.mca_analytic.perception.odometry import dead_reckon, to_world
from baselines.mca_analytic.perception.tracking import ObstacleTracker, PerceptionConfig
from mca_gym.simulator.vehicle import VehicleParams


class ObstacleEstimator:
    """Obstacle ellipses estimated online from one vehicle's lidar and odometry."""

    def __init__(
        self, n_rays: int, max_range: float, params: VehicleParams, period: float, config: PerceptionConfig | None = None
    ) -> None:
        """Args: the lidar's rays (ray k at -pi + 2 pi k / n_rays from the heading) and range (m),
        the nominal vehicle and the control period (s) of the odometry."""
        self.angles = -math.pi + 2.0 * math.pi * np.arange(n_rays) / n_rays
        self.n_rays = int(n_rays)
        self.max_range = float(max_range)
        self.params = params
        self.period = float(period)
        self.tracker = ObstacleTracker(config)
        self.pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._last_ego: tuple[float, float] | None = None

    def reset(self) -> None:
        """Start a new episode: the world frame at the next pose, no track."""
        self.tracker.reset()
        self.pose = (0.0, 0.0, 0.0)
        self._last_ego = None

    def observe(self, ego: tuple[float, float], ranges: np.ndarray) -> None:
        """Take one observation: measured (v, gamma) (m/s, rad) and the lidar ranges (m)."""
        ego = (float(ego[0]), float(ego[1]))
        if self._last_ego is not None:
            self.pose = dead_reckon(self.pose, self._last_ego, ego, self.params, self.period)
        self._last_ego = ego
        points, rays = scan_points(ranges, self.angles, self.max_range, self.tracker.config.miss_band)
        groups = [part for g in segment(points, rays, self.n_rays) for part in split_walls(points, g)[0]]
        world = to_world(self.pose, points) if len(points) else points
        r = np.hypot(points[:, 0], points[:, 1])
        self.tracker.update(
            [world[g] for g in groups], [r[g] for g in groups], np.array(self.pose[:2]), 2.0 * math.pi / self.n_rays
        )

    def obstacle_rows(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest estimated obstacles as observation rows (k, 8) and their mask (k,).

        Rows as the map sensor's: centre x, y in the vehicle's frame, cos and sin of 2 (Omega -
        theta), semi-axes a, b, velocity (zero: static tracks); ranked by centre distance minus
        the larger semi-axis.
        """
        rows = np.zeros((k, 8), dtype=np.float32)
        mask = np.zeros(k, dtype=np.float32)
        ellipses = self.tracker.obstacles()
        if not ellipses:
            return rows, mask
        x, y, theta = self.pose
        c, s = math.cos(theta), math.sin(theta)
        table = []
        for e in ellipses:
            dx, dy = e.x - x, e.y - y
            table.append((math.hypot(dx, dy) - e.a, c * dx + s * dy, -s * dx + c * dy, 2.0 * (e.angle - theta), e.a, e.b))
        table.sort(key=lambda row: row[0])
        for j, (_, ex, ey, ang, a, b) in enumerate(table[:k]):
            rows[j, :6] = (ex, ey, math.cos(ang), math.sin(ang), a, b)
            mask[j] = 1.0
        return rows, mask
