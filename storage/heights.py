"""The cloud height product: ``/<site>/products/height/<pair>`` (time, layer).

One row per image pair (the reference camera's image time, UTC):

- ``height_p20_m``, ``height_p50_m``, ``height_p80_m`` (time): percentiles of the triangulated
  cloud base heights, both layers together [m above the reference camera, the site's altitude];
- ``n_points`` (time): valid triangulated points (the method's wall time is in the records and
  the stage's answer, not in the product: two runs on the same inputs write equal arrays);
- ``n_layers`` (time) and ``layer_height_m``, ``layer_p20_m``, ``layer_p80_m``,
  ``layer_fraction`` (time, layer): one or two layers (layer 0 the lowest), NaN where absent;
- ``time_difference_s`` (time): time between the two images;
- ``provenance`` (time): JSON text (pair file hash, method and options, calibration ids, image
  sources, code version).

Written through :meth:`skycast.storage.archive.Archive.write_product` (the whole product:
rows already stored for other times are kept, rows for the same time are replaced, so a rerun
is idempotent) and read with :meth:`~skycast.storage.archive.Archive.product`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import pandas as pd
import xarray as xr

from skycast import __version__
from skycast.times import to_datetime64, to_utc

__all__ = ["MAX_LAYERS", "product_name", "heights_dataset", "write_heights", "read_heights",
           "stored_times"]

MAX_LAYERS = 2
_TIME_ENC = {"units": "nanoseconds since 1970-01-01", "dtype": "int64"}


def product_name(pair_id: str) -> str:
    """Product name of a pair's heights: ``height/<pair_id>``."""
    return f"height/{pair_id}"


def _f(v) -> float:
    return float("nan") if v is None else float(v)


def heights_dataset(records: Sequence[dict], *, pair_id: str, method: str) -> xr.Dataset:
    """A product dataset from per-time records (the ``skycast stereo`` JSON objects).

    Each record needs ``time`` (ISO UTC), ``height_p20_m``, ``height_p50_m``, ``height_p80_m``,
    ``n_points``, ``seconds``, ``layers`` (list of dicts with ``height_m``, ``p20_m``, ``p80_m``,
    ``fraction``), and optionally ``time_difference_s`` and ``provenance`` (dict).
    """
    recs = sorted(records, key=lambda r: pd.Timestamp(r["time"]))
    n = len(recs)
    t = to_datetime64([r["time"] for r in recs], source="height records") if n else \
        np.array([], "datetime64[ns]")
    lay = {k: np.full((n, MAX_LAYERS), np.nan) for k in ("height_m", "p20_m", "p80_m",
                                                         "fraction")}
    for i, r in enumerate(recs):
        for j, layer in enumerate((r.get("layers") or [])[:MAX_LAYERS]):
            for k in lay:
                lay[k][i, j] = _f(layer.get(k))
    m = "m"
    desc = "cloud base height above the reference camera (site altitude)"

    def col(key, dtype=float):
        return np.array([_f(r.get(key)) for r in recs], dtype=dtype)

    ds = xr.Dataset(
        {
            "height_p20_m": ("time", col("height_p20_m"), {
                "units": m, "long_name": f"20th percentile of the {desc}"}),
            "height_p50_m": ("time", col("height_p50_m"), {
                "units": m, "long_name": f"median {desc}", "standard_name": "cloud_base_altitude"}),
            "height_p80_m": ("time", col("height_p80_m"), {
                "units": m, "long_name": f"80th percentile of the {desc}"}),
            "n_points": ("time", np.array([int(r.get("n_points") or 0) for r in recs],
                                          dtype="int64"),
                         {"units": "1", "long_name": "valid triangulated points"}),
            "time_difference_s": ("time", col("time_difference_s"), {
                "units": "s", "long_name": "time between the two images of the pair"}),
            "n_layers": ("time", np.array([len(r.get("layers") or []) for r in recs],
                                          dtype="int64"),
                         {"units": "1", "long_name": "cloud layers found (0, 1 or 2)"}),
            "layer_height_m": (("time", "layer"), lay["height_m"], {
                "units": m, "long_name": "median height of each layer (0: lowest)"}),
            "layer_p20_m": (("time", "layer"), lay["p20_m"], {
                "units": m, "long_name": "20th percentile of each layer's heights"}),
            "layer_p80_m": (("time", "layer"), lay["p80_m"], {
                "units": m, "long_name": "80th percentile of each layer's heights"}),
            "layer_fraction": (("time", "layer"), lay["fraction"], {
                "units": "1", "long_name": "share of the image's points in the layer"}),
            "provenance": ("time", np.array([json.dumps(r.get("provenance") or {},
                                                        sort_keys=True, default=str)
                                             for r in recs], dtype=object),
                           {"long_name": "JSON provenance of the row"}),
        },
        coords={"time": ("time", t, {"timezone": "UTC", "long_name": "reference image time"}),
                "layer": ("layer", np.arange(MAX_LAYERS))},
        attrs={"pair": pair_id, "method": method, "skycast_version": __version__,
               "title": f"cloud heights of stereo pair {pair_id}"},
    )
    ds["time"].encoding = dict(_TIME_ENC)
    return ds


def read_heights(archive, site: str, pair_id: str) -> xr.Dataset | None:
    """The stored height product of a pair (loaded), None when there is none."""
    try:
        return archive.product(site, product_name(pair_id)).load()
    except KeyError:
        return None


def stored_times(archive, site: str, pair_id: str) -> pd.DatetimeIndex:
    """UTC times already in the pair's height product."""
    ds = read_heights(archive, site, pair_id)
    if ds is None or ds.sizes.get("time", 0) == 0:
        return pd.DatetimeIndex([], tz="UTC")
    return to_utc(ds["time"].values, source=pair_id, timezone="UTC")


def write_heights(archive, site: str, pair_id: str, records: Sequence[dict], *, method: str,
                  provenance: dict | None = None) -> xr.Dataset:
    """Merge records into the pair's height product (same time: replaced) and write it whole."""
    new = heights_dataset(records, pair_id=pair_id, method=method)
    old = read_heights(archive, site, pair_id)
    if old is not None and old.sizes.get("time", 0):
        keep = ~np.isin(old["time"].values, new["time"].values)
        old = old.isel(time=np.flatnonzero(keep))
        if old.sizes["time"]:
            old["provenance"] = old["provenance"].astype(object)
            new = xr.concat([old, new], dim="time", data_vars="all").sortby("time")
            new.attrs = {**old.attrs, **heights_dataset([], pair_id=pair_id,
                                                        method=method).attrs}
    new["time"].encoding = dict(_TIME_ENC)
    new["provenance"] = new["provenance"].astype(object)
    archive.write_product(site, product_name(pair_id), new, provenance=provenance)
    return new
