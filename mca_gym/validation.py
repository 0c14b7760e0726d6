"""Field checks shared by the configuration dataclasses (``__post_init__``)."""

from __future__ import annotations

import math
from collections.abc import Iterable


def require_positive(owner: str, obj: object, names: Iterable[str]) -> None:
    """Raise ValueError naming ``owner.name`` for the first field that is not positive and finite."""
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{owner}.{name} must be positive and finite, got {value!r}")


def require_non_negative(owner: str, obj: object, names: Iterable[str]) -> None:
    """Raise ValueError naming ``owner.name`` for the first field that is not finite and >= 0."""
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{owner}.{name} must be finite and >= 0, got {value!r}")
