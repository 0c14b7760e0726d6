"""An SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` (SB3 2.x takes Gymnasium vector envs only
through its own VecEnv classes, and ships no such adapter).

The Gymnasium env must autoreset in the same step (``AutoresetMode.SAME_STEP``), which is SB3's
convention: when episode i ends, the returned observation is already the next episode's first,
and ``infos[i]`` carries the last one as ``terminal_observation``, ``TimeLimit.truncated`` (a
truncation, not a termination: SB3 bootstraps the value there) and the final info's scalar
entries (``is_success``, ``collision``, ...; VecMonitor's ``info_keywords`` read them).
Other steps get empty info dicts: building N per-env dicts of every key each step would cost
more than the native env's step.

It also keeps SB3's episode statistics, as ``Monitor`` does for one env: ``infos[i]["episode"]``
(return ``r``, length ``l``, time ``t``, and ``info_keywords``) at each episode end, and the rows
of a ``.monitor.csv`` when given a ``monitor_file``. (A ``VecMonitor`` on top would make the
training stack differ from the evaluation stack, DummyVecEnv of Monitor-wrapped pymunk envs,
and SB3's ``sync_envs_normalization`` refuses that.)

Used by ``python -m baselines.rl.train --vec native`` (:func:`baselines.rl.envs.make_native_vec_env`).
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn


class GymnasiumVectorAdapter(VecEnv):
    """SB3 VecEnv view of a Gymnasium VectorEnv in same-step autoreset mode (see the module docstring)."""

    def __init__(self, venv: VectorEnv, monitor_file: str | None = None, info_keywords: tuple[str, ...] = ()) -> None:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"GymnasiumVectorAdapter needs autoreset_mode=SAME_STEP (SB3's convention), got {mode}")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self.info_keywords = tuple(info_keywords)
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._t_start = time.time()
        self._writer = None
        if monitor_file is not None:
            from stable_baselines3.common.monitor import ResultsWriter

            self._writer = ResultsWriter(monitor_file, header={"t_start": self._t_start}, extra_keys=self.info_keywords)

    def reset(self) -> VecEnvObs:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        self._returns += rewards
        self._lengths += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = info.get("final_info", {})
            scalars = [k for k, v in final.items() if not k.startswith("_") and isinstance(v, np.ndarray) and v.ndim == 1]
            for i in np.flatnonzero(dones):
                entry = infos[i]
                entry["terminal_observation"] = info["final_obs"][i]
                entry["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                for key in scalars:
                    entry[key] = final[key][i].item()
                episode = {"r": float(self._returns[i]), "l": int(self._lengths[i]), "t": round(time.time() - self._t_start, 6)}
                episode.update({key: entry[key] for key in self.info_keywords})
                entry["episode"] = episode
                if self._writer is not None:
                    self._writer.write_row(episode)
            self._returns[dones] = 0.0
            self._lengths[dones] = 0
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()
        if self._writer is not None:
            self._writer.close()

    # ------------------------------------------------ attribute access, per env
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name, None) if attr_name == "render_mode" else getattr(self.venv, attr_name)
        return [value] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs
