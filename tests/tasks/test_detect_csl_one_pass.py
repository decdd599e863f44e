"""The clear-sky library build (:func:`skycast.tasks.detect.build_csl`, seed sections
4.2.2-4.2.4) decodes each image of the days once for both the library and the static
obstruction mask: its stored library and mask are bit for bit those of the two separate passes
it replaced (the reference below: the clear images in time order, then the obstruction
images spread over the days), for an HDR camera and a TSI (shadowband), clear images found
from the sensors (a cloudy day) and from the images (a clear day), and limits that make the two sets overlap partly."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest
import yaml

from skycast.flows.twin import run_twin_generate_local
from skycast.storage.archive import Archive

SITE = "onepass-site"
SCENE = {
    "id": "onepass",
    "site": {"id": SITE, "latitude": 32.88, "longitude": -117.23, "altitude_m": 120},
    "cadence_s": 60, "start_hour_utc": 19.0, "hours": 0.2, "seed": 5,
    "cameras": [
        {"id": "u1", "kind": "usi", "image_size": [48, 48]},
        {"id": "t1", "kind": "tsi", "image_size": [48, 40], "position_enu_m": [300, 0, 0]},
    ],
    "stations": [{"id": "s1", "position_enu_m": [0, 0, 0]}],
    "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.3, "grid_size": 128,
                "seed": 2}],
}
DAY = "2024-05-02"
CLEAR_DAY = "2024-05-01"  # the same scene without its cloud layer


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    d = tmp_path_factory.mktemp("onepass")
    scene = d / "scene.yaml"
    scene.write_text(yaml.safe_dump(SCENE))
    clear = d / "clear.yaml"
    clear.write_text(yaml.safe_dump({k: v for k, v in SCENE.items() if k != "layers"}))
    url = str(d / "a.zarr")
    run_twin_generate_local(str(scene), url, DAY, 1)
    run_twin_generate_local(str(clear), url, CLEAR_DAY, 1)  # appended: slots not time-sorted
    return url


def _reference(url: str, inst: str, day: str, *, max_images: int, obstruction_images: int,
               clear_override=None):
    """The library and obstruction mask by the two separate passes (each image decoded once
    per pass), from the same inputs build_csl reads."""
    from skycast.camera.solar import sun_position
    from skycast.detect.csl import empty_library, is_clear_image
    from skycast.detect.obstruction import ObstructionAccumulator
    from skycast.detect.sky_region import shadowband_mask
    from skycast.geometry.rays import ViewVectors
    from skycast.tasks.detect import (
        _encoding,
        _site_latlon,
        _static_sky,
        _view,
        csl_product_name,
        detection_camera,
    )
    from skycast.tasks.detect_csl import _clear_slots_from_sensors, _reader
    from skycast.times import to_utc

    arc = Archive(url, "r")
    ds = arc.images(SITE, inst)
    t_all = pd.DatetimeIndex(ds["time"].values)
    t0 = pd.Timestamp(day)
    sel = [int(i) for i in np.flatnonzero((t_all >= t0) & (t_all < t0 + pd.Timedelta(days=1)))]
    cam = detection_camera(arc, SITE, inst, at=pd.Timestamp(day, tz="UTC"))
    h, w = ds.sizes["y"], ds.sizes["x"]
    zen, az, vv = _view(cam.model.to_json(), h, w)
    sky_static = _static_sky(arc, SITE, inst, (h, w), csl=csl_product_name(inst))
    sky_config = _static_sky(arc, SITE, inst, (h, w), found=False)
    cfg = _site_latlon(arc, SITE)
    times = t_all[sel]
    clear = (clear_override(len(sel)) if clear_override is not None
             else _clear_slots_from_sensors(arc, SITE, times.to_numpy()))
    enc = _encoding(arc, SITE, inst, int(ds["slot"].values[sel[0]]))
    is_tsi = arc.instrument_config(SITE, inst).kind == "tsi"
    read = _reader(arc, SITE, inst, ds)
    zs, azs = sun_position(to_utc(times, source="t", timezone="UTC"), cfg.latitude,
                           cfg.longitude, cfg.altitude_m)
    lib = empty_library(inst, enc)
    sky_base = np.isfinite(zen) if sky_static is None else np.isfinite(zen) & sky_static
    added = 0
    for k, i in enumerate(sel):  # pass 1: the library's clear images
        if added >= max_images:
            break
        if np.isfinite(clear[k]) and not clear[k]:
            continue
        img = read(i)
        sky = sky_base & ~shadowband_mask(zen, az, float(azs[k])) if is_tsi else sky_base
        if not np.isfinite(clear[k]) and not is_clear_image(
                img, sky=sky, scattering_deg=vv.scattering_deg(zs[k], azs[k]), zenith_deg=zen,
                encoding=enc):
            continue
        lib.add_image(img, zen, az, float(zs[k]), float(azs[k]), sky=sky, day=day, view=vv)
        added += 1
    fov = np.isfinite(zen) & (zen < 90.0)
    if sky_config is not None:
        fov &= sky_config
    acc = ObstructionAccumulator(fov.shape, fov, encoding=enc)
    vv2 = ViewVectors(zen, az)
    pick = np.unique(np.linspace(0, len(sel) - 1, min(obstruction_images, len(sel)))
                     .astype(int))
    for k in pick:  # pass 2: the obstruction mask's spread images
        img = read(sel[k])
        valid = vv2.scattering_deg(zs[k], azs[k]) > 10.0
        if is_tsi:
            valid &= ~shadowband_mask(zen, az, float(azs[k]))
        acc.add(img, valid=valid)
    return lib, acc.mask(), added, len(pick)


@pytest.mark.parametrize("inst", ["u1", "t1"])
@pytest.mark.parametrize("clear_source", ["sensors", "images"])
def test_one_pass_build_equals_two_passes(source, tmp_path, monkeypatch, inst, clear_source):
    import skycast.tasks.detect_csl as dc
    from skycast.tasks.detect import build_csl, csl_product_name

    url = str(tmp_path / "a.zarr")
    shutil.copytree(source, url)
    override, day = None, DAY
    if clear_source == "images":  # no sensor verdict: every image tested by its pixels
        day = CLEAR_DAY  # (the cloudy day's 48 px images all fail the test)
        def override(n):
            return np.full(n, np.nan)

        monkeypatch.setattr(dc, "_clear_slots_from_sensors", lambda arc, site, t: None)
    # limits below the day's 12 images, so the two sets overlap only partly
    kw = {"max_images": 4, "obstruction_images": 5}
    ref_lib, ref_mask, ref_added, ref_n_obs = _reference(url, inst, day, **kw,
                                                         clear_override=override)
    res = build_csl(url, SITE, inst, day, day, **kw)
    assert res["images_added"] == ref_added and res["clear_source"] == clear_source
    assert res["obstruction"]["images"] == ref_n_obs == 5
    stored = Archive(url, "r").product(SITE, csl_product_name(inst)).load()
    for v in ("count", "rbr_sum", "rbr_sumsq"):
        np.testing.assert_array_equal(stored[v].values, getattr(ref_lib, v), err_msg=v)
    assert stored.attrs["q_sum"] == ref_lib.q_sum and stored.attrs["q_n"] == ref_lib.q_n
    np.testing.assert_array_equal(stored["static_obstruction"].values > 0, ref_mask.obstructed)
    assert ref_added > 0 and ref_lib.count.sum() > 0  # the comparison compared something


def test_a_run_of_rows_is_written_as_their_concatenation():
    """The detection writes the rows of consecutive slots as one region: the stacked rows are
    the dataset ``xr.concat`` along time gives (the same variables, dims, dtypes, values)."""
    import xarray as xr

    from skycast.tasks.detect import _write_run

    rng = np.random.default_rng(1)
    rows = []
    for s in range(5, 9):
        rows.append((s, xr.Dataset({
            "cloud_class": (("time", "y", "x"), rng.integers(0, 3, (1, 6, 5)).astype(np.uint8)),
            "cloud_fraction": ("time", np.array([rng.random()], np.float32)),
            "thin_fraction": ("time", np.array([np.nan], np.float32)),
            "csl_version": ("time", np.array([3], np.int32))})))
    got = {}

    class Arc:
        def write_product(self, site, name, ds, region=None):
            got.update(ds=ds, region=region)

    assert _write_run(Arc(), "s", "cloud_class/u1", rows) == 4
    xr.testing.assert_identical(got["ds"], xr.concat([p for _, p in rows], dim="time"))
    assert got["ds"]["cloud_class"].dtype == np.uint8 and got["region"] == {"time": slice(5, 9)}


def test_ledger_marks_a_range_in_one_write(tmp_path):
    import zarr

    from skycast.storage.ledger import ChunkLedger

    led = ChunkLedger.create(zarr.open_group(str(tmp_path / "g.zarr"), mode="w"), 10)
    led.mark_range(range(2, 6), when_ns=123)
    led.mark_range(range(0))
    led.mark_range(range(7, 10, 2))
    assert led.done_mask().tolist() == [False, False, True, True, True, True, False, True,
                                        False, True]
    assert np.asarray(led.array[2:6]).tolist() == [123] * 4
