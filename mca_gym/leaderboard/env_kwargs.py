"""Env kwargs of an entry: constructor settings played on top of the env id.

``mca-leaderboard evaluate --env-kwargs JSON`` and ``mca-leaderboard sweep`` pass a JSON object
of keyword arguments to the env constructor (``gym.make(env_id, **env_kwargs)``, or the
formation env's ``parallel_env(**env_kwargs)``), e.g. ``{"disturbances": {"lidar_noise_std":
0.05}}`` or ``{"sensors": {"map": false}}``. The entry stores them under ``env_kwargs``; an
entry of the nominal env has no such key, so the shipped entries keep their form. ``verify``
replays with the stored kwargs, so an entry whose kwargs were edited no longer reproduces.

For a registered id the kwargs are laid over the id's own (:func:`merged_with`): an object
updates the registered object key by key, so a sweep of one disturbance on
``MCAWaypointNoisy-v0`` keeps that variant's other disturbances.

Settings are addressed by **paths**: ``sensors.map`` is ``{"sensors": {"map": ...}}``, and a
name without a dot is a disturbance, ``lidar_noise_std`` being
``{"disturbances": {"lidar_noise_std": ...}}``. An entry's default name is the policy's
followed by ``@`` and its settings as ``path=value``, joined by ``+`` in path order
(:func:`label`): ``mca@lidar_noise_std=0.05``, ``mca@sensors.map=false``.
"""

from __future__ import annotations

import copy
import json
import re
from collections.abc import Callable, Mapping
from typing import Any

from mca_gym.leaderboard.errors import LeaderboardError

#: Constructor kwargs the leaderboard sets itself or that would change what an entry means.
RESERVED: dict[str, str] = {
    "observation_format": "the policy decides it",
    "render_mode": "the leaderboard does not render",
    "render_config": "the leaderboard does not render",
    "scenario": "a fixed scenario would ignore the suite's layout seeds",
    "seed_set": "the suite's layout seeds decide the layouts",
    "difficulty": "it is another env: evaluate its own id",
    "max_episode_steps": "each layout's time limit ends its episode",
    "final_leg_starts": "a training curriculum: an entry plays the suite's whole layouts",
    "e_dis": "the task's tolerance: an entry is scored on the layouts' own E_dis",
}
#: Top-level key of the disturbances; a path without a dot is a key under it.
DISTURBANCES = "disturbances"
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MISSING = object()


class EnvKwargsError(LeaderboardError, ValueError):
    """Bad env kwargs or sweep levels: one line naming the flag (and the key) at fault."""


def canonical(value: Any) -> Any:
    """A JSON value with every object's keys sorted (so that equal settings print alike)."""
    if isinstance(value, Mapping):
        return {str(k): canonical(value[k]) for k in sorted(value, key=str)}
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    return value


def parse_env_kwargs(value: str | Mapping[str, Any] | None, flag: str = "--env-kwargs") -> dict[str, Any]:
    """Checked env kwargs from a JSON text or a mapping (``{}`` for None or empty).

    Raises:
        EnvKwargsError: naming ``flag``, for text that is not JSON, JSON that is not an
            object, values that are not plain JSON (NaN, infinities, other types) or a
            key of :data:`RESERVED`.
    """
    if value is None:
        return {}
    if isinstance(value, str):
        try:
            value = json.loads(value, parse_constant=_reject_constant)
        except (json.JSONDecodeError, ValueError) as exc:
            raise EnvKwargsError(f"{flag} must be a JSON object, e.g. '{{\"sensors\": {{\"map\": false}}}}': {exc}") from None
    if not isinstance(value, Mapping):
        raise EnvKwargsError(f"{flag} must be a JSON object of env constructor kwargs, got {type(value).__name__} {value!r}")
    try:
        text = json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise EnvKwargsError(f"{flag} must hold plain JSON values: {exc}") from None
    for key in value:
        if key in RESERVED:
            raise EnvKwargsError(f"{flag} may not set {key!r}: {RESERVED[key]}")
    return canonical(json.loads(text))


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def parse_path(name: str, flag: str) -> tuple[str, ...]:
    """The path of a setting name: ``a.b`` -> ``("a", "b")``, a bare name -> ``("disturbances", name)``."""
    parts = name.split(".")
    if not all(_KEY_RE.match(p) for p in parts):
        raise EnvKwargsError(f"{flag}: bad setting name {name!r}: use a disturbance key (lidar_noise_std) or a path (sensors.map)")
    if len(parts) == 1:
        return (DISTURBANCES, parts[0])
    if parts[0] in RESERVED:
        raise EnvKwargsError(f"{flag} may not set {parts[0]!r}: {RESERVED[parts[0]]}")
    return tuple(parts)


def path_name(path: tuple[str, ...]) -> str:
    """Inverse of :func:`parse_path`: ``("disturbances", "x")`` -> ``x``, others dotted."""
    return path[1] if len(path) == 2 and path[0] == DISTURBANCES else ".".join(path)


def get_path(kwargs: Mapping[str, Any], path: tuple[str, ...]) -> Any:
    """The value at ``path`` in ``kwargs``; a private sentinel (see :func:`has_path`) when absent."""
    node: Any = kwargs
    for key in path:
        if not isinstance(node, Mapping) or key not in node:
            return _MISSING
        node = node[key]
    return node


def has_path(kwargs: Mapping[str, Any], path: tuple[str, ...]) -> bool:
    """Whether ``kwargs`` holds a value at ``path``."""
    return get_path(kwargs, path) is not _MISSING


def with_path(kwargs: Mapping[str, Any], path: tuple[str, ...], value: Any, flag: str) -> dict[str, Any]:
    """A copy of ``kwargs`` with ``value`` at ``path`` (objects created on the way)."""
    out = copy.deepcopy(dict(kwargs))
    node = out
    for key in path[:-1]:
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise EnvKwargsError(f"{flag}: {'.'.join(path)} lies under {key!r}, which the env kwargs set to a non-object")
    node[path[-1]] = value
    return canonical(out)


def without_path(kwargs: Mapping[str, Any], path: tuple[str, ...]) -> dict[str, Any]:
    """A copy of ``kwargs`` without the value at ``path`` (objects left empty are dropped)."""
    out = copy.deepcopy(dict(kwargs))
    trail = [out]
    for key in path[:-1]:
        node = trail[-1].get(key)
        if not isinstance(node, dict):
            return canonical(out)
        trail.append(node)
    trail[-1].pop(path[-1], None)
    for depth in range(len(path) - 1, 0, -1):
        if not trail[depth]:
            trail[depth - 1].pop(path[depth - 1], None)
    return canonical(out)


def leaves(kwargs: Mapping[str, Any], prefix: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], Any]]:
    """(path, value) of every non-object value, in key order."""
    out: list[tuple[tuple[str, ...], Any]] = []
    for key in sorted(kwargs, key=str):
        value = kwargs[key]
        if isinstance(value, Mapping) and value:
            out.extend(leaves(value, (*prefix, str(key))))
        else:
            out.append(((*prefix, str(key)), value))
    return out


def format_value(value: Any) -> str:
    """A setting's value as it appears in a name: JSON (``0.05``, ``true``, ``3``), made file-safe."""
    text = value if isinstance(value, str) else json.dumps(canonical(value), separators=(",", ":"))
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "_"


def label(kwargs: Mapping[str, Any]) -> str:
    """``path=value`` of every setting, joined by ``+``: ``lidar_noise_std=0.05+sensors.map=false``."""
    return "+".join(f"{path_name(p)}={format_value(v)}" for p, v in leaves(kwargs))


def name_with(base: str, kwargs: Mapping[str, Any]) -> str:
    """Entry name of a run with env kwargs: ``<base>@<label>`` (``base`` alone without kwargs)."""
    return f"{base}@{label(kwargs)}" if kwargs else base


def merged_with(registered: Mapping[str, Any], env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``env_kwargs`` laid over an id's registered kwargs: objects are updated key by key.

    So ``{"disturbances": {"lidar_noise_std": 0.1}}`` on an id registered with other
    disturbances changes the lidar noise and keeps the rest. Only the keys ``env_kwargs`` names
    are returned (the registered ones still apply through the id).
    """
    out: dict[str, Any] = {}
    for key, value in env_kwargs.items():
        base = registered.get(key)
        if isinstance(value, Mapping) and isinstance(base, Mapping):
            out[key] = {**copy.deepcopy(dict(base)), **merged_with(base, value)}
        else:
            out[key] = copy.deepcopy(value)
    return out


def make_env(factory: Callable[..., Any], env_id: str, env_kwargs: Mapping[str, Any] | None, **fixed: Any) -> Any:
    """``factory(**fixed, **env_kwargs)``; EnvKwargsError when the env rejects the kwargs.

    A TypeError (an unknown keyword) or ValueError (a bad value) raised while building with
    env kwargs becomes one EnvKwargsError naming them; without kwargs nothing is caught.
    """
    if not env_kwargs:
        return factory(**fixed)
    try:
        return factory(**fixed, **env_kwargs)
    except (TypeError, ValueError) as exc:
        shown = json.dumps(env_kwargs, separators=(", ", ": "))
        raise EnvKwargsError(f"{env_id} rejects the env kwargs {shown}: {exc}") from None
