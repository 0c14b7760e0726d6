"""A bounded memo of a function of observation rows, keyed by each row's bytes.

The features extractors of :mod:`baselines.rl.features` compute columns in numpy that depend on the
observation alone; a learner passes the same observations through them many times (PPO's epochs,
an off-policy learner's replay samples). :class:`RowMemo` keeps each row's result in one float32
table, so a batch of known rows costs one dict lookup per row and one gather, and it forgets the
oldest rows first once it holds ``limit`` of them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class RowMemo:
    """Results of a row-wise function, by row bytes, oldest first out (a ring of table slots)."""

    def __init__(self) -> None:
        self._slots: dict[bytes, int] = {}
        self._keys: list[bytes] = []
        """The key held by each used slot."""
        self._table = np.empty((0, 0), dtype=np.float32)
        self._next = 0
        """The slot the next row replaces once the memo is full (the oldest)."""
        self._limit = 0
        """The limit the slots are laid out for."""

    def __len__(self) -> int:
        return len(self._slots)

    def clear(self) -> None:
        """Forget every row (the table's memory is kept for reuse)."""
        self._slots.clear()
        self._keys.clear()
        self._next = 0

    def __call__(self, rows: np.ndarray, compute: Callable[[np.ndarray], np.ndarray], limit: int) -> np.ndarray:
        """``compute(rows)`` as float32 (batch, n), calling it only on the rows not kept; then keeps those,
        dropping the oldest past ``limit`` (>= 1) rows; the new rows of a batch count as kept in the order of
        their first appearance. ``compute`` maps (m, ...) rows to (m, n) values, n fixed until :meth:`clear`.

        Raises:
            ValueError: if ``compute`` gives another number of columns than the kept rows have.
        """
        keys = [row.tobytes() for row in rows]
        slots = np.fromiter((self._slots.get(key, -1) for key in keys), dtype=np.int64, count=len(keys))
        known = slots >= 0
        new: dict[bytes, int] = {}  # first index of each unknown key (a batch may repeat a row)
        for i in np.flatnonzero(~known):
            new.setdefault(keys[i], int(i))
        values = np.asarray(compute(rows[list(new.values())]), dtype=np.float32) if new else None
        if values is not None and self._slots and values.shape[1] != self._table.shape[1]:
            raise ValueError(f"compute gave {values.shape[1]} columns where the memo holds {self._table.shape[1]}")
        n_cols = values.shape[1] if values is not None else self._table.shape[1]
        out = np.empty((len(keys), n_cols), dtype=np.float32)
        if known.any():
            out[known] = self._table[slots[known]]
        if values is not None:
            where = {key: j for j, key in enumerate(new)}
            out[~known] = values[[where[keys[i]] for i in np.flatnonzero(~known)]]
            self._keep(list(new), values, int(limit))
        return out

    def _keep(self, keys: list[bytes], values: np.ndarray, limit: int) -> None:
        if self._table.shape[1] != values.shape[1]:  # the first rows (or the first since clear)
            self._table = np.empty((0, values.shape[1]), dtype=np.float32)
        if limit != self._limit:
            self._reorder(limit)
        for key, value in zip(keys[-limit:], values[-limit:]):
            if len(self._keys) < limit:
                slot = len(self._keys)
                if slot >= len(self._table):
                    grown = np.empty((min(limit, max(2 * len(self._table), 1024)), values.shape[1]), dtype=np.float32)
                    grown[: len(self._table)] = self._table
                    self._table = grown
                self._keys.append(key)
            else:
                slot = self._next
                del self._slots[self._keys[slot]]
                self._keys[slot] = key
                self._next = (slot + 1) % limit
            self._slots[key] = slot
            self._table[slot] = value

    def _reorder(self, limit: int) -> None:
        """Lay the rows out oldest first in slots 0.., keeping the newest ``limit`` (a new limit)."""
        order = [*range(self._next, len(self._keys)), *range(self._next)][-limit:]
        self._table = self._table[order]
        self._keys = [self._keys[slot] for slot in order]
        self._slots = {key: slot for slot, key in enumerate(self._keys)}
        self._next, self._limit = 0, limit
