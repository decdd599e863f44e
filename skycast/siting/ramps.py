"""Ramp rates, exact percentiles of aggregate ramps and the siting objectives (seed appendix A).

The siting study of Urquhart (2014), appendix A, allocates a fixed PV capacity over candidate sites
with weights ``w`` (``sum(w) = 1``, ``0 <= w_j <= 1``). Each site's power ``p_j(t)`` is simulated
at the full capacity, so the aggregate is ``sum_j w_j p_j(t)``. This module holds

- :func:`ramp_rates` (eq. A.1), with ramps across gaps in the record left out,
- :func:`energy_objective` (eq. A.2) and :class:`AggregateRamps` (eq. A.3, evaluated exactly and
  for a whole population of weight vectors at once),
- :func:`ramp_ratio` (eq. A.4), per month when the record spans several months.

Percentiles follow ``numpy.percentile``'s default ``"linear"`` method everywhere, so an exact
result here equals ``np.percentile(np.abs(R @ w), n)`` on the same samples.

References
----------
Urquhart B (2014). Sky imager forecasting ... , UC San Diego dissertation, appendix A
("Optimal geographic allotment of distributed PV"), eqs. A.1-A.4.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from skycast.errors import BadInputError

__all__ = [
    "ramp_rates",
    "energy_objective",
    "AggregateRamps",
    "ramp_ratio",
    "normalise_weights",
]


def normalise_weights(w: np.ndarray) -> np.ndarray:
    """Project non-negative allocations onto the simplex by dividing by their sum.

    Parameters
    ----------
    w : array (..., n_sites)
        Non-negative allocations. A row of zeros becomes equal weights.

    Returns
    -------
    array (..., n_sites)
        Weights summing to one along the last axis (the constraint under eq. A.3).
    """
    w = np.clip(np.asarray(w, dtype=float), 0.0, None)
    s = w.sum(axis=-1, keepdims=True)
    out = np.where(s > 0, w / np.where(s > 0, s, 1.0), 1.0 / w.shape[-1])
    return out


def ramp_rates(
    power_w: np.ndarray,
    time: np.ndarray,
    *,
    dt_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Ramp rates of eq. A.1, ``r_j(t, dt) = (p_j(t + dt) - p_j(t)) / dt``.

    Parameters
    ----------
    power_w : array (n_time, n_sites)
        Power of each site [W]. NaN marks missing samples.
    time : array (n_time,) of datetime64
        Sample times, strictly increasing (UTC).
    dt_s : float
        Ramp interval [s]; must be a positive multiple of the sampling step found in ``time``.

    Returns
    -------
    ramps : array (n_ramps, n_sites)
        Ramp rates [W s-1] at the times ``t`` for which both ``t`` and ``t + dt`` exist in the
        record and every site has a valid sample at both. Ramps that would span a gap (a missing
        stretch, or the join between separate windows) are left out.
    t0 : array (n_ramps,) of datetime64
        The start time ``t`` of each ramp.

    Raises
    ------
    BadInputError
        If times are not increasing or ``dt_s`` is not a multiple of the sampling step.
    """
    p = np.asarray(power_w, dtype=float)
    if p.ndim != 2:
        raise BadInputError("power_w", f"expected (n_time, n_sites), got shape {p.shape}")
    t = np.asarray(time).astype("datetime64[ns]").astype(np.int64)
    if t.shape[0] != p.shape[0]:
        raise BadInputError("time", f"{t.shape[0]} times for {p.shape[0]} power samples")
    if t.shape[0] < 2:
        raise BadInputError("time", "need at least two samples to form a ramp")
    steps = np.diff(t)
    if np.any(steps <= 0):
        raise BadInputError("time", "sample times must be strictly increasing")
    base = int(np.median(steps))
    dt_ns = int(round(dt_s * 1e9))
    if dt_ns <= 0 or dt_ns % base != 0:
        raise BadInputError(
            "dt_s", f"ramp interval {dt_s} s is not a positive multiple of the {base / 1e9:g} s step"
        )
    m = dt_ns // base
    idx = np.arange(t.shape[0] - m)
    # the sample m rows later must be exactly dt later (no gap in between)
    ok = (t[idx + m] - t[idx]) == dt_ns
    idx = idx[ok]
    r = (p[idx + m] - p[idx]) / dt_s
    good = np.all(np.isfinite(r), axis=1)
    return r[good], t[idx[good]].astype("datetime64[ns]")


def energy_objective(power_w: np.ndarray, weights: np.ndarray, *, step_s: float) -> np.ndarray:
    """Eq. A.2 without the sign: aggregate energy ``sum_i w_j p_j(t_i) dt`` [J].

    Parameters
    ----------
    power_w : array (n_time, n_sites)
        Site power at full capacity [W]; NaN samples count as zero.
    weights : array (n_sites,) or (n_pop, n_sites)
    step_s : float
        Sampling step [s].

    Returns
    -------
    float or array (n_pop,)
        Energy [J]. The optimisation minimises its negative (eq. A.2).
    """
    site_energy = np.nansum(np.asarray(power_w, float), axis=0) * step_s
    return np.asarray(weights, float) @ site_energy


@njit(parallel=True, cache=True)
def _select_desc(S, W, L, d_lo, d_hi, amax, nb):  # pragma: no cover - compiled
    """Order statistics of descending rank d_lo >= d_hi of |S[:L] @ w| for each row w of W."""
    P = W.shape[0]
    J = S.shape[1]
    out_lo = np.empty(P)
    out_hi = np.empty(P)
    scale = nb / amax
    for p in prange(P):
        hist = np.zeros(nb, np.int64)
        w = W[p]
        for i in range(L):
            s = 0.0
            for j in range(J):
                s += w[j] * S[i, j]
            b = int(abs(s) * scale)
            if b >= nb:
                b = nb - 1
            hist[b] += 1
        cum = 0
        b_hi = -1
        b_lo = 0
        c_top = 0
        for b in range(nb - 1, -1, -1):
            if b_hi < 0 and cum + hist[b] > d_hi:
                b_hi = b
                c_top = cum
            if cum + hist[b] > d_lo:
                b_lo = b
                break
            cum += hist[b]
        m = 0
        for b in range(b_lo, b_hi + 1):
            m += hist[b]
        buf = np.empty(m)
        n = 0
        for i in range(L):
            s = 0.0
            for j in range(J):
                s += w[j] * S[i, j]
            a = abs(s)
            b = int(a * scale)
            if b >= nb:
                b = nb - 1
            if b >= b_lo and b <= b_hi:
                buf[n] = a
                n += 1
        buf = np.sort(buf)[::-1]
        out_hi[p] = buf[d_hi - c_top]
        out_lo[p] = buf[d_lo - c_top]
    return out_lo, out_hi


def _linear_ranks(n: int, q: float) -> tuple[int, int, float]:
    """Ascending order-statistic indices and fraction of numpy's 'linear' percentile."""
    h = (n - 1) * q / 100.0
    lo = int(np.floor(h))
    hi = min(lo + 1, n - 1)
    return lo, hi, h - lo


class AggregateRamps:
    """Exact percentiles of ``|sum_j w_j r_j(t_i)|`` (eq. A.3) for many weight vectors at once.

    A ramp sample's aggregate magnitude is bounded by ``M_i = max_j |r_ij|`` for any weights on
    the simplex, since ``|sum_j w_j r_ij| <= sum_j w_j |r_ij| <= M_i``. Samples are sorted once
    by ``M_i`` (descending, all-zero samples set aside). For a high percentile only the largest
    aggregate magnitudes matter: the needed order statistic ``T`` is first found on a prefix of
    the sorted samples, which gives a lower bound of the true one; if every sample with
    ``M_i >= T`` lies inside the prefix, no sample outside it can reach ``T`` and the value is
    exact. Otherwise the prefix grows to the reported count and the step repeats. The result
    equals ``np.percentile(np.abs(R @ w), q)`` to floating-point rounding, with no sampling or
    binning, while touching only the upper tail of the data for each candidate.

    Tighter bounds are kept for allocations without a dominant site: if every ``|w_j| <= c``,
    then ``|sum_j w_j r_ij| <= c (s_1 + ... + s_m) + (1 - m c) s_(m+1)`` with ``s`` the sample's
    ``|r_ij|`` sorted descending and ``m = floor(1 / c)``. One sorted copy is kept per cap
    ``c`` in ``caps`` and each candidate uses the smallest cap above its largest weight, so
    evenly spread allocations (whose large aggregate ramps are rare) scan far fewer samples.

    Parameters
    ----------
    ramps : array (n_ramps, n_sites)
        Site ramp rates at full capacity (any unit; results are in the same unit).
    caps : tuple of float, optional
        Weight caps of the bound levels, starting at 1 (default ``(1, 0.5, 0.35)``, keeping
        those at least ``1 / n_sites``).
    dtype : numpy dtype
        Storage type of the sorted ramps (float32 halves memory for year-long 3 s records;
        the default float64 keeps results identical to numpy on the same data).

    Notes
    -----
    Memory is about ``len(caps) * n_ramps * (n_sites + 2) * itemsize`` for the sorted copies
    and their bounds.
    The inner selection is a compiled (numba, parallel over candidates) two-pass histogram
    select: pass one bins ``|sum_j w_j r_ij|`` in 16 384 equal bins of ``[0, max M]``, pass
    two gathers the bins holding the two wanted order statistics and sorts only those, so the
    values returned are order statistics of the data, not bin edges. The prefix reached for a
    percentile is remembered and reused as the first guess on the next call (a genetic
    algorithm calls with similar weights generation after generation).
    """

    def __init__(self, ramps: np.ndarray, *, dtype=np.float64,
                 caps: tuple[float, ...] | None = None):
        r = np.asarray(ramps)
        if r.ndim != 2 or r.shape[0] < 2:
            raise BadInputError("ramps", f"expected (n_ramps >= 2, n_sites), got {r.shape}")
        if not np.all(np.isfinite(r)):
            raise BadInputError("ramps", "ramp rates must be finite (drop missing samples first)")
        self.n = int(r.shape[0])
        self.n_sites = J = int(r.shape[1])
        if caps is None:
            caps = tuple(c for c in (1.0, 0.5, 0.35) if c >= 1.0 / J - 1e-12) or (1.0,)
        if caps[0] != 1.0 or any(b >= a for a, b in zip(caps, caps[1:], strict=False)):
            raise BadInputError("caps", f"caps must start at 1 and decrease, got {caps}")
        mags = -np.sort(-np.abs(r), axis=1)  # |r_i| sorted descending per sample
        self.caps = tuple(float(c) for c in caps)
        self._levels = []
        for c in self.caps:
            m = int(np.floor(1.0 / c + 1e-12))
            bound = c * mags[:, :m].sum(axis=1)
            if m < J:
                bound = bound + (1.0 - m * c) * mags[:, m]
            nz = np.flatnonzero(bound > 0)
            order = nz[np.argsort(-bound[nz], kind="stable")]
            self._levels.append({
                "sorted": np.ascontiguousarray(r[order], dtype=dtype),
                "bound_desc": bound[order].astype(np.float64),
                "bound_asc": bound[order][::-1].astype(np.float64).copy(),
            })
            if c == 1.0:
                del bound
        del mags
        top = self._levels[0]
        self.sorted = top["sorted"]
        self.bound_desc = top["bound_desc"]
        self.n_nonzero = int(self.bound_desc.size)
        self._last_prefix: dict[tuple[float, int], int] = {}

    def _count_at_least(self, t: np.ndarray, level: int = 0) -> np.ndarray:
        """Number of samples whose bound at ``level`` is ``>= t`` (for each t)."""
        asc = self._levels[level]["bound_asc"]
        return asc.size - np.searchsorted(asc, t, side="left")

    def site_percentile(self, q: float) -> np.ndarray:
        """``P_q(|r_j|)`` of each single site (the numerator of eq. A.4)."""
        eye = np.eye(self.n_sites)
        return self.percentile(eye, q)

    def percentile(self, weights: np.ndarray, q: float | np.ndarray) -> np.ndarray:
        """Exact q-th percentile of the aggregate ramp magnitude for each weight vector.

        Parameters
        ----------
        weights : array (n_sites,) or (n_pop, n_sites)
            Allocation weights (not renormalised here; the bound holds for ``sum |w| <= 1``).
        q : float
            Percentile in [0, 100].

        Returns
        -------
        float or array (n_pop,)
        """
        w = np.asarray(weights, dtype=np.float64)
        single = w.ndim == 1
        w = np.atleast_2d(w)
        if w.shape[1] != self.n_sites:
            raise BadInputError("weights", f"{w.shape[1]} weights for {self.n_sites} sites")
        if np.any(np.abs(w).sum(axis=1) > 1 + 1e-9):
            raise BadInputError("weights", "sum of |w| must not exceed 1 for the exact bound")
        if not 0.0 <= float(q) <= 100.0:
            raise BadInputError("q", f"percentile {q} outside [0, 100]")
        lo, hi, frac = _linear_ranks(self.n, float(q))
        # descending ranks (0 = largest) of the two order statistics
        d_hi, d_lo = self.n - 1 - hi, self.n - 1 - lo
        k = d_lo + 1  # number of largest values needed
        out = np.empty(w.shape[0])
        if k > self.n_nonzero:
            # the lower order statistic is one of the all-zero samples (or past them)
            for i in range(w.shape[0]):
                out[i] = self._full(w[i], lo, hi, frac)
            return out[0] if single else out
        # each candidate uses the tightest bound its largest weight allows
        wmax = np.abs(w).max(axis=1)
        level_of = np.zeros(w.shape[0], dtype=int)
        for lev, c in enumerate(self.caps):
            level_of[wmax <= c + 1e-12] = lev
        for lev in np.unique(level_of):
            lv = self._levels[lev]
            n_lev = lv["bound_desc"].size
            ids = np.flatnonzero(level_of == lev)
            if k > n_lev:  # fewer non-zero bounds than needed values: use the full data
                for i in ids:
                    out[i] = self._full(w[i], lo, hi, frac)
                continue
            key = (float(q), int(lev))
            prefix = int(min(n_lev, max(4 * k, 4096, self._last_prefix.get(key, 0))))
            todo = ids
            while todo.size:
                v_lo, v_hi = _select_desc(lv["sorted"], np.ascontiguousarray(w[todo]), prefix,
                                          d_lo, d_hi, lv["bound_desc"][0], 16384)
                need = self._count_at_least(v_lo, lev)
                done = need <= prefix
                out[todo[done]] = v_lo[done] + frac * (v_hi[done] - v_lo[done])
                todo = todo[~done]
                if todo.size:
                    prefix = int(min(n_lev, max(need[~done].max(), int(prefix * 1.25))))
            self._last_prefix[key] = prefix
        return out[0] if single else out

    def _full(self, w: np.ndarray, lo: int, hi: int, frac: float) -> float:
        a = np.abs(self.sorted @ w.astype(self.sorted.dtype)).astype(np.float64)
        a = np.concatenate([a, np.zeros(self.n - self.n_nonzero)])
        part = np.partition(a, (lo, hi))
        return float(part[lo] + frac * (part[hi] - part[lo]))


def ramp_ratio(
    ramps: np.ndarray,
    weights: np.ndarray,
    q: float,
    *,
    groups: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Ramp ratio of eq. A.4, ``RR_j^n = P_n(|r_j|) / P_n(|sum_k w_k r_k|)``.

    Parameters
    ----------
    ramps : array (n_ramps, n_sites)
        Site ramp rates at full capacity.
    weights : array (n_sites,)
        The distributed allocation.
    q : float
        Percentile n.
    groups : array (n_ramps,), optional
        A label per ramp (for example the month, as in the seed's figure A.6); the ratio is
        computed within each group. None: one group.

    Returns
    -------
    labels : array (n_groups,)
        The sorted group labels (``[0]`` when ``groups`` is None).
    rr : array (n_groups, n_sites)
        Ramp ratios; above 1 means the aggregate is smoother per unit capacity than site j.
        NaN where the aggregate percentile is zero.
    """
    r = np.asarray(ramps, float)
    w = np.asarray(weights, float)
    if groups is None:
        groups = np.zeros(r.shape[0], dtype=int)
    groups = np.asarray(groups)
    labels = np.unique(groups)
    rr = np.full((labels.size, r.shape[1]), np.nan)
    for g, lab in enumerate(labels):
        sub = r[groups == lab]
        if sub.shape[0] < 2:
            continue
        site = np.percentile(np.abs(sub), q, axis=0)
        agg = np.percentile(np.abs(sub @ w), q)
        if agg > 0:
            rr[g] = site / agg
    return labels, rr
