"""Prefect task: verify a month (any window) of an archived forecast product.

``verify_forecast_fn(archive, site, start, end, ...)`` opens the forecast product
``/<site>/products/<product>`` (a cube ``(issue_time, horizon, target)``, lazy), the sensor
table of ``network`` as observations (stations are the targets), and runs
:func:`skycast.verify.cube.verify_cube`, block by block on the active Dask scheduler, both
accumulator passes merged. The metrics Dataset ``(horizon, sky_condition)`` is written to
``/<site>/products/<product>_verification`` (rerunning overwrites it) and a JSON-safe summary is
returned. No science is decided here: the metrics, the daylight filter and the time-grid rules
are skycast's.
"""

from __future__ import annotations

from typing import Any

from prefect import task

from skycast.times import to_datetime64


def verify_forecast_fn(archive: str, site: str, start: str, end: str, *,
                       product: str = "forecast", variable: str = "ghi",
                       reference: str | None = "ghi_persistence", network: str | None = None,
                       metrics: list[str] | None = None, by_sky_condition: bool = False,
                       observed_average_s: float | None = 30.0, block: int | None = None,
                       write: bool = True) -> dict[str, Any]:
    """Verify the forecasts issued in ``[start, end]`` (UTC days, inclusive).

    Parameters
    ----------
    archive, site : str
        Archive URL and site id.
    start, end : str
        First and last issue day (``YYYY-MM-DD``, UTC).
    product, variable, reference : str
        Forecast product, its forecast variable and its reference (baseline) variable; None
        verifies without a reference.
    network : str, optional
        Sensor network holding ``variable`` (default: the site's only network).
    metrics : list of str, optional
        Metric groups (default: errors, pearson, spearman, dispersion).
    by_sky_condition : bool
        Split by sky condition; the product must carry ``cloud_fraction`` on ``issue_time``.
    observed_average_s : float, optional
        Centred averaging window of the observations [s] (30 s in section 6.5.2.1); None
        matches observation times exactly.
    block : int, optional
        Issue times per block (default: the product's chunks).
    write : bool
        Store the metrics as ``<product>_verification``.

    Returns
    -------
    dict
        ``{"site", "product", "window", "n_issue_times", "horizons": [per-horizon records of
        the "all" condition], "n_outside_observations", "n_absent_observations",
        "written"}``; NaN for undefined metrics.
    """
    import numpy as np

    from skycast.errors import BadInputError
    from skycast.storage.archive import Archive
    from skycast.verify.accumulate import records
    from skycast.verify.cube import verify_cube

    arc = Archive(archive, mode="a" if write else "r")
    src = f"{archive}:{site}"
    if product not in arc.products(site):
        raise BadInputError(src, f"no forecast product {product!r} (products: "
                                 f"{arc.products(site)})")
    fc = arc.product(site, product)
    t0 = to_datetime64(start, source="start", timezone="UTC")[0]
    t1 = to_datetime64(end, source="end", timezone="UTC")[0] + np.timedelta64(1, "D")
    it = fc["issue_time"].values
    fc = fc.isel(issue_time=np.flatnonzero((it >= t0) & (it < t1)))
    if fc.sizes["issue_time"] == 0:
        raise BadInputError(src, f"product {product!r} has no issue times in {start}..{end}")
    for name in (variable, reference):
        if name is not None and name not in fc:
            raise BadInputError(src, f"product {product!r} has no variable {name!r} (has "
                                     f"{list(fc.data_vars)})")
    nets = arc.networks(site)
    if network is None:
        if len(nets) != 1:
            raise BadInputError(src, f"name the observation network (the site has {nets})")
        network = nets[0]
    sensors = arc.sensors(site, network)
    if variable not in sensors:
        raise BadInputError(f"{src}/sensors/{network}", f"no variable {variable!r}")
    cfg = arc.site_config(site)
    zsite = (cfg.latitude, cfg.longitude, cfg.altitude_m) if cfg is not None else None
    cf = fc["cloud_fraction"] if by_sky_condition and "cloud_fraction" in fc else None
    if by_sky_condition and cf is None:
        raise BadInputError(src, f"product {product!r} has no cloud_fraction to split by sky "
                                 "condition")
    res, counts = verify_cube(fc, sensors[variable], variable=variable, reference=reference,
                              metrics=tuple(metrics) if metrics else None,
                              by_sky_condition=by_sky_condition, cloud_fraction=cf,
                              zenith_site=zsite, observed_average_s=observed_average_s,
                              block=block, units=sensors[variable].attrs.get("units", "W m-2"))
    if zsite is None:
        res.attrs["daylight_filter"] = "none: the site has no configuration (no position)"
    name = f"{product}_verification"
    if write:
        out = res.copy()
        out["sky_condition"] = out["sky_condition"].astype(str).astype(object)
        out.attrs.update({"window": f"{start}..{end}", "product": product,
                          "network": network})
        arc.write_product(site, name, out, provenance={"product": product, "start": start,
                                                       "end": end, "network": network})
    return {"site": site, "product": product, "window": [start, end],
            "n_issue_times": int(fc.sizes["issue_time"]), "horizons": records(res),
            "n_outside_observations": counts.n_outside_observations,
            "n_absent_observations": counts.n_absent_observations,
            "written": name if write else None}


verify_forecast = task(verify_forecast_fn, name="verify-forecast", retries=1)
