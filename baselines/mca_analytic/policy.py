"""`MCAPolicy`: the analytic MCA as a policy with stable-baselines3's ``predict``.

It reads only the observation (the Dict or the flat form of MCAWaypoint, laid out by the
env's :class:`~mca_gym.tasks.observation.ObservationLayout`), runs the hierarchical action selection
of Fig. 10 (:func:`baselines.mca_analytic.selection.mca_command`) in the ego frame, and returns
the normalized action, so the leaderboard evaluates it exactly like an SB3 model.

Each obstacle row gives the ellipse (x, y, cos 2 Omega, sin 2 Omega, a, b) and the obstacle's
velocity (vx, vy), all in the ego frame; the velocities go to ``mca_command`` as
``obstacle_velocities`` (its moving-obstacle extension; zero rows keep the static selection).

The hot path decodes one observation with ``tolist()`` and plain floats (numpy calls on arrays
of a few elements cost more than the arithmetic): about 5 us, the rest is ``mca_command``.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from baselines.mca_analytic.selection import MCAConfig, mca_command
from mca_gym.tasks.observation import ObservationLayout
from mca_gym.simulator.vehicle import VehicleParams, command_to_action


#: The observation fields the policy reads (the rest, lidar and next waypoint, it ignores).
_KEYS = ("ego", "waypoint", "obstacles", "obstacle_mask")


class MCAPolicy:
    """The paper's multi-controller architecture for MCAWaypoint (sequential target reaching)."""

    def __init__(
        self,
        layout: ObservationLayout,
        params: VehicleParams,
        config: MCAConfig | None = None,
        use_velocities: bool = True,
    ) -> None:
        self.layout = layout
        self.params = params
        self.config = config or MCAConfig(control_period=0.1)
        self.use_velocities = use_velocities
        """Pass the obstacles' velocities to mca_command (False: every obstacle taken as static,
        the paper's assumption; for ablations)."""
        self.last_modes: list[str] = []
        """Controller chosen for each observation of the last ``predict`` call ('target', 'avoid', 'recover')."""
        sl = layout.slices
        self._flat_slices = tuple((sl[name].start, sl[name].stop) for name in _KEYS)

    @classmethod
    def from_env(
        cls, env: Any, config: MCAConfig | None = None, use_velocities: bool = True, mode: str = "reactive"
    ) -> "MCAPolicy":
        """Build from an MCAWaypoint env (wrapped or not): its vehicle parameters and observation layout.

        mode "reactive" (the default) is the MCA of Fig. 10 (this class); "cognitive" plans a
        global path and follows it (:class:`~baselines.mca_analytic.cognitive.CognitiveMCAPolicy`).
        """
        if mode == "cognitive":
            from baselines.mca_analytic.cognitive import CognitiveMCAPolicy

            return CognitiveMCAPolicy.from_env(env, config, use_velocities)
        if mode != "reactive":
            raise ValueError(f"MCAPolicy.from_env mode must be 'reactive' or 'cognitive', got {mode!r}")
        base = env.unwrapped
        for attr in ("observation_layout", "vehicle_params", "control_period"):
            if not hasattr(base, attr):
                raise ValueError(f"MCAPolicy.from_env needs an MCAWaypoint environment; {type(base).__name__} has no {attr}")
        cfg = config or MCAConfig(control_period=base.control_period)
        sensors = getattr(base, "sensor_config", None)
        if cls is MCAPolicy and sensors is not None and not sensors.map:  # no map: obstacles from the lidar
            from baselines.mca_analytic.perception import LidarMCAPolicy

            return LidarMCAPolicy(base.observation_layout, base.vehicle_params, cfg, use_velocities)
        return cls(base.observation_layout, base.vehicle_params, cfg, use_velocities)

    def _act_lists(self, ego: list, waypoint: list, obstacles: list, mask: list) -> tuple[float, float]:
        """Normalized action for one observation given as plain lists (obstacles: flat, 8 per row)."""
        v, gamma = ego[0], ego[1]
        wx, wy, wc, ws, wv = waypoint[:5]
        rows, vels = [], []
        atan2 = math.atan2
        for j, m in enumerate(mask):
            if m > 0.5:
                i = 8 * j
                rows.append((obstacles[i], obstacles[i + 1], obstacles[i + 4], obstacles[i + 5],
                             0.5 * atan2(obstacles[i + 3], obstacles[i + 2])))  # Omega from 2 Omega
                vels.append((obstacles[i + 6], obstacles[i + 7]))
        v_cmd, gamma_cmd, mode = mca_command(
            v, gamma, (wx, wy, math.atan2(ws, wc), wv), rows, self.params, self.config,
            obstacle_velocities=vels if self.use_velocities else None,
        )
        self.last_modes.append(mode)
        return command_to_action(v_cmd, gamma_cmd, self.params)

    def act(self, fields: Mapping[str, np.ndarray]) -> tuple[float, float]:
        """Normalized action (speed, steering) for one decoded observation (named fields)."""
        return self._act_lists(
            np.asarray(fields["ego"], dtype=float).ravel().tolist(),
            np.asarray(fields["waypoint"], dtype=float).ravel().tolist(),
            np.asarray(fields["obstacles"], dtype=float).ravel().tolist(),
            np.asarray(fields["obstacle_mask"], dtype=float).ravel().tolist(),
        )

    def predict(
        self,
        observation: np.ndarray | Mapping[str, np.ndarray],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's predict: actions of shape (2,) for one observation, (n, 2) for a batch.

        The policy is deterministic and stateless; ``state`` is returned unchanged.
        """
        self.last_modes = []
        if type(observation) is dict or isinstance(observation, Mapping):
            parts = [np.asarray(observation[k]) for k in _KEYS]
            if parts[0].ndim == 1:  # one observation: the hot path
                action = self._act_lists(*[p.ravel().tolist() for p in parts])
                return np.array(action, dtype=np.float32), state
            n = len(parts[0])
            rows = list(zip(*(p.reshape(n, -1).tolist() for p in parts)))
        else:
            flat = np.asarray(observation)
            if flat.ndim not in (1, 2) or flat.shape[-1] != self.layout.size:
                raise ValueError(
                    f"flat observation must have shape ({self.layout.size},) or (n, {self.layout.size}), got {flat.shape}"
                )
            if flat.ndim == 1:
                vec = flat.tolist()
                action = self._act_lists(*[vec[a:b] for a, b in self._flat_slices])
                return np.array(action, dtype=np.float32), state
            rows = [[vec[a:b] for a, b in self._flat_slices] for vec in flat.tolist()]
        actions = np.array([self._act_lists(*row) for row in rows], dtype=np.float32).reshape(len(rows), 2)
        return actions, state
