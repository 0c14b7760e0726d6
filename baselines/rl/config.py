"""Arguments of the RL baselines and their hyperparameters (one YAML file per algorithm).

The YAML files in ``hyperparams/`` are keyed by environment id, with a ``default:`` block that
every environment starts from; an environment's own block overrides it key by key (dicts such
as ``policy_kwargs`` are merged one key at a time). Values are plain YAML data: numbers, strings,
booleans, lists and dicts. Nothing is evaluated; the few values that must become Python objects
go through explicit tables (:data:`ACTIVATIONS`, :data:`OPTIMIZERS`, :data:`ACTION_NOISES`).

Keys are either constructor arguments of the algorithm (checked against its ``__init__``
signature with :func:`inspect.signature`; ``policy_kwargs`` against the policy class's) or one of
the script's own :data:`META_KEYS`. Any other key raises ValueError naming it.
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import inspect
import math
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
"""Folder of the shipped ``<algo>.yml`` files."""

class ConfigError(ValueError):
    """A configuration mistake (unknown env, algorithm, hyperparameter...): reported as a usage error by the CLI."""


ALGO_NAMES = ("ppo", "sac", "td3")
"""Algorithms the script trains."""


def algo_class(name: str):
    """The stable-baselines3 class of an algorithm name (``ppo``, ``sac``, ``td3``)."""
    if name not in ALGO_NAMES:
        raise ConfigError(f"unknown --algo {name!r}; choose one of {list(ALGO_NAMES)}")
    from stable_baselines3 import PPO, SAC, TD3

    return {"ppo": PPO, "sac": SAC, "td3": TD3}[name]


@dataclass
class TrainArgs:
    """Arguments of ``python -m baselines.rl.train`` (one flag per field, ``--kebab-case``)."""

    env: str = "MCAWaypoint-v0"
    """Environment id: a registered Gymnasium id (the MCAWaypoint variants) or ``formation_v0`` (PettingZoo, shared-parameter PPO)."""
    algo: str = "ppo"
    """Algorithm: ppo, sac or td3 (stable-baselines3), or fast-ppo (large-batch PPO on the native batched env, baselines.rl.fast_ppo)."""
    seed: int = 1
    """Seed of the run (torch, numpy, action space, environments); part of the run name."""
    timesteps: int | None = None
    """Total environment steps of the run (all copies counted; with --resume, the total to reach). Default: the YAML n_timesteps."""
    n_envs: int | None = None
    """Parallel environment copies (for formation_v0: copies of the whole formation). Default: the YAML n_envs."""
    out: str = "runs"
    """Folder under which the run folder is created."""
    run_name: str | None = None
    """Name of the run folder. Default: ENV__ALGO__sSEED."""
    resume: bool = False
    """Continue the run from its last checkpoint (the timestep count goes on); start it when it has none."""
    tensorboard: bool = False
    """Also write TensorBoard logs beside the CSV logs, RUN/logs/segment_K/ (skipped with a warning when tensorboard is not installed)."""
    vec_env: str = "dummy"
    """Vectorization: dummy (one process, the default; best for small n_envs of a cheap env), subproc (one process per copy) or native (the MCAWaypoint ids' batched core, mca_gym.batched; also --vec native)."""
    hyperparams_file: str | None = None
    """A YAML file to read instead of the shipped hyperparams/ALGO.yml."""
    hyperparams: list[str] = field(default_factory=list)
    """Overrides KEY=VALUE applied last, VALUE read as plain YAML (e.g. n_steps=64 policy_kwargs.net_arch=[16])."""
    eval_freq: int = 25_000
    """Environment steps (all copies) between evaluations on the validation seeds; 0 disables evaluation."""
    n_eval_episodes: int = 10
    """Episodes per evaluation: the first N layouts of the validation suite, the same ones every time (formations on formation_v0, all followers in each)."""
    checkpoint_freq: int = 100_000
    """Environment steps (all copies) between checkpoints (model, VecNormalize statistics, replay buffer, state file)."""
    save_replay_buffer: bool = True
    """Save the replay buffer (SAC, TD3) in checkpoints, so that --resume continues exactly (large files)."""
    progress_bar: bool = True
    """Show SB3's progress bar (tqdm + rich)."""
    torch_threads: int = 1
    """torch.set_num_threads; one thread is fastest for these small networks on a shared CPU."""
    lookahead_backend: str = "numpy"
    """The navigation_lookahead extractor's look-ahead: numpy or numba (compiled, the same values to ~1e-12, faster; needs the fast extra). A speed setting of the process, not saved with the model."""
    device: str = "cpu"
    """Torch device (cpu, cuda or auto)."""
    verbose: int = 1
    """SB3 verbosity: 0 silent, 1 log tables."""
    init_from: str | None = None
    """Start the policy from a run folder's model.zip and vecnormalize.pkl (e.g. a DAgger learner: dagger-ppo); see baselines.rl.warm_start."""
    init_log_std: float | None = None
    """With --init-from: set the policy's log_std to this (e.g. -3.0, std 0.05); default: keep the source's."""


def field_help(cls: type) -> dict[str, str]:
    """The attribute docstrings of a dataclass, read from its source (empty when unavailable)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body  # type: ignore[attr-defined]
    helps: dict[str, str] = {}
    for node, nxt in zip(body, body[1:]):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            helps[node.target.id] = " ".join(nxt.value.value.split())
    return helps


# ---------------------------------------------------------------------------- tables
def _activations() -> dict[str, Any]:
    from torch import nn

    return {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU, "gelu": nn.GELU, "silu": nn.SiLU}


def _optimizers() -> dict[str, Any]:
    import torch

    return {"adam": torch.optim.Adam, "adamw": torch.optim.AdamW, "rmsprop": torch.optim.RMSprop}


ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "gelu", "silu")
"""Names allowed for ``policy_kwargs.activation_fn``."""
OPTIMIZERS = ("adam", "adamw", "rmsprop")
"""Names allowed for ``policy_kwargs.optimizer_class``."""
FEATURES_EXTRACTORS = ("waypoint_geometry", "navigation_geometry", "navigation_lookahead")
"""Names allowed for ``policy_kwargs.features_extractor_class`` (see :mod:`baselines.rl.features`)."""
ACTION_NOISES = ("normal", "ornstein_uhlenbeck")
"""Types allowed for ``action_noise: {type: ..., sigma: ...}`` (SAC, TD3)."""

SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
"""Hyperparameters that take a linear schedule ``lin_<start>`` (rl-zoo's convention): the value falls
linearly from <start> at the first step to 0 at the run's total_timesteps."""
LINEAR_PREFIX = "lin_"


def linear_schedule_start(key: str, value: Any, source: str) -> float | None:
    """<start> of a ``lin_<start>`` value of ``key`` (a finite number > 0), None for a plain value;
    ConfigError naming the key for any other string."""
    if not isinstance(value, str):
        return None
    start = None
    if key in SCHEDULE_KEYS and value.startswith(LINEAR_PREFIX):
        try:
            start = float(value[len(LINEAR_PREFIX) :])
        except ValueError:
            pass
    if start is None or not math.isfinite(start) or start <= 0:
        allowed = f"a number or {LINEAR_PREFIX}<start> with start > 0" if key in SCHEDULE_KEYS else "a number"
        raise ConfigError(f"{source}: {key} must be {allowed}, got {value!r}")
    return start


META_KEYS = {
    "n_timesteps": "default total environment steps of the run",
    "n_envs": "default number of parallel environment copies",
    "normalize": "VecNormalize: true/false or a dict of norm_obs, norm_reward, clip_obs, clip_reward, epsilon",
    "env_kwargs": "keyword arguments of the environment (e.g. reward_weights: {...})",
    "approach_shaping": "potential-based shaping of the final approach for training: {weight: W, scale: SIGMA_M} (baselines/rl/shaping.py)",
    "clearance_cost": "training cost per step closer than a margin to the nearest lidar return: {weight: W, margin: M_M} (baselines/rl/shaping.py)",
    "final_leg_progress": "training reward's progress on the last leg: distance (the env's) or best (decrease of the best distance so far; baselines/rl/shaping.py)",
    "train_env_kwargs": "keyword arguments of the training env only, over env_kwargs: the curriculum's final_leg_starts (probability of a final-leg start) and e_dis (m); validation plays the task itself",
    "e_dis_schedule": "training accuracy curriculum: {start: M, end: M, until: FRACTION}, the training env's E_dis lowered linearly over the run (baselines/rl/curriculum.py)",
    "residual": "residual RL: learn a correction of at most {bound: B} added to the analytic reference's action (baselines/rl/residual.py)",
}
"""Keys of the YAML that the script uses itself (not passed to the algorithm)."""

SET_BY_SCRIPT = {
    "env": "the environment is built by the script (--env)",
    "seed": "use --seed",
    "verbose": "use --verbose",
    "tensorboard_log": "use --tensorboard",
    "device": "use --device",
    "_init_setup_model": "internal to stable-baselines3",
}
"""Constructor arguments that the YAML may not set, with what to use instead."""

NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon")
ENV_KWARGS_SET_BY_SCRIPT = {
    "seed_set": "training always uses seed_set='train' and evaluation seed_set='validation'",
    "render_mode": "training does not render",
    "final_leg_starts": "set it under train_env_kwargs, which reach the training env only (validation plays whole layouts)",
    "e_dis": "set it under train_env_kwargs, which reach the training env only (validation plays the task's own E_dis)",
}

TRAIN_ENV_KWARGS = ("final_leg_starts", "e_dis")
"""Keys of the YAML's ``train_env_kwargs``: MCAWaypoint curriculum settings of the training env."""


# ----------------------------------------------------------------------- loading
def parse_value(text: str) -> Any:
    """A plain value from YAML text (no evaluation); '3e-4' (YAML 1.1 reads it as a string) becomes a float."""
    value = yaml.safe_load(text) if text.strip() else None
    return _numbers(value)


def _numbers(value: Any) -> Any:
    """Turn number-like strings (YAML 1.1 needs a dot in floats: '3e-4' is a string) into floats, recursively."""
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            return value
        return number if math.isfinite(number) else value
    if isinstance(value, list):
        return [_numbers(v) for v in value]
    if isinstance(value, dict):
        return {k: _numbers(v) for k, v in value.items()}
    return value


def merge(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``update``; where both values are dicts they are merged recursively."""
    out = copy.deepcopy(dict(base))
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def apply_overrides(params: Mapping[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``KEY=VALUE`` overrides; a dotted KEY (``policy_kwargs.net_arch``) sets a nested value."""
    out = copy.deepcopy(dict(params))
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"hyperparameter override {item!r} is not KEY=VALUE")
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ConfigError(f"hyperparameter override {item!r}: {part!r} is not a dict")
            node = child
        node[parts[-1]] = parse_value(text)
    return out


def _check_features_extractor(pk: Mapping[str, Any], norm: Any, source: str) -> None:
    """ConfigError unless ``policy_kwargs.features_extractor_class`` (if set) is a known name, its
    kwargs are arguments of that class, and observation normalization is off (the extractor scales
    the raw observation). Their values are checked when the policy is built (ValueError naming them)."""
    if "features_extractor_class" not in pk:
        if "features_extractor_kwargs" in pk:
            raise ConfigError(f"{source}: policy_kwargs.features_extractor_kwargs needs policy_kwargs.features_extractor_class")
        return
    name = pk["features_extractor_class"]
    if name not in FEATURES_EXTRACTORS:
        raise ConfigError(f"{source}: policy_kwargs.features_extractor_class must be one of {list(FEATURES_EXTRACTORS)}, got {name!r}")
    fkw = pk.get("features_extractor_kwargs") or {}
    if not isinstance(fkw, dict):
        raise ConfigError(f"{source}: policy_kwargs.features_extractor_kwargs must be a mapping, got {fkw!r}")
    from baselines.rl.features import FEATURES_EXTRACTORS as classes

    allowed = set(inspect.signature(classes[name].__init__).parameters) - {"self", "observation_space"}
    if set(fkw) - allowed:
        raise ConfigError(f"{source}: unknown policy_kwargs.features_extractor_kwargs key(s) {sorted(set(fkw) - allowed)}; allowed: {sorted(allowed)}")
    if (normalize_settings({"normalize": norm}) or {}).get("norm_obs"):
        raise ConfigError(
            f"{source}: policy_kwargs.features_extractor_class {name!r} scales the raw observation; "
            "set normalize: {norm_obs: false} (rewards may still be normalized)"
        )


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None, overrides: list[str] | None = None) -> dict[str, Any]:
    """The hyperparameters of ``algo`` on ``env_id``: ``default:`` < the env's block < overrides, validated."""
    algo_class(algo)  # clear error for an unknown algorithm
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    with open(path, encoding="utf-8") as f:
        table = yaml.safe_load(f) or {}
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: expected a mapping of environment ids, got {type(table).__name__}")
    for block, value in table.items():
        if value is not None and not isinstance(value, dict):
            raise ConfigError(f"{path}: block {block!r} must be a mapping, got {type(value).__name__}")
    params = merge(table.get("default") or {}, table.get(env_id) or {})
    params = apply_overrides(_numbers(params), overrides or [])
    validate_hyperparams(algo, params, source=str(path))
    return params


def _takes_actor_critic(cls: type) -> bool:
    """Whether the algorithm's ``MlpPolicy`` is SB3's ``ActorCriticPolicy`` (PPO, A2C), which the YAML's extra policies subclass."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    return cls.policy_aliases.get("MlpPolicy") is ActorCriticPolicy


def _constructor_keywords(policy_cls: type) -> set[str]:
    """The keywords a policy class takes: its ``__init__``'s, and its bases' for as long as an
    ``__init__`` passes ``**kwargs`` on (a subclass such as ``BoundedStdMlpPolicy``)."""
    names: set[str] = set()
    for klass in policy_cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        parameters = inspect.signature(init).parameters.values()
        names |= {p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    return names


def validate_hyperparams(algo: str, params: Mapping[str, Any], source: str = "hyperparameters") -> None:
    """Raise ValueError on keys that are neither constructor arguments of the algorithm nor META_KEYS."""
    cls = algo_class(algo)
    allowed = set(inspect.signature(cls.__init__).parameters) - {"self"}
    for key in params:
        if key in SET_BY_SCRIPT:
            raise ConfigError(f"{source}: key {key!r} may not be set for {algo}: {SET_BY_SCRIPT[key]}")
    unknown = sorted(set(params) - allowed - set(META_KEYS))
    if unknown:
        raise ConfigError(
            f"{source}: unknown {algo} hyperparameter(s) {unknown}; allowed: "
            f"{sorted(allowed - set(SET_BY_SCRIPT))} (constructor of {cls.__name__}) and {sorted(META_KEYS)}"
        )
    for key in SCHEDULE_KEYS:
        if key in params:
            linear_schedule_start(key, params[key], source)
    from baselines.rl.policies import POLICIES, check_action_std_bounds

    policy = params.get("policy", "MlpPolicy")
    names = sorted(cls.policy_aliases) + (sorted(POLICIES) if _takes_actor_critic(cls) else [])
    if not isinstance(policy, str) or policy not in names:
        raise ConfigError(f"{source}: policy must be one of {names}, got {policy!r}")
    pk = params.get("policy_kwargs") or {}
    if not isinstance(pk, dict):
        raise ConfigError(f"{source}: policy_kwargs must be a mapping, got {pk!r}")
    policy_cls = POLICIES.get(policy) or cls.policy_aliases[policy]
    policy_allowed = _constructor_keywords(policy_cls) - {"self", "observation_space", "action_space", "lr_schedule"}
    bad = sorted(set(pk) - policy_allowed)
    if bad:
        raise ConfigError(f"{source}: unknown policy_kwargs key(s) {bad} for {policy_cls.__name__}; allowed: {sorted(policy_allowed)}")
    if "activation_fn" in pk and pk["activation_fn"] not in ACTIVATIONS:
        raise ConfigError(f"{source}: policy_kwargs.activation_fn must be one of {list(ACTIVATIONS)}, got {pk['activation_fn']!r}")
    if "optimizer_class" in pk and pk["optimizer_class"] not in OPTIMIZERS:
        raise ConfigError(f"{source}: policy_kwargs.optimizer_class must be one of {list(OPTIMIZERS)}, got {pk['optimizer_class']!r}")
    if "action_std_bounds" in pk:
        try:
            check_action_std_bounds(pk["action_std_bounds"])
        except ValueError as exc:
            raise ConfigError(f"{source}: {exc}") from exc
        if params.get("use_sde"):
            raise ConfigError(f"{source}: policy_kwargs.action_std_bounds bounds the plain Gaussian; it cannot be used with use_sde")
    if "net_arch_class" in pk:
        raise ConfigError(f"{source}: policy_kwargs.net_arch_class is not supported (classes cannot be named in the YAML)")
    if "action_noise" in params and params["action_noise"] is not None:
        noise = params["action_noise"]
        if not isinstance(noise, dict) or noise.get("type") not in ACTION_NOISES or set(noise) - {"type", "sigma"}:
            raise ConfigError(f"{source}: action_noise must be null or {{type: {'|'.join(ACTION_NOISES)}, sigma: FLOAT}}, got {noise!r}")
    if "replay_buffer_class" in params:
        raise ConfigError(f"{source}: replay_buffer_class is not supported (classes cannot be named in the YAML)")
    norm = params.get("normalize", False)
    if not isinstance(norm, (bool, dict)):
        raise ConfigError(f"{source}: normalize must be true, false or a mapping, got {norm!r}")
    if isinstance(norm, dict) and set(norm) - set(NORMALIZE_KEYS):
        raise ConfigError(f"{source}: unknown normalize key(s) {sorted(set(norm) - set(NORMALIZE_KEYS))}; allowed: {list(NORMALIZE_KEYS)}")
    _check_features_extractor(pk, norm, source)
    env_kwargs = params.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{source}: env_kwargs must be a mapping, got {env_kwargs!r}")
    for key, why in ENV_KWARGS_SET_BY_SCRIPT.items():
        if key in env_kwargs:
            raise ConfigError(f"{source}: env_kwargs.{key} may not be set: {why}")
    from baselines.rl.curriculum import EDisSchedule
    from baselines.rl.residual import ResidualConfig
    from baselines.rl.shaping import ApproachShapingConfig, ClearanceCostConfig, check_final_leg_progress
    from mca_gym.config import waypoint_env_settings

    train_kwargs = params.get("train_env_kwargs") or {}
    if not isinstance(train_kwargs, dict) or set(train_kwargs) - set(TRAIN_ENV_KWARGS):
        raise ConfigError(f"{source}: train_env_kwargs must be a mapping with keys among {list(TRAIN_ENV_KWARGS)}, got {train_kwargs!r}")
    checks = {  # script key -> (check raising ValueError, prefix of its message)
        "approach_shaping": (ApproachShapingConfig.from_mapping, ""),
        "clearance_cost": (ClearanceCostConfig.from_mapping, ""),
        "final_leg_progress": (check_final_leg_progress, ""),
        "train_env_kwargs": (lambda kw: waypoint_env_settings("cluttered", "train", None, None, None, 0.5, 2, **kw), "train_env_kwargs."),
        "e_dis_schedule": (EDisSchedule.from_mapping, ""),
        "residual": (ResidualConfig.from_mapping, ""),
    }
    for key, (check, prefix) in checks.items():
        if key in params and (params[key] is not None or key == "final_leg_progress"):  # the others may be null
            try:
                check(params[key])
            except ValueError as exc:
                raise ConfigError(f"{source}: {prefix}{exc}") from exc
    if params.get("e_dis_schedule") is not None and "e_dis" in train_kwargs:
        raise ConfigError(f"{source}: set either e_dis_schedule or train_env_kwargs.e_dis, not both")
    for key in ("n_timesteps", "n_envs"):
        if key in params and (isinstance(params[key], bool) or not isinstance(params[key], (int, float)) or params[key] < 1):
            raise ConfigError(f"{source}: {key} must be a positive integer, got {params[key]!r}")


def training_env_kwargs(params: Mapping[str, Any], env_id: str) -> dict[str, Any]:
    """The training env's keyword arguments: ``env_kwargs`` with ``train_env_kwargs`` laid over them
    (and ``e_dis`` at the start of ``e_dis_schedule``).

    The validation env takes ``env_kwargs`` alone. ConfigError when the curriculum is set for an
    env without it (anything but an MCAWaypoint id).
    """
    kwargs = dict(params.get("env_kwargs") or {})
    extra = dict(params.get("train_env_kwargs") or {})
    if params.get("e_dis_schedule") is not None:  # the first rollout already plays the schedule's start
        from baselines.rl.curriculum import EDisSchedule

        extra["e_dis"] = EDisSchedule.from_mapping(params["e_dis_schedule"]).start
    if extra:
        from mca_gym.registration import WAYPOINT_VARIANTS

        if env_id not in WAYPOINT_VARIANTS:
            raise ConfigError(f"train_env_kwargs apply to the MCAWaypoint envs {sorted(WAYPOINT_VARIANTS)}, not to {env_id}")
        kwargs.update(extra)
    return kwargs


def progress_weight(params: dict[str, Any]) -> float:
    """w_p, the progress weight of the training env's reward (``env_kwargs.reward_weights.progress``, else the env's default)."""
    from mca_gym.config import RewardWeights

    weights = (params.get("env_kwargs") or {}).get("reward_weights") or {}
    return float(weights.get("progress", RewardWeights().progress))


def normalize_settings(params: Mapping[str, Any]) -> dict[str, Any] | None:
    """VecNormalize keyword arguments (gamma taken from the algorithm), or None without normalization."""
    norm = params.get("normalize", False)
    if norm is False:
        return None
    settings = {"norm_obs": True, "norm_reward": False}
    if isinstance(norm, dict):
        settings.update(norm)
    settings["gamma"] = float(params.get("gamma", 0.99))
    return settings


def algo_kwargs(params: Mapping[str, Any], action_space) -> dict[str, Any]:
    """Constructor keyword arguments from validated plain hyperparameters (names mapped to classes)."""
    import numpy as np
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    kwargs = {k: copy.deepcopy(v) for k, v in params.items() if k not in META_KEYS}
    from baselines.rl.policies import POLICIES

    if kwargs.get("policy") in POLICIES:
        kwargs["policy"] = POLICIES[kwargs["policy"]]
    pk = kwargs.get("policy_kwargs")
    if pk:
        if "activation_fn" in pk:
            pk["activation_fn"] = _activations()[pk["activation_fn"]]
        if "optimizer_class" in pk:
            pk["optimizer_class"] = _optimizers()[pk["optimizer_class"]]
        if "features_extractor_class" in pk:
            from baselines.rl.features import FEATURES_EXTRACTORS as classes

            pk["features_extractor_class"] = classes[pk["features_extractor_class"]]
    noise = kwargs.get("action_noise")
    if noise is not None:
        n = int(np.prod(action_space.shape))
        sigma = float(noise.get("sigma", 0.1)) * np.ones(n)
        cls = NormalActionNoise if noise["type"] == "normal" else OrnsteinUhlenbeckActionNoise
        kwargs["action_noise"] = cls(mean=np.zeros(n), sigma=sigma)
    for key in ("n_steps", "batch_size", "n_epochs", "buffer_size", "learning_starts", "gradient_steps", "policy_delay"):
        if key in kwargs and isinstance(kwargs[key], float) and kwargs[key].is_integer():
            kwargs[key] = int(kwargs[key])
    for key in SCHEDULE_KEYS:
        start = linear_schedule_start(key, kwargs.get(key), "hyperparameters")
        if start is not None:
            from stable_baselines3.common.utils import LinearSchedule

            kwargs[key] = LinearSchedule(start, 0.0, 1.0)  # progress_remaining 1 -> start, 0 -> 0
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = (int(kwargs["train_freq"][0]), str(kwargs["train_freq"][1]))
    return kwargs


def args_to_dict(args: TrainArgs) -> dict[str, Any]:
    """The arguments as a JSON-ready dict."""
    return dataclasses.asdict(args)
