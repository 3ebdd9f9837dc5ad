"""A robot's cost matrix kept as its own row 0 plus a task block shared by every robot of its graph shape.

At fleet size the dense (M+1)² float64 matrix per robot was the simulator's memory: robots on one map at
one speed differ only in row 0 (where their routes start), so N robots held N copies of the same
task-to-task block (16·N·(2N+1)² bytes with two copies: ≈ 60 GiB at 1,000 robots). A `SharedBlockMatrix`
holds the robot's row 0 (M+1 floats) and a reference to its group's rows 1..M (one read-only (M, M+1)
float64 array, column 0 and the diagonal zero as in a dense matrix); the block stays float64 because the
costs are float64 everywhere else (a modified matrix's row 0 carries a fractional remaining cost) and one
block per shape is small (32 MB at 2,000 tasks), so nothing is rounded and every entry reads exactly as the
dense matrix's would.

It answers the indexing the solvers use (``m[0, k]``, ``m[j, k]``, ``m[1:, 1:]``, ``m[np.ix_(a, b)]``,
paired index arrays, ``m[:, k]``) without building the dense matrix; ``np.asarray(m)`` builds it (only
small or seldom paths do). `select` takes the same rows and columns of many matrices, one sub-block per
shared block.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


class SharedBlockMatrix:
    """An (M+1)x(M+1) float64 cost matrix: ``row0`` of its own and rows 1..M in the shared ``rows``."""

    __slots__ = ("row0", "rows", "metric")
    ndim = 2
    dtype = np.dtype(np.float64)

    def __init__(self, row0: np.ndarray, rows: np.ndarray, metric: bool = False) -> None:
        row0 = np.asarray(row0, dtype=np.float64)
        if row0.ndim != 1 or rows.ndim != 2 or rows.shape != (len(row0) - 1, len(row0)):
            raise ValueError(f"a shared block needs a row 0 of M+1 entries and M rows of M+1, got "
                             f"{row0.shape} and {rows.shape}")
        row0.setflags(write=False)
        self.row0 = row0
        self.rows = rows
        # Built from one graph's shortest-path times (costs.py): the triangle inequality holds, so the
        # cheapest chain of entries is the direct entry (chain_costs reads it off instead of relaxing).
        self.metric = metric

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.row0), len(self.row0))

    @property
    def nbytes(self) -> int:
        """Bytes of this robot's own data (the shared rows are counted once, by whoever holds them)."""
        return self.row0.nbytes

    def __len__(self) -> int:
        return len(self.row0)

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        dense = np.vstack([self.row0[None, :], self.rows])
        return dense if dtype is None else dense.astype(dtype, copy=False)

    def copy(self) -> np.ndarray:
        """A dense, writable copy (as ``ndarray.copy`` gives)."""
        return np.asarray(self)

    def tolist(self) -> list:
        return [self.row0.tolist()] + self.rows.tolist()

    def __getitem__(self, key):
        if _has_mask(key):
            return np.asarray(self)[key]
        if type(key) is tuple and len(key) == 2:
            r, c = key
            if isinstance(r, (int, np.integer)):
                r = int(r)
                return self.row0[c] if r == 0 else self.rows[r - 1 if r > 0 else r, c]
            if isinstance(r, slice):
                start, stop, step = r.indices(len(self.row0))
                if start >= 1 and step > 0:
                    return self.rows[start - 1:max(start - 1, stop - 1):step, c]
                if start == 0 and step == 1:
                    taken = self.rows[:max(0, stop - 1), c]
                    return np.concatenate([np.asarray(self.row0[c])[None], taken], axis=0)
                return np.asarray(self)[key]
            rows = np.asarray(r, dtype=np.intp)
            if isinstance(c, slice):
                return self._pairs(rows[..., None], np.arange(len(self.row0))[c])
            return self._pairs(rows, np.asarray(c, dtype=np.intp))
        if isinstance(key, (int, np.integer)):
            key = int(key)
            return self.row0 if key == 0 else self.rows[key - 1 if key > 0 else key]
        if isinstance(key, slice):
            return self[key, :]
        rows = np.asarray(key, dtype=np.intp)
        return self._pairs(rows[..., None], np.arange(len(self.row0)))

    def _pairs(self, r: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Entries [r, c] for index arrays that broadcast together (numpy's advanced indexing)."""
        size = len(self.row0)
        r = np.where(r < 0, r + size, r)
        c = np.where(c < 0, c + size, c)
        if r.size and (r.min() < 0 or r.max() >= size):
            raise IndexError(f"row index out of range for a {size}x{size} matrix")
        out = self.rows[np.maximum(r - 1, 0), c]
        first = np.broadcast_to(r == 0, out.shape)
        if first.any():
            out = np.where(first, self.row0[np.broadcast_to(c, out.shape)], out)
        return out

    def take(self, index: Sequence[int], rows: np.ndarray | None = None) -> SharedBlockMatrix:
        """The matrix of rows and columns ``index`` (index[0] must be 0: the route start stays first);
        ``rows``, when given, the shared rows already taken for a robot of the same block."""
        index = np.asarray(index, dtype=np.intp)
        if rows is None:
            rows = self.rows[np.ix_(index[1:] - 1, index)]
            rows.setflags(write=False)
        return SharedBlockMatrix(self.row0[index], rows, self.metric)


def _has_mask(key) -> bool:
    """A boolean index (numpy masks): answered from the dense matrix."""
    parts = key if type(key) is tuple else (key,)
    return any(isinstance(p, np.ndarray) and p.dtype == bool for p in parts)


def select(matrices: Sequence, index: Sequence[int]) -> list:
    """``m[np.ix_(index, index)]`` of every matrix, with shared blocks taken once per block."""
    index = list(index)
    taken: dict[int, np.ndarray] = {}
    out = []
    for m in matrices:
        if isinstance(m, SharedBlockMatrix):
            rows = taken.get(id(m.rows))
            sub = m.take(index, rows)
            taken.setdefault(id(m.rows), sub.rows)
            out.append(sub)
        else:
            out.append(np.asarray(m)[np.ix_(index, index)])
    return out


def distinct_parts(matrices: Sequence) -> list[np.ndarray]:
    """Arrays whose entries together are every matrix's entries: a dense matrix whole, a shared one as its
    row 0 plus its block once (for checks over all entries: finiteness, signs, integrality)."""
    parts: list[np.ndarray] = []
    seen: set[int] = set()
    for m in matrices:
        if isinstance(m, SharedBlockMatrix):
            parts.append(m.row0)
            if id(m.rows) not in seen:
                seen.add(id(m.rows))
                parts.append(m.rows)
        else:
            parts.append(m)
    return parts


def same_block(a, b) -> bool:
    """Both matrices hold the very same shared rows (then their task blocks are equal without looking)."""
    return isinstance(a, SharedBlockMatrix) and isinstance(b, SharedBlockMatrix) and a.rows is b.rows


def as_costs(matrix):
    """A shared matrix as it is, anything else as a float64 array."""
    return matrix if isinstance(matrix, SharedBlockMatrix) else np.asarray(matrix, dtype=float)
