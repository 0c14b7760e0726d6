"""Classical controllers for MCAWaypoint beside the MCA: the dynamic window (Fox et al. 1997),
artificial potential fields (Khatib 1986) and pure pursuit (Coulter 1992, no obstacle avoidance).

``dwa``, ``apf`` and ``pure_pursuit`` are the factories the leaderboard specs
``classical:dwa``, ``classical:apf`` and ``classical:pure_pursuit`` name.
"""

from baselines.classical.policy import APFPolicy, ClassicalPolicy, DWAPolicy, PurePursuitPolicy

dwa = DWAPolicy.from_env
apf = APFPolicy.from_env
pure_pursuit = PurePursuitPolicy.from_env

__all__ = ["APFPolicy", "ClassicalPolicy", "DWAPolicy", "PurePursuitPolicy", "apf", "dwa", "pure_pursuit"]
