"""Environments of the RL baselines: the wrapper stack, the vectorized envs and VecNormalize.

Single-vehicle envs (the MCAWaypoint variants, or any Gymnasium id) are built by
:func:`make_env`, one thunk per copy, and vectorized by SB3's DummyVecEnv or SubprocVecEnv.
The PettingZoo formation env goes through SuperSuit (``pettingzoo_env_to_vec_env_v1`` then
``concat_vec_envs_v1(..., base_class="stable_baselines3")``): every follower is one entry of
the vector env, so one PPO policy is shared by all followers.

Seed sets: training envs are built with ``seed_set="train"``, evaluation envs with
``seed_set="validation"``; the ``test`` suite is never used here.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper
from stable_baselines3.common.vec_env import VecEnvWrapper

import mca_gym  # noqa: F401  (registers the environments)
from baselines.rl.config import ConfigError
from mca_gym.scenarios.generator import suite_seeds

PARALLEL_ENVS: dict[str, Any] = {"formation_v0": "mca_gym.envs.formation_v0:parallel_env"}
"""PettingZoo env ids -> ``"module:function"`` of their ``parallel_env(**kwargs)`` (or the function itself)."""

VEC_ENVS = ("dummy", "subproc", "native")
"""Vectorizations: SB3's DummyVecEnv or SubprocVecEnv of env copies, or the native batched core."""

TRAIN_SEED_SET = "train"
EVAL_SEED_SET = "validation"


# ------------------------------------------------------------------ env ids
def is_parallel_env(env_id: str) -> bool:
    """True for the PettingZoo env ids of :data:`PARALLEL_ENVS`."""
    return env_id in PARALLEL_ENVS


def is_mca_env(env_id: str) -> bool:
    """True for Gymnasium ids whose entry point is in mca_gym (they take seed_set and observation_format)."""
    spec = gym.registry.get(env_id)
    if spec is None:
        return False
    entry = spec.entry_point
    module = entry.split(":")[0] if isinstance(entry, str) else getattr(entry, "__module__", "")
    return module.startswith("mca_gym")


def check_env_id(env_id: str) -> None:
    """Raise ValueError (with the known ids) for an id that is neither registered nor in PARALLEL_ENVS."""
    if is_parallel_env(env_id) or env_id in gym.registry:
        return
    mca_ids = sorted(i for i in gym.registry if is_mca_env(i))
    raise ConfigError(
        f"unknown --env {env_id!r}; mca_gym environments: {mca_ids}, PettingZoo: {sorted(PARALLEL_ENVS)}"
        " (any registered Gymnasium id also works)"
    )


def parallel_env_factory(env_id: str) -> Callable[..., Any]:
    """The ``parallel_env`` function of a PettingZoo env id; ValueError when its module is missing."""
    entry = PARALLEL_ENVS[env_id]
    if callable(entry):
        return entry
    module_name, _, attr = entry.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"--env {env_id} needs the module {module_name}, which cannot be imported: {exc}") from exc
    try:
        return getattr(module, attr)
    except AttributeError as exc:
        raise ConfigError(f"--env {env_id}: {module_name} has no {attr}()") from exc


# ----------------------------------------------------------------- wrappers
class _LayoutSeedCycle:
    """The layout seeds of an evaluation, in turn; a seeded reset starts again from the first."""

    def __init__(self, layout_seeds: list[int]) -> None:
        if not layout_seeds:
            raise ConfigError("LayoutCycle needs at least one layout seed")
        self.layout_seeds = [int(s) for s in layout_seeds]
        self._next = 0

    def options(self, seed: int | None, options: dict[str, Any] | None) -> dict[str, Any]:
        """``options`` with the next ``layout_seed`` unless they name a layout already."""
        if seed is not None:
            self._next = 0
        options = dict(options or {})
        if "layout_seed" not in options and "scenario" not in options:
            options["layout_seed"] = self.layout_seeds[self._next % len(self.layout_seeds)]
            self._next += 1
        return options


class LayoutCycle(gym.Wrapper):
    """Reset to the given layout seeds in turn; ``reset(seed=...)`` starts again from the first.

    Used for evaluation so that every evaluation runs the same validation layouts, in order.
    """

    def __init__(self, env: gym.Env, layout_seeds: list[int]) -> None:
        super().__init__(env)
        self.cycle = _LayoutSeedCycle(layout_seeds)
        self.layout_seeds = self.cycle.layout_seeds

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        return self.env.reset(seed=seed, options=self.cycle.options(seed, options))


class ParallelLayoutCycle(BaseParallelWrapper):
    """:class:`LayoutCycle` for a PettingZoo parallel env (the formation evaluation env)."""

    def __init__(self, env, layout_seeds: list[int]) -> None:
        super().__init__(env)
        self.cycle = _LayoutSeedCycle(layout_seeds)
        self.layout_seeds = self.cycle.layout_seeds

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        return self.env.reset(seed=seed, options=self.cycle.options(seed, options))


class FinalStepInfos(BaseParallelWrapper):
    """Below SuperSuit's vector wrapper: keep each episode's last infos, and say how it ended.

    - SuperSuit's ``MarkovVectorEnv`` (3.11) autoresets a finished formation and merges the reset
      infos *over* the last step's, so ``is_success`` and ``collision`` of the last step were
      replaced by the reset's False and SB3's EvalCallback read a success rate of 0. Here reset
      infos travel under one key, ``reset_info``, which :class:`SuperSuitAdapter` unpacks.
    - A follower's ``collision`` is its own contact; the episode also ends on the leader's. The
      last step's infos get ``episode_contact``: the episode ended on any vehicle's contact
      (terminated without success).
    """

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        return observations, {agent: {"reset_info": info} for agent, info in infos.items()}

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        for agent, info in infos.items():
            if terminations.get(agent):
                info["episode_contact"] = not info.get("is_success", False)
        return observations, rewards, terminations, truncations, infos


def check_training_seed_set(seed_set: str) -> None:
    """ConfigError for ``"test"``: the test suite is kept for the leaderboard."""
    if seed_set == "test":
        raise ConfigError("the test suite is kept for the leaderboard; train and validate on 'train'/'validation'")


def env_kwargs_for(env_id: str, seed_set: str, env_kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    """Keyword arguments of ``gym.make``: mca_gym envs get the flat observation and the seed set."""
    kwargs = dict(env_kwargs or {})
    if is_mca_env(env_id):
        kwargs.setdefault("observation_format", "flat")
        kwargs["seed_set"] = seed_set
    return kwargs


def make_env(
    env_id: str,
    seed_set: str = TRAIN_SEED_SET,
    env_kwargs: Mapping[str, Any] | None = None,
    monitor_file: str | None = None,
    layout_seeds: list[int] | None = None,
) -> Callable[[], gym.Env]:
    """A thunk building one copy; the wrapper stack, innermost first:

    1. ``gym.make(env_id, seed_set=..., observation_format="flat", **env_kwargs)``: the env
       (it truncates at the scenario's time limit itself);
    2. :class:`LayoutCycle` (evaluation only): fixed validation layouts in order;
    3. ``Monitor``: episode return, length, time and ``is_success`` (to ``monitor_file``.monitor.csv).

    Observation normalization (VecNormalize) is applied on the vector env, see :func:`normalize`.
    """
    check_training_seed_set(seed_set)
    kwargs = env_kwargs_for(env_id, seed_set, env_kwargs)
    mca = is_mca_env(env_id)

    def thunk() -> gym.Env:
        from stable_baselines3.common.monitor import Monitor

        env = gym.make(env_id, **kwargs)
        if layout_seeds:
            env = LayoutCycle(env, layout_seeds)
        env = Monitor(env, filename=monitor_file, info_keywords=("is_success",) if mca else (), override_existing=False)
        return env

    return thunk


def make_vec_env(
    env_id: str,
    n_envs: int,
    seed: int,
    seed_set: str = TRAIN_SEED_SET,
    env_kwargs: Mapping[str, Any] | None = None,
    vec_env: str = "dummy",
    monitor_dir: str | None = None,
    layout_seeds: list[int] | None = None,
):
    """An SB3 VecEnv of ``n_envs`` copies (copy i seeded ``seed + i`` at its first reset).

    ``vec_env="native"`` steps all copies in the batched core instead (:func:`make_native_vec_env`).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec_env not in VEC_ENVS:
        raise ConfigError(f"vec_env must be one of {list(VEC_ENVS)}, got {vec_env!r}")
    if vec_env == "native":
        if layout_seeds:
            raise ConfigError("vec_env 'native' draws its layouts from the seed set; evaluate on the pymunk env (dummy)")
        return make_native_vec_env(env_id, n_envs, seed, seed_set, env_kwargs, monitor_dir)
    if is_parallel_env(env_id):
        return make_parallel_vec_env(env_id, n_envs, seed, seed_set, env_kwargs, vec_env, layout_seeds)
    if monitor_dir is not None:
        os.makedirs(monitor_dir, exist_ok=True)
    thunks = [
        make_env(
            env_id,
            seed_set,
            env_kwargs,
            None if monitor_dir is None else str(Path(monitor_dir) / f"{seed_set}_{i}"),
            layout_seeds,
        )
        for i in range(n_envs)
    ]
    venv = SubprocVecEnv(thunks, start_method="spawn") if vec_env == "subproc" else DummyVecEnv(thunks)
    venv.seed(seed)
    return venv


def has_native_vector_env(env_id: str) -> bool:
    """True for the Gymnasium ids registered with a ``vector_entry_point`` (the MCAWaypoint family)."""
    spec = gym.registry.get(env_id)
    return spec is not None and spec.vector_entry_point is not None


def native_backend() -> str:
    """``"numba"`` when numba can be imported (the faster backend, same results), else ``"numpy"``."""
    return "numba" if importlib.util.find_spec("numba") is not None else "numpy"


def make_native_vec_env(
    env_id: str,
    n_envs: int,
    seed: int,
    seed_set: str = TRAIN_SEED_SET,
    env_kwargs: Mapping[str, Any] | None = None,
    monitor_dir: str | None = None,
):
    """``n_envs`` episodes in the native vector env, as an SB3 VecEnv (episode i seeded ``seed + i``).

    Stack: ``gym.make_vec(env_id, n_envs, vectorization_mode="vector_entry_point",
    autoreset_mode=SAME_STEP, seed_set=..., **env_kwargs)`` -> :class:`GymnasiumVectorAdapter`, which
    keeps the episode statistics (return, length, ``is_success``; to ``monitor_dir``/``<seed_set>_native.monitor.csv``).
    The same layouts are drawn as by the DummyVecEnv of the pymunk env with the same seed.
    The backend is :func:`native_backend`'s (the results do not depend on it).
    """
    from gymnasium.vector import AutoresetMode

    from baselines.rl.sb3_vector import GymnasiumVectorAdapter

    check_training_seed_set(seed_set)
    if not has_native_vector_env(env_id):
        native = sorted(i for i in gym.registry if has_native_vector_env(i))
        raise ConfigError(f"--vec native needs an env with a native vector env {native}, got {env_id!r}")
    kwargs = env_kwargs_for(env_id, seed_set, env_kwargs)
    kwargs["autoreset_mode"] = AutoresetMode.SAME_STEP
    kwargs.setdefault("backend", native_backend())
    vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kwargs)
    filename = None
    if monitor_dir is not None:
        os.makedirs(monitor_dir, exist_ok=True)
        filename = str(Path(monitor_dir) / f"{seed_set}_native")
    venv = GymnasiumVectorAdapter(vec, monitor_file=filename, info_keywords=("is_success",))
    venv.seed(seed)
    return venv


# ---------------------------------------------------------------- formation
def _accepts(fn: Callable[..., Any], name: str) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def make_parallel_env(env_id: str, seed_set: str = TRAIN_SEED_SET, env_kwargs: Mapping[str, Any] | None = None):
    """One PettingZoo parallel env for shared-parameter training: ``parallel_env(seed_set=...,
    observation_format="flat", **env_kwargs)``; ConfigError unless every agent observes a Box.

    Used by the SB3 path (SuperSuit, :func:`make_parallel_vec_env`) and by RLlib
    (``baselines.rl.train_rllib``), so both train on the same observations.
    """
    check_training_seed_set(seed_set)
    factory = parallel_env_factory(env_id)
    kwargs = dict(env_kwargs or {})
    if _accepts(factory, "seed_set"):
        kwargs["seed_set"] = seed_set
    if _accepts(factory, "observation_format"):
        kwargs.setdefault("observation_format", "flat")
    try:
        par_env = factory(**kwargs)
    except TypeError as exc:
        raise ConfigError(f"--env {env_id}: parallel_env(**{sorted(kwargs)}) failed: {exc}") from exc
    space = par_env.observation_space(par_env.possible_agents[0])
    if not isinstance(space, gym.spaces.Box):
        raise ConfigError(f"--env {env_id}: shared-parameter training needs a Box observation per agent, got {space}")
    return par_env


def make_parallel_vec_env(
    env_id: str,
    n_copies: int,
    seed: int,
    seed_set: str = TRAIN_SEED_SET,
    env_kwargs: Mapping[str, Any] | None = None,
    vec_env: str = "dummy",
    layout_seeds: list[int] | None = None,
):
    """Followers of ``n_copies`` formations as one SB3 VecEnv (num_envs = n_copies * followers).

    Stack: ``parallel_env(seed_set=..., observation_format="flat", **env_kwargs)`` ->
    [:class:`ParallelLayoutCycle` when ``layout_seeds`` are given] -> :class:`FinalStepInfos` ->
    ``supersuit.pettingzoo_env_to_vec_env_v1`` -> ``supersuit.concat_vec_envs_v1(...,
    base_class="stable_baselines3")`` -> :class:`SuperSuitAdapter` -> ``VecMonitor``.
    """
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecMonitor

    par_env = make_parallel_env(env_id, seed_set, env_kwargs)
    if layout_seeds:
        par_env = ParallelLayoutCycle(par_env, layout_seeds)
    vec = ss.pettingzoo_env_to_vec_env_v1(FinalStepInfos(par_env))
    num_cpus = min(n_copies, os.cpu_count() or 1) if vec_env == "subproc" else 0
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*render_mode.*")
        vec = ss.concat_vec_envs_v1(vec, n_copies, num_cpus=num_cpus, base_class="stable_baselines3")
        venv = VecMonitor(SuperSuitAdapter(vec), info_keywords=())
    venv.seed(seed)
    return venv


class SuperSuitAdapter(VecEnvWrapper):
    """Fixes four gaps of SuperSuit's SB3 vector wrapper (3.11) for SB3 2.x.

    - ``seed()``: the wrapper forwards it to the Gymnasium ``ConcatVecEnv``, which has none
      (AttributeError when SB3 seeds the env); here the seed is kept and passed to the next reset.
    - truncation: the wrapper merges terminations and truncations into ``dones`` and drops which
      was which; here a truncated episode gets ``info["TimeLimit.truncated"] = True`` so that SB3
      bootstraps the value at a time limit instead of treating it as a terminal state.
    - reset infos: :class:`FinalStepInfos` below SuperSuit keeps them under ``reset_info`` (so
      that the autoreset cannot overwrite the last step's); here they are unpacked into
      ``reset_infos`` and taken out of the step infos.
    - ``get_attr``: the wrapper asks the Gymnasium ``ConcatVecEnv``, which has none; here entry
      i's attribute is read from its formation's parallel env (in-process copies).

    Each goes to the Gymnasium vector env the SuperSuit wrapper holds (``self.venv.venv``).
    """

    def __init__(self, venv) -> None:
        super().__init__(venv)
        self._pending_seed: int | None = None

    def get_attr(self, attr_name: str, indices=None):
        if attr_name == "render_mode":  # SuperSuit's wrapper cannot answer it (SB3 would warn)
            return [getattr(self.venv, "render_mode", None)] * len(self._get_indices(indices))
        copies = getattr(self.venv.venv, "vec_envs", None)  # in-process copies: ask each entry's parallel env
        if copies and all(hasattr(c, "par_env") for c in copies):
            per_copy = self.num_envs // len(copies)
            return [getattr(copies[i // per_copy].par_env, attr_name) for i in self._get_indices(indices)]
        return self.venv.get_attr(attr_name, indices)

    def seed(self, seed: int | None = None):
        self._pending_seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self):
        obs, infos = self.venv.venv.reset(seed=self._pending_seed)
        self._pending_seed = None
        self.venv.reset_infos = self.reset_infos = [info.get("reset_info", info) for info in infos]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, terminations, truncations, infos = self.venv.venv.step_wait()
        terminations = np.asarray(terminations, dtype=bool)
        truncations = np.asarray(truncations, dtype=bool)
        dones = terminations | truncations
        infos = [dict(info) for info in infos]
        for i, info in enumerate(infos):
            if "reset_info" in info:  # an autoreset: its infos are the next episode's reset infos
                self.reset_infos[i] = info.pop("reset_info")
        for i in np.flatnonzero(dones):
            infos[i]["TimeLimit.truncated"] = bool(truncations[i] and not terminations[i])
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos


# --------------------------------------------------------------- normalize
def normalize(venv, settings: Mapping[str, Any] | None, training: bool = True, load_path: str | None = None):
    """Wrap ``venv`` in VecNormalize (``settings`` from the YAML) or load saved statistics onto it.

    An evaluation env (``training=False``) never updates the statistics and returns raw rewards.
    Returns ``venv`` unchanged when ``settings`` is None and nothing is to be loaded.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    if load_path is not None:
        wrapped = VecNormalize.load(load_path, venv)
    elif settings is None:
        return venv
    else:
        wrapped = VecNormalize(venv, **dict(settings))
    wrapped.training = training
    if not training:
        wrapped.norm_reward = False
    return wrapped


def validation_layouts(n: int) -> list[int]:
    """The first ``n`` layout seeds of the validation suite."""
    seeds = suite_seeds(EVAL_SEED_SET)
    return seeds[: max(1, min(n, len(seeds)))]
