"""Calibration tasks (undecorated functions) on a synthetic archive with a known camera:
sun detection per window, fit, storage with validity start, drift warning after a bump."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from skycast.camera.model import CameraModel
from skycast.camera.solar import sun_position
from skycast.camera.track import DriftWarning
from skycast.config import InstrumentConfig
from skycast.storage.archive import Archive
from skycast.storage.calibrations import list_calibrations, load_calibration
from skycast.tasks.calibrate import (
    detect_sun_window_fn,
    fit_and_store_fn,
    image_circle_fn,
    monte_carlo_chunk_fn,
)

SITE = dict(latitude=36.604043, longitude=-97.484856, altitude=318.0)  # keyword arguments
W = H = 160


def _render(model, zen, az):
    """HDR-like uint16 image: sky background and a 3 px sun disc at the model's sun pixel."""
    x, y = model.project(zen, az)
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    sky = 300.0 + 200.0 * yy / H
    sky[np.hypot(xx - 80.3, yy - 79.6) > 70.0] = 5.0  # dark lens surround: the image circle
    if np.isfinite(x):
        d = np.hypot(xx - x, yy - y)
        sky = sky + 60000.0 * np.clip(3.5 - d, 0, 1) + 2000.0 * np.exp(-d / 4.0)
    img = np.clip(sky, 0, 65000).astype(np.uint16)
    return np.repeat(img[:, :, None], 3, axis=2)


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    url = str(tmp_path_factory.mktemp("c") / "a.zarr")
    truth = CameraModel.simple(image_size=(W, H), center_xy_px=(80.3, 79.6), radius_px=70.0,
                               rotation_deg=30.0, tilt_deg=2.0, tilt_azimuth_deg=200.0)
    bumped = truth.replace(rotation_deg=31.5)
    times = []
    for day in ("2013-05-13", "2013-05-20"):
        t = pd.date_range(f"{day} 11:30", f"{day} 23:30", freq="20min", tz="UTC")
        times.append(t)
    times = times[0].append(times[1])
    inst = InstrumentConfig(id="cam", site="sgp", image_size=(W, H))
    a = Archive(url, "a")
    a.ensure_site("sgp")
    zen, az = sun_position(times, **SITE)
    with a.transaction("test images"):
        a.ensure_image_cube("sgp", inst, times, height=H, width=W)
        for t, z, s in zip(times, zen, az, strict=True):
            model = bumped if t.strftime("%Y-%m-%d") == "2013-05-20" else truth
            a.write_image("sgp", "cam", t, _render(model, z, s))
    return url, truth


def test_detect_fit_store_and_drift(archive):
    url, truth = archive
    recs = detect_sun_window_fn(url, "sgp", "cam", "2013-05-13", "2013-05-14")
    assert len(recs) > 30
    circle = image_circle_fn(url, "sgp", "cam", "2013-05-13", "2013-05-14")
    assert circle is not None
    assert abs(circle[0] - 80.3) < 2 and abs(circle[1] - 79.6) < 2 and abs(circle[2] - 70) < 3
    out = fit_and_store_fn(url, "sgp", "cam", recs, projection="equisolid",
                           image_size=(W, H), mirrored=False, valid_from="2013-05-13T00:00:00Z",
                           source="test", circle=circle, **SITE)
    assert out["rmse_px"] < 0.3 and out["drift"] is None
    model, entry = load_calibration(url, "sgp", "cam", at=pd.Timestamp("2013-05-15", tz="UTC"))
    assert entry["id"] == "sgp/cam/2013-05-13T00:00:00Z" == out["calibration_id"]
    assert model.rotation_deg == pytest.approx(truth.rotation_deg, abs=0.3)
    assert model.x0_px == pytest.approx(truth.x0_px, abs=0.5)
    # the camera was bumped by 1.5 deg before 2013-05-20: the drift check warns
    recs2 = detect_sun_window_fn(url, "sgp", "cam", "2013-05-20", "2013-05-20")
    with pytest.warns(DriftWarning):
        out2 = fit_and_store_fn(url, "sgp", "cam", recs2, projection="equisolid",
                                image_size=(W, H), mirrored=False,
                                valid_from="2013-05-20T00:00:00Z", source="test", **SITE)
    assert out2["drift"]["drift"]
    assert len(list_calibrations(url, "sgp", "cam")) == 2
    new, _ = load_calibration(url, "sgp", "cam", at=pd.Timestamp("2013-05-21", tz="UTC"))
    assert new.rotation_deg == pytest.approx(31.5, abs=0.3)


def test_monte_carlo_chunks_are_split_invariant():
    a = monte_carlo_chunk_fn(5.2, 7, 0, 4)
    b = monte_carlo_chunk_fn(5.2, 7, 2, 2)
    assert a["true_rmse_px"][2:] == b["true_rmse_px"]


def test_sun_window_and_circle_read_the_cubes_finished_images_in_time_order(archive):
    # the tasks read the finished slots and their times without the lazy dataset: the same
    # images, in the same order, as ``Archive.images`` (the reference they replaced)
    from skycast.camera.initial import hough_image_circle
    from skycast.camera.sun import detect_sun

    url, _ = archive
    ds = Archive(url, "r").images("sgp", "cam")
    tt = pd.DatetimeIndex(ds["time"].values, tz="UTC")
    sel = (tt >= pd.Timestamp("2013-05-13", tz="UTC")) & (tt < pd.Timestamp("2013-05-15",
                                                                               tz="UTC"))
    ref = []
    for i in np.flatnonzero(sel):
        d = detect_sun(ds["image"].isel(time=int(i)).values)
        if d.ok and d.confidence >= 0.5:
            ref.append({"time_utc": tt[i].isoformat(), "x_px": float(d.x_px),
                        "y_px": float(d.y_px), "confidence": float(d.confidence)})
    assert len(ref) > 30
    assert detect_sun_window_fn(url, "sgp", "cam", "2013-05-13", "2013-05-14") == ref
    mid = pd.Timestamp("2013-05-13 12:00", tz="UTC")  # the window's middle
    i = int(np.argmin(np.abs((tt - mid).total_seconds())))
    img = np.asarray(ds["image"].isel(time=i).values, dtype=float)
    assert image_circle_fn(url, "sgp", "cam", "2013-05-13", "2013-05-13") == \
        hough_image_circle(img)
