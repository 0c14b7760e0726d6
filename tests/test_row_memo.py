"""baselines.rl.row_memo.RowMemo against a first-in-first-out reference written with an OrderedDict:
the same values, the same rows computed, the same rows kept, over random batches with repeats and
a changing limit."""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import pytest

from baselines.rl.row_memo import RowMemo


def _f(rows: np.ndarray) -> np.ndarray:
    """A row-wise function with two float32-exact columns."""
    return np.stack((rows.sum(axis=1), rows[:, 0] * 2.0), axis=1)


class _Reference:
    def __init__(self) -> None:
        self.kept: OrderedDict[bytes, None] = OrderedDict()

    def __call__(self, rows: np.ndarray, limit: int) -> np.ndarray:
        new = [key for key in dict.fromkeys(row.tobytes() for row in rows) if key not in self.kept]
        for key in new:  # first appearance order
            self.kept[key] = None
        while len(self.kept) > limit:
            self.kept.popitem(last=False)
        return _f(rows).astype(np.float32)


def test_a_first_batch_is_computed_once_and_kept():
    memo, calls = RowMemo(), []
    rows = np.arange(12, dtype=np.float32).reshape(4, 3)
    out = memo(rows, lambda r: calls.append(len(r)) or _f(r), limit=10)
    np.testing.assert_array_equal(out, _f(rows))
    assert out.dtype == np.float32 and calls == [4] and len(memo) == 4
    np.testing.assert_array_equal(memo(rows[::-1], lambda r: calls.append(len(r)) or _f(r), limit=10), _f(rows[::-1]))
    assert calls == [4]  # all known
    memo.clear()
    assert not memo


@pytest.mark.parametrize("seed", range(4))
def test_random_batches_match_the_fifo_reference(seed):
    rng = np.random.default_rng(seed)
    pool = rng.integers(0, 50, size=(40, 3)).astype(np.float32)  # 40 distinct-ish rows, drawn with repeats
    memo, ref = RowMemo(), _Reference()
    limit = 16
    for step in range(60):
        if step % 20 == 19:
            limit = int(rng.integers(3, 30))  # a new limit, lower or higher
        rows = pool[rng.integers(0, len(pool), size=int(rng.integers(1, 25)))]
        calls = []
        out = memo(rows, lambda r: calls.append(r.copy()) or _f(r), limit)
        want = ref(rows, limit)
        np.testing.assert_array_equal(out, want)
        computed = np.concatenate(calls) if calls else np.empty((0, 3), np.float32)
        assert len({r.tobytes() for r in computed}) == len(computed)  # a repeated row is computed once
        assert len(memo) == len(ref.kept) <= limit
        assert set(memo._slots) == set(ref.kept)  # the same rows kept: the oldest went first


def test_a_batch_larger_than_the_limit_keeps_its_newest_rows():
    memo = RowMemo()
    rows = np.arange(30, dtype=np.float32).reshape(10, 3)
    np.testing.assert_array_equal(memo(rows, _f, limit=4), _f(rows))
    assert set(memo._slots) == {row.tobytes() for row in rows[-4:]}


def test_another_width_is_a_value_error_until_cleared():
    memo = RowMemo()
    rows = np.arange(6, dtype=np.float32).reshape(2, 3)
    memo(rows, _f, limit=5)
    with pytest.raises(ValueError, match="compute gave 5 columns where the memo holds 2"):
        memo(rows + 1, lambda r: np.zeros((len(r), 5)), limit=5)
    assert len(memo) == 2  # nothing changed
    memo.clear()
    assert memo(rows, lambda r: np.zeros((len(r), 5)), limit=5).shape == (2, 5)
