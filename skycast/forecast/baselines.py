"""Baseline forecasts: persistence (seed section 6.5.2.1), smart persistence, window-mean kt.

Every baseline carries a clear-sky index ``kt = GHI / GHI_clr`` (seed section 6.4) measured up
to the issue time ``t`` forward to each valid time ``t + h`` and multiplies it by the clear-sky
GHI there, so the forecast follows the changing solar geometry through the horizon:

- ``persistence`` (sections 6.5.2.1 and 7.3.4): the mean measured kt of the last 60 s,
  ``(t - 60 s, t]``, "averaged for 1 min prior to forecast issue and ... applied to the
  remainder of the 15 min forecast window", with "adjustments ... for changing solar geometry
  ... by computing the clear sky GI for each of the 30 s intervals";
- ``smart_persistence``: the kt of the latest finite measurement at or before ``t`` (no
  averaging; at most ``max_age_s`` old), the usual "smart persistence" of the solar forecasting
  literature;
- ``window_mean_kt``: the mean kt of the last two hours (the window of section 6.4's kt
  histogram), the climatological baseline a sky-imager forecast must also beat.

Clear-sky GHI is pvlib's Ineichen-Perez model (the Kasten model modified by Ineichen and Perez,
section 6.4) with the Linke turbidity given, or else pvlib's monthly climatology for the site,
Kasten-Young relative air mass (pvlib's default, as in the seed) and the factor
``exp(0.01 m**1.8)`` of the seed's formula (pvlib's ``perez_enhancement``, off by default in
pvlib and on here).
``kt`` is undefined (NaN) where the clear-sky GHI is below ``min_clear_sky_wm2``.

The methods are registered in the ``baseline`` registry of :mod:`skycast.forecast.interface`,
whose docstring states their call contract.

References
----------
Ineichen, P., Perez, R. (2002). A new airmass independent formulation for the Linke turbidity
coefficient. Solar Energy 73(3), 151-157. doi:10.1016/S0038-092X(02)00045-2
Holmgren, W. F., Hansen, C. W., Mikofski, M. A. (2018). pvlib python: a python package for
modeling solar energy systems. JOSS 3(29), 884. doi:10.21105/joss.00884
Pedro, H. T. C., Coimbra, C. F. M. (2012). Assessment of forecasting techniques for solar power
production with no exogenous inputs. Solar Energy 86(7), 2017-2028.
doi:10.1016/j.solener.2012.04.004
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from skycast.errors import BadInputError
from skycast.forecast.interface import BASELINES, get_baseline
from skycast.forecast.series import times_ns, window_mean
from skycast.times import from_ns, to_utc

__all__ = ["ClearSky", "clear_sky_ghi", "clear_sky_index", "persistence", "smart_persistence",
           "window_mean_kt", "BASELINES", "get_baseline", "carried_kt", "latest_kt",
           "MIN_CLEAR_SKY_WM2", "power_clear_sky_index", "MIN_CLEAR_POWER_FRACTION"]

MIN_CLEAR_SKY_WM2 = 20.0
"""The one guard of the clear-sky index: below this clear-sky GHI [W m-2] ``kt`` is undefined
(NaN) everywhere (measurements, baselines, forecasts, the folder forecast)."""

@dataclass(frozen=True)
class ClearSky:
    """A site's clear-sky model: pvlib Ineichen-Perez (seed section 6.4).

    Attributes
    ----------
    latitude_deg, longitude_deg : float
        Site [deg north, deg east].
    altitude_m : float
        Site altitude [m a.s.l.].
    linke_turbidity : float, optional
        Linke turbidity [-]; None takes pvlib's monthly climatology at the site
        (``pvlib.clearsky.lookup_linke_turbidity``).
    perez_enhancement : bool
        Include the seed's ``exp(0.01 m**1.8)`` factor (section 6.4).
    """

    latitude_deg: float
    longitude_deg: float
    altitude_m: float = 0.0
    linke_turbidity: float | None = None
    perez_enhancement: bool = True

    def ghi(self, times) -> np.ndarray:
        """Clear-sky GHI [W m-2] at ``times`` (shape (n,); tz-aware or datetime64 UTC)."""
        return clear_sky_ghi(times, latitude_deg=self.latitude_deg,
                             longitude_deg=self.longitude_deg, altitude_m=self.altitude_m,
                             linke_turbidity=self.linke_turbidity,
                             perez_enhancement=self.perez_enhancement)


def clear_sky_ghi(times, *, latitude_deg: float, longitude_deg: float, altitude_m: float = 0.0,
                  linke_turbidity: float | None = None,
                  perez_enhancement: bool = True) -> np.ndarray:
    """Ineichen-Perez clear-sky GHI [W m-2] through pvlib (seed section 6.4).

    Parameters
    ----------
    times : array_like of datetimes, shape (n,)
        Tz-aware, or datetime64 meaning UTC.
    latitude_deg, longitude_deg, altitude_m : float
        Site position [deg, deg, m a.s.l.].
    linke_turbidity : float, optional
        Linke turbidity [-] (default: pvlib's monthly climatology).
    perez_enhancement : bool
        Include the seed's ``exp(0.01 m**1.8)`` factor (section 6.4; pvlib's default is off).

    Returns
    -------
    ndarray, shape (n,)
        Clear-sky GHI, 0 with the sun below the horizon.
    """
    from pvlib.location import Location

    ns = times_ns(times)
    uniq, inv = np.unique(ns, return_inverse=True)
    idx = to_utc(from_ns(uniq), source="times", timezone="UTC")
    loc = Location(latitude_deg, longitude_deg, altitude=altitude_m)
    kw = {"perez_enhancement": bool(perez_enhancement)}
    if linke_turbidity is not None:
        kw["linke_turbidity"] = float(linke_turbidity)
    cs = loc.get_clearsky(idx, model="ineichen", **kw)["ghi"].to_numpy(dtype="float64")
    return np.nan_to_num(cs, nan=0.0)[inv]


def clear_sky_index(ghi_wm2, ghi_clear_wm2, *,
                    min_clear_sky_wm2: float = MIN_CLEAR_SKY_WM2) -> np.ndarray:
    """``kt = GHI / GHI_clr`` (seed section 6.4); NaN where ``GHI_clr < min_clear_sky_wm2``.

    Parameters
    ----------
    ghi_wm2 : array_like, shape (n,) or (n, m)
        Measured GHI [W m-2].
    ghi_clear_wm2 : array_like, shape (n,) or the shape of ``ghi_wm2``
        Clear-sky GHI [W m-2] at the same times (and stations).
    min_clear_sky_wm2 : float
        Below this clear-sky GHI (the sun near the horizon) kt is undefined.
    """
    g = np.asarray(ghi_wm2, dtype="float64")
    c = np.asarray(ghi_clear_wm2, dtype="float64")
    if g.ndim == 2 and c.ndim == 1:
        c = c[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        kt = g / c
    return np.where(c >= min_clear_sky_wm2, kt, np.nan)


MIN_CLEAR_POWER_FRACTION = 0.02
"""The guard of a power clear-sky index: below this fraction of the clear-sky power's maximum
over the record (the sun near the horizon, or behind the array) the index is undefined."""


def power_clear_sky_index(power, clear_power, *,
                          min_fraction: float = MIN_CLEAR_POWER_FRACTION) -> np.ndarray:
    """``P / P_clr`` of a measured power series against its clear-sky power (the clear-sky
    index of a PV target); NaN where ``P_clr`` is at most ``min_fraction`` of its maximum over
    the record (the clear-sky model's own values, not a measurement)."""
    p = np.asarray(power, dtype="float64")
    ref = np.asarray(clear_power, dtype="float64")
    with np.errstate(invalid="ignore", divide="ignore"):
        top = np.nanmax(ref) if np.isfinite(ref).any() else np.nan
        return np.where(ref > min_fraction * top, p / ref, np.nan)


def _horizons_s(horizons_s) -> np.ndarray:
    h = np.atleast_1d(np.asarray(horizons_s, dtype="float64"))
    if h.ndim != 1 or not np.isfinite(h).all() or (h < 0).any():
        raise BadInputError("horizons_s", "horizons must be finite, non-negative seconds")
    return h


def _carry(kt_issue: np.ndarray, issue_ns: np.ndarray, horizons_s: np.ndarray,
           clear_sky: ClearSky, targets, method: str, window_s: float | None) -> xr.Dataset:
    """Multiply the carried kt by the clear-sky GHI at every valid time."""
    hns = np.rint(horizons_s * 1e9).astype("int64")
    valid = issue_ns[:, None] + hns[None, :]
    cs = clear_sky.ghi(valid.ravel().astype("datetime64[ns]")).reshape(valid.shape)
    if kt_issue.ndim == 2:
        ghi = kt_issue[:, None, :] * cs[:, :, None]
        dims3, dims_kt = ("issue_time", "horizon", "target"), ("issue_time", "target")
    else:
        ghi = kt_issue[:, None] * cs
        dims3, dims_kt = ("issue_time", "horizon"), ("issue_time",)
    coords = {"issue_time": ("issue_time", issue_ns.astype("datetime64[ns]"),
                             {"timezone": "UTC", "long_name": "forecast issue time (UTC)"}),
              "horizon": ("horizon", hns.astype("timedelta64[ns]"),
                          {"long_name": "forecast horizon"}),
              "horizon_s": ("horizon", horizons_s, {"units": "s"})}
    if kt_issue.ndim == 2:
        coords["target"] = ("target", np.asarray(targets, dtype=object))
    ds = xr.Dataset(
        {"ghi": (dims3, ghi, {"units": "W m-2", "long_name": f"{method} GHI forecast",
                              "standard_name": "surface_downwelling_shortwave_flux_in_air"}),
         "ghi_clear": (("issue_time", "horizon"), cs,
                       {"units": "W m-2", "long_name": "Ineichen-Perez clear-sky GHI at the "
                                                       "valid time"}),
         "kt": (dims_kt, kt_issue, {"units": "1", "long_name": "clear-sky index carried "
                                                                "forward"})},
        coords=coords)
    ds.attrs.update({"baseline": method, "window_s": float(window_s) if window_s else 0.0,
                     "clear_sky_model": "ineichen (pvlib)",
                     "linke_turbidity": (float(clear_sky.linke_turbidity)
                                         if clear_sky.linke_turbidity is not None
                                         else "pvlib climatology")})
    return ds


def _measured_kt(times, ghi_wm2, clear_sky: ClearSky, min_clear_sky_wm2: float):
    g = np.asarray(ghi_wm2, dtype="float64")
    if g.ndim not in (1, 2):
        raise BadInputError("ghi_wm2", f"expected shape (n,) or (n, targets), got {g.shape}")
    t = times_ns(times)
    if g.shape[0] != t.size:
        raise BadInputError("ghi_wm2", f"{g.shape[0]} values for {t.size} times")
    cs = clear_sky.ghi(t.astype("datetime64[ns]"))
    return t, clear_sky_index(g, cs, min_clear_sky_wm2=min_clear_sky_wm2)


@BASELINES.register("persistence")
def persistence(times, ghi_wm2, issue_times, horizons_s, *, clear_sky: ClearSky,
                window_s: float = 60.0, min_samples: int = 1, targets=None,
                min_clear_sky_wm2: float = MIN_CLEAR_SKY_WM2) -> xr.Dataset:
    """Persistence of the last ``window_s`` of measured kt (seed sections 6.5.2.1, 7.3.4).

    Parameters
    ----------
    times : array_like of datetimes, shape (n,)
        Measurement times (strictly increasing; tz-aware or datetime64 UTC).
    ghi_wm2 : array_like, shape (n,) or (n, m)
        Measured GHI [W m-2] (one column per target); NaN is missing.
    issue_times : array_like of datetimes, shape (p,)
        Forecast issue times.
    horizons_s : array_like, shape (q,)
        Forecast horizons [s] (e.g. 0, 30, ..., 900).
    clear_sky : ClearSky
        The site's clear-sky model.
    window_s : float
        Averaging window before issue [s] (60 s in the seed).
    min_samples : int
        Fewer finite kt samples in the window give a NaN forecast (counted as missing later,
        never zero).
    targets : sequence of str, optional
        Target ids for a 2-D ``ghi_wm2``.
    min_clear_sky_wm2 : float
        kt is undefined below this clear-sky GHI.

    Returns
    -------
    xarray.Dataset
        The registry's call contract (module docstring).
    """
    t, kt = _measured_kt(times, ghi_wm2, clear_sky, min_clear_sky_wm2)
    issue = times_ns(issue_times, source="issue_times")
    k = window_mean(t.astype("datetime64[ns]"), kt, issue.astype("datetime64[ns]"),
                    window_s=window_s, align="trailing", min_samples=min_samples)
    return _carry(k, issue, _horizons_s(horizons_s), clear_sky, _targets(targets, kt),
                  "persistence", window_s)


@BASELINES.register("smart_persistence")
def smart_persistence(times, ghi_wm2, issue_times, horizons_s, *, clear_sky: ClearSky,
                      max_age_s: float = 60.0, targets=None,
                      min_clear_sky_wm2: float = MIN_CLEAR_SKY_WM2) -> xr.Dataset:
    """Smart persistence: the latest finite measured kt at or before issue, carried forward.

    Parameters are those of :func:`persistence`, with ``max_age_s`` [s]: a latest finite
    measurement older than this gives NaN.
    """
    t, kt = _measured_kt(times, ghi_wm2, clear_sky, min_clear_sky_wm2)
    issue = times_ns(issue_times, source="issue_times")
    k = latest_kt(t, kt, issue, max_age_s=max_age_s)
    return _carry(k, issue, _horizons_s(horizons_s), clear_sky, _targets(targets, kt),
                  "smart_persistence", None)


def latest_kt(times, kt, issue_times, *, max_age_s: float = 60.0) -> np.ndarray:
    """The latest finite kt at or before each issue time, at most ``max_age_s`` old, else NaN.

    Parameters
    ----------
    times : array_like of datetimes or int64 ns, shape (n,)
        Measurement times, increasing.
    kt : array_like, shape (n,) or (n, m)
        Measured clear-sky index [-].
    issue_times : array_like of datetimes or int64 ns, shape (p,)

    Returns
    -------
    ndarray, shape (p,) or (p, m)
    """
    t = _ns(times, "times")
    issue = _ns(issue_times, "issue_times")
    kt = np.asarray(kt, dtype="float64")
    k2 = kt if kt.ndim == 2 else kt[:, None]
    out = np.full((issue.size, k2.shape[1]), np.nan)
    max_age = int(round(max_age_s * 1e9))
    for j in range(k2.shape[1]):
        fin = np.flatnonzero(np.isfinite(k2[:, j]))
        if fin.size == 0:
            continue
        i = np.searchsorted(t[fin], issue, side="right") - 1
        ok = i >= 0
        src = fin[np.maximum(i, 0)]
        ok &= (issue - t[src]) <= max_age
        out[ok, j] = k2[src[ok], j]
    return out if kt.ndim == 2 else out[:, 0]


def carried_kt(method: str, times, kt, issue_times, *, window_s: float | None = None,
               max_age_s: float = 60.0, min_samples: int = 1) -> np.ndarray:
    """The clear-sky index a baseline carries forward from each issue time.

    ``persistence``: mean of ``(t - window_s, t]`` (60 s by default, sections 6.5.2.1 and
    7.3.4); ``window_mean_kt``: the same over two hours by default; ``smart_persistence``:
    :func:`latest_kt`. The baselines of :data:`BASELINES` and the forecast registry's
    baselines (``skycast.forecast.interface``) both use this.

    Parameters
    ----------
    method : {"persistence", "window_mean_kt", "smart_persistence"}
    times : array_like of datetimes or int64 ns, shape (n,)
    kt : array_like, shape (n,) or (n, m)
        Measured clear-sky index [-]; NaN is missing.
    issue_times : array_like of datetimes or int64 ns, shape (p,)

    Returns
    -------
    ndarray, shape (p,) or (p, m)
    """
    if method == "smart_persistence":
        return latest_kt(times, kt, issue_times, max_age_s=max_age_s)
    if method not in ("persistence", "window_mean_kt"):
        raise BadInputError("baseline", f"unknown baseline {method!r}; use persistence, "
                            "smart_persistence or window_mean_kt")
    w = window_s if window_s is not None else (60.0 if method == "persistence" else 7200.0)
    return window_mean(_ns(times, "times").astype("datetime64[ns]"), kt,
                       _ns(issue_times, "issue_times").astype("datetime64[ns]"),
                       window_s=w, align="trailing", min_samples=min_samples)


def _ns(times, source: str) -> np.ndarray:
    from skycast.forecast.series import as_ns

    return as_ns(times, source=source)


@BASELINES.register("window_mean_kt")
def window_mean_kt(times, ghi_wm2, issue_times, horizons_s, *, clear_sky: ClearSky,
                   window_s: float = 7200.0, min_samples: int = 1, targets=None,
                   min_clear_sky_wm2: float = MIN_CLEAR_SKY_WM2) -> xr.Dataset:
    """The mean measured kt of the last ``window_s`` (two hours, section 6.4), carried forward.

    Parameters are those of :func:`persistence`.
    """
    out = persistence(times, ghi_wm2, issue_times, horizons_s, clear_sky=clear_sky,
                      window_s=window_s, min_samples=min_samples, targets=targets,
                      min_clear_sky_wm2=min_clear_sky_wm2)
    out.attrs["baseline"] = "window_mean_kt"
    out["ghi"].attrs["long_name"] = "window_mean_kt GHI forecast"
    return out


def _targets(targets, kt: np.ndarray):
    if kt.ndim == 1:
        return None
    if targets is None:
        return [str(i) for i in range(kt.shape[1])]
    if len(targets) != kt.shape[1]:
        raise BadInputError("targets", f"{len(targets)} ids for {kt.shape[1]} columns")
    return list(targets)
