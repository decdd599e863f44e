"""Evaluate an archived forecast product against the site's measurements (seed sections 6.5.2,
7.3): the metrics of :mod:`skycast.verify`, block by block on Dask and merged.

:func:`evaluate_forecast` opens ``forecast/<instrument>`` (lazy), measures the targets' clear-sky
index (or GHI, or power) over the window of the valid times
(:func:`skycast.tasks.forecast_inputs.measured_kt`), and runs
:func:`skycast.verify.cube.verify_cube` twice:

- forecast against measured (``variable`` and the baseline ``<variable>_<reference>``): MBE,
  MAE, RMSE and their normalised values, Pearson, Spearman, the 1:1 dispersion and the skill
  against the baseline, per horizon and per sky condition (the cloud fraction of the issue's
  image: clear < 0.2 <= partly cloudy <= 0.8 < overcast, section 6.3.1);
- the clear fraction ``1 - shadow_fraction`` against the measured clear-sky index (figures 7.3,
  7.4b, 7.5b, 7.7): Pearson, Spearman and the dispersion about the P5-P95 line (section 7.3.7).

Observations are 30 s means centred on the valid time (section 6.5.2.1) unless
``observed_average_s`` says otherwise; forecasts whose valid time has no measurement are
counted missing, never zero. The metrics are written to ``forecast_verification/<instrument>``
and returned as JSON-safe records.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.times import to_datetime64

__all__ = ["evaluate_forecast", "observations_for", "forecast_window"]

VARIABLES = ("kt", "ghi", "power")


def _assisted_of(ds: xr.Dataset) -> list[str]:
    """The ``truth_assisted`` list a product's attributes carry (``[]``: blind)."""
    raw = ds.attrs.get("truth_assisted")
    if not raw:
        return []
    return sorted(json.loads(raw)) if isinstance(raw, str) else sorted(raw)


def forecast_window(arc: Archive, site: str, instrument: str, start: str | None,
                    end: str | None, product: str | None = None) -> xr.Dataset:
    """The forecast product's issues in ``[start, end]`` (UTC days or times, inclusive)."""
    from skycast.tasks.forecast import product_name
    from skycast.tasks.forecast_inputs import open_product

    name = product or product_name(instrument)
    src = f"{arc.url}:{site}"
    fc = open_product(arc, site, name)
    if fc is None:
        how = ("`skycast forecast` with --camera, --classes or --height truth first (it is what "
               "evaluate --truth verifies)" if name.endswith("_truth") else
               "`skycast forecast` first")
        fcs = [p for p in arc.products(site) if p.startswith("forecast/")]
        raise BadInputError(src, f"no forecast product {name} (run {how}; forecast products: "
                                 f"{fcs or 'none'})")
    it = np.asarray(fc["issue_time"].values, "datetime64[ns]")
    sel = np.ones(it.size, bool)
    if start:
        sel &= it >= to_datetime64(start, source="start", timezone="UTC")[0]
    if end:
        e = pd.Timestamp(end, tz="UTC")
        if len(str(end)) <= 10:  # a day: the whole day
            e = e + pd.Timedelta(days=1) - pd.Timedelta(1, "ns")
        sel &= it <= to_datetime64(e, source="end")[0]
    fc = fc.isel(issue_time=np.flatnonzero(sel))
    if fc.sizes["issue_time"] == 0:
        raise BadInputError(src, f"product {name} has no issue times in {start}..{end}")
    return fc


def observations_for(arc: Archive, site: str, fc: xr.Dataset, variable: str, *,
                     network: str | None = None, pad_s: float = 30.0
                     ) -> tuple[xr.DataArray, list[str]]:
    """Measured ``variable`` (time, target) over the forecast's valid times, and the targets
    that have it."""
    from skycast.forecast.baselines import ClearSky
    from skycast.forecast.targets import point_targets
    from skycast.tasks.forecast_inputs import measured_kt

    if variable not in VARIABLES:
        raise BadInputError("variable", f"{variable!r}: use one of {', '.join(VARIABLES)}")
    cfg = arc.site_config(site)
    if cfg is None:
        raise BadInputError(f"{arc.url}:{site}", "the site has no configuration (position)")
    lt = fc.attrs.get("linke_turbidity")
    cs = ClearSky(cfg.latitude, cfg.longitude, cfg.altitude_m,
                  linke_turbidity=None if lt in (None, "pvlib climatology") else float(lt))
    ids = [str(t) for t in fc["target"].values]
    tg = point_targets(ids, np.zeros((len(ids), 3)), tilt_deg=fc["target_tilt"].values,
                       azimuth_deg=fc["target_azimuth"].values,
                       capacity_w=fc["target_capacity"].values)
    it = np.asarray(fc["issue_time"].values, "datetime64[ns]").astype(np.int64)
    hmax = int(np.asarray(fc["horizon"].values).astype("timedelta64[ns]").astype(np.int64).max())
    pad = int(pad_s * 1e9)
    times, kt, basis, _ = measured_kt(arc, site, tg, cs, int(it.min() - pad),
                                      int(it.max() + hmax + pad), network=network,
                                      transposition=fc.attrs.get("transposition", "haydavies"))
    measured = np.isfinite(kt).any(axis=0)
    if variable == "kt":
        vals, keep = kt, measured
    else:
        keep = measured & (np.asarray(basis) == variable)
        if variable == "ghi":
            vals = kt * cs.ghi(times.astype("datetime64[ns]"))[:, None]
        else:
            from skycast.forecast.cube import irradiance_from_kt
            from skycast.forecast.interface import sun_at

            zen, az = sun_at(times[:, None], cs)
            doy = pd.DatetimeIndex(times.astype("datetime64[ns]")).day_of_year.to_numpy()
            ghi_c = cs.ghi(times.astype("datetime64[ns]"))[:, None]
            p_clr = irradiance_from_kt(np.ones((times.size, 1, len(ids))), ghi_c, zen, az,
                                       doy[:, None], tg, ["power"] * len(ids),
                                       transposition=fc.attrs.get("transposition",
                                                                  "haydavies"))["power"][:, 0]
            vals = kt * p_clr
    if not keep.any():
        raise BadInputError(f"{arc.url}:{site}", f"no target of the forecast has a measured "
                            f"{variable} (targets {ids[:5]})")
    sel = [ids[j] for j in np.flatnonzero(keep)]
    da = xr.DataArray(vals[:, keep], dims=("time", "target"),
                      coords={"time": times.astype("datetime64[ns]"), "target": sel})
    return da, sel


def evaluate_forecast(archive: str, site: str, instrument: str, start: str | None = None,
                      end: str | None = None, *, variable: str = "kt",
                      reference: str = "persistence", metrics: list[str] | None = None,
                      by_sky_condition: bool = True, observed_average_s: float | None = 30.0,
                      targets: list[str] | None = None, network: str | None = None,
                      product: str | None = None, block: int | None = 120,
                      write: bool = True) -> dict[str, Any]:
    """Verify the forecasts issued in ``[start, end]`` (module docstring).

    Returns
    -------
    dict
        ``{"site", "instrument", "variable", "reference", "window", "n_issue_times",
        "targets", "horizons": [records of all conditions], "by_sky_condition": {condition:
        [records]}, "clear_fraction": [records] or None, "n_outside_observations",
        "n_absent_observations", "written"}``; NaN for undefined metrics.
    """
    from skycast.verify.accumulate import records
    from skycast.verify.cube import verify_cube

    arc = Archive(archive, "a" if write else "r")
    fc = forecast_window(arc, site, instrument, start, end, product)
    ref = f"{variable}_{reference}"
    src = f"{archive}:{site}/{product or instrument}"
    for name in (variable, ref):
        if name not in fc:
            raise BadInputError(src, f"the forecast has no variable {name!r} (has "
                                     f"{sorted(fc.data_vars)[:12]}...)")
    obs, have = observations_for(arc, site, fc, variable, network=network)
    use = have if targets is None else [t for t in targets if t in have]
    if targets is not None and len(use) != len(targets):
        missing = sorted(set(targets) - set(have))
        raise BadInputError(src, f"targets {missing[:5]} have no measured {variable}")
    fc = fc.sel(target=use)
    obs = obs.sel(target=use)
    cfg = arc.site_config(site)
    zsite = (cfg.latitude, cfg.longitude, cfg.altitude_m)
    cf = fc["cloud_fraction"] if by_sky_condition and "cloud_fraction" in fc else None
    if cf is not None:
        cf = cf.load()
    units = {"kt": "1", "ghi": "W m-2", "power": "W"}[variable]
    res, counts = verify_cube(fc[[variable, ref]], obs, variable=variable, reference=ref,
                              metrics=tuple(metrics) if metrics else None,
                              by_sky_condition=cf is not None, cloud_fraction=cf,
                              zenith_site=zsite, observed_average_s=observed_average_s,
                              block=block, units=units)
    cfr = None
    if "shadow_fraction" in fc and variable == "kt":
        cfv = (1.0 - fc["shadow_fraction"]).rename("clear_fraction_known").to_dataset()
        kt_obs = obs
        cres, _ = verify_cube(cfv, kt_obs, variable="clear_fraction_known",
                              metrics=("pearson", "spearman", "dispersion_p5p95"),
                              zenith_site=zsite, observed_average_s=observed_average_s,
                              block=block, units="1")
        cfr = cres
    comps: dict[str, list] = {}
    for label, sfx in (("statistics", "statistics"), ("blend", "blend")):
        name = f"{variable}_{sfx}"
        if name in fc and ref in fc and name != ref:
            cres, _ = verify_cube(fc[[name, ref]], obs, variable=name, reference=ref,
                                  metrics=("errors", "pearson"), by_sky_condition=False,
                                  zenith_site=zsite, observed_average_s=observed_average_s,
                                  block=block, units=units)
            comps[label] = records(cres)
    out: dict[str, Any] = {
        "site": site, "instrument": instrument, "variable": variable, "reference": reference,
        "window": [start, end], "n_issue_times": int(fc.sizes["issue_time"]), "targets": use,
        "horizons": records(res),
        "by_sky_condition": ({c: records(res, c) for c in
                              [str(x) for x in res["sky_condition"].values]}
                             if cf is not None else {}),
        "clear_fraction": records(cfr) if cfr is not None else None,
        "components": comps,
        "n_outside_observations": counts.n_outside_observations,
        "n_absent_observations": counts.n_absent_observations,
        "written": None}
    assisted = _assisted_of(fc)
    if assisted:
        from skycast.truth import truth_sentence

        out["truth_assisted"] = assisted
        out["truth_note"] = truth_sentence(assisted)
    if write:
        from skycast.truth import truth_attrs, truth_product_name

        name = truth_product_name(f"forecast_verification/{instrument}", assisted)
        ds = res.copy()
        ds["sky_condition"] = ds["sky_condition"].astype(str).astype(object)
        if cfr is not None:
            c = cfr.sel(sky_condition="all", drop=True)
            for k in c.data_vars:
                ds[f"clear_fraction_{k}"] = c[k]
        ds.attrs.update({"variable": variable, "reference": reference,
                         "window": f"{start}..{end}", "targets": ",".join(use),
                         **truth_attrs(assisted)})
        arc.write_product(site, name, ds, provenance={"product": product or
                                                      f"forecast/{instrument}",
                                                      "start": start, "end": end,
                                                      "variable": variable})
        out["written"] = name
    return out
