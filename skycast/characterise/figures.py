"""Figures of a characterisation (matplotlib's object-oriented API; no global state).

Each function takes a result of :mod:`skycast.characterise` and returns a
:class:`matplotlib.figure.Figure` (saving is the caller's business). The figures follow the
seed's: fig. 2.5 (dark histograms), 2.6 (dark fixed pattern), 2.8 (linearity), 2.11 (photon
transfer and HDR noise), 2.12 (stray light).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["dark_figure", "ptc_figure", "linearity_figure", "prnu_figure", "hdr_noise_figure",
           "stray_light_figure", "colour_figure", "run_figures"]

_CH_COLOURS = {"R": "tab:red", "G": "tab:green", "B": "tab:blue", "mono": "k"}


def dark_figure(dark) -> Figure:
    """Seed figs. 2.5a/b and 2.6a: dark histograms per integration time, single-frame
    differences from the shortest level's mean, the bias map and the dark-current spread."""
    fig = Figure(figsize=(13, 7.5), layout="constrained")
    ax = fig.subplots(2, 2)
    t = dark.exposure_s
    cmap = np.linspace(0.0, 0.8, len(t))
    hi = int(np.percentile(dark.bias, 99.99)) + 15
    lo = max(0, int(np.percentile(dark.bias, 0.01)) - 5)
    x = np.arange(dark.histograms.shape[1])
    for k in range(len(t)):
        ax[0, 0].plot(x[lo:hi], dark.histograms[k, lo:hi], color=str(cmap[k]), lw=0.8)
    ax[0, 0].set_xlabel("mean dark signal [counts]")
    ax[0, 0].set_ylabel("pixels")
    ax[0, 0].set_title(f"dark signal, {len(t)} integration times "
                       f"{t.min() * 1e3:g}-{t.max() * 1e3:g} ms (black: shortest)")
    edges = np.arange(-dark.diff_range, dark.diff_range + 0.5, 0.5)
    xc = 0.5 * (edges[:-1] + edges[1:])
    for k in range(1, len(t)):
        ax[0, 1].semilogy(xc, np.maximum(dark.diff_histograms[k], 0.5), color=str(cmap[k]),
                          lw=0.8)
    ax[0, 1].set_xlabel("single frame - mean of the shortest level [counts]")
    ax[0, 1].set_title("temporal and dark-current change (seed fig. 2.5b)")
    im = ax[1, 0].imshow(dark.bias, cmap="gray", vmin=np.percentile(dark.bias, 0.5),
                         vmax=np.percentile(dark.bias, 99.5))
    fig.colorbar(im, ax=ax[1, 0], label="bias [counts]")
    ax[1, 0].set_title("bias (fixed pattern, two A/D halves; seed fig. 2.6a)")
    dc = dark.dark_current
    ok = ~dark.hot
    bins = np.linspace(np.percentile(dc[ok], 0.1), max(np.percentile(dc, 99.99),
                                                       dark.thresholds.get(
                                                           "dark_current_counts_per_s", 0)) * 1.1,
                       120)
    ax[1, 1].hist(dc[ok].ravel(), bins=bins, color="0.4", log=True, histtype="step",
                  label="ordinary")
    if dark.hot.any():
        ax[1, 1].hist(dc[dark.hot].ravel(), bins=bins, color="tab:red", log=True,
                      histtype="step", label=f"hot ({int(dark.hot.sum())})")
    thr = dark.thresholds.get("dark_current_counts_per_s")
    if thr is not None:
        ax[1, 1].axvline(thr, color="tab:red", ls="--", lw=0.8)
    ax[1, 1].set_xlabel("dark current [counts s-1]")
    ax[1, 1].legend()
    ax[1, 1].set_title(f"dark current (median {np.median(dc[ok]):.3g} counts/s), read noise "
                       f"{dark.read_noise_counts:.2f} counts")
    return fig


def ptc_figure(flat) -> Figure:
    """Seed fig. 2.11a: temporal noise against mean signal per channel, the fit and the
    shot-noise limit."""
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.subplots()
    chans = flat.channels if flat.pattern is not None else ["mono"]
    for c, name in enumerate(chans):
        mu, var, n = flat.bins.curve(c if flat.pattern is not None else None, min_pixels=20)
        ok = mu > 0.5
        ax.loglog(mu[ok], np.sqrt(var[ok]), ".", ms=1.5, color=_CH_COLOURS.get(name, "k"),
                  alpha=0.5, label=f"{name} measured")
    p = flat.ptc["pooled"]
    x = np.geomspace(1, max(p.saturation_counts if np.isfinite(p.saturation_counts)
                            else flat.full_scale, 10), 200)
    ax.loglog(x, np.sqrt(p.gain_counts_per_e * x), "k-", lw=1,
              label=f"shot-noise limit, {p.gain_e_per_count:.3f} e-/count")
    ax.loglog(x, np.sqrt(p.gain_counts_per_e * x + flat.read_noise_counts**2), "k--", lw=1,
              label=f"shot + read noise {flat.read_noise_counts:.2f} counts")
    lo, hi = p.fit_range_counts
    ax.axvspan(lo, hi, color="0.9", zorder=0, label="fitted range")
    if np.isfinite(p.saturation_counts):
        ax.axvline(p.saturation_counts, color="tab:purple", lw=0.8,
                   label=f"saturation {p.saturation_counts:.0f} counts "
                         f"({p.full_well_e:.0f} e-)")
    ax.set_xlabel("mean net signal [counts]")
    ax.set_ylabel("temporal noise [counts]")
    ax.set_title("photon transfer curve (seed fig. 2.11a)")
    ax.legend(fontsize=8)
    return fig


def linearity_figure(resp, ratio=None, *, window_truth=None) -> Figure:
    """Seed fig. 2.8: measured / modelled longer exposure against the shorter one's counts per
    colour, and the fitted response deviation with the linear window."""
    fig = Figure(figsize=(13, 5), layout="constrained")
    ax = fig.subplots(1, 2)
    if ratio is not None:
        x = ratio["bin_centres_counts"]
        for c, name in enumerate(resp.channels):
            if c < ratio["median"].shape[0]:
                ax[0].semilogx(x, ratio["median"][c], "-", color=_CH_COLOURS.get(name, "k"),
                               label=name)
                ax[0].fill_between(x, ratio["p25"][c], ratio["p75"][c],
                                   color=_CH_COLOURS.get(name, "k"), alpha=0.15)
        ax[0].axhline(1.0, color="k", lw=0.6)
        ax[0].set_ylim(0.85, 1.1)
        ax[0].set_xlabel("counts in the shorter exposure")
        ax[0].set_ylabel("measured / modelled longer exposure")
        ax[0].set_title(f"ratio {ratio['ratio']:g} pairs (seed fig. 2.8)")
        ax[0].legend()
    x = resp.nodes_counts + resp.offset_counts
    for c, name in enumerate(resp.channels):
        ax[1].semilogx(x, 100 * np.expm1(resp.h[c]), ".-", ms=3,
                       color=_CH_COLOURS.get(name, "k"), label=name)
    ax[1].semilogx(x, 100 * np.expm1(resp.h_pooled), "k-", lw=1.2, label="all")
    lo, hi = resp.window_counts
    for v in (lo, hi):
        ax[1].axvline(v, color="tab:purple", lw=0.8)
    ax[1].axhspan(-100 * resp.tolerance, 100 * resp.tolerance, color="0.9", zorder=0)
    if window_truth is not None:
        for v in window_truth:
            ax[1].axvline(v, color="tab:orange", lw=0.8, ls="--")
    ax[1].set_ylim(-12, 4)
    ax[1].set_xlabel("raw counts")
    ax[1].set_ylabel("response deviation [%]")
    ax[1].set_title(f"linear window {lo:.0f}-{hi:.0f} counts (|d| <= "
                    f"{100 * resp.tolerance:g} %)")
    ax[1].legend(fontsize=8)
    return fig


def prnu_figure(flat) -> Figure:
    """The flat reference and the PRNU gains b_ij (seed section 2.5.3)."""
    fig = Figure(figsize=(13, 4.5), layout="constrained")
    ax = fig.subplots(1, 3)
    im = ax[0].imshow(flat.flat, cmap="gray")
    fig.colorbar(im, ax=ax[0])
    ax[0].set_title(f"flat reference ({flat.flat_method})")
    b = flat.prnu_map
    im = ax[1].imshow(b, cmap="RdBu_r", vmin=1 - 0.04, vmax=1 + 0.04)
    fig.colorbar(im, ax=ax[1])
    ax[1].set_title("PRNU gains b_ij")
    v = b[np.isfinite(b)].ravel()
    ax[2].hist(v, bins=np.linspace(0.95, 1.05, 101), color="0.4", histtype="step")
    ax[2].set_xlabel("b_ij")
    ax[2].set_title(f"PRNU {flat.prnu['pooled']:.3f} %")
    return fig


def hdr_noise_figure(hn) -> Figure:
    """Seed fig. 2.11b: measured noise of HDR composites against the shot-noise limit."""
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.subplots()
    ok = hn.n_pixels >= 20
    ax.loglog(hn.mean_counts[ok], hn.std_counts[ok], "r.-", ms=3, label="measured (RMS)")
    ax.loglog(hn.mean_counts[ok], hn.limit_counts[ok], "k-", lw=1,
              label="shot-noise limit (eq. 2.7)")
    ax.loglog(hn.mean_counts[ok], hn.model_counts[ok], "k--", lw=1, label="shot + read noise")
    ax.set_xlabel("HDR composite [counts at the longest exposure]")
    ax.set_ylabel("RMS noise [counts]")
    ax.set_title(f"HDR noise, {hn.n_repeats} repeats of t = "
                 f"{', '.join(f'{t * 1e3:g}' for t in hn.exposure_times_s)} ms")
    ax.legend()
    return fig


def stray_light_figure(sl) -> Figure:
    """Seed fig. 2.12: residual fractional intensity and RBR shift, with the principal plane."""
    fig = Figure(figsize=(15, 4.8), layout="constrained")
    ax = fig.subplots(1, 3)
    im = ax[0].imshow(sl.fraction, cmap="magma", vmin=0, vmax=np.nanpercentile(sl.fraction, 99))
    fig.colorbar(im, ax=ax[0], label="(I2 - I1) / I1")
    ax[0].set_title(f"stray light, mean {100 * sl.mean_fraction:.1f} %")
    lim = np.nanpercentile(np.abs(sl.rbr_shift), 99)
    im = ax[1].imshow(sl.rbr_shift, cmap="RdBu_r", vmin=-lim, vmax=lim)
    fig.colorbar(im, ax=ax[1], label="RBR2 - RBR1")
    ax[1].set_title(f"RBR shift, mean {sl.mean_rbr_shift:+.3f}")
    if sl.sun_xy_px is not None:
        cx, cy = sl.center_xy_px
        sx, sy = sl.sun_xy_px
        for a in ax[:2]:
            a.plot([cx - 3 * (sx - cx), cx + 3 * (sx - cx)], [cy - 3 * (sy - cy),
                   cy + 3 * (sy - cy)], "c--", lw=0.7)
            a.plot([sx], [sy], "y*", ms=8)
            a.set_xlim(0, sl.fraction.shape[1] - 1)
            a.set_ylim(sl.fraction.shape[0] - 1, 0)
    if sl.plane.get("profile_u"):
        ax[2].plot(sl.plane["profile_u"], np.asarray(sl.plane["profile_fraction"]) * 100, "k-")
        for u in sl.plane.get("peaks_u", []):
            ax[2].axvline(u, color="tab:orange", lw=0.8)
        ax[2].set_xlabel("position along the principal plane [sun offsets; 1 = sun]")
        ax[2].set_ylabel("stray light [%]")
        ax[2].set_title("profile along the solar principal plane")
    return fig


def colour_figure(co) -> Figure:
    """Patches before and after the fitted colour-correction matrix (seed section 2.5.8)."""
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax = fig.subplots(1, 2)
    n = len(co.reference)
    for a, vals, title in ((ax[0], co.measured, f"measured (RMS {co.rms_before:.3f})"),
                           (ax[1], co.corrected, f"corrected (RMS {co.rms_after:.3f})")):
        for c, col in enumerate(("tab:red", "tab:green", "tab:blue")):
            a.plot(co.reference[:, c], vals[:, c], "o", color=col, ms=4)
        a.plot([0, 1], [0, 1], "k-", lw=0.6)
        a.set_xlabel("reference linear RGB")
        a.set_ylabel("camera RGB")
        a.set_title(f"{n} patches, {title}")
    return fig


def run_figures(objects: dict) -> dict[str, Figure]:
    """Every figure the results of a run allow, by name."""
    figs: dict[str, Figure] = {}
    if "dark" in objects:
        figs["dark"] = dark_figure(objects["dark"])
    if "flat" in objects:
        figs["ptc"] = ptc_figure(objects["flat"])
        figs["prnu"] = prnu_figure(objects["flat"])
        if objects["flat"].response is not None and "linearity" not in objects:
            figs["linearity"] = linearity_figure(objects["flat"].response, objects["flat"].ratio)
    if "linearity" in objects:
        figs["linearity"] = linearity_figure(objects["linearity"], objects.get("ratio"))
    if "hdr_noise" in objects:
        figs["hdr_noise"] = hdr_noise_figure(objects["hdr_noise"])
    if "stray_light" in objects:
        figs["stray_light"] = stray_light_figure(objects["stray_light"])
    if "colour" in objects:
        figs["colour"] = colour_figure(objects["colour"])
    return figs
