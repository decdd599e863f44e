"""The archive on an object store: S3 served by a local moto server (no network)."""

from __future__ import annotations

import socket

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from skycast.config import InstrumentConfig, SiteConfig
from skycast.storage.archive import Archive

moto_server = pytest.importorskip("moto.server")
boto3 = pytest.importorskip("boto3")

SITE = SiteConfig(id="site", latitude=32.88, longitude=-117.23, altitude_m=100)
INST = InstrumentConfig(id="cam", site="site", image_size=(10, 8))
T = pd.date_range("2024-06-01 18:00", periods=3, freq="30s", tz="UTC")


@pytest.fixture(scope="module")
def s3():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=port)
    server.start()
    endpoint = f"http://127.0.0.1:{port}"
    opts = {"endpoint_url": endpoint, "key": "testing", "secret": "testing",
            "region": "us-east-1"}
    boto3.client("s3", endpoint_url=endpoint, aws_access_key_id="testing",
                 aws_secret_access_key="testing", region_name="us-east-1").create_bucket(
        Bucket="skycast")
    yield opts
    server.stop()


@pytest.mark.slow
def test_archive_on_s3_transactions_and_late_data(s3):
    url = "s3://skycast/archives/a.zarr"
    a = Archive(url, "w", storage_options=s3)
    a.ensure_site(SITE)
    with a.transaction("two images"):
        a.ensure_image_cube(SITE.id, INST, T[1:], height=8, width=10)
        for k in (1, 2):
            a.write_image(SITE.id, "cam", T[k], np.full((8, 10, 3), k, np.uint16))
    with pytest.raises(RuntimeError), a.transaction("killed"):
        a.ensure_image_cube(SITE.id, INST, T[:1], height=8, width=10)
        raise RuntimeError("connection dropped")
    with a.transaction("late image"):
        a.ensure_image_cube(SITE.id, INST, T[:1], height=8, width=10)
        a.write_image(SITE.id, "cam", T[0], np.full((8, 10, 3), 0, np.uint16))
    sens = xr.Dataset({"ghi": (("time", "station"), np.ones((3, 1)), {"units": "W m-2"})},
                      coords={"time": T.tz_convert(None).values,
                              "station": np.asarray(["a"], object)})
    a.write_sensors(SITE.id, "net", sens)
    r = Archive(url, "r", storage_options=s3)
    ds = r.images(SITE.id, "cam")
    np.testing.assert_array_equal(ds.image.values[:, 0, 0, 0], [0, 1, 2])
    np.testing.assert_array_equal(ds.slot.values, [2, 0, 1])
    assert r.sensors(SITE.id, "net").sizes == {"time": 3, "station": 1}
    assert [h["message"] for h in r.history(3)] == ["sensors site/sensors/net <- 3 times",
                                                    "late image", "two images"]
