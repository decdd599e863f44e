"""Calibrations in the archive (validity periods) and the sun-track CSV reader."""

from __future__ import annotations

import datetime as dt
import json

import numpy as np
import pytest

from skycast.camera.model import CameraModel
from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.storage.calibrations import (
    calibration_attrs,
    list_calibrations,
    load_calibration,
    read_sun_track,
    store_calibration,
    write_sun_track,
)

UTC = dt.UTC


def test_store_and_select_by_validity(tmp_path):
    url = str(tmp_path / "a.zarr")
    m1 = CameraModel.simple(image_size=(64, 64), center_xy_px=(32, 32), radius_px=30)
    m2 = m1.replace(tilt_deg=2.0)
    id1 = store_calibration(url, "s", "cam", m1, valid_from=dt.datetime(2020, 1, 1, tzinfo=UTC),
                            metrics={"rmse_px": 0.5, "n_points": 100})
    id2 = store_calibration(url, "s", "cam", m2, valid_from=dt.datetime(2021, 1, 1, tzinfo=UTC),
                            metrics={"rmse_px": np.float64(0.7)})
    assert id1 == "s/cam/2020-01-01T00:00:00Z" and id2.endswith("2021-01-01T00:00:00Z")
    got, entry = load_calibration(url, "s", "cam", at=dt.datetime(2020, 6, 1, tzinfo=UTC))
    assert got == m1 and entry["id"] == id1
    attrs = calibration_attrs(entry)
    assert attrs["calibration_id"] == id1
    assert CameraModel.from_dict(json.loads(attrs["camera_model"])) == m1
    assert load_calibration(url, "s", "cam")[0] == m2
    # replacing the same validity start keeps one entry
    store_calibration(url, "s", "cam", m2, valid_from=dt.datetime(2020, 1, 1, tzinfo=UTC))
    assert len(list_calibrations(url, "s", "cam")) == 2
    ds = Archive(url, "r").calibration("s", "cam")
    assert ds["rmse_px"].attrs["units"] == "pixel" and ds.sizes["valid_from"] == 2
    with pytest.raises(BadInputError, match="valid at"):
        load_calibration(url, "s", "cam", at=dt.datetime(2019, 1, 1, tzinfo=UTC))
    with pytest.raises(BadInputError, match="no calibration"):
        load_calibration(url, "s", "other")
    with pytest.raises(BadInputError, match="timezone-aware"):
        store_calibration(url, "s", "cam", m1, valid_from=dt.datetime(2020, 1, 1))


def test_sun_track_csv_round_trip_and_errors(tmp_path):
    import pandas as pd

    t = pd.date_range("2017-05-20 15:00", periods=3, freq="5min", tz="UTC")
    p = tmp_path / "track.csv"
    write_sun_track(p, t, [1.0, 2.0, 3.5], [4.0, 5.0, 6.0])
    df = read_sun_track(p)
    assert list(df["x_px"]) == [1.0, 2.0, 3.5] and df["time_utc"].dt.tz is not None
    assert pd.DatetimeIndex(df["time_utc"]).equals(t)
    (tmp_path / "bad.csv").write_text("time_utc,x_px\n2017-05-20T15:00:00Z,1\n")
    with pytest.raises(BadInputError, match="y_px"):
        read_sun_track(tmp_path / "bad.csv")
    (tmp_path / "bad2.csv").write_text("time_utc,x_px,y_px\n2017-05-20T15:00:00Z,1,abc\n")
    with pytest.raises(BadInputError, match="row 2, column y_px"):
        read_sun_track(tmp_path / "bad2.csv")
    with pytest.raises(BadInputError, match="not found"):
        read_sun_track(tmp_path / "missing.csv")
