"""Mergeable exact statistics: co-moments (Chan et al.) and distinct-value tables.

Two primitives carry every verification metric in :mod:`skycast.verify`:

- :class:`Moments`: count, mean vector and centred co-moment matrix of ``k`` variables. A chunk's
  moments are computed in two passes over the chunk (mean, then centred products); two states
  merge with the pairwise update of Chan, Golub and LeVeque (1979), so a month verified chunk by
  chunk equals one pass over all of it to rounding (relative 1e-12 in the tests, far below the
  1e-9 asked of it).
- :class:`ValueTable`: the sorted distinct values of a variable with their counts. It is the
  exact empirical distribution, so fractional ranks (seed eq. 7.3) and percentiles (the P5-P95
  reference line of section 7.3.7) computed from a merged table equal those of the pooled data,
  with no binning. Its size is the number of distinct values, not the number of samples: data
  stored at a finite resolution (a float32 product, a logger's 0.1 W m-2 steps) keep it small;
  arbitrary float64 data make it as large as the data (still exact).

References
----------
Chan, T. F., Golub, G. H., LeVeque, R. J. (1979). Updating formulae and a pairwise algorithm for
computing sample variances. Stanford CS report STAN-CS-79-773.
Hyndman, R. J., Fan, Y. (1996). Sample quantiles in statistical packages. The American
Statistician 50(4), 361-365. doi:10.1080/00031305.1996.10473566
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Moments", "ValueTable"]


@dataclass
class Moments:
    """Count, means and centred co-moments of ``k`` variables (a mergeable state).

    Attributes
    ----------
    n : int
        Number of samples.
    mean : ndarray, shape (k,)
        Sample means.
    m2 : ndarray, shape (k, k)
        Centred co-moments ``sum_i (x_i - mean)(x_i - mean)^T`` (not divided by ``n``).
    """

    n: int
    mean: np.ndarray
    m2: np.ndarray

    @classmethod
    def empty(cls, k: int) -> Moments:
        return cls(0, np.zeros(k), np.zeros((k, k)))

    @classmethod
    def of(cls, x: np.ndarray) -> Moments:
        """Moments of the rows of ``x`` (shape (n, k), float64), two passes over ``x``."""
        x = np.asarray(x, dtype="float64")
        n = x.shape[0]
        if n == 0:
            return cls.empty(x.shape[1])
        mu = x.mean(axis=0)
        xc = x - mu
        return cls(int(n), mu, xc.T @ xc)

    @classmethod
    def of_rows(cls, x: np.ndarray) -> Moments:
        """Moments of the columns of ``x`` (shape (k, n), float64, rows contiguous)."""
        n = x.shape[1]
        if n == 0:
            return cls.empty(x.shape[0])
        mu = x.mean(axis=1)
        xc = x - mu[:, None]
        return cls(int(n), mu, xc @ xc.T)

    @property
    def k(self) -> int:
        return int(self.mean.shape[0])

    def merge(self, other: Moments) -> Moments:
        """The moments of the union of both sample sets (Chan et al. 1979, eq. 2.1)."""
        if other.n == 0:
            return Moments(self.n, self.mean.copy(), self.m2.copy())
        if self.n == 0:
            return Moments(other.n, other.mean.copy(), other.m2.copy())
        n = self.n + other.n
        d = other.mean - self.mean
        mean = self.mean + d * (other.n / n)
        m2 = self.m2 + other.m2 + np.outer(d, d) * (self.n * other.n / n)
        return Moments(n, mean, m2)

    def var(self, i: int) -> float:
        """Population variance of variable ``i`` (``m2[i, i] / n``); NaN when empty."""
        return float(self.m2[i, i] / self.n) if self.n else float("nan")

    def mean_square(self, i: int) -> float:
        """``mean(x_i**2)`` = variance + mean squared (no cancellation: both are >= 0)."""
        if not self.n:
            return float("nan")
        return float(self.m2[i, i] / self.n + self.mean[i] ** 2)

    def corr(self, i: int, j: int) -> float:
        """Pearson correlation of variables ``i`` and ``j`` (seed eq. 7.2); NaN if undefined."""
        den = self.m2[i, i] * self.m2[j, j]
        if not self.n or not den > 0:
            return float("nan")
        return float(np.clip(self.m2[i, j] / np.sqrt(den), -1.0, 1.0))


@dataclass
class ValueTable:
    """The exact empirical distribution of one variable: sorted distinct values and counts.

    Attributes
    ----------
    values : ndarray, shape (u,)
        Sorted distinct values (their dtype is kept: float32 data stay float32).
    counts : ndarray of int64, shape (u,)
        Occurrences of each value.
    """

    values: np.ndarray
    counts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype="int64"))

    @classmethod
    def empty(cls, dtype="float64") -> ValueTable:
        return cls(np.zeros(0, dtype=dtype), np.zeros(0, dtype="int64"))

    @classmethod
    def of(cls, x: np.ndarray) -> ValueTable:
        """The table of the finite values ``x`` (shape (n,)); NaN must be removed first."""
        from skycast.verify._sorting import value_counts

        v, c = value_counts(np.asarray(x))
        return cls(v, c)

    @property
    def n(self) -> int:
        return int(self.counts.sum())

    def merge(self, other: ValueTable) -> ValueTable:
        """The table of the pooled samples (counts of equal values add)."""
        if other.values.size == 0:
            return ValueTable(self.values.copy(), self.counts.copy())
        if self.values.size == 0:
            return ValueTable(other.values.copy(), other.counts.copy())
        from skycast.verify._sorting import merge_counts

        v, c = merge_counts(np.concatenate([self.values, other.values]),
                            np.concatenate([self.counts, other.counts]))
        return ValueTable(v, c)

    def ranks(self) -> np.ndarray:
        """Fractional (average) rank of each distinct value, 1-based (seed section 7.3.7).

        Tied samples share the mean of the ranks they occupy, as ``scipy.stats.rankdata``
        with ``method="average"`` gives them.
        """
        cum = np.cumsum(self.counts)
        return cum - (self.counts - 1) / 2.0

    def rank_of(self, x: np.ndarray) -> np.ndarray:
        """Fractional ranks of samples ``x`` (each must be one of ``values``)."""
        i = np.searchsorted(self.values, x)
        return self.ranks()[i]

    def centred_rank_ss(self) -> float:
        """``sum over samples (rank - (n + 1) / 2)**2``, exactly from the table."""
        m = (self.n + 1) / 2.0
        return float(np.sum(self.counts * (self.ranks() - m) ** 2))

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile [0..100] of the samples, as ``numpy.percentile`` (linear,
        Hyndman and Fan 1996 type 7) computes it on the pooled data; NaN when empty."""
        n = self.n
        if n == 0:
            return float("nan")
        h = (n - 1) * (q / 100.0)
        lo = int(np.floor(h))
        hi = min(lo + 1, n - 1)
        cum = np.cumsum(self.counts)
        vlo = float(self.values[np.searchsorted(cum, lo, side="right")])
        vhi = float(self.values[np.searchsorted(cum, hi, side="right")])
        return vlo + (h - lo) * (vhi - vlo)
