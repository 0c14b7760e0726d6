"""Policy specs: the strings that name a policy on the command line and in entries.

Six forms:

``mca``
    The analytic reference of the env (the paper's multi-controller architecture), an alias
    for the import path the env's runner names, e.g. ``baselines.mca_analytic:MCAPolicy``.
``mca-cognitive``
    The cognitive MCA of MCAWaypoint (a global plan followed in a Frenet frame), an alias for
    its factory ``baselines.mca_analytic.cognitive:mca_cognitive``; see :data:`ALIASES`. It is
    not the reference.
``classical:NAME``
    A classical controller of :mod:`baselines.classical` (``dwa``, ``apf``, ``pure_pursuit``,
    ``mpc``, the last with the ``mpc`` extra),
    an alias for its factory, e.g. ``baselines.classical:dwa``; see :data:`CLASSICAL`.
``sb3:ALGO:PATH.zip``
    A stable-baselines3 (or sb3-contrib) checkpoint, loaded with ``ALGO.load(PATH,
    device="cpu")``. On the command line PATH is relative to the current folder; in an entry
    it is relative to the entry's root (:mod:`mca_gym.leaderboard.paths`), under which the
    checkpoint must lie. If a VecNormalize file was saved beside it, its observation
    normalization is applied to every observation before ``predict`` (statistics frozen).
    The file is looked for, in this order, in the checkpoint's folder:
    ``<name>_vecnormalize.pkl`` for ``<name>.zip``; ``<prefix>_vecnormalize_<n>_steps.pkl``
    for a CheckpointCallback file ``<prefix>_<n>_steps.zip``; ``vecnormalize.pkl``.
    The checkpoint's observation space decides the env's ``observation_format`` (a Dict
    space: ``"dict"``, a Box: ``"flat"``).
``residual:ALGO:BOUND:PATH.zip``
    Residual RL on top of the env's analytic reference: the action is
    ``clip(a_mca + BOUND * a_learner, -1, 1)`` (:func:`residual_action`), ``a_mca`` the
    reference's normalized action and ``a_learner`` the deterministic action of the SB3
    checkpoint at PATH (loaded, normalized and stored exactly like ``sb3:``), which was trained
    on that composition (``baselines/rl/residual.py``). BOUND in (0, 2] is the largest correction
    per action component, as a fraction of the normalized range [-1, 1]; the spec carries it, so
    the entry's row says how far the learner may move the reference.
``module:factory``
    An importable callable that takes the env and returns an object with SB3's
    ``predict(obs, state=None, episode_start=None, deterministic=False) -> (action, state)``,
    or a class with a ``from_env(env)`` classmethod. An ``observation_format`` attribute on
    the callable (``"dict"`` or ``"flat"``) picks the observation form; default ``"dict"``.

The factory is called (and a checkpoint's policy wrapped) once per episode, so a policy may
keep per-episode state; a loaded checkpoint is cached per process.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import pickle
import re
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mca_gym.leaderboard.errors import LeaderboardError, PolicyError
from mca_gym.leaderboard.paths import default_root, portable_path, resolve_portable

_IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
_IMPORT_RE = re.compile(rf"^{_IDENT}(\.{_IDENT})*:{_IDENT}(\.{_IDENT})*$")
_SB3_MODULES = ("stable_baselines3", "sb3_contrib")

#: The ``classical:NAME`` specs and the factories they stand for.
CLASSICAL = {name: f"baselines.classical:{name}" for name in ("dwa", "apf", "pure_pursuit", "mpc")}

#: Other named policies (the spec is also the entry's default name) and the factories they stand for.
ALIASES = {"mca-cognitive": "baselines.mca_analytic.cognitive:mca_cognitive"}

#: Policy specs that need an optional extra: spec -> (the extra, the module it installs).
NEEDS_EXTRA = {"classical:mpc": ("mpc", "casadi")}


def missing_extra(runs: list[dict[str, Any]]) -> str | None:
    """Why an entry with these ``runs`` cannot be replayed here (a missing extra), or None."""
    import importlib.util

    for run in runs:
        extra, module = NEEDS_EXTRA.get(run.get("policy"), (None, None))
        if module is not None and importlib.util.find_spec(module) is None:
            return f"{run['policy']} needs {module}: pip install 'mca-gym[{extra}]'"
    return None


@dataclass(frozen=True)
class PolicySpec:
    """A parsed policy spec; ``text`` is the normalized form stored in entries."""

    text: str
    kind: str
    """``"mca"``, ``"sb3"``, ``"residual"`` or ``"factory"``."""
    target: str
    """Import path ``module:attr`` (mca, factory) or the algorithm's class name (sb3, residual)."""
    path: str | None = None
    """Checkpoint path relative to the entry's root, as stored (sb3, residual)."""
    file: str | None = None
    """Absolute checkpoint path where this process found it (sb3, residual); workers on another
    machine (Ray) that lack it resolve ``path`` against their own checkout instead."""
    expert: str | None = None
    """Import path of the reference the residual is added to (residual only)."""
    bound: float | None = None
    """Largest correction per normalized action component (residual only)."""

    @property
    def has_checkpoint(self) -> bool:
        """Whether the policy loads an SB3 checkpoint (sb3 and residual specs)."""
        return self.kind in ("sb3", "residual")

    @property
    def is_reference(self) -> bool:
        """Whether this is the env's analytic reference."""
        return self.kind == "mca"


def parse_spec(text: str, reference: str, root: str | os.PathLike[str] | None = None) -> PolicySpec:
    """Parse and check a policy spec (see the module docstring).

    Args:
        text: the spec as given.
        reference: import path the ``mca`` alias stands for in this env.
        root: the folder a checkpoint path is stored relative to (the entry's root);
            default :func:`~mca_gym.leaderboard.paths.default_root`.

    Raises:
        LeaderboardError: for an unknown form, an unknown algorithm, a missing checkpoint or
            one outside ``root``.
    """
    text = text.strip()
    if text == "mca":
        return PolicySpec("mca", "mca", reference)
    if text in ALIASES:
        return PolicySpec(text, "factory", ALIASES[text])
    if text.startswith("classical:"):
        name = text.partition(":")[2]
        if name not in CLASSICAL:
            raise LeaderboardError(f"unknown classical controller {name!r}; known: {', '.join(CLASSICAL)}")
        return PolicySpec(text, "factory", CLASSICAL[name])
    if text.startswith("sb3:"):
        parts = text.split(":", 2)
        if len(parts) != 3 or not parts[1] or not parts[2]:
            raise LeaderboardError(f"bad policy spec {text!r}: expected sb3:ALGO:PATH.zip")
        algo, stored, path = _checkpoint(parts[1], parts[2], root)
        return PolicySpec(f"sb3:{algo}:{stored}", "sb3", algo, stored, path)
    if text.startswith("residual:"):
        parts = text.split(":", 3)
        if len(parts) != 4 or not all(parts[1:]):
            raise LeaderboardError(f"bad policy spec {text!r}: expected residual:ALGO:BOUND:PATH.zip")
        bound = parse_bound(parts[2])
        algo, stored, path = _checkpoint(parts[1], parts[3], root)
        return PolicySpec(f"residual:{algo}:{bound:g}:{stored}", "residual", algo, stored, path, reference, bound)
    if _IMPORT_RE.match(text):
        return PolicySpec(text, "factory", text)
    raise LeaderboardError(
        f"unknown policy spec {text!r}: expected 'mca', 'mca-cognitive', 'classical:NAME', 'sb3:ALGO:PATH.zip', "
        "'residual:ALGO:BOUND:PATH.zip' or 'module:factory'"
    )


def _checkpoint(algo_name: str, given: str, root: str | os.PathLike[str] | None) -> tuple[str, str, str]:
    """(algorithm class name, stored path, absolute path) of a checkpoint spec's ALGO and PATH."""
    path = Path(given).expanduser()
    if not path.is_file() and path.suffix != ".zip" and path.with_name(path.name + ".zip").is_file():
        path = path.with_name(path.name + ".zip")
    if not path.is_file():
        raise LeaderboardError(f"checkpoint not found: {given}")
    algo = sb3_algorithm(algo_name).__name__
    stored = portable_path(path, default_root() if root is None else root)
    return algo, stored, str(path.resolve())


MAX_RESIDUAL_BOUND = 2.0
"""The largest residual bound: 2 lets the correction reach any action from any reference action."""


def parse_bound(text: str | float) -> float:
    """The residual bound of a spec, a number in (0, :data:`MAX_RESIDUAL_BOUND`]; LeaderboardError otherwise."""
    try:
        bound = float(text)
    except (TypeError, ValueError):
        raise LeaderboardError(f"residual bound must be a number in (0, {MAX_RESIDUAL_BOUND:g}], got {text!r}") from None
    if not (0.0 < bound <= MAX_RESIDUAL_BOUND):  # also rejects nan
        raise LeaderboardError(f"residual bound must be a number in (0, {MAX_RESIDUAL_BOUND:g}], got {text!r}")
    return bound


def residual_action(reference_action: Any, correction: Any, bound: float) -> Any:
    """clip(a_ref + bound * clip(a_learner, -1, 1), -1, 1): the residual policy's normalized action."""
    import numpy as np

    correction = np.clip(np.asarray(correction, dtype=np.float32), -1.0, 1.0)
    return np.clip(np.asarray(reference_action, dtype=np.float32) + np.float32(bound) * correction, -1.0, 1.0)


def sb3_algorithm(name: str) -> type:
    """The SB3 / sb3-contrib algorithm class called ``name`` (case-insensitive)."""
    found = False
    known: list[str] = []
    for module_name in _SB3_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ImportError:
            continue
        found = True
        from stable_baselines3.common.base_class import BaseAlgorithm

        for attr in getattr(module, "__all__", dir(module)):
            obj = getattr(module, attr, None)
            if isinstance(obj, type) and issubclass(obj, BaseAlgorithm):
                known.append(attr)
                if attr.lower() == name.lower():
                    return obj
    if not found:
        raise LeaderboardError("sb3 policy specs need stable-baselines3 (pip install 'mca-gym[rl]')")
    raise LeaderboardError(f"unknown SB3 algorithm {name!r}; known: {', '.join(sorted(known))}")


def import_object(path: str) -> Any:
    """The object named by ``module:attr`` (attr may be dotted)."""
    module_name, _, attr = path.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise LeaderboardError(f"cannot import {module_name!r} for policy {path!r}: {exc}") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise LeaderboardError(f"cannot find {attr!r} in module {module_name!r} for policy {path!r}") from None
    return obj


def file_sha256(path: str | Path) -> str:
    """SHA-256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def vecnormalize_path(checkpoint: Path) -> Path | None:
    """The VecNormalize file saved beside a checkpoint, if any (names in the module docstring)."""
    stem = checkpoint.stem
    candidates = [checkpoint.with_name(f"{stem}_vecnormalize.pkl")]
    m = re.match(r"^(.*)_(\d+)_steps$", stem)
    if m:
        candidates.append(checkpoint.with_name(f"{m.group(1)}_vecnormalize_{m.group(2)}_steps.pkl"))
    candidates.append(checkpoint.with_name("vecnormalize.pkl"))
    return next((c for c in candidates if c.is_file()), None)


class SB3Policy:
    """An SB3 model with frozen VecNormalize observation statistics applied before predict."""

    def __init__(self, model: Any, vecnormalize: Any | None = None) -> None:
        self.model = model
        self.vecnormalize = vecnormalize

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False):
        """SB3's predict on the (normalized) observation."""
        if self.vecnormalize is not None:
            observation = self.vecnormalize.normalize_obs(observation)
        return self.model.predict(observation, state=state, episode_start=episode_start, deterministic=deterministic)


def checkpoint_file(spec: PolicySpec) -> Path:
    """Where to read an sb3 spec's checkpoint: ``spec.file``, else ``spec.path`` under :func:`default_root`."""
    if spec.file is not None and Path(spec.file).is_file():
        return Path(spec.file)
    return resolve_portable(spec.path or "", default_root())


@functools.lru_cache(maxsize=8)
def _load_sb3(algo: str, path: str, checkpoint: Path) -> tuple[Any, Any | None]:
    cls = sb3_algorithm(algo)
    if not checkpoint.is_file():
        raise LeaderboardError(f"checkpoint not found: {path}")
    try:
        model = cls.load(str(checkpoint), device="cpu")
    except Exception as exc:  # a corrupt or foreign zip, a wrong algorithm
        raise LeaderboardError(f"cannot load {path} with {algo}.load: {type(exc).__name__}: {exc}") from None
    vn = None
    vn_path = vecnormalize_path(checkpoint)
    if vn_path is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        try:
            with open(vn_path, "rb") as f:
                vn = pickle.load(f)
        except Exception as exc:
            raise LeaderboardError(f"cannot read {_beside(path, vn_path)}: {type(exc).__name__}: {exc}") from None
        if not isinstance(vn, VecNormalize):
            raise LeaderboardError(f"{_beside(path, vn_path)} is not a pickled VecNormalize")
        vn.training = False
        vn.norm_reward = False
    return model, vn


def _beside(stored: str, other: Path) -> str:
    """The stored form of a file ``other`` that lies beside the checkpoint stored as ``stored``."""
    parent = Path(stored).parent
    return (parent / other.name).as_posix() if parent != Path(".") else other.name


class ResidualPolicy:
    """The reference's action plus a bounded learned correction (:func:`residual_action`)."""

    def __init__(self, reference: Any, learner: SB3Policy, bound: float) -> None:
        self.reference = reference
        self.learner = learner
        self.bound = float(bound)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False):
        """SB3's predict: the reference's action on ``observation`` plus the learner's correction."""
        base, _ = self.reference.predict(observation, deterministic=True)
        correction, _ = self.learner.predict(observation, deterministic=deterministic)
        return residual_action(base, correction, self.bound), state


class PolicySource:
    """Builds the policy of a spec for an env, once per episode (see the module docstring)."""

    def __init__(self, spec: PolicySpec) -> None:
        self.spec = spec
        self._factory: Any = None
        self._model: Any = None
        self._vecnormalize: Any = None
        self._expert: Any = None
        if spec.has_checkpoint:
            self._model, self._vecnormalize = _load_sb3(spec.target, spec.path, checkpoint_file(spec))
            if spec.kind == "residual":
                self._expert = import_object(spec.expert or "")
        else:
            try:
                self._factory = import_object(spec.target)
            except LeaderboardError as exc:
                if spec.is_reference:
                    raise LeaderboardError(f"the analytic reference {spec.target} is not available: {exc}") from None
                raise
            if not callable(getattr(self._factory, "from_env", None)) and not callable(self._factory):
                raise LeaderboardError(f"policy {spec.target!r} is neither callable nor a class with from_env()")

    @property
    def observation_format(self) -> str:
        """``"dict"`` or ``"flat"``: the observation form the policy reads."""
        if self._model is not None:
            from gymnasium import spaces

            return "dict" if isinstance(self._model.observation_space, spaces.Dict) else "flat"
        fmt = getattr(self._factory, "observation_format", "dict")
        if fmt not in ("dict", "flat"):
            raise LeaderboardError(f"policy {self.spec.target!r} has observation_format {fmt!r}; use 'dict' or 'flat'")
        return fmt

    @property
    def model(self) -> Any:
        """The loaded SB3 model of a checkpoint spec; None for other specs."""
        return self._model

    @property
    def model_spaces(self) -> tuple[Any, Any] | None:
        """(observation_space, action_space) a checkpoint was trained with; None otherwise."""
        if self._model is None:
            return None
        return self._model.observation_space, self._model.action_space

    def build(self, env: Any) -> Any:
        """A fresh policy object with ``predict`` for this env."""
        if self._model is not None:
            learner = SB3Policy(self._model, self._vecnormalize)
            if self._expert is None:
                return learner
            return ResidualPolicy(self._make(self._expert, env, self.spec.expert or ""), learner, self.spec.bound or 0.0)
        return self._make(self._factory, env, self.spec.target)

    def _make(self, factory: Any, env: Any, name: str) -> Any:
        """The policy a factory (callable or class with from_env, imported as ``name``) builds for ``env``."""
        maker = factory.from_env if callable(getattr(factory, "from_env", None)) else factory
        try:
            policy = maker(env)
        except LeaderboardError:
            raise
        except Exception as exc:
            raise PolicyError(f"policy factory {name} failed: {type(exc).__name__}: {exc}") from None
        if not callable(getattr(policy, "predict", None)):
            raise PolicyError(f"policy factory {name} returned {type(policy).__name__}, which has no predict()")
        return policy

    def details(self) -> dict[str, Any]:
        """What an entry stores about this run's policy: spec, checkpoint and VecNormalize hashes."""
        out: dict[str, Any] = {"policy": self.spec.text, "import_path": None, "checkpoint": None}
        if self.spec.kind == "residual":
            out["import_path"] = self.spec.expert
        elif self.spec.kind != "sb3":
            out["import_path"] = self.spec.target
        if self.spec.has_checkpoint:
            checkpoint = checkpoint_file(self.spec)
            vn_path = vecnormalize_path(checkpoint)
            out["checkpoint"] = {
                "algorithm": self.spec.target,
                "path": self.spec.path,
                "sha256": file_sha256(checkpoint),
                "vecnormalize": None
                if vn_path is None
                else {"path": _beside(self.spec.path or "", vn_path), "sha256": file_sha256(vn_path)},
            }
        return out


@functools.lru_cache(maxsize=16)
def policy_source(spec: PolicySpec) -> PolicySource:
    """The (per-process cached) :class:`PolicySource` of a spec."""
    return PolicySource(spec)
