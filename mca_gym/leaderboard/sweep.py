"""Sweeps: one leaderboard entry per level of one env setting (a disturbance by default).

``mca-leaderboard sweep --env MCAWaypoint-v0 --policy mca --disturbance lidar_noise_std=0,0.05,0.1
--suite validation`` plays the suite once per level and writes one entry per level, each an
ordinary entry (same schema, same ``verify``) with the level's ``env_kwargs``
(:mod:`mca_gym.leaderboard.env_kwargs`) and a ``sweep`` record ``{"name", "value"}``. Entry
``<name>@<setting>=<value>`` goes to ``<out>/<env id>/``, beside the nominal entries, e.g.
``leaderboards/MCAWaypoint-v0/mca@lidar_noise_std=0.05.json``; ``render`` keeps entries with
env kwargs out of the main tables and draws each sweep against its level.

Every level is checked (its entry's destination, the env built with its kwargs and one step
of the policy) before any episode is played, so a bad name or value stops the sweep at once.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mca_gym.leaderboard.env_kwargs import (
    EnvKwargsError,
    format_value,
    name_with,
    parse_env_kwargs,
    parse_path,
    path_name,
    with_path,
)

FLAG = "--disturbance"


@dataclass(frozen=True)
class SweepSpec:
    """A parsed ``--disturbance NAME=v1,v2,...``."""

    name: str
    """The setting's name as given: a disturbance key, or a dotted path (``sensors.max_range``)."""
    path: tuple[str, ...]
    """Where it lies in the env kwargs (:func:`~mca_gym.leaderboard.env_kwargs.parse_path`)."""
    values: tuple[Any, ...]
    """The levels, JSON numbers or booleans, in the order given."""


def parse_disturbance(text: str) -> SweepSpec:
    """``NAME=v1,v2,...`` as a :class:`SweepSpec`.

    Raises:
        EnvKwargsError: naming ``--disturbance``, for a missing ``=``, a bad name, an empty,
            non-numeric or repeated level.
    """
    if not isinstance(text, str) or "=" not in text:
        raise EnvKwargsError(f"{FLAG} must be NAME=v1,v2,... (e.g. lidar_noise_std=0,0.05,0.1), got {text!r}")
    name, _, levels = text.partition("=")
    name = name.strip()
    path = parse_path(name, FLAG)
    values: list[Any] = []
    for item in levels.split(","):
        item = item.strip()
        try:
            value = json.loads(item)
        except json.JSONDecodeError:
            value = None
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise EnvKwargsError(f"{FLAG} {name}: level {item!r} is not a number or true/false (levels are comma separated)")
        if any(type(v) is type(value) and v == value for v in values):
            raise EnvKwargsError(f"{FLAG} {name}: level {item!r} is given twice")
        values.append(value)
    return SweepSpec(name=path_name(path), path=path, values=tuple(values))


def sweep_levels(spec: SweepSpec, base: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """The env kwargs of each level: ``base`` with the level's value at the sweep's path."""
    base = parse_env_kwargs(base, "--env-kwargs")
    return [with_path(base, spec.path, value, FLAG) for value in spec.values]


def sweep_record(spec: SweepSpec, value: Any) -> dict[str, Any]:
    """The ``sweep`` field of a level's entry."""
    return {"name": spec.name, "value": value}


def run_sweep(
    env_id: str,
    policies: str | Sequence[str],
    disturbance: str | SweepSpec,
    *,
    suite: str,
    episodes: int | None = None,
    workers: int | None = None,
    out: str | os.PathLike[str],
    name: str | None = None,
    env_kwargs: str | Mapping[str, Any] | None = None,
    progress: bool = True,
    backend: str = "process",
    ray_address: str | None = None,
    force: bool = False,
) -> list[tuple[Path, dict[str, Any]]]:
    """Evaluate the policy at every level of a sweep; one entry per level, in level order.

    Args:
        env_id, policies, suite, episodes, workers, out, progress, backend, ray_address,
            force: as for :func:`mca_gym.leaderboard.evaluation.evaluate`.
        disturbance: ``NAME=v1,v2,...`` (:func:`parse_disturbance`) or its parsed form.
        name: the entries' base name (default: the policy's); each level's entry is
            ``<name>@<settings>`` (:func:`mca_gym.leaderboard.env_kwargs.name_with`).
        env_kwargs: settings common to every level (the swept one is set on top).

    Returns:
        (path, entry) of each level.

    Raises:
        LeaderboardError: for anything :func:`evaluate` rejects, and (EnvKwargsError, naming
            ``--disturbance NAME=VALUE``) a level the env does not accept; all found before
            the first episode is played.
    """
    from mca_gym.leaderboard.evaluation import check_level, evaluate

    spec = disturbance if isinstance(disturbance, SweepSpec) else parse_disturbance(disturbance)
    levels = sweep_levels(spec, env_kwargs)
    names = [None if name is None else name_with(name, kwargs) for kwargs in levels]
    for value, kwargs, level_name in zip(spec.values, levels, names):
        flag = f"{FLAG} {spec.name}={format_value(value)}"
        check_level(
            env_id, policies, kwargs, suite=suite, episodes=episodes, out=out, name=level_name, force=force, flag=flag
        )
    results = []
    for value, kwargs, level_name in zip(spec.values, levels, names):
        results.append(
            evaluate(
                env_id, policies, suite=suite, episodes=episodes, workers=workers, out=out, name=level_name,
                progress=progress, backend=backend, ray_address=ray_address, force=force,
                env_kwargs=kwargs, sweep=sweep_record(spec, value),
            )
        )
    return results
