"""Exposure series of a steady scene for the linearity test (seed section 2.5.4): the pairs of
its integration times, its pixel sample at every time streamed from the frames, and the seed's
fig. 2.8 statistic over the pairs.

:func:`ratio_curve` is that statistic itself: the median of ``x_j / (k x_i)`` in bins of the
raw count of the shorter exposure, per channel. The response fit from the same pairs is
:func:`skycast.characterise.linearity.fit_response`.

References
----------
Urquhart (2014), section 2.5.4, eq. 2.5, fig. 2.8.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from skycast.errors import BadInputError

__all__ = ["exposure_pairs", "ratio_curve", "SeriesSamples", "series_samples"]


def exposure_pairs(times_s: Sequence[float], *, max_ratio: float = 16.0) -> list[tuple[int, int]]:
    """Index pairs (i, j), t_i < t_j <= max_ratio t_i, of a set of integration times."""
    t = np.asarray(times_s, np.float64)
    out = []
    for i in range(len(t)):
        for j in range(len(t)):
            if t[j] > t[i] * (1 + 1e-9) and t[j] <= t[i] * max_ratio * (1 + 1e-9):
                out.append((i, j))
    return out


def ratio_curve(times_s: Sequence[float], samples, *, ratio: float = 4.0, channels=None,
                offset_counts: float = 0.0, ceiling_counts: float | None = None,
                bins=None, linearize=None, min_count: int = 20) -> dict:
    """The seed's fig. 2.8 statistic: measured / modelled longer exposure vs the shorter one.

    For every pair of times whose ratio is closest to ``ratio``, ``x_j / (k x_i)`` per pixel,
    binned by the shorter exposure's raw count ``x_i + offset_counts``; pixels whose longer
    exposure is at or above the ceiling (saturated) are left out, as the seed did.

    Parameters
    ----------
    times_s, samples, channels, offset_counts, ceiling_counts : as for
        :func:`~skycast.characterise.linearity.fit_response`
    ratio : the pair ratio to show (seed: 4, 1.5 -> 6 ms and 6 -> 24 ms)
    bins : raw-count bin edges (default 48 log-spaced from 10 counts to the ceiling)
    linearize : optional callable ``(x, channel) -> linear signal`` applied to both exposures
        first (e.g. a recovered JPEG response); None uses ``x`` itself
    min_count : bins with fewer pixels are NaN

    Returns
    -------
    dict with ``bin_centres_counts`` (B,), ``median`` (C, B), ``p25``, ``p75`` (C, B),
    ``n`` (C, B), ``ratio`` (the k used) and ``pairs`` (list of (t_i, t_j)).
    """
    t = np.asarray(times_s, np.float64)
    x = np.asarray(samples, np.float64)
    p = x.shape[1]
    ch = np.zeros(p, np.int64) if channels is None else np.asarray(channels, np.int64)
    n_ch = int(ch.max()) + 1 if ch.size else 1
    ceil = float(ceiling_counts) if ceiling_counts is not None else 0.98 * float(np.nanmax(x))
    pairs = [(i, j) for i, j in exposure_pairs(t, max_ratio=1e9)]
    if not pairs:
        raise BadInputError("linearity", "no exposure pairs")
    logs = np.array([np.log(t[j] / t[i]) for i, j in pairs])
    best = np.min(np.abs(logs - np.log(ratio)))
    chosen = [pr for pr, lg in zip(pairs, logs, strict=True)
              if abs(abs(lg - np.log(ratio)) - best) < 1e-6]
    k = float(np.exp(logs[pairs.index(chosen[0])]))
    if bins is None:
        bins = np.geomspace(10.0, max(ceil + offset_counts, 20.0), 49)
    bins = np.asarray(bins, np.float64)
    nb = len(bins) - 1
    xs_all, r_all, c_all = [], [], []
    for i, j in chosen:
        xi, xj = x[i], x[j]
        ok = np.isfinite(xi) & np.isfinite(xj) & (xi > 0) & (xj > 0) & (xj < ceil)
        a, b = xi[ok], xj[ok]
        cc = ch[ok]
        if linearize is not None:
            la = np.empty_like(a)
            lb = np.empty_like(b)
            for c in range(n_ch):
                s = cc == c
                la[s] = linearize(a[s], c)
                lb[s] = linearize(b[s], c)
            rr = lb / (k * la)
        else:
            rr = b / (k * a)
        xs_all.append(a + offset_counts)
        r_all.append(rr)
        c_all.append(cc)
    xs = np.concatenate(xs_all)
    rr = np.concatenate(r_all)
    cc = np.concatenate(c_all)
    med = np.full((n_ch, nb), np.nan)
    q1 = np.full((n_ch, nb), np.nan)
    q3 = np.full((n_ch, nb), np.nan)
    n = np.zeros((n_ch, nb), np.int64)
    b_idx = np.searchsorted(bins, xs) - 1
    for c in range(n_ch):
        for bi in range(nb):
            s = (cc == c) & (b_idx == bi) & np.isfinite(rr)
            n[c, bi] = int(s.sum())
            if n[c, bi] >= min_count:
                q1[c, bi], med[c, bi], q3[c, bi] = np.percentile(rr[s], [25, 50, 75])
    return {"bin_centres_counts": np.sqrt(bins[:-1] * bins[1:]), "median": med, "p25": q1,
            "p75": q3, "n": n, "ratio": k, "pairs": [(float(t[i]), float(t[j]))
                                                     for i, j in chosen]}


@dataclass
class SeriesSamples:
    """Net signals of a fixed pixel sample at every integration time of a series.

    Attributes
    ----------
    times_s : (K,) sorted; samples, variances : (K, P) [counts], [counts^2]; n_repeats : (K,)
    channels : (P,) channel of each sampled pixel; indices : (P,) flat pixel indices
    offset_counts : mean dark level removed [counts]; shape : (H, W)
    """

    times_s: np.ndarray
    samples: np.ndarray
    variances: np.ndarray
    n_repeats: np.ndarray
    channels: np.ndarray
    indices: np.ndarray
    offset_counts: float
    shape: tuple[int, int]


def series_samples(levels, *, full_scale: float, pattern: str | None = None, dark=None,
                   n_samples: int = 60_000, seed: int = 0, shape=None) -> SeriesSamples:
    """Stream a series (one level at a time) keeping the mean and variance of a pixel sample.

    ``dark`` is a :class:`~skycast.characterise.dark.DarkResult` (a_ij(t) removed per pixel,
    hot pixels left out of the sample) or a scalar bias [counts]; the window's low end is
    sensitive to it, so give the dark series (or 0-ms bias frames in the series: without a
    dark their per-pixel mean is the bias). Signal that does not scale with integration time
    (the smear of an interline CCD, a wrong dark level) reads as nonlinearity at the low end:
    record the series at integration times long against the smear (``rows x transfer time``).
    """
    from skycast.characterise.dark import DarkResult
    from skycast.characterise.stack import channel_index, level_stats, sample_indices

    times, vals, vars_, reps = [], [], [], []
    idx = ch = None
    offset = 0.0
    bias_sample = None  # the 0-ms bias frames' per-pixel mean at the sample (no dark given)
    for level in levels:
        st = level_stats(level, shape=shape, full_scale=full_scale)
        shape = st.mean.shape
        if idx is None:
            idx = sample_indices(shape, n_samples, pattern=pattern, seed=seed)
            if isinstance(dark, DarkResult):  # hot pixels: their dark model is the least sure
                idx = idx[~dark.hot.ravel()[idx]]
            ch = channel_index(shape, pattern).ravel()[idx]
        mean = st.mean.ravel()[idx]
        if st.exposure_s == 0:  # bias frames: the bias when no dark is given, never a pair
            if times:
                raise BadInputError(st.sources[0], "bias frames (0 ms) must come before the "
                                    "lit levels")
            if dark is None:
                bias_sample = mean.astype(np.float64)
                offset = float(np.mean(st.mean))
            continue
        if bias_sample is not None:
            ref = bias_sample
        elif isinstance(dark, DarkResult):
            ref = dark.reference([st.exposure_s])[0].ravel()[idx]
            offset = float(np.mean(dark.bias))
        else:
            ref = float(dark or 0.0)
            offset = ref
        times.append(st.exposure_s)
        vals.append(mean - ref)
        vars_.append(st.var.ravel()[idx] if st.n > 1 else np.full(idx.size, np.nan))
        reps.append(st.n)
    if len(times) < 2:
        raise BadInputError("linearity series", "needs frames at two or more integration times")
    o = np.argsort(times)
    return SeriesSamples(np.asarray(times)[o], np.stack(vals)[o], np.stack(vars_)[o],
                         np.asarray(reps)[o], ch, idx, offset, tuple(shape))
