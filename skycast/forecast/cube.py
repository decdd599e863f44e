"""The forecast product: a cube ``(issue_time, horizon, target)`` (CONVENTIONS.md, "Time").

:func:`forecast_dataset` turns a method's clear-sky index forecast
(:class:`skycast.forecast.interface.KtForecast`) and the baselines' into GHI, plane-of-array
irradiance and power (:mod:`skycast.forecast.irradiance`) and returns one ``xarray.Dataset``:

===========================  ==============================  ======================================
variable                     dims                            meaning
===========================  ==============================  ======================================
``ghi``                      issue_time, horizon, target     forecast GHI [W m-2]
``poa``                      issue_time, horizon, target     plane-of-array irradiance [W m-2]
``power``                    issue_time, horizon, target     AC power [W] (NaN without capacity)
``kt``                       issue_time, horizon, target     clear-sky index [1]
``shadow_fraction``          issue_time, horizon, target     shaded share of the known points [1]
``clear/thin/thick/unknown``
``_fraction``                issue_time, horizon, target     class fractions of all points [1]
``<var>_<baseline>``         issue_time, horizon, target     the same for each baseline
``ghi_clear``, ``sun_zenith``  issue_time, horizon           clear-sky GHI [W m-2], solar zenith [deg]
``flags``, ``clear_kt``,
``thin_kt``, ``thick_kt``,
``cloud_fraction``, ``u``,
``v``, ``cloud_height``       issue_time                      per-issue state
``shadow_map``               snapshot, horizon, y, x         optional shadow maps (uint8 classes)
===========================  ==============================  ======================================

The forecast is undefined (NaN, never zero) where the clear-sky GHI is below
``min_clear_sky_wm2`` (the clear-sky index is undefined there, as in the baselines).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
import xarray as xr

from skycast import __version__
from skycast.errors import BadInputError
from skycast.forecast.baselines import MIN_CLEAR_SKY_WM2, ClearSky
from skycast.forecast.interface import (
    ISSUE_FLAGS,
    ForecastInputs,
    KtForecast,
    sun_at,
    valid_times_ns,
)
from skycast.forecast.irradiance import plane_of_array, pvwatts_power
from skycast.forecast.targets import ForecastTargets, ShadowGrid

__all__ = ["forecast_dataset", "irradiance_from_kt", "KT_BASES"]

KT_BASES = ("ghi", "power")
"""What a target's clear-sky index is the index of: GHI (eq. 7.1b) or power (eq. 7.1a)."""

_GHI = {"units": "W m-2", "standard_name": "surface_downwelling_shortwave_flux_in_air"}


def irradiance_from_kt(kt: np.ndarray, ghi_clear: np.ndarray, sun_zenith: np.ndarray,
                       sun_azimuth: np.ndarray, day_of_year: np.ndarray,
                       targets: ForecastTargets, kt_basis: Sequence[str], *,
                       transposition: str = "haydavies",
                       min_clear_sky_wm2: float = MIN_CLEAR_SKY_WM2) -> dict[str, np.ndarray]:
    """GHI, POA and power (p, q, T) from a clear-sky index forecast (module docstring).

    Parameters
    ----------
    kt : ndarray (p, q, T)
    ghi_clear, sun_zenith, sun_azimuth, day_of_year : ndarray (p, q)
        At the valid times.
    targets : ForecastTargets
    kt_basis : sequence of {"ghi", "power"}, length T
    """
    p, q, n_t = kt.shape
    basis = np.asarray(list(kt_basis))
    if basis.shape != (n_t,) or not np.isin(basis, KT_BASES).all():
        raise BadInputError("kt_basis", f"one of {KT_BASES} per target ({n_t}) expected")
    dark = ghi_clear < min_clear_sky_wm2
    k = np.where(dark[..., None], np.nan, kt)
    ghi = k * ghi_clear[..., None]
    flat = (p * q, n_t)
    zf, af, df = sun_zenith.ravel(), sun_azimuth.ravel(), day_of_year.ravel()
    poa = plane_of_array(ghi.reshape(flat), zf, af, df, targets.tilt_deg, targets.azimuth_deg,
                         model=transposition).reshape(kt.shape)
    power = pvwatts_power(poa.reshape(flat), targets.capacity_w).reshape(kt.shape)
    by_power = basis == "power"
    if by_power.any():
        cs = np.broadcast_to(ghi_clear.reshape(-1, 1), flat)
        poa_c = plane_of_array(cs, zf, af, df, targets.tilt_deg, targets.azimuth_deg,
                               model=transposition)
        p_clr = pvwatts_power(poa_c, targets.capacity_w).reshape(kt.shape)
        power = np.where(by_power[None, None, :], k * p_clr, power)
    return {"ghi": ghi, "poa": poa, "power": power, "kt": k}


def forecast_dataset(fc: KtForecast, inputs: ForecastInputs, targets: ForecastTargets,
                     horizons_s, *, clear_sky: ClearSky, kt_basis: Sequence[str] | None = None,
                     baselines: Mapping[str, KtForecast] | None = None,
                     transposition: str = "haydavies", shadow_grid: ShadowGrid | None = None,
                     min_clear_sky_wm2: float = MIN_CLEAR_SKY_WM2, dtype=np.float32,
                     attrs: Mapping | None = None) -> xr.Dataset:
    """The product cube of a forecast and its baselines (module docstring).

    Parameters
    ----------
    fc : KtForecast
        The forecast (any registered method).
    inputs : ForecastInputs
        Its inputs (issue times).
    targets : ForecastTargets
    horizons_s : array_like (q,)
    clear_sky : ClearSky
    kt_basis : sequence of {"ghi", "power"}, optional
        Per target (default all ``ghi``).
    baselines : mapping of name -> KtForecast, optional
        Stored as ``ghi_<name>``, ``poa_<name>``, ``power_<name>``, ``kt_<name>``.
    transposition : str
        pvlib transposition model for POA.
    shadow_grid : ShadowGrid, optional
        Grid of the shadow maps in ``fc.shadow_maps`` (their coordinates).
    dtype : numpy dtype
        Storage type of the cube's float variables.
    attrs : mapping, optional
        Extra dataset attributes (provenance).
    """
    h = np.asarray(horizons_s, dtype=np.float64)
    p, q, n_t = inputs.n_issues, h.size, targets.n_targets
    if fc.kt.shape != (p, q, n_t):
        raise BadInputError("forecast", f"kt of shape {fc.kt.shape}, expected {(p, q, n_t)}")
    basis = list(kt_basis) if kt_basis is not None else ["ghi"] * n_t
    valid = valid_times_ns(inputs.issue_times, h)
    zen, az = sun_at(valid, clear_sky)
    cs = clear_sky.ghi(valid.ravel().astype("datetime64[ns]")).reshape(valid.shape)
    doy = pd.DatetimeIndex(valid.ravel().astype("datetime64[ns]")).day_of_year.to_numpy(
        ).reshape(valid.shape)
    dims3 = ("issue_time", "horizon", "target")
    out: dict[str, tuple] = {}

    def put(name: str, arr: np.ndarray, attrs: dict) -> None:
        out[name] = (dims3, np.asarray(arr).astype(dtype), attrs)

    def put_all(prefix: str, k: KtForecast) -> None:
        irr = irradiance_from_kt(k.kt, cs, zen, az, doy, targets, basis,
                                 transposition=transposition,
                                 min_clear_sky_wm2=min_clear_sky_wm2)
        sfx = "" if prefix == "" else f"_{prefix}"
        label = fc.method if prefix == "" else prefix
        put(f"ghi{sfx}", irr["ghi"], {**_GHI, "long_name": f"{label} GHI forecast"})
        put(f"poa{sfx}", irr["poa"], {"units": "W m-2", "long_name": f"{label} plane-of-"
                                      f"array irradiance forecast ({transposition})"})
        put(f"power{sfx}", irr["power"], {"units": "W", "long_name": f"{label} AC power "
                                          "forecast (pvlib PVWatts)"})
        put(f"kt{sfx}", irr["kt"], {"units": "1", "long_name": f"{label} clear-sky index "
                                    "forecast"})

    put_all("", fc)
    if fc.fractions is not None:
        f = fc.fractions
        for j, name in enumerate(("clear", "thin", "thick", "unknown")):
            put(f"{name}_fraction", f[..., j], {"units": "1", "long_name": f"fraction of the "
                                                f"target's ground points under {name} sky"})
        known = f[..., 0] + f[..., 1] + f[..., 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            sf = np.where(known > 0, (f[..., 1] + f[..., 2]) / known, np.nan)
        put("shadow_fraction", sf, {"units": "1", "long_name": "shaded (thin or thick cloud) "
                                    "share of the target's points whose sky is known"})
    for name, b in (baselines or {}).items():
        if b.kt.shape != fc.kt.shape:
            raise BadInputError("forecast", f"baseline {name} kt of shape {b.kt.shape}, "
                                f"expected {fc.kt.shape}")
        put_all(name, b)
    out["ghi_clear"] = (("issue_time", "horizon"), cs.astype(dtype),
                        {**_GHI, "long_name": "clear-sky GHI at the valid time (Ineichen-"
                         "Perez, pvlib)"})
    out["sun_zenith"] = (("issue_time", "horizon"), zen.astype(dtype),
                         {"units": "degree", "long_name": "apparent solar zenith at the valid "
                          "time"})
    out["flags"] = ("issue_time", fc.flags.astype(np.int64),
                    {"units": "1", "long_name": "issue flags",
                     "flag_masks": list(ISSUE_FLAGS),
                     "flag_meanings": " ".join(ISSUE_FLAGS.values())})
    if fc.modes is not None:
        for name in ("clear", "thin", "thick"):
            out[f"{name}_kt"] = ("issue_time", np.array([getattr(m, f"{name}_kt")
                                                         for m in fc.modes], dtype),
                                 {"units": "1", "long_name": f"{name}-sky clear-sky index mode "
                                  "of the last two hours (section 6.4)"})
        out["kt_modes_source"] = ("issue_time", np.array(
            [",".join(f"{k}:{v}" for k, v in sorted(m.source.items())) for m in fc.modes],
            dtype=object), {"long_name": "where each mode came from"})
    for name, arr, unit, long in (
            ("cloud_fraction", fc.cloud_fraction, "1", "cloud fraction of the issue's image"),
            ("u", fc.u_ms, "m s-1", "cloud motion toward east"),
            ("v", fc.v_ms, "m s-1", "cloud motion toward north"),
            ("cloud_height", fc.layer_height_m, "m", "cloud layer height above the "
             "reference camera")):
        if arr is not None:
            out[name] = ("issue_time", np.asarray(arr, dtype), {"units": unit,
                                                                 "long_name": long})
    coords = {
        "issue_time": ("issue_time", inputs.issue_times.astype("datetime64[ns]"),
                       {"timezone": "UTC", "long_name": "forecast issue time (UTC)"}),
        "horizon": ("horizon", np.rint(h * 1e9).astype("int64").astype("timedelta64[ns]"),
                    {"long_name": "forecast horizon"}),
        "horizon_s": ("horizon", h, {"units": "s"}),
        "target": ("target", np.asarray(targets.ids, dtype=object)),
        "target_kind": ("target", np.asarray(targets.kinds, dtype=object)),
        "target_tilt": ("target", targets.tilt_deg, {"units": "degree"}),
        "target_azimuth": ("target", targets.azimuth_deg, {"units": "degree"}),
        "target_capacity": ("target", targets.capacity_w, {"units": "W"}),
        "target_points": ("target", targets.counts.astype(np.int64), {"units": "1"}),
        "kt_basis": ("target", np.asarray(basis, dtype=object)),
    }
    ds = xr.Dataset(out, coords=coords)
    if fc.shadow_maps:
        order = sorted(fc.shadow_maps)
        stack = (fc.shadow_maps[order[0]][None] if len(order) == 1 else
                 np.stack([fc.shadow_maps[i] for i in order]))
        ds["shadow_map"] = (("snapshot", "horizon", "y", "x"), stack,
                            {"long_name": "shadow map classes (0 clear, 1 thin, 2 thick, 255 "
                             "unknown); rows along north", "flag_values": [0, 1, 2, 255]})
        ds = ds.assign_coords(snapshot_time=("snapshot", inputs.issue_times[order].astype(
            "datetime64[ns]"), {"timezone": "UTC"}))
        if shadow_grid is not None:
            ds = ds.assign_coords(y_north_m=("y", shadow_grid.north_m, {"units": "m"}),
                                  x_east_m=("x", shadow_grid.east_m, {"units": "m"}))
    ds.attrs.update({"method": fc.method, "baselines": ",".join(baselines or {}),
                     "transposition": transposition, "clear_sky_model": "ineichen (pvlib)",
                     "latitude": clear_sky.latitude_deg, "longitude": clear_sky.longitude_deg,
                     "altitude": clear_sky.altitude_m, "skycast_version": __version__,
                     "method_options": str(fc.options)})
    ds.attrs.update(dict(attrs or {}))
    return ds
