"""Online obstacle estimation from the lidar (paper sec. II-C.1), for the MCA without a map.

:mod:`.clustering` (returns to points, points to one cluster per obstacle),
:mod:`.ellipse_fit` (an enclosing ellipse per cluster, weighted least squares),
:mod:`.tracking` (tracks over time, each smoothed by an extended Kalman filter),
:mod:`.odometry` (ego motion by dead reckoning), :mod:`.estimator` (the whole chain) and
:class:`LidarMCAPolicy` (the MCA fed with the estimates).
"""

from baselines.mca_analytic.perception.estimator import ObstacleEstimator
from baselines.mca_analytic.perception.policy import LidarMCAPolicy
from baselines.mca_analytic.perception.tracking import PerceptionConfig

__all__ = ["LidarMCAPolicy", "ObstacleEstimator", "PerceptionConfig"]
