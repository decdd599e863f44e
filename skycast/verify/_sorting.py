"""Kernels of the exact value tables and ranks (internal to skycast.verify).

A value table is the sorted distinct values of a segment with their counts; a fractional rank
is a look-up of each sample's value in a merged table. Two exact ways to do both:

- **decimal codes** (the fast path): when every value of a segment is ``k / 10**d`` for
  integers ``k`` (``d`` in 0..3, what loggers and stored products hold: 1, 0.1, 0.01 W m-2
  steps), checked for every sample by converting back (``float(k / 10**d) == value`` in the
  samples' own dtype), the integer code ``k`` identifies the value one to one, so counts are a
  ``bincount`` and look-ups index a table by ``k``. Nothing is rounded: a segment that fails
  the check takes the sorting path;
- **sorting**: float32 samples sort together with their positions as one uint64 key (the
  order-preserving bits of the value in the high word, the position in the low word), which
  numpy sorts with its vectorised kernels; float64 samples use a stable ``argsort``. Only the
  distinct values of a segment are searched in the merged table.
"""

from __future__ import annotations

import numpy as np

from skycast.errors import BadInputError

__all__ = ["value_counts", "merge_counts", "ranks_in", "decimal_codes"]

_HI = np.uint32(0x80000000)
_MAX_CODE_RANGE = 4_000_000  # look-up tables above this many codes take the sorting path
_MISSING = np.inf


def decimal_codes(x: np.ndarray, d: int | None = None):
    """``(k, kmin, kmax, d)`` with ``x == k / 10**d`` exactly for every sample, or None.

    ``d`` given: only that number of decimals is tried. Codes span at most
    ``_MAX_CODE_RANGE`` values.
    """
    if x.size == 0 or x.dtype.kind != "f":
        return None
    tries = (d,) if d is not None else (0, 1, 2, 3)
    for dd in tries:
        scale = 10.0 ** dd
        probe = x[:: max(1, x.size // 64)]
        kp = np.rint(probe.astype("float64") * scale)
        if not ((kp / scale).astype(x.dtype) == probe).all():
            continue
        k = np.rint(x.astype("float64") * scale)
        if not ((k / scale).astype(x.dtype) == x).all():
            continue
        kmin, kmax = float(k.min()), float(k.max())
        if kmax - kmin >= _MAX_CODE_RANGE or abs(kmin) > 2**52 or abs(kmax) > 2**52:
            return None
        return k.astype("int64"), int(kmin), int(kmax), dd
    return None


def value_counts(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted distinct values of finite ``x`` (shape (n,)) and their counts (int64)."""
    x = x + x.dtype.type(0)  # -0.0 + 0.0 is +0.0: one zero
    codes = decimal_codes(x)
    if codes is not None:
        k, kmin, _, dd = codes
        c = np.bincount(k - kmin)
        nz = np.flatnonzero(c)
        return ((nz + kmin) / 10.0 ** dd).astype(x.dtype), c[nz].astype("int64")
    s = np.sort(x)
    if s.size == 0:
        return s, np.zeros(0, "int64")
    first = np.empty(s.size, bool)
    first[0] = True
    np.not_equal(s[1:], s[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    return s[starts], np.diff(np.append(starts, s.size)).astype("int64")


def merge_counts(values: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted distinct values of ``values`` with the sums of their ``counts``."""
    if values.size == 0:
        return values, counts.astype("int64")
    s, order = _sorted_with_order(values)
    first = np.empty(s.size, bool)
    first[0] = True
    np.not_equal(s[1:], s[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    return s[starts], np.add.reduceat(counts[order].astype("int64"), starts)


def _sorted_with_order(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x sorted, order)`` with ``x[order]`` sorted (ties in any order)."""
    x = x + x.dtype.type(0)
    if x.dtype == np.float32 and x.size < 2**32:
        b = x.view(np.uint32)
        key = np.where(b & _HI, ~b, b | _HI).astype(np.uint64) << np.uint64(32)
        key |= np.arange(x.size, dtype=np.uint64)
        key.sort()
        order = (key & np.uint64(0xFFFFFFFF)).astype(np.intp)
    else:
        order = np.argsort(x, kind="stable")
    return x[order], order


class CodeTable:
    """A merged table as a look-up by decimal code (built once per table, reused)."""

    def __init__(self, values: np.ndarray, table: np.ndarray):
        self.values = values
        self.table = table
        self.lut = None
        codes = decimal_codes(values) if values.size else None
        if codes is not None and codes[2] - codes[1] <= max(65536, 8 * values.size):
            k, self.kmin, kmax, self.d = codes  # (a sparse code range takes the sort path)
            self.lut = np.full(kmax - self.kmin + 1, _MISSING)
            self.lut[k - self.kmin] = table

    def lookup(self, x: np.ndarray, where: str) -> np.ndarray | None:
        """``table`` at each sample, or None when ``x`` is not on this table's codes."""
        if self.lut is None or x.dtype != self.values.dtype:
            return None
        c = decimal_codes(x, self.d)
        if c is None:
            return None
        k, kmin, kmax, _ = c
        if kmin < self.kmin or kmax - self.kmin >= self.lut.size:
            _missing(where)
        r = self.lut[k - self.kmin]
        if np.isinf(r).any():
            _missing(where)
        return r


def _missing(where: str):
    raise BadInputError(where, "the second pass met values the first pass did not see "
                               "(pass the same chunks to both)")


def ranks_in(x: np.ndarray, lookups: list, where: str) -> list[np.ndarray]:
    """Per-sample look-ups of ``x`` in merged tables.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Finite samples.
    lookups : list of CodeTable or (values, table)
        Sorted distinct values (shape (u,)) with one number per value (a centred rank).
    where : str
        Named in the error when a value is missing from a table.

    Returns
    -------
    list of ndarray, shape (n,)
        ``table[index of x_i in values]`` for each look-up.

    Raises
    ------
    BadInputError
        A sample value that a table does not hold.
    """
    n = x.size
    if n == 0:
        return [np.zeros(0) for _ in lookups]
    x = x + x.dtype.type(0)
    out: list[np.ndarray | None] = [None] * len(lookups)
    rest = []
    for i, lk in enumerate(lookups):
        r = lk.lookup(x, where) if isinstance(lk, CodeTable) else None
        if r is None:
            rest.append(i)
        else:
            out[i] = r
    if rest:
        s, order = _sorted_with_order(x)
        first = np.empty(n, bool)
        first[0] = True
        np.not_equal(s[1:], s[:-1], out=first[1:])
        uniq = s[first]
        inv = np.cumsum(first) - 1
        for i in rest:
            lk = lookups[i]
            values, table = (lk.values, lk.table) if isinstance(lk, CodeTable) else lk
            pos = np.searchsorted(values, uniq)
            pos_c = np.minimum(pos, max(values.size - 1, 0))
            if values.size == 0 or (values[pos_c] != uniq).any():
                _missing(where)
            r = np.empty(n)
            r[order] = table[pos_c][inv]
            out[i] = r
    return out  # type: ignore[return-value]
