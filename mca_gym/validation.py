"""Field checks shared by the configuration dataclasses, the scenario schemas and both environments.

Every check raises ValueError naming the field (``where``) and nothing else: a value of the
wrong type (a string, None, a bool where a number is meant), a non-finite number, an integer too
large for a float, or a number outside its documented range all give the same one-line error.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any


def _shown(value: Any) -> str:
    """``repr(value)``, shortened: a 400-digit integer would swamp the message."""
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:40]}...({len(text)} characters)"


def check_number(
    value: Any, where: str, low: float = -math.inf, high: float = math.inf, *, low_open: bool = False
) -> float:
    """``value`` as a finite float in [low, high] (or (low, high] with ``low_open``); else ValueError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{where} must be a number, got {_shown(value)}")
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if not math.isfinite(out):
        raise ValueError(f"{where} must be finite, got {_shown(value)}")
    if out < low or (low_open and out == low) or out > high:
        raise ValueError(f"{where} must be {_interval(low, high, low_open)}, got {_shown(value)}")
    return out


def _interval(low: float, high: float, low_open: bool) -> str:
    if high == math.inf:
        return f"{'>' if low_open else '>='} {low:g}" if low else ("positive" if low_open else ">= 0")
    return f"in {'(' if low_open else '['}{low:g}, {high:g}]"


def check_integer(value: Any, where: str, low: int, high: int) -> int:
    """``value`` as an int in [low, high] (a Python or numpy integer, not a float or a bool); else ValueError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{where} must be an integer, got {_shown(value)}")
    out = int(value)
    if not low <= out <= high:
        raise ValueError(f"{where} must be an integer in [{low}, {high}], got {_shown(value)}")
    return out


def check_keys(data: Mapping[Any, Any], where: str, allowed: Iterable[str]) -> None:
    """Raise ValueError if a key of ``data`` is not a string or not one of ``allowed``."""
    allowed = sorted(allowed)
    for key in data:
        if not isinstance(key, str):
            raise ValueError(f"{where} keys must be strings, got {_shown(key)}")
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ValueError(f"unknown {where} key(s) {unknown}; allowed: {allowed}")


def require_positive(owner: str, obj: object, names: Iterable[str]) -> None:
    """Raise ValueError naming ``owner.name`` for the first field that is not a positive finite number."""
    for name in names:
        check_number(getattr(obj, name), f"{owner}.{name}", 0.0, low_open=True)


def require_non_negative(owner: str, obj: object, names: Iterable[str]) -> None:
    """Raise ValueError naming ``owner.name`` for the first field that is not a finite number >= 0."""
    for name in names:
        check_number(getattr(obj, name), f"{owner}.{name}", 0.0)


SAFETY_MARGIN_BOUND = 100.0
"""Largest ``safety_margin`` of an environment, in m (clearances are reported up to 100 m,
:data:`mca_gym.simulator.world.CLEARANCE_CAP`)."""
MAX_SUBSTEPS = 100
"""Most physics substeps per control period (``n_substeps``)."""


def check_env_numbers(safety_margin: Any, n_substeps: Any) -> tuple[float, int]:
    """The environments' ``safety_margin`` (m, in [0, 100]) and ``n_substeps`` (in [1, 100]), checked alike by both."""
    return (
        check_number(safety_margin, "safety_margin", 0.0, SAFETY_MARGIN_BOUND),
        check_integer(n_substeps, "n_substeps", 1, MAX_SUBSTEPS),
    )


def check_reset_options(options: Any, allowed: Iterable[str], ignored: Iterable[str] = ()) -> dict[str, Any]:
    """``reset(options=...)`` of either environment as a dict, checked.

    ``options`` must be None or a dict with string keys among ``allowed`` (keys in ``ignored``
    are dropped); ``scenario`` and ``layout_seed`` exclude each other, and ``layout_seed`` must
    be a non-negative integer. Anything else raises ValueError.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict, got {type(options).__name__}")
    ignored = set(ignored)
    out = {k: v for k, v in options.items() if k not in ignored}
    check_keys(out, "reset option", allowed)
    if "scenario" in out and "layout_seed" in out:
        raise ValueError("reset options scenario and layout_seed exclude each other")
    if "layout_seed" in out:
        seed = out["layout_seed"]
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ValueError(f"reset option layout_seed must be a non-negative integer, got {_shown(seed)}")
        out["layout_seed"] = int(seed)
    return out
