"""Per-hour block sums of paired forecasts and the block-bootstrap intervals computed from them.

A verification of several forecasts of the same quantity at the same issue times and horizons
(the instruments of a comparison, seed chapter 7, and the reference forecast, persistence)
keeps, for every ``(horizon, block)`` with blocks of ``block_s`` seconds of issue time (one
hour by default), the sums

``n, sum(o), sum(o**2)`` and, for every forecast ``f``: ``sum(f), sum(f**2), sum(f*o),
sum((f - o)**2), sum(|f - o|)``

over the samples where the observation and *every* forecast are finite (paired samples: each
forecast is scored on the same samples). States are built chunk by chunk and merged in any
order and grouping (pySTEPS pattern ``init / accumulate / merge / compute``): merging adds the
sums of equal keys, so a block split between two chunks (a month verified day by day, an hour
cut at a chunk edge) is the same block after merging. Nothing else is kept, so a state of a
month of 30-s issues at 31 horizons is a few hundred kilobytes.

:func:`point_metrics` gives MBE, MAE, RMSE, nMAE, Pearson (seed eq. 7.2) and the skill
``1 - RMSE / RMSE_reference`` per horizon from the merged sums; :func:`bootstrap` the
percentile intervals of the skill and the Pearson correlation of every forecast and of the
difference of chosen pairs by a block bootstrap: the blocks are drawn with replacement
(:func:`resample_counts`, a fixed seed), the same draw for every horizon, forecast and pair
(paired resampling: the interval of a difference accounts for the correlation between the two
forecasts' errors), and each resample's metric is computed from the summed block sums. Hourly
blocks keep the serial correlation of errors within an hour inside a block (Kunsch 1989;
non-overlapping blocks, Carlstein 1986).

References
----------
Urquhart, B. (2014), section 7.3.5 (eq. 7.2), section 6.5.2.1.
Kunsch, H. R. (1989). The jackknife and the bootstrap for general stationary observations.
Ann. Statist. 17(3), 1217-1241.
Carlstein, E. (1986). The use of subseries values for estimating the variance of a general
statistic from a stationary sequence. Ann. Statist. 14(3), 1171-1179.
Efron, B., Tibshirani, R. (1993). An Introduction to the Bootstrap, chapter 13 (percentile
intervals).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from skycast.errors import BadInputError

__all__ = ["BlockState", "init", "accumulate", "merge", "point_metrics", "bootstrap",
           "resample_counts", "select_blocks", "block_stats", "N_BASE", "N_PER_FORECAST"]

N_BASE = 3  # n, sum(o), sum(o**2)
N_PER_FORECAST = 5  # sum(f), sum(f**2), sum(f*o), sum((f-o)**2), sum(|f-o|)
_NS = 1_000_000_000


@dataclass
class BlockState:
    """Block sums per ``(horizon_s, block)``; ``block`` = ``floor(issue_time / block_s)``.

    Attributes
    ----------
    names : tuple of str
        The forecasts, in the order of their sums (the reference among them).
    block_s : float
        Block length [s] of issue time.
    sums : dict
        ``(horizon_s, block) -> float64 array`` of ``N_BASE + N_PER_FORECAST * len(names)``.
    """

    names: tuple[str, ...]
    block_s: float = 3600.0
    sums: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)

    @property
    def horizons_s(self) -> list[int]:
        return sorted({h for h, _ in self.sums})

    @property
    def blocks(self) -> list[int]:
        return sorted({b for _, b in self.sums})

    def block_start(self, block: int) -> pd.Timestamp:
        """UTC start of a block."""
        return pd.Timestamp(int(round(block * self.block_s * _NS)), tz="UTC")


def init(names: Sequence[str], *, block_s: float = 3600.0) -> BlockState:
    """An empty state for the forecasts ``names`` and blocks of ``block_s`` seconds."""
    names = tuple(str(n) for n in names)
    if not names or len(set(names)) != len(names):
        raise BadInputError("names", f"forecast names must be distinct and not empty: {names}")
    if not block_s > 0:
        raise BadInputError("block_s", f"block length must be positive, got {block_s}")
    return BlockState(names, float(block_s))


def accumulate(state: BlockState, *, issue_time, horizon_s, observed,
               forecasts: Mapping[str, np.ndarray]) -> BlockState:
    """Add samples (flat arrays of equal length) to ``state`` in place; returns it.

    Parameters
    ----------
    state : BlockState
    issue_time : array of datetime64 or int64 nanoseconds since 1970 (UTC)
        The issue time of each sample (it decides the block).
    horizon_s : array of int
        Horizon of each sample [s].
    observed : array of float
        The measurement at the valid time.
    forecasts : mapping name -> array of float
        Every name of ``state.names``; samples where any of them or ``observed`` is not
        finite are left out.
    """
    missing = [n for n in state.names if n not in forecasts]
    if missing:
        raise BadInputError("forecasts", f"missing {missing} (state has {list(state.names)})")
    t = np.asarray(issue_time)
    t_ns = (t.astype("datetime64[ns]").astype(np.int64) if np.issubdtype(t.dtype, np.datetime64)
            else t.astype(np.int64)).ravel()
    h = np.asarray(horizon_s).astype(np.int64).ravel()
    o = np.asarray(observed, float).ravel()
    fs = [np.asarray(forecasts[n], float).ravel() for n in state.names]
    for name, a in (("horizon_s", h), ("observed", o), *zip(state.names, fs, strict=True)):
        if a.size != t_ns.size:
            raise BadInputError(name, f"{a.size} samples, issue_time has {t_ns.size}")
    ok = np.isfinite(o)
    for f in fs:
        ok &= np.isfinite(f)
    if not ok.any():
        return state
    t_ns, h, o, fs = t_ns[ok], h[ok], o[ok], [f[ok] for f in fs]
    blk = np.floor_divide(t_ns, int(round(state.block_s * _NS)))
    cols = [np.ones_like(o), o, o * o]
    for f in fs:
        e = f - o
        cols += [f, f * f, f * o, e * e, np.abs(e)]
    x = np.column_stack(cols)
    keys, inv = np.unique(np.column_stack([h, blk]), axis=0, return_inverse=True)
    inv = inv.ravel()
    tot = np.zeros((len(keys), x.shape[1]))
    np.add.at(tot, inv, x)
    for (hh, bb), s in zip(keys.tolist(), tot, strict=True):
        k = (int(hh), int(bb))
        state.sums[k] = state.sums[k] + s if k in state.sums else s
    return state


def merge(a: BlockState, b: BlockState) -> BlockState:
    """A new state with the sums of both (equal keys added)."""
    if a.names != b.names or a.block_s != b.block_s:
        raise BadInputError("merge", f"states differ: {a.names} / {a.block_s} s against "
                            f"{b.names} / {b.block_s} s")
    out = dict(a.sums)
    for k, s in b.sums.items():
        out[k] = out[k] + s if k in out else s.copy()
    return BlockState(a.names, a.block_s, out)


def select_blocks(state: BlockState, keep) -> BlockState:
    """The state restricted to the blocks where ``keep(block_start_timestamp)`` is true
    (e.g. one day of a merged month: ``lambda t: t.date() == day``)."""
    return BlockState(state.names, state.block_s,
                      {k: s for k, s in state.sums.items() if keep(state.block_start(k[1]))})


def block_stats(state: BlockState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(horizons_s, blocks, S)`` with ``S[h, b]`` the sums (zeros where a horizon has no
    sample in a block)."""
    hs, bs = state.horizons_s, state.blocks
    hi = {h: i for i, h in enumerate(hs)}
    bi = {b: i for i, b in enumerate(bs)}
    s = np.zeros((len(hs), len(bs), N_BASE + N_PER_FORECAST * len(state.names)))
    for (h, b), v in state.sums.items():
        s[hi[h], bi[b]] = v
    return np.asarray(hs, np.int64), np.asarray(bs, np.int64), s


def _cols(s: np.ndarray, j: int) -> tuple[np.ndarray, ...]:
    k = N_BASE + N_PER_FORECAST * j
    return tuple(s[..., k + i] for i in range(N_PER_FORECAST))


def _metrics(s: np.ndarray, j: int, jref: int | None) -> dict[str, np.ndarray]:
    """Metrics of forecast ``j`` from summed sums ``s[..., stat]`` (any leading shape)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        n, so, soo = s[..., 0], s[..., 1], s[..., 2]
        sf, sff, sfo, see, sae = _cols(s, j)
        nn = np.where(n > 0, n, np.nan)
        mean_o = so / nn
        mbe = (sf - so) / nn
        vf = nn * sff - sf * sf
        vo = nn * soo - so * so
        den = np.sqrt(np.where((vf > 0) & (vo > 0), vf * vo, np.nan))
        out = {"n": n, "mean_observed": mean_o, "mbe": mbe, "mae": sae / nn,
               "rmse": np.sqrt(see / nn),
               "nmae": np.where(mean_o > 0, sae / nn / mean_o, np.nan),
               "pearson": np.clip((nn * sfo - sf * so) / den, -1.0, 1.0)}
        if jref is not None:
            see_r = _cols(s, jref)[3]
            out["skill"] = np.where(see_r > 0, 1.0 - np.sqrt(see / np.where(see_r > 0, see_r,
                                                                            np.nan)), np.nan)
    return out


def point_metrics(state: BlockState, *, reference: str | None = None) -> pd.DataFrame:
    """Metrics over all blocks, one row per (horizon, forecast).

    Returns
    -------
    DataFrame with columns ``horizon_s, forecast, n, n_blocks, mean_observed, mbe, mae,
    rmse, nmae, pearson[, skill]`` (skill against ``reference``; units of the inputs,
    fractions for nMAE and skill; NaN where undefined).
    """
    jref = _index(state, reference) if reference is not None else None
    hs, _, s = block_stats(state)
    tot = s.sum(axis=1)
    nb = (s[..., 0] > 0).sum(axis=1)
    rows = []
    for j, name in enumerate(state.names):
        m = _metrics(tot, j, jref)
        for i, h in enumerate(hs):
            rows.append({"horizon_s": int(h), "forecast": name, "n_blocks": int(nb[i]),
                         **{k: float(v[i]) for k, v in m.items()}})
    df = pd.DataFrame(rows)
    if len(df):
        df["n"] = df["n"].astype(np.int64)
    return df


def _index(state: BlockState, name: str) -> int:
    if name not in state.names:
        raise BadInputError("reference", f"{name!r} is not one of {list(state.names)}")
    return state.names.index(name)


def resample_counts(n_blocks: int, n_resamples: int, seed: int) -> np.ndarray:
    """``(n_resamples, n_blocks)`` counts: how often each block is drawn in each resample
    (``n_blocks`` draws with replacement, ``numpy.random.default_rng(seed).integers``)."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_blocks, size=(n_resamples, n_blocks))
    w = np.zeros((n_resamples, n_blocks))
    np.add.at(w, (np.repeat(np.arange(n_resamples), n_blocks), idx.ravel()), 1.0)
    return w


def bootstrap(state: BlockState, *, reference: str, forecasts: Sequence[str] | None = None,
              pairs: Sequence[tuple[str, str]] = (), n_resamples: int = 2000,
              confidence: float = 0.9, seed: int = 20141103) -> pd.DataFrame:
    """Block-bootstrap percentile intervals of skill and Pearson correlation.

    Parameters
    ----------
    state : BlockState
        Merged block sums.
    reference : str
        The reference forecast of the skill ``1 - RMSE / RMSE_reference`` (persistence).
    forecasts : sequence of str, optional
        Forecasts to report (default: every name; the reference gets its Pearson only).
    pairs : sequence of (a, b)
        Differences ``metric(a) - metric(b)`` to report, resampled jointly.
    n_resamples : int
        Bootstrap resamples.
    confidence : float
        Central coverage of the interval (0.9: the 5th and 95th percentiles).
    seed : int
        Seed of :func:`resample_counts` (fixed: the intervals are reproducible).

    Returns
    -------
    DataFrame with columns ``horizon_s, metric (skill | pearson), forecast (a name or
    "a - b"), estimate, lo, hi, n, n_blocks, n_resamples_defined``: the estimate from all
    blocks, ``lo`` and ``hi`` the ``(1 -+ confidence) / 2`` quantiles of the resampled
    values (over the resamples where the metric is defined); NaN where undefined.
    """
    if not 0 < confidence < 1:
        raise BadInputError("confidence", f"must be in (0, 1), got {confidence}")
    if n_resamples < 1:
        raise BadInputError("n_resamples", f"must be at least 1, got {n_resamples}")
    jref = _index(state, reference)
    names = list(state.names if forecasts is None else forecasts)
    for a in names + [x for p in pairs for x in p]:
        _index(state, a)
    hs, bs, s = block_stats(state)
    cols = ["horizon_s", "metric", "forecast", "estimate", "lo", "hi", "n", "n_blocks",
            "n_resamples_defined"]
    if not len(bs):
        return pd.DataFrame(columns=cols)
    w = resample_counts(len(bs), n_resamples, seed)
    boot = np.einsum("rb,hbs->rhs", w, s)  # (resample, horizon, stat)
    tot = s.sum(axis=1)  # (horizon, stat)
    n = tot[:, 0]
    nb = (s[..., 0] > 0).sum(axis=1)
    q = ((1 - confidence) / 2, (1 + confidence) / 2)

    def metric_of(arr, j, metric):
        m = _metrics(arr, j, jref if j != jref else None)
        return m[metric]

    rows = []

    def add(label, metric, est, res):
        ok = np.isfinite(res)
        lo = np.full(len(hs), np.nan)
        hi = np.full(len(hs), np.nan)
        for i in range(len(hs)):
            if ok[:, i].any():
                lo[i], hi[i] = np.quantile(res[ok[:, i], i], q)
        for i, h in enumerate(hs):
            rows.append({"horizon_s": int(h), "metric": metric, "forecast": label,
                         "estimate": float(est[i]), "lo": float(lo[i]), "hi": float(hi[i]),
                         "n": int(n[i]), "n_blocks": int(nb[i]),
                         "n_resamples_defined": int(ok[:, i].sum())})

    for name in names:
        j = _index(state, name)
        for metric in (("skill", "pearson") if j != jref else ("pearson",)):
            add(name, metric, metric_of(tot, j, metric), metric_of(boot, j, metric))
    for a, b in pairs:
        ja, jb = _index(state, a), _index(state, b)
        for metric in ("skill", "pearson"):
            if metric == "skill" and jref in (ja, jb):
                continue
            add(f"{a} - {b}", metric, metric_of(tot, ja, metric) - metric_of(tot, jb, metric),
                metric_of(boot, ja, metric) - metric_of(boot, jb, metric))
    return pd.DataFrame(rows, columns=cols)
