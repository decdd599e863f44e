"""Clear-sky index modes of recent measurements (seed section 6.4, figure 6.9).

The shadow map is binary (or trinary: clear, thin cloud, thick cloud), so a forecast needs one
characteristic clear-sky index per state. The seed takes them from "the probability density
function (PDF) generated from recent observations (usually 2 hours)": the peak near ``kt = 1``
is the clear sky, the peak below it "the modal cloud transmissivity" (figure 6.9: 1.05 and 0.45
for a day of normalised plant power). :func:`kt_modes` does this for one window:

1. the density: a histogram of the finite kt in ``[0, kt_max)`` with bins of
   ``grid_step_kt``, smoothed by a Gaussian kernel of standard deviation ``bandwidth_kt`` (a
   binned kernel density estimate), normalised so that the *unfiltered* density integrates to
   one (the normalisation of figure 6.9);
2. its peaks (``scipy.signal.find_peaks``) with a prominence of at least ``min_prominence``
   times the highest density and at least ``min_peak_fraction`` of the samples within two
   bandwidths; smaller bumps (the seed's "small peak near kt = 1.3" of cloud enhancement, noise)
   are not modes;
3. the **clear** mode: the highest peak above ``cloudy_kt`` (0.7, the seed's cloudy threshold
   of table 6.2); the **cloud** modes: the peaks at least ``min_separation_kt`` below the clear
   mode. The highest is the modal cloud transmissivity; when the density shows two, the higher
   kt of the two highest is **thin** cloud, the lower **thick** cloud (with one, thin = thick =
   cloud).

Fallbacks (each recorded in :attr:`KtModes.source`):

- fewer than ``min_samples`` finite samples: every mode from the fallback;
- no clear mode (the window is all cloudy): the clear mode from the fallback;
- no cloud mode (the window is all clear): the cloud modes from the fallback;
- the fallback is ``previous`` (the modes of an earlier window, passed by the caller) where its
  value came from a density (its own or an earlier one), else the defaults: clear ``kt = 1`` (the clear-sky model's
  own definition), thick and modal cloud 0.45 (figure 6.9's modal cloud transmissivity), thin
  the midpoint of clear and thick (a placeholder, flagged ``default``).

The defaults are a-priori values from the seed; nothing here was fitted to the real data the
tests check it on.

References
----------
Urquhart, B. (2014), section 6.4 and figure 6.9.
Luoma, J., Kleissl, J., Murray, K. (2012). Optimal inverter sizing considering cloud
enhancement. Solar Energy 86(1), 421-429. doi:10.1016/j.solener.2011.10.012
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = ["KtModes", "kt_modes", "kt_modes_at", "kt_density"]

DEFAULT_CLEAR_KT = 1.0
DEFAULT_THICK_KT = 0.45


@dataclass(frozen=True)
class KtModes:
    """Characteristic clear-sky indices of one window.

    Attributes
    ----------
    clear_kt, cloud_kt, thin_kt, thick_kt : float
        Clear mode, modal cloud transmissivity, thin- and thick-cloud modes [-].
    n_samples : int
        Finite samples in ``[0, kt_max)`` used.
    cloudy_fraction : float
        Fraction of those at or below ``cloudy_kt`` [-] (NaN without samples).
    peaks_kt : tuple of float
        Every significant density peak [-], ascending.
    source : dict
        ``{"clear" | "cloud" | "thin" | "thick": "density" | "previous" | "default"}``.
    """

    clear_kt: float
    cloud_kt: float
    thin_kt: float
    thick_kt: float
    n_samples: int
    cloudy_fraction: float
    peaks_kt: tuple[float, ...] = ()
    source: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["peaks_kt"] = list(self.peaks_kt)
        return d


def kt_density(kt, *, bandwidth_kt: float = 0.025, grid_step_kt: float = 0.005,
               kt_max: float = 2.0) -> tuple[np.ndarray, np.ndarray, int]:
    """The smoothed density of step 1 (module docstring).

    Returns
    -------
    centres : ndarray, shape (g,)
        Bin centres [-].
    density : ndarray, shape (g,)
        Smoothed density [1/kt].
    n : int
        Samples used.
    """
    from scipy.ndimage import gaussian_filter1d

    k = np.asarray(kt, dtype="float64").ravel()
    k = k[np.isfinite(k) & (k >= 0) & (k < kt_max)]
    nb = int(round(kt_max / grid_step_kt))
    edges = np.linspace(0.0, kt_max, nb + 1)
    hist, _ = np.histogram(k, bins=edges)
    centres = 0.5 * (edges[:-1] + edges[1:])
    if k.size == 0:
        return centres, np.zeros(nb), 0
    dens = gaussian_filter1d(hist.astype("float64"), bandwidth_kt / grid_step_kt,
                             mode="constant", truncate=4.0)
    return centres, dens / (k.size * grid_step_kt), int(k.size)


def kt_modes(kt, *, cloudy_kt: float = 0.7, bandwidth_kt: float = 0.025,
             grid_step_kt: float = 0.005, kt_max: float = 2.0, min_samples: int = 30,
             min_prominence: float = 0.1, min_peak_fraction: float = 0.05,
             min_separation_kt: float = 0.15, previous: KtModes | None = None,
             default_clear_kt: float = DEFAULT_CLEAR_KT,
             default_thick_kt: float = DEFAULT_THICK_KT) -> KtModes:
    """Clear and cloud modes of one window of measured clear-sky index (section 6.4).

    Parameters
    ----------
    kt : array_like, shape (n,) or (n, m)
        Measured clear-sky index [-] of the window (all targets pooled); NaN is ignored.
    cloudy_kt : float
        The clear mode lies above this (table 6.2: kt <= 0.7 is cloudy).
    bandwidth_kt, grid_step_kt, kt_max : float
        Density kernel standard deviation, bin width and upper end [-].
    min_samples : int
        Fewer finite samples: all modes from the fallback.
    min_prominence : float
        Peak prominence relative to the highest density [-].
    min_peak_fraction : float
        Fraction of the samples a peak must hold within two bandwidths [-].
    min_separation_kt : float
        Cloud modes lie at least this far below the clear mode [-].
    previous : KtModes, optional
        Modes of an earlier window, the first fallback.
    default_clear_kt, default_thick_kt : float
        Last-resort fallbacks (module docstring).

    Returns
    -------
    KtModes
    """
    centres, dens, n = kt_density(kt, bandwidth_kt=bandwidth_kt, grid_step_kt=grid_step_kt,
                                  kt_max=kt_max)
    k = np.asarray(kt, dtype="float64").ravel()
    k = k[np.isfinite(k) & (k >= 0) & (k < kt_max)]
    cloudy_fraction = float(np.mean(k <= cloudy_kt)) if n else float("nan")
    peaks: list[float] = []
    heights: list[float] = []
    if n >= min_samples and dens.max() > 0:
        from scipy.signal import find_peaks

        idx, _ = find_peaks(np.concatenate([[0.0], dens, [0.0]]),
                            prominence=min_prominence * dens.max())
        idx = idx - 1
        for i in idx:
            c = centres[i]
            mass = np.mean(np.abs(k - c) <= 2 * bandwidth_kt)
            if mass >= min_peak_fraction:
                peaks.append(float(c))
                heights.append(float(dens[i]))
    src: dict[str, str] = {}

    def fallback(name: str, default: float) -> float:
        if previous is not None and previous.source.get(name) in ("density", "previous"):
            src[name] = "previous"
            return float(getattr(previous, f"{name}_kt"))
        src[name] = "default"
        return float(default)

    clear_c = [(h, p) for p, h in zip(peaks, heights, strict=True) if p > cloudy_kt]
    if clear_c:
        clear = max(clear_c)[1]
        src["clear"] = "density"
    else:
        clear = fallback("clear", default_clear_kt)
    cloud_c = sorted(((h, p) for p, h in zip(peaks, heights, strict=True)
                      if p <= clear - min_separation_kt), reverse=True)
    if cloud_c:
        cloud = cloud_c[0][1]
        src["cloud"] = "density"
        if len(cloud_c) >= 2:
            a, b = cloud_c[0][1], cloud_c[1][1]
            thin, thick = max(a, b), min(a, b)
        else:
            thin = thick = cloud
        src["thin"] = src["thick"] = "density"
    else:
        thick = fallback("thick", default_thick_kt)
        cloud = fallback("cloud", default_thick_kt)
        thin = fallback("thin", 0.5 * (clear + thick))
    return KtModes(clear, cloud, thin, thick, n, cloudy_fraction, tuple(sorted(peaks)), src)


def kt_modes_at(times, kt, at_times, *, window_s: float = 7200.0,
                **kw) -> list[KtModes]:
    """:func:`kt_modes` of the trailing window ``(t - window_s, t]`` at every ``at_times``.

    Each window's result is the ``previous`` fallback of the next, so an all-clear window
    after a cloudy one keeps the last measured cloud modes.

    Parameters
    ----------
    times : array_like of datetimes, shape (n,)
        Measurement times, increasing (tz-aware or datetime64 UTC).
    kt : array_like, shape (n,) or (n, m)
        Measured clear-sky index [-].
    at_times : array_like of datetimes, shape (p,)
        Issue times.
    window_s : float
        Window length [s] (two hours in the seed).
    **kw
        Passed to :func:`kt_modes`.
    """
    from skycast.forecast.series import times_ns

    t = times_ns(times)
    at = times_ns(at_times, source="at_times")
    k = np.asarray(kt, dtype="float64")
    w = int(round(window_s * 1e9))
    lo = np.searchsorted(t, at - w, side="right")
    hi = np.searchsorted(t, at, side="right")
    out: list[KtModes] = []
    prev = kw.pop("previous", None)
    for a, b in zip(lo, hi, strict=True):
        m = kt_modes(k[a:b], previous=prev, **kw)
        out.append(m)
        prev = m
    return out
