"""Every group of the archive opens in plain xarray the documented way and writes to netCDF
(CF attributes: Conventions, featureType / cf_role on sensor tables, a band coordinate, fill
values declared, dict attributes as JSON text)."""

from __future__ import annotations

import json

import icechunk
import netCDF4
import numpy as np
import pandas as pd
import pytest
import xarray as xr

from skycast.config import InstrumentConfig, SiteConfig
from skycast.storage.archive import Archive

SITE = SiteConfig(id="site", latitude=32.88, longitude=-117.23, altitude_m=100)
INST = InstrumentConfig(id="cam", site="site", image_size=(10, 8))
T = pd.date_range("2024-06-01 18:00", periods=3, freq="30s", tz="UTC")


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    url = str(tmp_path_factory.mktemp("cf") / "a.zarr")
    a = Archive(url, "w")
    a.ensure_site(SITE)
    for part in ([1, 2], [0]):  # the first image arrives late, in a run of its own
        with a.transaction(f"images {part}"):
            a.ensure_image_cube(SITE.id, INST, T[part], height=8, width=10,
                                preview_size=(4, 5))
            for k in part:
                a.write_image(SITE.id, "cam", T[k], np.full((8, 10, 3), k, np.uint16),
                              preview=np.full((4, 5, 3), k, np.uint8), provenance={"k": k})
    sens = xr.Dataset({"ghi": (("time", "station"), np.ones((3, 2)), {"units": "W m-2"})},
                      coords={"time": T.tz_convert(None).values,
                              "station": np.asarray(["a", "b"], object)},
                      attrs={"source_files": ["x.csv"], "quarantine": []})
    a.write_sensors(SITE.id, "net", sens)
    prod = xr.Dataset({"cloud_fraction": (("time",), [0.1, 0.2, 0.3], {"units": "1"})},
                      coords={"time": T.tz_convert(None).values},
                      attrs={"method": {"name": "rbr", "thin": 0.05}})
    a.write_product(SITE.id, "cloud_fraction", prod, provenance={"inputs": ["images/cam"]})
    tmpl = prod.chunk({"time": 1})
    a.write_product_template(SITE.id, "tiled", tmpl)
    a.write_calibration(SITE.id, "cam", xr.Dataset({"rmse_px": (("valid_from",), [1.0])},
                                                   coords={"valid_from": T.tz_convert(None)
                                                           .values[:1]}))
    a.quarantine(SITE.id, "bad.jpg", "truncated")
    return url


def _open(url: str, group: str) -> xr.Dataset:
    """The two lines of the README (an xarray user without skycast)."""
    store = icechunk.Repository.open(icechunk.local_filesystem_storage(url)).readonly_session(
        "main").store
    return xr.open_zarr(store, group=group, consolidated=False)


GROUPS = ["", "site", "site/images/cam", "site/previews/cam", "site/sensors/net",
          "site/products/cloud_fraction", "site/products/tiled", "site/calibrations/cam",
          "site/quarantine"]


@pytest.mark.parametrize("group", GROUPS)
def test_every_group_to_netcdf(archive, group, tmp_path):
    ds = _open(archive, group or None)
    assert ds.attrs["Conventions"] == "CF-1.10"
    out = tmp_path / "g.nc"
    ds.to_netcdf(out)
    with netCDF4.Dataset(out) as nc:
        assert nc.getncattr("Conventions") == "CF-1.10"


def test_image_cube_sorted_view_and_fill_values(archive):
    ds = _open(archive, "site/images/cam").sortby("time")
    assert ds.image.dims == ("slot", "y", "x", "band") and list(ds.band.values) == ["R", "G",
                                                                                    "B"]
    np.testing.assert_array_equal(ds.time.values, T.tz_convert(None).values)
    np.testing.assert_array_equal(ds.image.values[:, 0, 0, 0], [0, 1, 2])
    assert ds.image.encoding["_FillValue"] == 65535  # masked: missing pixels read as NaN
    assert (ds.ledger.values > 0).all()
    raw = _open(archive, "site/images/cam")
    assert raw.slot.size == 3 and raw.time.values[0] > raw.time.values[-1]  # arrival order
    assert json.loads(raw.attrs["instrument"])["id"] == "cam"


def test_sensor_table_is_a_cf_timeseries(archive):
    ds = _open(archive, "site/sensors/net")
    assert ds.attrs["featureType"] == "timeSeries"
    assert ds.station.attrs["cf_role"] == "timeseries_id"
    assert ds.ghi.dims == ("obs", "station")
    v = ds.swap_dims(obs="time").sortby("time")
    assert (np.diff(v.time.values.astype("int64")) > 0).all()


def test_dict_attributes_are_json_text(archive):
    ds = _open(archive, "site/products/cloud_fraction")
    assert json.loads(ds.attrs["method"]) == {"name": "rbr", "thin": 0.05}
    assert json.loads(ds.attrs["provenance"]) == {"inputs": ["images/cam"]}
    q = _open(archive, "site/quarantine")
    assert json.loads(q.attrs["records"])[0]["source"] == "bad.jpg"
