"""Photoresponse linearity from exposure pairs of a steady scene (seed section 2.5.4).

The seed's test (fig. 2.8): for a steady scene (thin overcast) imaged at integration times
t and k t, the linear model (eq. 2.5) predicts that the net signal scales with k; "the ratio
between a 6 ms exposure and a modeled 6 ms exposure generated from a 1.5 ms exposure, as a
function of measured value in the 1.5 ms image", per colour, shows where it does not. The seed
found "significant non-linearity effects" below 100 counts and chose 10-90 % of full scale
(409-3686 counts) as "sufficiently linear" for the HDR composite.

Here the same pairs determine the response deviation everywhere at once. With net signals
``x = c - a`` (dark removed) of one pixel at times t_i < t_j, write the recorded signal as
``x = x_lin (1 + d(x))`` and ``h = ln(1 + d)``; then

.. math:: \\ln x_j - \\ln x_i - \\ln(t_j / t_i) = h(x_j) - h(x_i)

for every pixel and pair. :func:`fit_response` solves these equations (weighted least squares,
``h`` piecewise linear in ``ln x`` on log-spaced nodes, a small second-difference penalty, the
gauge ``h = 0`` on the middle of the range, two passes rejecting outliers such as moving
cloud), and the *linear window* is the interval around the middle where ``|d| <= tolerance``.
The same equations are Debevec and Malik's (1997) with the unknown radiances eliminated by
differencing, so the code runs unchanged on 8-bit JPEG brackets (``a = 0``, codes as ``x``),
where ``g(z) = ln z - h(z)`` is the log inverse response that
:func:`skycast.imaging.response.recover_response` recovers.

The pairs of a series' times (:func:`exposure_pairs`), the seed's fig. 2.8 statistic itself
(:func:`ratio_curve`) and the pixel sample of a series (:func:`series_samples`) are in
:mod:`skycast.characterise.exposure_series`, re-exported here.

References
----------
Urquhart (2014), section 2.5.4, eqs. 2.5-2.6, fig. 2.8.
Debevec, P. E. and Malik, J. (1997), Recovering high dynamic range radiance maps from
photographs, SIGGRAPH 97, doi:10.1145/258734.258884.
Mitsunaga, T. and Nayar, S. K. (1999), Radiometric self calibration, CVPR 1999,
doi:10.1109/CVPR.1999.786966.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from skycast.characterise.exposure_series import (  # noqa: F401 - re-exported
    SeriesSamples,
    exposure_pairs,
    ratio_curve,
    series_samples,
)
from skycast.errors import BadInputError

__all__ = ["ResponseFit", "fit_response", "ratio_curve", "exposure_pairs", "window_from_h",
           "contiguous_run"]


@dataclass
class ResponseFit:
    """Result of :func:`fit_response`.

    Attributes
    ----------
    nodes_counts : (M,) net signal at the nodes [counts above the dark level]
    h : (C, M) log response deviation ``ln(1 + d)`` per channel [1]; ``h_pooled`` (M,) all
    supported : (C, M) bool, nodes with data nearby (outside them ``h`` is extrapolated)
    channels : list of channel names
    window_counts : (low, high) raw counts of the pooled linear window (``offset_counts`` added)
    window_channel : {channel: (low, high)} raw counts
    tolerance : |d| bound of the window [1]
    offset_counts : dark level added to net signals to give raw counts [counts]
    n_equations : pixel-pair equations used (after rejection)
    rms_residual : RMS of the residuals in units of their expected noise (about 1 when the
        noise model holds)
    """

    nodes_counts: np.ndarray
    h: np.ndarray
    h_pooled: np.ndarray
    supported: np.ndarray
    channels: list[str]
    window_counts: tuple[float, float]
    window_channel: dict[str, tuple[float, float]]
    tolerance: float
    offset_counts: float
    n_equations: int
    rms_residual: float
    pairs: list[tuple[float, float]] = field(default_factory=list)

    def deviation(self, x, channel: int | None = None) -> np.ndarray:
        """Relative deviation ``d`` at net signal ``x`` [counts] (pooled, or one channel)."""
        h = self.h_pooled if channel is None else self.h[channel]
        u = np.log(np.clip(np.asarray(x, np.float64), self.nodes_counts[0], None))
        return np.expm1(np.interp(u, np.log(self.nodes_counts), h))

    def log_inverse_response(self, x, channel: int | None = None) -> np.ndarray:
        """``g(x) = ln x - h(x)``: the log of the linear signal that gives ``x`` (up to a
        constant), comparable with Debevec-Malik's g."""
        x = np.asarray(x, np.float64)
        return np.log(x) - np.log1p(self.deviation(x, channel))

    def summary(self) -> dict:
        lo, hi = self.window_counts
        return {
            "linear_window_counts": [float(lo), float(hi)],
            "linear_window_tolerance": float(self.tolerance),
            "linear_window_channel_counts": {k: [float(a), float(b)]
                                             for k, (a, b) in self.window_channel.items()},
            "linearity_equations": int(self.n_equations),
            "linearity_rms_residual": float(self.rms_residual),
        }



def _interp_weights(u: np.ndarray, nodes_u: np.ndarray):
    m = len(nodes_u)
    k = np.clip(np.searchsorted(nodes_u, u) - 1, 0, m - 2)
    f = np.clip((u - nodes_u[k]) / (nodes_u[k + 1] - nodes_u[k]), 0.0, 1.0)
    return k, f


def _rows(xi, xj, nodes_u):
    """Indices (4, n) and coefficients (4, n) of h(x_j) - h(x_i) in the node values."""
    ki, fi = _interp_weights(np.log(xi), nodes_u)
    kj, fj = _interp_weights(np.log(xj), nodes_u)
    idx = np.stack([kj, kj + 1, ki, ki + 1])
    coef = np.stack([1 - fj, fj, -(1 - fi), -fi])
    return idx, coef


def contiguous_run(ok: np.ndarray, centre: int) -> tuple[int, int] | None:
    """First and last index of the run of True in ``ok`` that holds ``centre`` (None when
    ``ok[centre]`` is False): the widest interval of nodes around the middle that pass a test,
    as the linear windows take it."""
    ok = np.asarray(ok, bool)
    if not ok[centre]:
        return None
    bad = np.flatnonzero(~ok)
    before, after = bad[bad < centre], bad[bad > centre]
    return (int(before[-1]) + 1 if before.size else 0,
            int(after[0]) - 1 if after.size else len(ok) - 1)


def window_from_h(nodes_counts: np.ndarray, h: np.ndarray, tolerance: float,
                  centre: float, supported: np.ndarray | None = None) -> tuple[float, float]:
    """Net-signal interval around ``centre`` where ``|expm1(h)| <= tolerance`` (interpolated).

    Only the supported nodes (data nearby) are judged; an unsupported node between two
    supported ones is bridged (``h`` there is the penalised interpolation between them). A
    uniformly lit flat series puts every level in a narrow band of counts, so most nodes lie
    between levels: the window then runs over the levels, from the lowest to the highest one
    within the tolerance, and ends at the outermost supported node when the deviation never
    exceeds it. Returns (low, high) net counts.
    """
    keep = (np.ones(len(nodes_counts), bool) if supported is None
            else np.asarray(supported, bool))
    if not keep.any():
        return float("nan"), float("nan")
    x = np.asarray(nodes_counts, np.float64)[keep]
    d = np.abs(np.expm1(np.asarray(h, np.float64)[keep]))
    ok = d <= tolerance
    u = np.log(x)
    c = int(np.argmin(np.abs(u - np.log(centre))))
    run = contiguous_run(ok, c)
    if run is None:
        return float("nan"), float("nan")
    lo, hi = run

    def cross(a, b):  # node a inside, node b outside (or the end)
        if b < 0 or b >= len(u):
            return float(x[a])
        da, db = d[a], d[b]
        f = (tolerance - da) / (db - da) if db != da else 0.0
        return float(np.exp(u[a] + f * (u[b] - u[a])))

    return cross(lo, lo - 1), cross(hi, hi + 1)


def fit_response(
    times_s: Sequence[float],
    samples,
    *,
    channels=None,
    channel_names: Sequence[str] | None = None,
    variances=None,
    n_repeats=None,
    ceiling_counts: float | None = None,
    offset_counts: float = 0.0,
    max_ratio: float = 4.5,
    min_counts: float = 5.0,
    n_nodes: int = 48,
    smoothness: float = 0.1,
    tolerance: float = 0.01,
    gauge_counts: tuple[float, float] | None = None,
    reject_sigma: float = 4.0,
    floor_var: float = 1e-6,
    min_support: int = 20,
) -> ResponseFit:
    """Fit the response deviation ``h = ln(1 + d)`` from exposure pairs (module docstring).

    Parameters
    ----------
    times_s : (K,) integration times [s] (any order, distinct)
    samples : (K, P) net signal of P pixels at each time [counts above the dark level; for
        8-bit JPEG the codes themselves]
    channels : (P,) int channel of each pixel (None: one channel)
    channel_names : names of the channels (default ``ch0, ch1, ...``)
    variances : (K, P) temporal variance of the pixel's single frames [counts^2] (None: the
        1/12 count^2 of rounding); with ``n_repeats`` the variance of the K means
    n_repeats : (K,) frames averaged per time (default 1)
    ceiling_counts : net signals at or above this are saturated and left out (default 98 % of
        the largest value in ``samples``)
    offset_counts : dark level added to the window's ends to give raw counts [counts]
    max_ratio : longest pair ratio t_j / t_i used
    min_counts : net signals below this are left out [counts]
    n_nodes : nodes of ``h`` (log-spaced from the smallest to the largest used signal)
    smoothness : weight of the second-difference penalty relative to the data
    tolerance : |d| bound of the linear window (0.01: 1 %)
    gauge_counts : (low, high) net signal [counts] whose nodes define ``h = 0``: the gain of the
        middle of the range is "linear" (default 25 % to 60 % of the ceiling; pass 25 % to 60 %
        of full scale to compare cameras)
    reject_sigma : second pass drops equations beyond this many weighted RMS residuals
    floor_var : variance floor of each ``ln x`` [1] (model error; keeps weights finite)
    min_support : a node needs this many signals in each cell beside it, else it is
        unsupported and ends the window (a scene whose signals at one integration time span
        less than the step to the next leaves gaps the pairs cannot fill: use closer times)

    Returns
    -------
    ResponseFit

    Raises
    ------
    BadInputError
        Fewer than two times, shapes that do not match, or too few usable pairs.
    """
    t = np.asarray(times_s, np.float64)
    x = np.asarray(samples, np.float64)
    if x.ndim != 2 or x.shape[0] != t.size or t.size < 2:
        raise BadInputError("linearity", f"need (K >= 2, P) samples for K times, got "
                            f"{x.shape} for {t.size} times")
    p = x.shape[1]
    ch = np.zeros(p, np.int64) if channels is None else np.asarray(channels, np.int64)
    n_ch = int(ch.max()) + 1 if ch.size else 1
    names = list(channel_names) if channel_names else [f"ch{c}" for c in range(n_ch)]
    reps = np.ones(t.size) if n_repeats is None else np.asarray(n_repeats, np.float64)
    v = np.full(x.shape, np.nan) if variances is None else np.asarray(variances, np.float64)
    v = np.where(np.isfinite(v), v, 1.0 / 12.0)  # unknown: the rounding variance
    var_ln = v / reps[:, None] / np.maximum(x, 1e-3) ** 2 + floor_var
    fin = np.isfinite(x)
    ceil = float(ceiling_counts) if ceiling_counts is not None else 0.98 * float(
        np.nanmax(np.where(fin, x, -np.inf)))
    usable = fin & (x >= min_counts) & (x < ceil)
    if not usable.any():
        raise BadInputError("linearity", f"no signal between {min_counts:g} and {ceil:g} counts")
    x_lo = float(np.min(x[usable]))
    x_hi = float(np.max(x[usable]))
    nodes_u = np.linspace(np.log(x_lo), np.log(x_hi), n_nodes)
    m = n_nodes
    pairs = exposure_pairs(t, max_ratio=max_ratio)
    if not pairs:
        raise BadInputError("linearity", f"no exposure pairs within a ratio of {max_ratio:g}")
    g_lo, g_hi = gauge_counts if gauge_counts is not None else (0.25 * ceil, 0.6 * ceil)
    gauge = (np.exp(nodes_u) >= g_lo) & (np.exp(nodes_u) <= g_hi)
    if not gauge.any():
        gauge[int(np.argmin(np.abs(np.exp(nodes_u) - 0.4 * ceil)))] = True
    d2 = np.zeros((m - 2, m))
    for r in range(m - 2):
        d2[r, r: r + 3] = (1.0, -2.0, 1.0)
    pen = d2.T @ d2

    def equations(sel_ch: np.ndarray):
        """All pixel-pair equations of the selected pixels: (idx (4, n), coef (4, n), w, y)."""
        parts = []
        for i, j in pairs:
            ok = usable[i] & usable[j] & sel_ch
            if not ok.any():
                continue
            xi, xj = x[i, ok], x[j, ok]
            y = np.log(xj) - np.log(xi) - np.log(t[j] / t[i])
            w = 1.0 / (var_ln[i, ok] + var_ln[j, ok])
            idx, coef = _rows(xi, xj, nodes_u)
            parts.append((idx, coef, w, y))
        if not parts:
            return None
        return (np.concatenate([q[0] for q in parts], axis=1),
                np.concatenate([q[1] for q in parts], axis=1),
                np.concatenate([q[2] for q in parts]), np.concatenate([q[3] for q in parts]))

    def normal(eq, keep=None):
        idx, coef, w, y = eq
        if keep is not None:
            idx, coef, w, y = idx[:, keep], coef[:, keep], w[keep], y[keep]
        ata = np.zeros(m * m)
        aty = np.zeros(m)
        for a in range(4):
            wa = w * coef[a]
            aty += np.bincount(idx[a], weights=wa * y, minlength=m)
            for b in range(4):
                ata += np.bincount(idx[a] * m + idx[b], weights=wa * coef[b], minlength=m * m)
        # support: data points in the two cells either side of each node (a node between
        # the narrow bands of a scene without contrast is not determined by the pairs)
        cells = np.bincount(idx[[0, 2]].ravel(), minlength=m)[: m - 1]  # cell k: nodes k, k+1
        left = np.concatenate([[np.inf], cells])  # the cell below each node (none at 0)
        right = np.concatenate([cells, [np.inf]])
        support = np.minimum(left, right)
        return ata.reshape(m, m), aty, support, y.size

    def solve_normal(ata, aty):
        scale = np.trace(ata) / m if np.trace(ata) > 0 else 1.0
        g_row = gauge.astype(np.float64) / gauge.sum()
        lhs = ata + smoothness * scale * pen + scale * m * np.outer(g_row, g_row)
        sol = np.linalg.solve(lhs + 1e-12 * scale * np.eye(m), aty)
        return sol - np.sum(sol[gauge]) / gauge.sum()

    def residual_z(eq, sol):
        idx, coef, w, y = eq
        return (y - np.sum(coef * sol[idx], axis=0)) * np.sqrt(w)

    hs = np.full((n_ch, m), np.nan)
    sup = np.zeros((n_ch, m), bool)
    tot_ata = np.zeros((m, m))
    tot_aty = np.zeros(m)
    tot_sup = np.zeros(m)
    kept_eqs = []
    n_total = 0
    for c in range(n_ch):
        eq = equations(ch == c)
        if eq is None or eq[3].size < 10:
            continue
        ata, aty, support, n = normal(eq)
        first = solve_normal(ata, aty)
        z = residual_z(eq, first)  # second pass: drop outliers (moving cloud, defects)
        s = 1.4826 * float(np.median(np.abs(z)))
        keep = np.abs(z) <= reject_sigma * max(s, 1e-12)
        ata, aty, support, n = normal(eq, keep)
        hs[c] = solve_normal(ata, aty)
        sup[c] = support >= min_support
        tot_ata += ata
        tot_aty += aty
        tot_sup += support
        n_total += n
        kept_eqs.append((eq, keep))
    if n_total < 10:
        raise BadInputError("linearity", "too few pixel pairs with usable signal in both "
                            "exposures (need a steady scene spanning the count range)")
    pooled_h = solve_normal(tot_ata, tot_aty)
    ssr = 0.0
    for eq, keep in kept_eqs:
        z = residual_z(eq, pooled_h)[keep]
        ssr += float(np.sum(z * z))
    pooled = (pooled_h, tot_sup >= min_support, n_total, float(np.sqrt(ssr / n_total)))
    nodes = np.exp(nodes_u)
    centre = float(np.exp(np.mean(nodes_u[gauge])))
    lo, hi = window_from_h(nodes, pooled[0], tolerance, centre, pooled[1])
    win_ch = {}
    for c in range(n_ch):
        if np.all(np.isfinite(hs[c])):
            a, b = window_from_h(nodes, hs[c], tolerance, centre, sup[c])
            win_ch[names[c] if c < len(names) else f"ch{c}"] = (a + offset_counts,
                                                                 b + offset_counts)
    return ResponseFit(nodes, hs, pooled[0], sup, names[:n_ch],
                       (lo + offset_counts, hi + offset_counts), win_ch, float(tolerance),
                       float(offset_counts), int(pooled[2]), float(pooled[3]),
                       [(float(t[i]), float(t[j])) for i, j in pairs])

