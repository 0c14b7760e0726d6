"""The batched core of MCAWaypoint: N episodes in struct-of-arrays numpy, for training throughput.

Modules, one job each: :mod:`~mca_gym.batched.layout` (per-layout arrays and their cache),
:mod:`~mca_gym.batched.state` (the padded arrays of N episodes), :mod:`~mca_gym.batched.dynamics`
(eq. 6-7), :mod:`~mca_gym.batched.task` (Algorithm 1), :mod:`~mca_gym.batched.contacts`
(clearance and collisions), :mod:`~mca_gym.batched.lidar`, :mod:`~mca_gym.batched.observe`,
:mod:`~mca_gym.batched.reward` and the Gymnasium front end :mod:`~mca_gym.batched.vector_env`.
The pymunk env (:mod:`mca_gym.envs.waypoint`) stays the canonical one.
"""

from mca_gym.batched.vector_env import MCAWaypointVectorEnv

__all__ = ["MCAWaypointVectorEnv"]
