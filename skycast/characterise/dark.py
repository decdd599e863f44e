"""Dark response of a raw sensor (seed section 2.5.2): bias, dark current, hot pixels, read noise.

The seed recorded dark frames "at 25 different integration times ranging from 1 ms to 2 sec,
and the sequence was repeated ten times", averaged the ten frames at each time and found the
bias "centered at approximately 40 counts", a column fixed pattern with "two distinct image
halves" (two A/D converters), a low dark current, and "a small number of 'hot' pixels [with]
higher than average dark current and/or a nonlinear temporal dark response, and thus the time
dependence of a_ij is retained".

:func:`characterise_dark` streams such a series (one level at a time, :mod:`.stack`) and fits,
per pixel, the mean dark signal of each level against integration time with a line and with a
quadratic (least squares on running sums: the design is shared by all pixels, so the fit needs
four float64 maps whatever the number of levels). It returns a :class:`DarkResult`:

- the dark reference :math:`a_{ij}(t) = b_{0,ij} + b_{1,ij} t (+ b_{2,ij} t^2)` (seed eq. 2.3)
  for any integration time (:meth:`DarkResult.reference`): the line for ordinary pixels, the
  quadratic for hot ones;
- bias [counts] (the intercept), dark current [counts s-1] (the slope), DSNU;
- hot pixels: dark current above ``hot_factor`` x the median *and* beyond ``z`` robust sigmas
  of the population, or a curvature beyond ``z`` robust sigmas (a nonlinear dark response);
- read noise [counts]: the temporal standard deviation at the shortest integration time, over
  the pixels that are not hot, with the 1/12 count^2 of the ADC's rounding removed.

Frames that are lit or saturated (a light leak, an uncovered lens) are bad input naming the file.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from skycast.characterise.stack import Level, level_stats, robust_sigma
from skycast.errors import BadInputError

__all__ = ["DarkResult", "characterise_dark", "dark_frames", "QUANTISATION_VAR"]

QUANTISATION_VAR = 1.0 / 12.0
"""Variance added by rounding to integer counts [counts^2]."""


@dataclass
class DarkResult:
    """Result of :func:`characterise_dark` (maps (H, W); curves per level).

    Attributes
    ----------
    exposure_s : (K,) integration times [s]
    n_repeats : (K,) frames per level
    coef : (3, H, W) float32 dark model a(t) = coef[0] + coef[1] t + coef[2] t^2 [counts,
        counts s-1, counts s-2] (coef[2] is 0 except for hot pixels)
    hot : (H, W) bool hot pixels; ``hot_nonlinear`` those flagged by their curvature
    read_noise_counts : float
    level_mean_counts, level_temporal_std_counts : (K,) spatial means of the level's mean frame
        and of its per-pixel temporal standard deviation (pixels not hot)
    histograms : (K, B) counts of the level-mean frame in 1-count bins from 0 (seed fig. 2.5a)
    diff_histograms : (K, D) counts of (one frame - mean of the shortest level) in 0.5-count bins
        from -``diff_range`` (seed fig. 2.5b)
    full_scale : int
    thresholds : dict of the hot-pixel thresholds used
    """

    exposure_s: np.ndarray
    n_repeats: np.ndarray
    coef: np.ndarray
    hot: np.ndarray
    hot_nonlinear: np.ndarray
    read_noise_counts: float
    level_mean_counts: np.ndarray
    level_temporal_std_counts: np.ndarray
    histograms: np.ndarray
    diff_histograms: np.ndarray
    diff_range: float
    full_scale: int
    thresholds: dict = field(default_factory=dict)

    @property
    def bias(self) -> np.ndarray:
        """Bias map [counts] (the dark model at zero integration time)."""
        return self.coef[0]

    @property
    def dark_current(self) -> np.ndarray:
        """Dark current map [counts s-1] (the slope of the dark model)."""
        return self.coef[1]

    def reference(self, exposure_times_s) -> np.ndarray:
        """Dark reference frames a_ij(t) (seed eq. 2.3) at the given times, (n, H, W) float32."""
        return dark_frames(self.coef, exposure_times_s)

    def summary(self) -> dict:
        """The JSON figures (``bias_counts``, ``dark_current_counts_per_s``, ``hot_pixels``,
        ``read_noise_counts``, ...)."""
        ok = ~self.hot
        b = self.bias[ok]
        h, w = self.bias.shape
        cols = self.bias.mean(axis=0)
        return {
            "bias_counts": float(np.mean(b)),
            "bias_range_counts": [float(np.percentile(b, 0.1)), float(np.percentile(b, 99.9))],
            "bias_halves_counts": [float(self.bias[:, : w // 2].mean()),
                                   float(self.bias[:, w // 2:].mean())],
            "bias_column_std_counts": float(np.std(cols)),
            "dsnu_counts": float(np.std(b)),
            "dark_current_counts_per_s": float(np.median(self.dark_current[ok])),
            "dark_current_p99_counts_per_s": float(np.percentile(self.dark_current[ok], 99)),
            "hot_pixels": int(self.hot.sum()),
            "hot_pixels_nonlinear": int(self.hot_nonlinear.sum()),
            "hot_pixel_fraction": float(self.hot.mean()),
            "read_noise_counts": float(self.read_noise_counts),
            "n_levels": int(len(self.exposure_s)),
            "n_frames": int(self.n_repeats.sum()),
            "exposure_range_s": [float(self.exposure_s.min()), float(self.exposure_s.max())],
            "image_size": [int(w), int(h)],
        }


try:  # numba is a declared dependency; the numpy path is the reference implementation
    import numba

    @numba.njit(parallel=True, cache=True, nogil=True)
    def _accumulate_kernel(mean, ref, w, t, sy, sty, stty, rows):  # pragma: no cover
        h, wd = mean.shape
        for i in numba.prange(h):
            s = 0.0
            for j in range(wd):
                m = mean[i, j]
                y = w * (m - ref[i, j])
                sy[i, j] += y
                sty[i, j] += t * y
                stty[i, j] += t * t * y
                s += m
            rows[i] = s

    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    _HAVE_NUMBA = False


def _accumulate_level(mean, ref, w, t, sy, sty, stty) -> float:
    """sy += w y, sty += w t y, stty += w t^2 y with y = mean - ref; returns sum(mean)."""
    if _HAVE_NUMBA and mean.size >= 1 << 20:  # one fused pass on large frames
        rows = np.empty(mean.shape[0])
        _accumulate_kernel(mean, ref, float(w), float(t), sy, sty, stty, rows)
        return float(rows.sum())
    y = w * (mean - ref)
    sy += y
    sty += t * y
    stty += (t * t) * y
    return float(mean.sum())


def dark_frames(coef, exposure_times_s) -> np.ndarray:
    """Dark reference frames a_ij(t) = c0 + c1 t + c2 t^2 at the given times, (n, H, W) float32.

    Parameters
    ----------
    coef : (3, H, W) dark model [counts, counts s-1, counts s-2] (:attr:`DarkResult.coef`)
    exposure_times_s : n integration times [s]
    """
    t = np.atleast_1d(np.asarray(exposure_times_s, dtype=np.float64))
    if np.any(~np.isfinite(t)) or np.any(t < 0):
        raise BadInputError("dark reference", f"integration times must be >= 0, got {t}")
    c = np.asarray(coef, np.float32)
    if c.ndim != 3 or c.shape[0] != 3:
        raise BadInputError("dark reference", f"dark model must be (3, H, W), got {c.shape}")
    return np.stack([c[0] + np.float32(tk) * (c[1] + np.float32(tk) * c[2]) for tk in t])


def _check_dark_frame(src: str, frame_mean: float, sat_fraction: float, full_scale: float,
                      *, max_saturated: float, max_mean_fraction: float) -> None:
    if sat_fraction > max_saturated:
        raise BadInputError(src, f"dark frame has {100 * sat_fraction:.2g} % of its pixels at the "
                            f"full scale {int(full_scale)}: saturated or lit (lens not covered?)")
    if frame_mean > max_mean_fraction * full_scale:
        raise BadInputError(src, f"dark frame mean {frame_mean:.0f} counts is "
                            f"{100 * frame_mean / full_scale:.0f} % of full scale: not dark "
                            "(light leak or uncovered lens?)")


def characterise_dark(
    levels: Iterable[Level],
    *,
    full_scale: float,
    shape: tuple[int, int] | None = None,
    hot_factor: float = 5.0,
    z: float = 6.0,
    diff_range: float = 40.0,
    max_saturated: float = 0.005,
    max_mean_fraction: float = 0.25,
    method: str = "auto",
) -> DarkResult:
    """Characterise the dark response from a dark series (seed section 2.5.2).

    Parameters
    ----------
    levels : iterable of :class:`~skycast.characterise.stack.Level`
        Dark frames grouped by integration time, in any order of times; at least two times and
        at least two frames at the shortest one.
    full_scale : largest raw count (4095 for 12-bit)
    shape : (H, W) of every frame (None: the first frame's)
    hot_factor, z : a hot pixel's dark current exceeds ``hot_factor`` x the median and the
        median by more than ``z`` robust sigmas of the population, or its curvature is beyond
        ``z`` robust sigmas
    diff_range : half range of the single-frame difference histograms [counts]
    max_saturated, max_mean_fraction : a dark frame with more than this share of pixels at full
        scale, or a mean above this fraction of full scale, is bad input
    method : Welford implementation ('auto', 'numba', 'numpy')

    Returns
    -------
    DarkResult

    Raises
    ------
    BadInputError
        Mixed sizes, counts above full scale, a lit or saturated dark frame (file named), fewer
        than two integration times or a single frame at the shortest.

    References
    ----------
    Urquhart (2014), section 2.5.2, eq. 2.3, figs. 2.5-2.6.
    EMVA Standard 1288, release 4.0 (2021): dark current from the slope of the dark signal
    against exposure time; DSNU. https://www.emva.org/standards-technology/emva-1288/
    """
    times: list[float] = []
    reps: list[int] = []
    n_bins = int(full_scale) + 1
    hists: list[np.ndarray] = []
    dhists: list[np.ndarray] = []
    d_edges = np.arange(-diff_range, diff_range + 0.5, 0.5)
    ref = None  # mean of the first level processed (for the difference histograms)
    first_var = None
    sums = None
    lv_mean: list[float] = []
    lv_std: list[float] = []
    for level in levels:
        diff_h = np.zeros(len(d_edges) - 1, np.int64)

        def on_frame(src, frame, i, _dh=diff_h, _ref=ref):
            if i == 0 and _ref is not None:
                _dh += np.histogram(frame.astype(np.float32) - _ref, bins=len(d_edges) - 1,
                                    range=(d_edges[0], d_edges[-1]))[0]

        st = level_stats(level, shape=shape, full_scale=full_scale, on_frame=on_frame,
                         method=method)
        for src, fm, sf in zip(st.sources, st.frame_means, st.saturated_fraction, strict=True):
            _check_dark_frame(src, fm, sf, full_scale, max_saturated=max_saturated,
                              max_mean_fraction=max_mean_fraction)
        shape = st.mean.shape
        t = float(st.exposure_s)
        if t in times:
            raise BadInputError(st.sources[0], f"integration time {t * 1e3:g} ms appears twice "
                                "in the series")
        if ref is None:
            ref = st.mean.astype(np.float32)
            sums = {k: np.zeros(shape, np.float64) for k in ("y", "ty", "tty")}
        w = float(st.n)
        total = _accumulate_level(st.mean, ref, w, t, sums["y"], sums["ty"], sums["tty"])
        times.append(t)
        reps.append(st.n)
        if st.n >= 2:
            if first_var is None or t < first_var[0]:
                first_var = (t, st.var.astype(np.float32), st.sources[0])
            lv_std.append(float(np.sqrt(np.mean(st.m2) / (st.n - 1))))
        else:
            lv_std.append(float("nan"))
        lv_mean.append(total / st.mean.size)
        hists.append(np.bincount(np.clip(np.rint(st.mean).astype(np.int64), 0, n_bins - 1).ravel(),
                                 minlength=n_bins))
        dhists.append(diff_h)
        del st
    if len(times) < 2:
        src = "dark series" if not times else f"dark series ({len(times)} integration time)"
        raise BadInputError(src, "needs dark frames at two or more integration times")
    if first_var is None or first_var[0] != min(times):
        raise BadInputError("dark series", "needs at least two frames at the shortest "
                            "integration time (read noise)")
    t = np.asarray(times)
    wts = np.asarray(reps, np.float64)
    # normal equations in scaled time (conditioning); shared by all pixels
    ts = t / t.max()
    m = np.array([[np.sum(wts * ts ** (i + j)) for j in range(3)] for i in range(3)])
    sy = sums["y"]
    sty = sums["ty"]
    sty /= t.max()  # in place: no copies of the maps
    stty = sums["tty"]
    stty /= t.max() ** 2
    # line: [W, Wt; Wt, Wtt] b = [Sy, Sty]; maps are made one at a time (memory: the sums
    # and about four more maps, whatever the number of levels)
    inv2 = np.linalg.inv(m[:2, :2])
    b0l = inv2[0, 0] * sy + inv2[0, 1] * sty
    slope = (inv2[1, 0] * sy + inv2[1, 1] * sty) / t.max()  # counts per s
    quad = len(times) >= 3
    if quad:
        inv3 = np.linalg.inv(m)
        curv = (inv3[2, 0] * sy + inv3[2, 1] * sty + inv3[2, 2] * stty) / t.max() ** 2
    else:
        inv3 = None
        curv = np.zeros_like(slope)
    med_s = float(np.median(slope))
    sig_s = robust_sigma(slope[:: max(1, slope.size // 1_000_000)]) if slope.size else 0.0
    med_c = float(np.median(curv))
    sig_c = robust_sigma(curv[:: max(1, curv.size // 1_000_000)])
    thr_s = med_s + max(z * sig_s, (hot_factor - 1.0) * abs(med_s))
    hot_slope = slope > thr_s
    if quad and sig_c > 0:
        hot_nl = np.abs(curv - med_c) > z * sig_c
    else:
        hot_nl = np.zeros_like(hot_slope)
    hot = hot_slope | hot_nl
    coef = np.empty((3,) + tuple(shape), np.float32)
    coef[0] = b0l + ref
    coef[1] = slope
    coef[2] = 0.0
    del b0l, slope
    hi_ = np.flatnonzero(hot.ravel())
    if quad and hi_.size:  # hot pixels keep the quadratic (seed: a nonlinear dark response)
        y0, y1, y2 = (sy.ravel()[hi_], sty.ravel()[hi_], stty.ravel()[hi_])
        coef[0].ravel()[hi_] = inv3[0, 0] * y0 + inv3[0, 1] * y1 + inv3[0, 2] * y2 + ref.ravel()[hi_]
        coef[1].ravel()[hi_] = (inv3[1, 0] * y0 + inv3[1, 1] * y1 + inv3[1, 2] * y2) / t.max()
        coef[2].ravel()[hi_] = curv.ravel()[hi_]
    del sums, sy, sty, stty, curv
    t0, var0, _ = first_var
    ok = ~hot
    rn2 = float(np.mean(var0[ok])) - QUANTISATION_VAR
    read_noise = float(np.sqrt(max(rn2, 0.0)))
    order = np.argsort(t)
    return DarkResult(
        exposure_s=t[order], n_repeats=np.asarray(reps)[order], coef=coef, hot=hot,
        hot_nonlinear=hot_nl & ~hot_slope, read_noise_counts=read_noise,
        level_mean_counts=np.asarray(lv_mean)[order],
        level_temporal_std_counts=np.asarray(lv_std)[order],
        histograms=np.stack(hists)[order], diff_histograms=np.stack(dhists)[order],
        diff_range=float(diff_range), full_scale=int(full_scale),
        thresholds={"dark_current_counts_per_s": thr_s, "median_dark_current": med_s,
                    "robust_sigma_dark_current": sig_s, "curvature_z": z,
                    "robust_sigma_curvature": sig_c, "hot_factor": hot_factor},
    )
