"""Photon transfer curve: gain, read noise, full well and dynamic range (seed 2.5.1, 2.5.6).

The seed's fig. 2.11a: "system noise as a function of pixel value (in counts) was quantified by
computing the pixel-by-pixel mean ... into bins 0 to 4095, and finally by taking the median
sigma of each bin", compared with the shot-noise limit for the gain g of 0.174 counts per
electron. Here every pixel of every level of a flat series contributes its mean net signal
``mu`` (dark removed) and unbiased temporal variance ``s^2`` to 1-count bins of ``mu`` per
colour channel (:class:`PTCBins`, running sums, so a series is never held in memory), and
:func:`fit_ptc` fits the photon transfer relation

.. math:: \\sigma^2 = K \\mu + \\sigma_r^2 \\qquad (K = g \\text{ counts per electron})

by weighted least squares over the bins of the linear part of the response. The mean of the
variances per bin is used (unbiased; the median of sigma is not). Then

- ``gain_e_per_count = 1 / K``;
- read noise from the variance of the lowest level less its shot noise ``K mu`` when that level
  is nearly dark, else from the intercept; 1/12 count^2 of rounding removed;
- saturation: the mean signal where the temporal variance collapses to half its maximum above
  the fit range (:func:`saturation_from_bins`), ``full_well_e = mu_sat / K``;
- dynamic range ``20 log10(mu_sat / sigma_r)`` [dB] (the seed measured 61 dB for one exposure).

References
----------
Janesick, J. R. (2007), Photon Transfer, SPIE Press, doi:10.1117/3.725073.
EMVA Standard 1288, release 4.0 (2021), https://www.emva.org/standards-technology/emva-1288/
Urquhart (2014), sections 2.5.1 and 2.5.6, fig. 2.11a.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skycast.characterise.dark import QUANTISATION_VAR
from skycast.errors import BadInputError

__all__ = ["PTCBins", "PTCFit", "fit_ptc", "saturation_from_bins", "linearized_bins"]


class PTCBins:
    """Running per-channel sums of pixel means and variances in 1-count bins of the mean.

    Parameters
    ----------
    n_channels : int
    full_scale : largest count; bins 0..full_scale of the net mean
    """

    def __init__(self, n_channels: int, full_scale: float):
        self.n_channels = int(n_channels)
        self.n_bins = int(full_scale) + 1
        shape = (self.n_channels, self.n_bins)
        self.n = np.zeros(shape)
        self.s_mu = np.zeros(shape)
        self.s_var = np.zeros(shape)
        self.s_var2 = np.zeros(shape)
        self.levels: list[dict] = []

    def add(self, mu: np.ndarray, var: np.ndarray, channels: np.ndarray, *, exposure_s: float,
            n_frames: int, mask: np.ndarray | None = None) -> None:
        """Fold one level's (H, W) net means [counts] and temporal variances [counts^2] in."""
        ok = np.isfinite(mu) & np.isfinite(var) & (mu >= 0)
        if mask is not None:
            ok &= mask
        m = mu[ok]
        v = var[ok]
        c = channels[ok].astype(np.int64)
        key = c * self.n_bins + np.minimum(m, self.n_bins - 1).astype(np.int64)
        size = self.n_channels * self.n_bins
        shape = (self.n_channels, self.n_bins)
        self.n += np.bincount(key, minlength=size).reshape(shape)
        self.s_mu += np.bincount(key, weights=m, minlength=size).reshape(shape)
        self.s_var += np.bincount(key, weights=v, minlength=size).reshape(shape)
        self.s_var2 += np.bincount(key, weights=v * v, minlength=size).reshape(shape)
        cn = np.bincount(c, minlength=self.n_channels)
        cm = np.bincount(c, weights=m, minlength=self.n_channels)
        cv = np.bincount(c, weights=v, minlength=self.n_channels)
        lv = {"exposure_s": float(exposure_s), "n_frames": int(n_frames)}
        for k in range(self.n_channels):
            lv[f"mean_{k}"] = float(cm[k] / cn[k]) if cn[k] else float("nan")
            lv[f"var_{k}"] = float(cv[k] / cn[k]) if cn[k] else float("nan")
        lv["mean"] = float(m.mean()) if m.size else float("nan")
        lv["var"] = float(v.mean()) if v.size else float("nan")
        self.levels.append(lv)

    def curve(self, channel: int | None = None, *, min_pixels: int = 20):
        """(mu, var, n) per bin of at least ``min_pixels`` pixels (channel or pooled).

        Neighbouring 1-count bins are merged, in order of signal, until each holds
        ``min_pixels`` (a small sensor spreads few pixels over each count).
        """
        if channel is None:
            n, sm, sv = self.n.sum(0), self.s_mu.sum(0), self.s_var.sum(0)
        else:
            n, sm, sv = self.n[channel], self.s_mu[channel], self.s_var[channel]
        nz = np.flatnonzero(n > 0)
        if nz.size == 0:
            return np.empty(0), np.empty(0), np.empty(0)
        cum = np.cumsum(n[nz])
        group = np.floor_divide(cum - 1, max(1, int(min_pixels))).astype(np.int64)
        group = np.unique(group, return_inverse=True)[1].ravel()  # dense ids: one per group
        gn = np.bincount(group, weights=n[nz])
        gm = np.bincount(group, weights=sm[nz])
        gv = np.bincount(group, weights=sv[nz])
        ok = gn >= min_pixels
        return gm[ok] / gn[ok], gv[ok] / gn[ok], gn[ok]


@dataclass
class PTCFit:
    """Photon transfer fit of one channel (or pooled).

    Attributes
    ----------
    gain_counts_per_e : K [counts e-1]
    gain_e_per_count : 1 / K [e- count-1]
    read_noise_counts : sigma_r [counts]
    read_noise_method : 'lowest level' or 'intercept'
    intercept_counts2 : fitted intercept [counts^2]
    saturation_counts : mean net signal where the variance collapses [counts] (NaN: not reached)
    full_well_e : saturation_counts / K [e-]
    dynamic_range_db : 20 log10(saturation / read noise)
    fit_range_counts : (low, high) net signal of the fitted bins
    n_bins : bins fitted
    gain_rel_se : standard error of the slope K relative to K [1] (scatter-scaled; NaN with
        three bins)
    """

    gain_counts_per_e: float
    gain_e_per_count: float
    read_noise_counts: float
    read_noise_method: str
    intercept_counts2: float
    saturation_counts: float
    full_well_e: float
    dynamic_range_db: float
    fit_range_counts: tuple[float, float]
    n_bins: int
    gain_rel_se: float = float("nan")

    def summary(self) -> dict:
        return {"gain_e_per_count": self.gain_e_per_count,
                "gain_counts_per_e": self.gain_counts_per_e,
                "read_noise_counts": self.read_noise_counts,
                "read_noise_method": self.read_noise_method,
                "full_well_e": self.full_well_e,
                "saturation_counts": self.saturation_counts,
                "dynamic_range_db": self.dynamic_range_db,
                "ptc_fit_range_counts": list(self.fit_range_counts),
                "gain_rel_se": self.gain_rel_se}


def saturation_from_bins(bins: PTCBins, channel: int | None, *, above: float,
                         width: float, min_pixels: int = 1, drop: float = 0.5,
                         min_window_pixels: int = 50) -> float:
    """Mean signal where the temporal variance collapses at saturation [counts]; NaN if never.

    The bins above ``above`` are averaged (pixel-weighted) over windows ``width`` counts wide;
    from the window of largest variance upward, the saturation signal is where the variance
    first falls below ``drop`` x that maximum (linear interpolation between windows). A
    compressive response flattens the variance before the well fills, so the maximum itself
    (EMVA 1288's saturation point) is ill-defined on a plateau; the collapse is not. Windows
    of fewer than ``min_window_pixels`` pixels are left out.
    """
    mu, var, n = bins.curve(channel, min_pixels=min_pixels)
    sel = mu > above
    mu, var, n = mu[sel], var[sel], n[sel]
    if mu.size < 3:
        return float("nan")
    edges = np.arange(mu.min(), mu.max() + width, width)
    k = np.clip(np.searchsorted(edges, mu, side="right") - 1, 0, len(edges) - 1)
    sn = np.bincount(k, weights=n, minlength=len(edges))
    sv = np.bincount(k, weights=n * var, minlength=len(edges))
    sm = np.bincount(k, weights=n * mu, minlength=len(edges))
    # windows in the sparse tails between a flat's levels hold a few pixels whose variance
    # estimates scatter by their chi-square: they neither set the maximum nor the collapse
    ok = np.flatnonzero(sn >= max(min_window_pixels, 1))
    if ok.size < 3:
        return float("nan")
    wm, wv = sm[ok] / sn[ok], sv[ok] / sn[ok]
    i = int(np.argmax(wv))
    below = np.flatnonzero(wv[i:] < drop * wv[i])
    if below.size == 0:
        return float("nan")
    j = i + int(below[0])
    v0, v1 = wv[j - 1], wv[j]
    f = (v0 - drop * wv[i]) / (v0 - v1) if v0 != v1 else 1.0
    return float(wm[j - 1] + f * (wm[j] - wm[j - 1]))


def linearized_bins(nodes_counts, h):
    """A ``linearize`` for :func:`fit_ptc` from a response fit: ``s = x exp(-h(x))`` and
    ``var_s = var_x (ds/dx)^2`` with ``ds/dx = exp(-h) (1 - dh/d ln x)`` (``h`` piecewise
    linear in ``ln x`` on the nodes, its slope from finite differences)."""
    u = np.log(np.asarray(nodes_counts, np.float64))
    hh = np.asarray(h, np.float64)
    dh = np.gradient(hh, u)

    def f(mu, var):
        x = np.clip(mu, np.exp(u[0]), None)
        lx = np.log(x)
        hx = np.interp(lx, u, hh)
        slope = np.exp(-hx) * (1.0 - np.interp(lx, u, dh))
        return x * np.exp(-hx), var * slope**2

    return f


def fit_ptc(bins: PTCBins, *, fit_range: tuple[float, float], channel: int | None = None,
            min_pixels: int = 50, lowest_dark_fraction: float = 0.02,
            linearize=None) -> PTCFit:
    """Fit sigma^2 = K mu + sigma_r^2 over the bins with ``fit_range[0] <= mu <= fit_range[1]``.

    Parameters
    ----------
    bins : PTCBins
    fit_range : (low, high) net signal of the linear part [counts]
    channel : channel index, or None for all channels pooled
    min_pixels : bins with fewer pixels are left out
    lowest_dark_fraction : the lowest level gives the read noise when its mean is below this
        fraction of the saturation signal
    linearize : optional ``(mu, var) -> (mu_lin, var_lin)`` mapping the bins through a measured
        response first (:func:`linearized_bins`), so the whole linear window can be fitted

    Raises
    ------
    BadInputError
        Fewer than three usable bins in the fit range.
    """
    mu_raw, var_raw, n = bins.curve(channel, min_pixels=min_pixels)
    mu, var = linearize(mu_raw, var_raw) if linearize is not None else (mu_raw, var_raw)
    lo, hi = fit_range
    sel = (mu >= lo) & (mu <= hi) & np.isfinite(mu) & np.isfinite(var)
    if sel.sum() < 3:
        raise BadInputError("flat series", f"only {int(sel.sum())} photon-transfer bins with at "
                            f"least {min_pixels} pixels between {lo:.0f} and {hi:.0f} counts: "
                            "need uniformly lit levels across the linear range")
    x, y, nn = mu[sel], var[sel], n[sel]
    coef = np.polyfit(x, y, 1, w=np.sqrt(nn) / y)
    for _ in range(2):  # weights from the model: var of a bin's mean variance ~ 2 s^4 / n
        model = np.maximum(np.polyval(coef, x), 1e-6)
        coef = np.polyfit(x, y, 1, w=np.sqrt(nn) / model)
    k, c0 = float(coef[0]), float(coef[1])
    rel_se = float("nan")
    if x.size > 3:  # standard error of the slope, scaled by the scatter about the fit
        cov = np.polyfit(x, y, 1, w=np.sqrt(nn) / model, cov=True)[1]
        rel_se = float(np.sqrt(max(cov[0, 0], 0.0)) / abs(k)) if k else float("nan")
    if k <= 0:
        raise BadInputError("flat series", "the photon transfer curve does not rise with the "
                            "signal: are the frames lit?")
    width = max(16.0, 0.01 * bins.n_bins)
    sat = saturation_from_bins(bins, channel, above=hi, width=width)
    if not np.isfinite(sat):  # a fit range up to the last unclipped level leaves too few
        sat = saturation_from_bins(bins, channel, above=0.9 * hi, width=width)  # bins above
    # read noise: the lowest level if it is nearly dark, else the intercept
    lev = bins.levels
    key_m = "mean" if channel is None else f"mean_{channel}"
    key_v = "var" if channel is None else f"var_{channel}"
    low = min(lev, key=lambda d: d[key_m]) if lev else None
    ref = sat if np.isfinite(sat) else hi
    if low is not None and np.isfinite(low[key_m]) and low[key_m] < lowest_dark_fraction * ref:
        rn2 = low[key_v] - k * max(low[key_m], 0.0) - QUANTISATION_VAR
        method = "lowest level"
    else:
        rn2 = c0 - QUANTISATION_VAR
        method = "intercept"
    rn = float(np.sqrt(max(rn2, 0.0)))
    fw = sat / k if np.isfinite(sat) else float("nan")
    dr = 20 * np.log10(sat / rn) if np.isfinite(sat) and rn > 0 else float("nan")
    return PTCFit(k, 1.0 / k, rn, method, c0, sat, fw, float(dr), (float(x.min()), float(x.max())),
                  int(sel.sum()), rel_se)
