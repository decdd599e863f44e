"""One streaming pass over a flat-field series: photon transfer, linearity, PRNU, flat reference.

A flat series is uniformly lit frames at several integration times, at least two repeats each
(seed sections 2.5.1-2.5.4 use the same 25 times as the dark series, ten repeats). Each level is
folded into a per-pixel mean and temporal variance (:mod:`.stack`), the dark level is removed
(the dark reference a_ij(t) of :mod:`.dark`, a given bias, or a bias estimated from the levels'
means against time), and the level feeds

- the photon-transfer bins (:class:`~skycast.characterise.ptc.PTCBins`),
- a fixed random sample of pixels for the exposure-pair response fit
  (:func:`~skycast.characterise.linearity.fit_response`; the flats are pairs of a steady scene),
- running sums of the mean signal and of its variance over the levels in the middle of the
  range, for the PRNU map and the flat reference (:mod:`.prnu`).

The response fit gives the linear window; the photon transfer curve is fitted over the whole
window (when the window spans more than a factor 3; else over 10-70 % of saturation, the flats
then not determining the response between their levels) on the *linearised* signal (mean through the measured response, variance scaled by its
local slope), since a compressive response lowers the variance before it lowers the mean and
would bias the gain.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from skycast.characterise.dark import QUANTISATION_VAR, DarkResult
from skycast.characterise.linearity import (
    ResponseFit,
    contiguous_run,
    fit_response,
    ratio_curve,
    window_from_h,
)
from skycast.characterise.prnu import flat_reference, prnu_map, prnu_percent
from skycast.characterise.ptc import (
    PTCBins,
    PTCFit,
    fit_ptc,
    linearized_bins,
    saturation_from_bins,
)
from skycast.characterise.stack import (
    Level,
    channel_index,
    channel_names,
    level_stats,
    sample_indices,
)
from skycast.errors import BadInputError

__all__ = ["FlatResult", "characterise_flats", "linear_slope_range"]


@dataclass
class FlatResult:
    """Result of :func:`characterise_flats`.

    Attributes
    ----------
    pattern : Bayer pattern or None; ``channels`` its channel names
    ptc : {'pooled' | channel: PTCFit}
    bins : the photon-transfer bins (for fig. 2.11a)
    response : the exposure-pair response fit (None with fewer than 3 levels)
    ratio : fig. 2.8 curve of the flats (:func:`~skycast.characterise.linearity.ratio_curve`)
    prnu : {channel: percent, 'pooled': percent, ...}
    prnu_map : (H, W) float32 gains b_ij [1]
    flat : (H, W) float32 flat reference [1] (mean 1 per channel); ``flat_method`` how
    dark_source : where the dark level came from; ``bias_counts`` its mean [counts]
    read_noise_counts : the read noise reported (from the darks when given)
    prnu_exposures_s : levels summed for the PRNU and the flat
    levels : per-level table (exposure, mean, variance, saturated share)
    bias_frames : the 0-ms frames of the series (count, mean, temporal variance), or None
    warnings : plain sentences on what limits the result (a short signal range, ...)
    window_counts : the linear window [raw counts, bias included] judged at the levels'
        centres (None: not found)
    """

    pattern: str | None
    channels: list[str]
    ptc: dict[str, PTCFit]
    bins: PTCBins
    response: ResponseFit | None
    ratio: dict | None
    prnu: dict
    prnu_map: np.ndarray
    flat: np.ndarray
    flat_method: str
    dark_source: str
    bias_counts: float
    read_noise_counts: float
    prnu_exposures_s: list[float]
    levels: list[dict] = field(default_factory=list)
    full_scale: int = 4095
    bias_frames: dict | None = None
    warnings: list[str] = field(default_factory=list)
    window_counts: tuple[float, float] | None = None

    def summary(self) -> dict:
        p = self.ptc["pooled"]
        out = {
            "gain_e_per_count": p.gain_e_per_count,
            "gain_counts_per_e": p.gain_counts_per_e,
            "read_noise_counts": self.read_noise_counts,
            "read_noise_ptc_counts": p.read_noise_counts,
            "read_noise_ptc_method": p.read_noise_method,
            "full_well_e": p.full_well_e,
            "saturation_counts": p.saturation_counts,
            "dynamic_range_db": (20 * np.log10(p.saturation_counts / self.read_noise_counts)
                                 if np.isfinite(p.saturation_counts) and self.read_noise_counts > 0
                                 else float("nan")),
            "prnu_percent": self.prnu["pooled"],
            "ptc_fit_range_counts": list(p.fit_range_counts),
            "gain_rel_se": p.gain_rel_se,
            "flat_method": self.flat_method,
            "dark_source": self.dark_source,
            "bias_counts": self.bias_counts,
            "n_levels": len(self.levels),
            "n_frames": int(sum(lv["n_frames"] for lv in self.levels)),
            "prnu_exposures_s": self.prnu_exposures_s,
            "warnings": list(self.warnings),
        }
        if self.bias_frames is not None:
            out["bias_frames"] = dict(self.bias_frames)
        if self.response is not None:
            out.update(self.response.summary())
            w = self.window_counts or (float("nan"), float("nan"))
            out["linear_window_counts"] = [float(w[0]), float(w[1])]
        if self.pattern is not None:
            out["channels"] = {
                name: {"gain_e_per_count": self.ptc[name].gain_e_per_count,
                       "read_noise_ptc_counts": self.ptc[name].read_noise_counts,
                       "full_well_e": self.ptc[name].full_well_e,
                       "prnu_percent": self.prnu.get(name, float("nan"))}
                for name in self.channels if name in self.ptc}
        return out


def linear_slope_range(resp: ResponseFit, tolerance: float) -> tuple[float, float]:
    """Net-signal range around the middle where |d| <= tolerance / 2 and the response's local
    slope deviates by at most ``tolerance / 4`` (``|d ln(1 + d) / d ln x|``): the variance
    scales with the square of the slope, so this keeps the photon transfer slope within about
    half the tolerance."""
    x = resp.nodes_counts
    h = resp.h_pooled
    dh = np.gradient(h, np.log(x))
    ok = (np.abs(np.expm1(h)) <= tolerance / 2) & (np.abs(dh) <= tolerance / 4)
    ok &= resp.supported.any(axis=0)
    lo_w, hi_w = (v - resp.offset_counts for v in resp.window_counts)
    centre = np.sqrt(lo_w * hi_w) if np.isfinite(lo_w) and np.isfinite(hi_w) else np.median(x)
    c = int(np.argmin(np.abs(np.log(x) - np.log(centre))))
    run = contiguous_run(ok, c)
    if run is None:
        return float("nan"), float("nan")
    return float(x[run[0]]), float(x[run[1]])


def characterise_flats(
    levels: Iterable[Level],
    *,
    full_scale: float,
    shape: tuple[int, int] | None = None,
    pattern: str | None = None,
    dark: DarkResult | float | None = None,
    hot: np.ndarray | None = None,
    flat_method: str = "uniform",
    ad_halves: bool = False,
    prnu_range: tuple[float, float] = (0.2, 0.7),
    n_samples: int = 60_000,
    tolerance: float = 0.01,
    gauge: tuple[float, float] = (0.25, 0.6),
    seed: int = 0,
    method: str = "auto",
) -> FlatResult:
    """Characterise a flat-field series (module docstring).

    Parameters
    ----------
    levels : iterable of Level, at least two frames each and three or more integration times
        for the linearity (two suffice for the photon transfer curve)
    full_scale : largest raw count
    shape : frame shape (None: the first frame's)
    pattern : Bayer pattern (per-channel results) or None (greyscale)
    dark : a :class:`~skycast.characterise.dark.DarkResult` (per-pixel a_ij(t), its read noise
        and hot pixels are used), a scalar bias [counts], or None (bias estimated: the
        intercept of the levels' mean signal against integration time, over the levels between
        10 % and 60 % of full scale)
    hot : (H, W) bool pixels to leave out (default: the dark result's hot pixels)
    flat_method : 'uniform' (a uniformly lit flat) or 'surface' (a smooth source)
    ad_halves : balance the two A/D halves before the surface fit (seed 2.5.3)
    prnu_range : levels whose median net signal is in this fraction of full scale are summed
        for the PRNU and the flat (EMVA 1288 measures PRNU near half of saturation)
    n_samples : pixels sampled for the linearity fit
    tolerance : |d| bound of the linear window
    gauge : fractions of full scale (net signal) whose mean gain is "linear" (d = 0)
    seed : seed of the pixel sample

    Raises
    ------
    BadInputError
        Naming the file: mixed sizes, counts above full scale, a level with a single frame;
        or too few levels or signal for the photon transfer fit.
    """
    names = channel_names(pattern)
    bins = PTCBins(len(names), full_scale)
    ch_map = None
    sample = None
    s_times: list[float] = []
    s_vals: list[np.ndarray] = []
    s_vars: list[np.ndarray] = []
    s_reps: list[int] = []
    lv_table: list[dict] = []
    s_sum = v_sum = None
    prnu_t: list[float] = []
    closest = None  # (distance to mid-range, t, mean map, var/n map) if no level in range
    darkres = dark if isinstance(dark, DarkResult) else None
    scalar_bias = float(dark) if dark is not None and darkres is None else 0.0
    if hot is None and darkres is not None:
        hot = darkres.hot
    bias_map = None  # per-pixel mean of the 0-ms bias frames (without a dark series)
    bias_info: dict | None = None
    for level in levels:
        st = level_stats(level, shape=shape, full_scale=full_scale, method=method)
        if st.exposure_s == 0:  # bias frames, as a lab records them first
            if s_times:
                raise BadInputError(st.sources[0], "bias frames (0 ms) must come before the "
                                    "lit levels")
            shape = st.mean.shape
            bias_info = {"n_frames": st.n, "sources": [st.sources[0], st.sources[-1]],
                         "mean_counts": float(st.mean.mean()),
                         "temporal_var_counts2": float(np.mean(st.var)) if st.n > 1
                         else float("nan")}
            if dark is None:
                bias_map = st.mean.astype(np.float64)
            del st
            continue
        if st.n < 2:
            raise BadInputError(st.sources[0], f"only one frame at {st.exposure_s * 1e3:g} ms: "
                                "the photon transfer curve needs at least two repeats per "
                                "exposure")
        shape = st.mean.shape
        if ch_map is None:
            ch_map = channel_index(shape, pattern)
            sample = sample_indices(shape, n_samples, pattern=pattern, seed=seed)
            if hot is not None and hot.shape != shape:
                raise BadInputError("dark reference", f"dark reference is {hot.shape[1]}x"
                                    f"{hot.shape[0]} px but the flats are {shape[1]}x"
                                    f"{shape[0]} px")
        t = st.exposure_s
        if darkres is not None:
            net = st.mean - darkres.reference([t])[0]
        elif bias_map is not None:
            net = st.mean - bias_map
        else:
            net = st.mean - scalar_bias
        var = st.var
        mask = None if hot is None else ~hot
        bins.add(net, var, ch_map, exposure_s=t, n_frames=st.n, mask=mask)
        s_times.append(t)
        s_vals.append(net.ravel()[sample].copy())
        s_vars.append(var.ravel()[sample].copy())
        s_reps.append(st.n)
        med = float(np.median(net[::4, ::4]))
        lv_table.append({"exposure_s": t, "n_frames": st.n, "mean_counts": float(net.mean()),
                         "median_counts": med, "temporal_var_counts2": float(np.mean(var)),
                         "saturated_fraction": float(np.max(st.saturated_fraction)),
                         "sources": [st.sources[0], st.sources[-1]]})
        lo, hi = prnu_range[0] * full_scale, prnu_range[1] * full_scale
        if lo <= med <= hi:
            if s_sum is None:
                s_sum = np.zeros(shape, np.float64)
                v_sum = np.zeros(shape, np.float64)
            s_sum += net
            v_sum += var / st.n
            prnu_t.append(t)
        else:
            dist = abs(med - 0.45 * full_scale)
            if s_sum is None and (closest is None or dist < closest[0]):
                closest = (dist, t, net.copy(), var / st.n)
        del st, net, var
    if len(s_times) < 2:
        raise BadInputError("flat series", f"{len(s_times)} integration time(s): the photon "
                            "transfer curve needs flats at two or more")
    order = np.argsort(s_times)
    times = np.asarray(s_times)[order]
    samp = np.stack(s_vals)[order]
    svar = np.stack(s_vars)[order]
    reps = np.asarray(s_reps)[order]
    lv_table = [lv_table[i] for i in order]
    if darkres is not None:
        dark_source = "dark reference"
        bias = float(np.mean(darkres.bias))
    elif dark is not None:
        dark_source = "bias given"
        bias = scalar_bias
    elif bias_map is not None:
        dark_source = f"bias frames (0 ms, {bias_info['n_frames']} frames)"
        bias = float(np.mean(bias_map))
    else:  # intercept of the mean signal against time over the middle levels
        means = np.array([lv["mean_counts"] for lv in lv_table])
        sel = (means > 0.1 * full_scale) & (means < 0.6 * full_scale)
        if sel.sum() < 2:
            sel = np.argsort(np.abs(means - 0.35 * full_scale))[:2]
        bias = float(np.polyfit(times[sel], means[sel], 1)[1])
        dark_source = "estimated from the flats (intercept against integration time)"
        samp = samp - bias
        # shift the bins: the bins hold raw means; move their sums by the bias
        _shift_bins(bins, bias)
        for lv in lv_table:
            lv["mean_counts"] -= bias
            lv["median_counts"] -= bias
    # saturation (preliminary): the pooled variance maximum above a quarter of full scale
    sat0 = saturation_from_bins(bins, None, above=0.25 * full_scale,
                                width=max(16.0, 0.01 * full_scale))
    ceiling = 0.97 * sat0 if np.isfinite(sat0) else None
    # the levels the series gives below saturation (their median net signal)
    med_l = np.array([lv["median_counts"] for lv in lv_table])
    sat_l = np.array([lv["saturated_fraction"] for lv in lv_table])
    top_ok = med_l < (ceiling if ceiling is not None else np.inf)
    use_l = (med_l >= 5.0) & (sat_l < 1e-3) & top_ok
    warnings: list[str] = []
    data_top = float(med_l[use_l].max()) if use_l.any() else float("nan")
    g_counts = (gauge[0] * full_scale, gauge[1] * full_scale)
    if np.isfinite(data_top) and data_top < g_counts[1]:
        # the gauge (d = 0) moves to the same fractions of the series' own top
        g_counts = (gauge[0] * data_top, gauge[1] * data_top)
    if np.isfinite(data_top) and data_top + bias < 0.5 * full_scale:
        warnings.append(f"short range: the flats reach {data_top + bias:.0f} counts "
                        f"({100 * (data_top + bias) / full_scale:.0f} % of full scale); the "
                        "gain is the mean-variance slope over that range and the linear window "
                        "is measured only there: add longer exposures up to saturation")
    resp = ratio = None
    if len(times) >= 3:
        cs = ch_map.ravel()[sample]
        resp = fit_response(times, samp, channels=cs, channel_names=names, variances=svar,
                            n_repeats=reps, ceiling_counts=ceiling, offset_counts=bias,
                            tolerance=tolerance, gauge_counts=g_counts)
        ratio = ratio_curve(times, samp, channels=cs, offset_counts=bias,
                            ceiling_counts=ceiling)
    lin = None
    fr = (float("nan"), float("nan"))
    window = None
    if resp is not None and use_l.sum() >= 2:
        # the response at the levels' centres: a flat puts each level in a narrow band of
        # counts, and inside a band the pairs regress on noisy signals (the slope of h there
        # is noise); between the centres h is the response the pairs measure
        x_l = np.sort(med_l[use_l])
        h_l = np.interp(np.log(x_l), np.log(resp.nodes_counts), resp.h_pooled)
        centre = float(np.sqrt(g_counts[0] * g_counts[1]))
        in_g = (x_l >= g_counts[0]) & (x_l <= g_counts[1])
        if not in_g.any():
            in_g = np.abs(np.log(x_l / centre)) == np.min(np.abs(np.log(x_l / centre)))
        h_l = h_l - float(np.mean(h_l[in_g]))  # the gauge on the levels: d = 0 there
        lo_w, hi_w = window_from_h(x_l, h_l, tolerance, centre)
        if np.isfinite(lo_w) and np.isfinite(hi_w):
            window = (lo_w + bias, hi_w + bias)
        if window is not None and hi_w > 3.0 * lo_w:
            # fit the linearised signal over the whole window (its noise scaled by the slope)
            lin = linearized_bins(x_l, h_l)
            fr = (float(lin(np.array([lo_w]), np.ones(1))[0][0]),
                  float(lin(np.array([hi_w]), np.ones(1))[0][0]))
    if not all(np.isfinite(fr)):  # no wide window: every level below saturation, as given
        if use_l.any():
            fr = (0.5 * float(med_l[use_l].min()),
                  min(1.05 * data_top, ceiling if ceiling is not None else np.inf))
        else:
            sat = ceiling / 0.97 if ceiling else 0.9 * full_scale
            fr = (0.1 * sat, 0.7 * sat)
        lin = None
    ptc = {"pooled": fit_ptc(bins, fit_range=fr, linearize=lin)}
    for c, name in enumerate(names if pattern is not None else []):
        try:
            ptc[name] = fit_ptc(bins, fit_range=fr, channel=c, linearize=lin)
        except BadInputError:
            continue
    if darkres is not None:
        read_noise = darkres.read_noise_counts
    elif bias_map is not None and bias_info["n_frames"] > 1:  # the bias frames' temporal noise
        read_noise = float(np.sqrt(max(bias_info["temporal_var_counts2"] - QUANTISATION_VAR,
                                       0.0)))
    else:
        read_noise = ptc["pooled"].read_noise_counts
    if s_sum is None:
        if closest is None:
            raise BadInputError("flat series", "no level to measure the PRNU on")
        _, t_c, s_sum, v_sum = closest
        prnu_t = [t_c]
    if dark is None and bias_map is None:
        s_sum = s_sum - bias * len(prnu_t)
    mask = None if hot is None else ~hot
    bmap, _surf = prnu_map(s_sum, pattern=pattern, ad_halves=ad_halves, mask=mask)
    noise_rel = v_sum / np.maximum(s_sum, 1e-6) ** 2
    prnu = prnu_percent(bmap, pattern=pattern, noise_rel_var=noise_rel, mask=mask)
    flat = flat_reference(s_sum, method=flat_method, pattern=pattern, ad_halves=ad_halves,
                          mask=mask)
    return FlatResult(pattern, names, ptc, bins, resp, ratio, prnu, bmap, flat, flat_method,
                      dark_source, bias, float(read_noise), [float(t) for t in sorted(prnu_t)],
                      lv_table, int(full_scale), bias_info, warnings, window)


def _shift_bins(bins: PTCBins, bias: float) -> None:
    """Re-bin sums of raw means as net means (mean - bias), shifting by whole bins."""
    k = int(round(bias))
    if k == 0:
        return
    for arr in (bins.n, bins.s_mu, bins.s_var, bins.s_var2):
        arr[:] = np.roll(arr, -k, axis=1)
        if k > 0:
            arr[:, -k:] = 0
        else:
            arr[:, :-k] = 0
    bins.s_mu -= bias * bins.n
    for lv in bins.levels:
        for key in list(lv):
            if key.startswith("mean"):
                lv[key] -= bias
