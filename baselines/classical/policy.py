"""The classical controllers as policies with stable-baselines3's ``predict``.

Like :class:`baselines.mca_analytic.MCAPolicy`, each is built by ``from_env(env)`` from the
env's observation layout, nominal vehicle parameters and control period only, reads only the
observation (Dict or flat, single or batched) and returns the normalized action. Every command
is saturated to the vehicle's ranges and rate-limited from the measured (speed, steering) by
what the actuators follow in one control period
(:func:`baselines.mca_analytic.selection.saturate_and_rate_limit`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.classical.apf import APFConfig, apf_command
from baselines.classical.dwa import DWAConfig, dwa_command
from baselines.classical.pure_pursuit import PursuitConfig, pursuit_command
from baselines.classical.view import EgoView, decode
from baselines.mca_analytic.selection import saturate_and_rate_limit
from mca_gym.tasks.observation import ObservationLayout
from mca_gym.simulator.vehicle import VehicleParams, command_to_action


class ClassicalPolicy:
    """A stateless controller ``command(view) -> (v, gamma)`` with SB3's ``predict``."""

    def __init__(self, layout: ObservationLayout, params: VehicleParams, control_period: float, config: Any = None) -> None:
        self.layout = layout
        self.params = params
        self.control_period = float(control_period)
        self.config = self.default_config(self.control_period) if config is None else config

    @staticmethod
    def default_config(control_period: float) -> Any:
        """The controller's default parameters for this control period."""
        return None

    def command(self, view: EgoView) -> tuple[float, float]:
        """(v, gamma) before saturation and rate limits."""
        raise NotImplementedError

    @classmethod
    def from_env(cls, env: Any, config: Any = None) -> "ClassicalPolicy":
        """Build from an MCAWaypoint env (wrapped or not): its vehicle parameters, layout and T_s."""
        base = env.unwrapped
        for attr in ("observation_layout", "vehicle_params", "control_period"):
            if not hasattr(base, attr):
                raise ValueError(f"{cls.__name__}.from_env needs an MCAWaypoint environment; {type(base).__name__} has no {attr}")
        return cls(base.observation_layout, base.vehicle_params, base.control_period, config)

    def act(self, view: EgoView) -> tuple[float, float]:
        """Normalized action for one decoded observation."""
        return self.to_action(*self.command(view), view)

    def to_action(self, v: float, gamma: float, view: EgoView) -> tuple[float, float]:
        """The normalized action of a command (v, gamma), saturated and rate-limited from the view's inputs."""
        v, gamma = saturate_and_rate_limit(v, gamma, view.speed, view.steering, self.params, self.control_period)
        return command_to_action(v, gamma, self.params)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """SB3's predict: actions of shape (2,) for one observation, (n, 2) for a batch; ``state`` unchanged."""
        views, batched = decode(observation, self.layout)
        actions = np.array([self.act(v) for v in views], dtype=np.float32).reshape(len(views), 2)
        return (actions if batched else actions[0]), state


class DWAPolicy(ClassicalPolicy):
    """Dynamic window approach (Fox et al. 1997), :mod:`baselines.classical.dwa`."""

    @staticmethod
    def default_config(control_period: float) -> DWAConfig:
        return DWAConfig(control_period=control_period)

    def command(self, view: EgoView) -> tuple[float, float]:
        return dwa_command(view, self.params, self.config)


class APFPolicy(ClassicalPolicy):
    """Artificial potential field (Khatib 1986), :mod:`baselines.classical.apf`."""

    @staticmethod
    def default_config(control_period: float) -> APFConfig:
        return APFConfig()

    def command(self, view: EgoView) -> tuple[float, float]:
        return apf_command(view, self.params, self.config)


class PurePursuitPolicy(ClassicalPolicy):
    """Pure pursuit on the waypoint polyline (Coulter 1992), no obstacle avoidance, :mod:`baselines.classical.pure_pursuit`."""

    @staticmethod
    def default_config(control_period: float) -> PursuitConfig:
        return PursuitConfig()

    def command(self, view: EgoView) -> tuple[float, float]:
        return pursuit_command(view, self.params, self.config)
