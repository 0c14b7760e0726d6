"""What a replay must reproduce exactly, and within what tolerance the rest may move.

A replay on another CPU runs other SIMD kernels: numpy and torch pick theirs at import time
from what the processor offers (AVX2, AVX-512, ...), and kernels of different widths round
sums, norms and transcendental functions differently in the last bit. Those bits are not a
different result, so :func:`mca_gym.leaderboard.verify.verify_entry` compares

- **discrete outcomes exactly** (:data:`EXACT_METRICS`: success, collision, episode length
  in steps and seconds, waypoint switches; and ``n`` of an aggregate), so a flipped success
  flag or a shortened episode is always caught;
- **continuous metrics within** ``|a - b| <= ATOL + RTOL * max(|a|, |b|)`` (:func:`close`);
- **trajectory coordinates**, which entries store rounded to
  :data:`~mca_gym.leaderboard.runners.COORD_DECIMALS` decimals, within one step of that
  rounding (:data:`TRAJECTORY_ATOL`): a value that moves by one bit may round the other way.

Why these numbers: every shipped entry, every episode, was replayed under numpy's AVX-512,
AVX2 and baseline (SSE4.2) kernels and torch's AVX-512 and default kernels
(:mod:`mca_gym.leaderboard.numerics`, results in ``docs/numerical-paths.md``). The largest
relative deviation of any continuous metric was of the order of 1e-14 and no discrete outcome
ever changed; RTOL sits orders of magnitude above that spread and orders of magnitude below
both a tampering of a relative 1e-6 and the fourth significant digit a table shows.
"""

from __future__ import annotations

import math
from typing import Any

from mca_gym.leaderboard.runners import COORD_DECIMALS

#: Relative tolerance of continuous metrics and aggregates.
RTOL = 1e-9
#: Absolute tolerance of continuous metrics (their SI unit), for values at or near zero.
ATOL = 1e-12
#: Tolerance of a stored (rounded) trajectory coordinate, m: one step of its rounding.
TRAJECTORY_ATOL = 10.0**-COORD_DECIMALS * (1.0 + 1e-6)

#: Metrics that count or flag something; they must reproduce exactly.
EXACT_METRICS: frozenset[str] = frozenset(
    {"success", "collision", "num_steps", "duration_s", "time_to_complete_s", "num_switches"}
)
#: Fields of an aggregate (:mod:`mca_gym.evaluation.aggregate`) that must reproduce exactly.
EXACT_AGGREGATE_FIELDS: frozenset[str] = frozenset({"n"})


def describe() -> str:
    """The tolerance in one phrase, as the command line prints it."""
    return f"relative {RTOL:g}, absolute {ATOL:g}; discrete outcomes exact"


def relative_deviation(a: Any, b: Any) -> float:
    """``|a - b| / max(|a|, |b|)``: 0.0 when equal, inf when only one is a number."""
    if a is None or b is None:
        return 0.0 if a is None and b is None else math.inf
    if a == b:
        return 0.0
    return abs(float(a) - float(b)) / max(abs(float(a)), abs(float(b)))


def close(a: Any, b: Any, *, exact: bool = False, atol: float = ATOL, rtol: float = RTOL) -> bool:
    """Whether stored value ``a`` and recomputed value ``b`` match.

    ``None`` (an undefined metric) matches only ``None``; values of different JSON types
    (``1`` and ``1.0``, ``true`` and ``1``) never match; ``exact`` asks for equality.
    """
    if a is None or b is None:
        return a is None and b is None
    if type(a) is not type(b):
        return False
    if isinstance(a, bool) or exact or not isinstance(a, float):
        return a == b
    if not (math.isfinite(a) and math.isfinite(b)):
        return a == b or (math.isnan(a) and math.isnan(b))
    return abs(a - b) <= atol + rtol * max(abs(a), abs(b))


def metric_close(name: str, a: Any, b: Any) -> bool:
    """:func:`close` for an episode metric: exactly for :data:`EXACT_METRICS`."""
    return close(a, b, exact=name in EXACT_METRICS)


def aggregate_close(a: Any, b: Any) -> bool:
    """Whether two aggregate records (``{stat: value}``, or None) match."""
    if not isinstance(a, dict) or not isinstance(b, dict):
        return a == b
    if set(a) != set(b):
        return False
    return all(close(a[k], b[k], exact=k in EXACT_AGGREGATE_FIELDS) for k in a)
