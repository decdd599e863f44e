"""Registries of the forecast stage (seed chapter 6): forecast methods and baselines.

``METHODS`` (registry ``forecast``): the ray trace of chapter 6 and the persistence baselines
in one call contract (below). ``BASELINES`` (registry ``baseline``): the verification
baselines of :mod:`skycast.forecast.baselines` (their call contract: ``method(times, ghi_wm2,
issue_times, horizons_s, *, clear_sky, **options) -> xarray.Dataset`` where ``times`` (shape
(n,), tz-aware or datetime64 UTC, strictly increasing) and ``ghi_wm2`` (shape (n,) or (n,
targets), W m-2, NaN missing) are the measurements, ``issue_times`` (shape (p,)) the issue
times, ``horizons_s`` (shape (q,), s) the horizons and ``clear_sky`` a
:class:`skycast.forecast.baselines.ClearSky`; the Dataset has dims ``(issue_time, horizon[,
target])``, coordinates ``issue_time`` (datetime64[ns] UTC), ``horizon`` (timedelta64[ns]) and
``horizon_s``, and variables ``ghi`` [W m-2], ``ghi_clear`` [W m-2] on ``(issue_time,
horizon)`` and ``kt`` [-] (the clear-sky index carried forward) on ``(issue_time[, target])``;
NaN where the measurements give no index).

Call contract of ``METHODS`` of every registered method::

    kt = get_method(name)(inputs, targets, horizons_s, *, clear_sky, **options)

- ``inputs``: :class:`ForecastInputs`: the issue times, the measured clear-sky index history of
  the targets (``kt`` (n, T), NaN where a target has no measurement of its own; only samples at
  or before an issue time are used for that issue) and, for the ray trace, one
  :class:`skycast.forecast.raytrace.CloudObservation` per issue time (the cloud map at the
  cloud height and the filtered motion at that image);
- ``targets``: :class:`skycast.forecast.targets.ForecastTargets`;
- ``horizons_s``: (q,) increasing horizons [s] (0, 30, ..., 900 in the seed);
- ``clear_sky``: :class:`skycast.forecast.baselines.ClearSky` (the site's position and clear
  sky; the sun position at every valid time comes from it).

Returns a :class:`KtForecast`: the clear-sky index ``kt`` (p, q, T) [-] forecast for every
issue, horizon and target, and what the method knows about it (class fractions, modes, flags).
:func:`skycast.forecast.cube.forecast_dataset` turns it into GHI, POA and power and the product
cube. A target without measurements takes the mean of the measured targets (pooled).

Registered methods:

- ``raytrace``: the seed's geometric forecast (:mod:`skycast.forecast.raytrace`): cloud map,
  advection, shadow ray trace, kt modes of the last two hours (section 6.4), and for what the
  images do not show persistence relaxed toward the two-hour mean by the measured
  autocorrelation at the horizon (:mod:`skycast.forecast.fill`; ``unknown_fill="persistence"``
  is the seed's choice);
- ``persistence``: the mean kt of the last 60 s (sections 6.5.2.1, 7.3.4);
- ``smart_persistence``: the latest measured kt;
- ``window_mean_kt``: the mean kt of the last two hours.

The baselines carry their kt with :func:`skycast.forecast.baselines.carried_kt`, the same code
as the verification baselines of :data:`skycast.forecast.baselines.BASELINES`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from skycast.errors import BadInputError
from skycast.forecast.kt_modes import KtModes, kt_modes_at
from skycast.forecast.raytrace import (
    ISSUE_FLAGS,
    CloudObservation,
    issue_kt,
    raytrace_fractions,
    transmissivities,
)
from skycast.forecast.shadow import MAX_SUN_ZENITH_DEG
from skycast.forecast.targets import ForecastTargets, ShadowGrid
from skycast.registry import Registry
from skycast.times import first_unordered, from_ns, to_utc

if TYPE_CHECKING:  # baselines imports this module (its registry): no import cycle at run time
    from skycast.forecast.baselines import ClearSky

__all__ = ["METHODS", "BASELINES", "get_baseline", "ForecastInputs", "KtForecast", "get_method", "method_names",
           "DEFAULT_METHOD", "BASELINE_METHODS", "sun_at", "valid_times_ns"]

METHODS: Registry[Callable[..., KtForecast]] = Registry("forecast", "forecast method")
BASELINES: Registry = Registry("baseline", "baseline forecast")
DEFAULT_METHOD = "raytrace"
BASELINE_METHODS = ("persistence", "smart_persistence", "window_mean_kt")


@dataclass(frozen=True)
class ForecastInputs:
    """What a forecast of a window of issues is made from (module docstring).

    Attributes
    ----------
    issue_times : array_like (p,)
        Strictly increasing UTC times: int64 nanoseconds, tz-aware datetimes or datetime64
        meaning UTC (stored as int64 ns).
    times : array_like (n,)
        Measurement times, strictly increasing (same forms).
    kt : ndarray (n, T) float64
        Measured clear-sky index of each target [-]; NaN where missing.
    clouds : mapping of int -> CloudObservation
        Cloud observation per issue time (ns), for the ray trace; issues without one have no
        image.
    """

    issue_times: np.ndarray
    times: np.ndarray
    kt: np.ndarray
    clouds: Mapping[int, CloudObservation] = field(default_factory=dict)

    def __post_init__(self) -> None:
        it = _ns(self.issue_times, "issue times")
        t = _ns(self.times, "measurement times")
        kt = np.asarray(self.kt, dtype=np.float64)
        if kt.ndim == 1:
            kt = kt[:, None]
        if it.size == 0:
            raise BadInputError("forecast", "no issue times")
        for name, a in (("issue times", it), ("measurement times", t)):
            bad = first_unordered(a)
            if bad is not None:
                i, what = bad
                raise BadInputError("forecast", f"{what} {name} at "
                                    f"{pd.Timestamp(int(a[i]), tz='UTC').isoformat()}")
        if kt.shape[0] != t.size:
            raise BadInputError("forecast", f"{kt.shape[0]} kt rows for {t.size} measurement "
                                "times")
        object.__setattr__(self, "issue_times", it)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "kt", kt)

    @property
    def n_issues(self) -> int:
        return int(self.issue_times.size)


@dataclass
class KtForecast:
    """A method's clear-sky index forecast (see the module docstring).

    Attributes
    ----------
    method : str
    kt : ndarray (p, q, T)
    fill_kt : ndarray (p, T)
        Persistence kt at issue (the ray trace's fill for unknown sky; the baselines' own kt).
    flags : ndarray (p,) int64
        :data:`skycast.forecast.raytrace.ISSUE_FLAGS` bits (0 for the baselines).
    fractions : ndarray (p, q, T, 4) or None
        Clear, thin, thick, unknown fractions (ray trace).
    modes : list of KtModes or None
        The kt modes used at each issue (ray trace).
    shadow_maps : dict of int -> ndarray (q, ny, nx)
        Shadow maps of the issues asked for (index into the issue times).
    cloud_fraction, u_ms, v_ms, layer_height_m : ndarray (p,)
        Per-issue cloud state (ray trace; NaN without an image).
    """

    method: str
    kt: np.ndarray
    fill_kt: np.ndarray
    flags: np.ndarray
    fractions: np.ndarray | None = None
    modes: list[KtModes] | None = None
    shadow_maps: dict[int, np.ndarray] = field(default_factory=dict)
    cloud_fraction: np.ndarray | None = None
    u_ms: np.ndarray | None = None
    v_ms: np.ndarray | None = None
    layer_height_m: np.ndarray | None = None
    options: dict = field(default_factory=dict)


def _ns(times, source: str) -> np.ndarray:
    from skycast.forecast.series import as_ns

    return as_ns(times, source=source)


def valid_times_ns(issue_times_ns: np.ndarray, horizons_s) -> np.ndarray:
    """(p, q) int64 valid times ``issue + horizon`` [ns]."""
    h = np.rint(np.asarray(horizons_s, float) * 1e9).astype(np.int64)
    return np.asarray(issue_times_ns, np.int64)[:, None] + h[None, :]


def sun_at(valid_ns: np.ndarray, clear_sky: ClearSky) -> tuple[np.ndarray, np.ndarray]:
    """Apparent solar zenith and azimuth [deg] at valid times (any shape), NREL SPA."""
    from skycast.camera.solar import sun_position

    v = np.asarray(valid_ns, np.int64)
    uniq, inv = np.unique(v.ravel(), return_inverse=True)
    idx = to_utc(from_ns(uniq), source="valid times", timezone="UTC")
    zen, az = sun_position(idx, clear_sky.latitude_deg, clear_sky.longitude_deg,
                           clear_sky.altitude_m)
    return zen[inv].reshape(v.shape), az[inv].reshape(v.shape)


def _horizons(horizons_s) -> np.ndarray:
    h = np.atleast_1d(np.asarray(horizons_s, dtype=np.float64))
    if h.ndim != 1 or h.size == 0 or not np.isfinite(h).all() or (h < 0).any() or \
            np.any(np.diff(h) <= 0):
        raise BadInputError("horizons", "horizons must be finite, non-negative and increasing "
                            "seconds")
    return h


def _pooled(kt_issue: np.ndarray) -> np.ndarray:
    """(p, T): targets without their own value take the mean of those with one."""
    import warnings

    k = np.asarray(kt_issue, float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # issues without any measurement
        pooled = np.nanmean(k, axis=1)
    return np.where(np.isfinite(k), k, pooled[:, None])


def _carried(name: str, inputs: ForecastInputs, **kw) -> np.ndarray:
    """:func:`carried_kt` (p, T) over the rows and columns that can matter: measured columns
    only (the others are NaN, to be pooled) and rows within the window before the issues."""
    from skycast.forecast.baselines import carried_kt

    cols = np.flatnonzero(np.isfinite(inputs.kt).any(axis=0))
    out = np.full((inputs.n_issues, inputs.kt.shape[1]), np.nan)
    if cols.size == 0:
        return out
    w = kw.get("window_s") or (60.0 if name == "persistence" else 7200.0)
    span = max(w, kw.get("max_age_s", 60.0)) * 1e9
    lo = np.searchsorted(inputs.times, inputs.issue_times[0] - span, side="left")
    hi = np.searchsorted(inputs.times, inputs.issue_times[-1], side="right")
    if hi > lo:
        kt = inputs.kt[lo:hi][:, cols]
        out[:, cols] = carried_kt(name, inputs.times[lo:hi], kt, inputs.issue_times, **kw)
    return out


def _check_targets(inputs: ForecastInputs, targets: ForecastTargets) -> None:
    if inputs.kt.shape[1] != targets.n_targets:
        raise BadInputError("forecast", f"kt history has {inputs.kt.shape[1]} columns for "
                            f"{targets.n_targets} targets")


def _baseline(name: str) -> Callable[..., KtForecast]:
    def method(inputs: ForecastInputs, targets: ForecastTargets, horizons_s, *,
               clear_sky: ClearSky, window_s: float | None = None, max_age_s: float = 60.0,
               **_ignored) -> KtForecast:
        _check_targets(inputs, targets)
        h = _horizons(horizons_s)
        k = _pooled(_carried(name, inputs, window_s=window_s, max_age_s=max_age_s))
        kt = np.broadcast_to(k[:, None, :], (k.shape[0], h.size, k.shape[1])).copy()
        return KtForecast(name, kt, k, np.zeros(inputs.n_issues, np.int64),
                          options={"window_s": window_s, "max_age_s": max_age_s})

    method.__name__ = f"forecast_{name}"
    method.__doc__ = {"persistence": "Persistence: the mean measured kt of the last 60 s "
                                     "carried forward (sections 6.5.2.1, 7.3.4)",
                      "smart_persistence": "Smart persistence: the latest measured kt carried "
                                           "forward",
                      "window_mean_kt": "The mean measured kt of the last two hours carried "
                                        "forward"}[name]
    return method


@METHODS.register("raytrace")
def forecast_raytrace(inputs: ForecastInputs, targets: ForecastTargets, horizons_s, *,
                      clear_sky: ClearSky, step_s: float = 30.0,
                      shadow_grid: ShadowGrid | None = None, snapshot_issues=(),
                      kt_window_s: float = 7200.0, persistence_window_s: float = 60.0,
                      max_sun_zenith_deg: float = MAX_SUN_ZENITH_DEG,
                      kt_modes_options: dict | None = None,
                      unknown_fill: str = "blend", nowcast_anchor: bool = False) -> KtForecast:
    """Seed chapter 6: cloud map, advection, shadow ray trace, kt modes (section 6.4).

    Options: ``step_s`` advection step [s]; ``shadow_grid`` and ``snapshot_issues`` (indices of
    issue times whose shadow maps are kept); ``kt_window_s`` the kt-mode window (two hours);
    ``persistence_window_s`` the window of the persistence kt (60 s);
    ``kt_modes_options`` passed to :func:`skycast.forecast.kt_modes.kt_modes`;
    ``unknown_fill`` the kt of sky the images do not show (:mod:`skycast.forecast.fill`):
    ``blend`` (persistence relaxed toward the two-hour mean by the measured autocorrelation
    at the horizon) or ``persistence`` (the seed's choice); ``nowcast_anchor`` corrects each
    target's forecast by its own nowcast error against the measured kt at issue, fading with the
    measured autocorrelation at the horizon: ``kt(h) = x(h) + r(h) (kt_now - x(0))``
    (:mod:`skycast.forecast.fill`; off by default, as in the seed).
    """
    from skycast.forecast.fill import lag_autocorrelation, unknown_fill_kt

    _check_targets(inputs, targets)
    h = _horizons(horizons_s)
    p, q, n_t = inputs.n_issues, h.size, targets.n_targets
    valid = valid_times_ns(inputs.issue_times, h)
    zen, az = sun_at(valid, clear_sky)
    fill = _pooled(_carried("persistence", inputs, window_s=persistence_window_s))
    cols = np.isfinite(inputs.kt).any(axis=0)
    lo = np.searchsorted(inputs.times, inputs.issue_times[0] - kt_window_s * 1e9, side="left")
    hi = np.searchsorted(inputs.times, inputs.issue_times[-1], side="right")
    modes = kt_modes_at(inputs.times[lo:hi].astype("datetime64[ns]"),
                        inputs.kt[lo:hi][:, cols], inputs.issue_times.astype("datetime64[ns]"),
                        window_s=kt_window_s, **(kt_modes_options or {}))
    r = np.ones((p, q))
    if unknown_fill == "blend" or nowcast_anchor:
        r = lag_autocorrelation(inputs.times[lo:hi], inputs.kt[lo:hi][:, cols],
                                inputs.issue_times, h, window_s=kt_window_s)
    mean = _pooled(_carried("window_mean_kt", inputs, window_s=kt_window_s)) \
        if unknown_fill == "blend" else fill
    fill_h = unknown_fill_kt(unknown_fill, fill, mean, r)
    keep = {int(i) for i in snapshot_issues}
    kt = np.empty((p, q, n_t))
    fr = np.empty((p, q, n_t, 4))
    flags = np.zeros(p, np.int64)
    cf, u, v, lh = (np.full(p, np.nan) for _ in range(4))
    maps: dict[int, np.ndarray] = {}
    for i, t_ns in enumerate(inputs.issue_times):
        obs = inputs.clouds.get(int(t_ns))
        sh = raytrace_fractions(obs, targets, h, zen[i], az[i], step_s=step_s,
                                shadow_grid=shadow_grid,
                                keep_maps=(i in keep and shadow_grid is not None),
                                max_sun_zenith_deg=max_sun_zenith_deg)
        flags[i] = sh.flags | (8 if modes[i].n_samples == 0 else 0)
        fr[i] = sh.fractions
        tr = transmissivities(modes[i])
        kt[i] = issue_kt(sh, tr, fill_h[i])
        if nowcast_anchor and obs is not None:
            if h[0] == 0.0:
                x0 = kt[i, 0]
            else:
                s0 = raytrace_fractions(obs, targets, [0.0], zen[i, :1], az[i, :1],
                                        step_s=step_s, shadow_grid=shadow_grid,
                                        max_sun_zenith_deg=max_sun_zenith_deg)
                x0 = issue_kt(s0, tr, fill[i])[0]
            err = fill[i] - x0
            kt[i] = np.maximum(kt[i] + r[i][:, None] * np.where(np.isfinite(err), err, 0.0),
                               0.0)
        if sh.shadow_maps is not None:
            maps[i] = sh.shadow_maps
        if obs is not None:
            cf[i] = obs.cloud_fraction
            lh[i] = obs.layer_height_m
            if obs.velocity_ms.shape == (2,):
                u[i], v[i] = obs.velocity_ms
            else:
                u[i], v[i] = np.nanmedian(obs.velocity_ms.reshape(2, -1), axis=1)
    return KtForecast("raytrace", kt, fill, flags, fr, modes, maps, cf, u, v, lh,
                      options={"step_s": step_s, "kt_window_s": kt_window_s,
                               "persistence_window_s": persistence_window_s,
                               "max_sun_zenith_deg": max_sun_zenith_deg,
                               "unknown_fill": unknown_fill,
                               "nowcast_anchor": nowcast_anchor})


for _name in BASELINE_METHODS:
    METHODS.add(_name, _baseline(_name))


@METHODS.register("statistics")
def forecast_statistics(inputs: ForecastInputs, targets: ForecastTargets, horizons_s, *,
                        clear_sky: ClearSky, kt_window_s: float = 7200.0,
                        persistence_window_s: float = 60.0, **_ignored) -> KtForecast:
    """The statistics-only predictor the ray trace falls back to (:mod:`skycast.forecast.fill`):
    persistence (the last ``persistence_window_s`` of measured kt) relaxed toward the mean of
    the last ``kt_window_s`` by the measured series' autocorrelation at the horizon,
    ``kt_mean + r(h) (kt_now - kt_mean)``; the ray trace's fill of unknown sky, here for every
    share of the sky (no image). Only measurements at or before each issue."""
    from skycast.forecast.fill import lag_autocorrelation, unknown_fill_kt

    _check_targets(inputs, targets)
    h = _horizons(horizons_s)
    now = _pooled(_carried("persistence", inputs, window_s=persistence_window_s))
    mean = _pooled(_carried("window_mean_kt", inputs, window_s=kt_window_s))
    cols = np.isfinite(inputs.kt).any(axis=0)
    lo = np.searchsorted(inputs.times, inputs.issue_times[0] - kt_window_s * 1e9, side="left")
    hi = np.searchsorted(inputs.times, inputs.issue_times[-1], side="right")
    r = lag_autocorrelation(inputs.times[lo:hi], inputs.kt[lo:hi][:, cols],
                            inputs.issue_times, h, window_s=kt_window_s)
    kt = np.array(unknown_fill_kt("blend", now, mean, r))
    return KtForecast("statistics", kt, now, np.zeros(inputs.n_issues, np.int64),
                      options={"kt_window_s": kt_window_s,
                               "persistence_window_s": persistence_window_s})


def get_method(name: str) -> Callable[..., KtForecast]:
    """The forecast method registered under ``name`` (unknown names list the valid ones)."""
    return METHODS.get(name)


def method_names() -> list[str]:
    return METHODS.names()


__all__ += ["ISSUE_FLAGS"]


def get_baseline(name: str):
    """The verification baseline registered under ``name`` (unknown names list the valid ones)."""
    import skycast.forecast.baselines  # noqa: F401  (registers the methods)

    return BASELINES.get(name)
