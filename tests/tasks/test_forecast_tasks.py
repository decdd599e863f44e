"""Forecast and evaluation tasks over a tiny twin archive (seed chapter 6, sections 6.5.2, 7.3).

The twin gives images, the true cloud classes and camera, a ceilometer, stations and a plant;
the motion task writes ``motion/cam``. The forecast task must write the cube, the evaluation
must verify it per horizon against the stations' measured clear-sky index, and every missing
input must be an error naming what to run or pass.
"""

from __future__ import annotations

import numpy as np
import pytest

from skycast.errors import BadInputError
from skycast.storage.archive import Archive


@pytest.fixture(scope="module")
def twin(forecast_twin):
    url, dom, _ = forecast_twin
    return url, dom


def test_forecast_and_evaluate(twin, tmp_path):
    from skycast.flows.forecast import run_forecast
    from skycast.tasks.forecast_eval import evaluate_forecast

    url, dom = twin
    out = run_forecast(url, "tiny", "cam", dom, engine="local", classes="truth",
                       camera="truth", horizons_s=[0.0, 60.0, 120.0, 300.0], block_size=12)
    # truth camera and classes: truth-assisted, named and marked so
    assert out["product"] == "forecast/cam_truth" and out["n_targets"] == 7
    assert out["truth_assisted"] == ["camera", "classes"]
    ds = Archive(url, "r").product("tiny", "forecast/cam_truth").load()
    assert ds.attrs["truth_assisted"] == '["camera", "classes"]'
    assert ds.attrs["camera_source"] == "truth" and "TRUTH-ASSISTED" in ds.attrs["truth_note"]
    assert ds["ghi"].dims == ("issue_time", "horizon", "target")
    assert list(ds["kt_basis"].values) == ["power"] + ["ghi"] * 6
    assert np.isfinite(ds["ghi"].values).mean() > 0.95
    assert (ds["flags"].values & 1).sum() == 0  # every issue had its cloud map
    assert ds["cloud_height"].values == pytest.approx(1500, abs=60)  # the ceilometer
    # per issue: the image forecast (kt), the statistics-only predictor and their blend
    for v in ("kt_statistics", "kt_blend", "ghi_blend"):
        assert ds[v].dims == ("issue_time", "horizon", "target"), v
    assert ds["blend_weight_images"].dims == ("issue_time", "horizon")
    w = ds["blend_weight_images"].values
    assert ((w >= 0) & (w <= 1)).all()
    kb, ks, kp = (ds[v].values for v in ("kt_blend", "kt_statistics", "kt_persistence"))
    day = np.isfinite(kp)
    assert np.isfinite(kb[day]).all() and np.isfinite(ks[day]).all()
    # the blend lies within the hull of its parts (weights in [0, 1], a_2h + a_img <= 1)
    parts = np.stack([ds[v].values for v in ("kt", "kt_persistence", "kt_window_mean_kt")])
    assert (kb[day] >= np.nanmin(parts, axis=0)[day] - 1e-5).all()
    assert (kb[day] <= np.nanmax(parts, axis=0)[day] + 1e-5).all()
    assert np.isnan(ds["ghi_blend"].sel(target="plant").values).all()  # power basis
    ev = evaluate_forecast(url, "tiny", "cam", variable="kt", block=10,
                           product="forecast/cam_truth")
    assert ev["truth_assisted"] == ["camera", "classes"]
    rec = {r["horizon_s"]: r for r in ev["horizons"]}
    assert set(rec) == {0, 60, 120, 300}
    assert rec[0]["n"] > 0 and np.isfinite(rec[0]["mae"]) and rec[0]["mae"] < 0.3
    assert ev["written"] == "forecast_verification/cam_truth"
    assert ev["clear_fraction"] is not None
    comp = ev["components"]
    assert set(comp) == {"statistics", "blend"}
    assert [r["horizon_s"] for r in comp["blend"]] == [0, 60, 120, 300]
    assert all(np.isfinite(r["rmse"]) for r in comp["statistics"])
    print({h: (r["mae"], r["reference_mae"]) for h, r in rec.items()})
    gh = evaluate_forecast(url, "tiny", "cam", variable="ghi", block=10, write=False,
                           product="forecast/cam_truth")
    assert gh["targets"] == [f"s{i}" for i in range(6)]


def test_missing_inputs_are_named(twin):
    from skycast.tasks.forecast import forecast_block, plan_forecast

    url, dom = twin
    with pytest.raises(BadInputError, match="skycast detect"):
        plan_forecast(url, "tiny", "cam", classes="product")
    blocks = plan_forecast(url, "tiny", "cam", classes="truth", block_size=5)
    with pytest.raises(BadInputError, match="no calibration stored"):
        forecast_block(url, "tiny", "cam", blocks[0], domain=dom, scratch_dir="/tmp/x",
                       classes="truth", camera="calibration")
    with pytest.raises(BadInputError, match="no such domain"):
        forecast_block(url, "tiny", "cam", blocks[0], domain="nowhere", scratch_dir="/tmp/x",
                       classes="truth", camera="truth")
    with pytest.raises(BadInputError, match="no product motion/other: run .skycast motion"):
        from skycast.tasks.forecast_inputs import MotionSource

        MotionSource(Archive(url, "r"), "tiny", "other")


def test_bad_inputs_are_errors_or_counted(twin, tmp_path):
    """Different time grids, duplicates, NaN, a horizon without data, no height product."""
    import xarray as xr

    from skycast.flows.forecast import run_forecast
    from skycast.tasks.forecast import finish_forecast
    from skycast.tasks.forecast_eval import evaluate_forecast
    from skycast.tasks.forecast_inputs import HeightSource

    url, dom = twin
    # horizons of 45 s: valid times between the 30 s measurement grid
    run_forecast(url, "tiny", "cam", dom, engine="local", classes="detect", camera="nominal",
                 method="persistence", horizons_s=[0.0, 45.0, 3600.0], block_size=50)
    with pytest.raises(BadInputError, match="different time grids"):
        evaluate_forecast(url, "tiny", "cam", observed_average_s=None, write=False)
    # the centred 30 s mean works on any grid; a horizon beyond the record has no data: n = 0,
    # its metrics NaN (null in JSON), never zero
    ev = evaluate_forecast(url, "tiny", "cam", write=False, by_sky_condition=False)
    rec = {r["horizon_s"]: r for r in ev["horizons"]}
    assert rec[45]["n"] > 0 and np.isfinite(rec[45]["mae"])
    assert rec[3600]["n"] == 0 and np.isnan(rec[3600]["mae"]) and np.isnan(rec[3600]["skill"])
    # duplicate issue times across blocks are refused before anything is written
    ds = Archive(url, "r").product("tiny", "forecast/cam").isel(issue_time=slice(0, 3)).load()
    for i in (0, 1):
        ds.to_zarr(tmp_path / f"b{i}.zarr", mode="w", zarr_format=3, consolidated=False)
    with pytest.raises(BadInputError, match="duplicate issue times"):
        finish_forecast(url, "tiny", "cam", [{"path": str(tmp_path / f"b{i}.zarr"),
                                              "flags": {}} for i in (0, 1)],
                        provenance={}, remove_scratch=False)
    # no height product: named, with what to do
    with pytest.raises(BadInputError, match="no height/<pair> product"):
        HeightSource(Archive(url, "r"), "tiny", "product")
    with pytest.raises(BadInputError, match="must be positive"):
        HeightSource(Archive(url, "r"), "tiny", -3.0)
    assert xr is not None


def test_nan_measurements_give_nan_not_zero():
    """A clear-sky index that cannot be measured gives NaN forecasts (counted missing)."""
    import pandas as pd

    from skycast.forecast.baselines import ClearSky
    from skycast.forecast.cube import forecast_dataset
    from skycast.forecast.interface import ForecastInputs, get_method
    from skycast.forecast.targets import point_targets

    t = pd.date_range("2014-11-09T18:00Z", periods=20, freq="30s").as_unit("ns")
    kt = np.full(20, np.nan)
    inp = ForecastInputs(t[-2:], t, kt)
    tg = point_targets(["a"], [[0.0, 0.0, 0.0]])
    cs = ClearSky(32.88, -117.23, 120.0, linke_turbidity=3.0)
    fc = get_method("raytrace")(inp, tg, [0.0, 300.0], clear_sky=cs)
    assert (fc.flags & 1).all() and (fc.flags & 8).all()  # no image, no kt history
    ds = forecast_dataset(fc, inp, tg, [0.0, 300.0], clear_sky=cs)
    assert np.isnan(ds["ghi"].values).all() and np.isnan(ds["power"].values).all()


def test_latlon_domain_forecasts_as_its_enu_domain(twin, tmp_path):
    """The tiny twin's domain written in latitude/longitude (seed 6.5.1): the plant outline and
    the stations from GeoJSON, the ground from a flat GeoTIFF DEM at the camera's height, made
    here. Converted once to the site's ENU frame, the ray trace forecasts what it forecasts for
    the ENU domain (the DEM puts the ground d^2 / 2R below the tangent plane: 6 cm at 900 m)."""
    pytest.importorskip("rasterio", reason=(
        "RASTERIO NOT INSTALLED: the latitude/longitude domain's forecast is untested "
        "(pip install 'skycast[geo]')"))
    import json

    import xarray as xr
    import yaml
    from forecast_twin import DOMAIN, PLANT, SITE, STATIONS

    from skycast.geometry.geodetic import enu_to_geodetic
    from skycast.storage.geo import write_dem_geotiff
    from skycast.tasks.forecast import forecast_block, plan_forecast

    url, dom = twin
    o = {"lat0_deg": SITE["latitude"], "lon0_deg": SITE["longitude"], "h0_m": SITE["altitude"]}

    def lonlat(e, n, up=0.0):
        lat, lon, h = enu_to_geodetic(e, n, up, **o)
        return [float(lon), float(lat), float(h)]

    ring = [lonlat(e, n)[:2] for e, n in [*PLANT, PLANT[0]]]
    feats = [{"type": "Feature", "properties": {"id": "plant", "capacity_w": 1.0e6,
                                                "tilt_deg": 20, "azimuth_deg": 180},
              "geometry": {"type": "Polygon", "coordinates": [ring]}}]
    feats += [{"type": "Feature", "properties": {"id": f"s{i}"},
               "geometry": {"type": "Point", "coordinates": lonlat(e, n)}}
              for i, (e, n) in enumerate(STATIONS)]
    (tmp_path / "plant.geojson").write_text(json.dumps({"type": "FeatureCollection",
                                                        "features": feats}))
    write_dem_geotiff(tmp_path / "dem.tif", np.full((60, 60), float(SITE["altitude"])),
                      west_deg=SITE["longitude"] - 0.015, north_deg=SITE["latitude"] + 0.015,
                      cell_deg=0.0005)
    geo = {k: v for k, v in DOMAIN.items() if k not in ("targets", "points")}
    geo.update(targets_geojson="plant.geojson", dem="dem.tif")
    (tmp_path / "geo.yaml").write_text(yaml.safe_dump(geo))

    block = plan_forecast(url, "tiny", "cam", classes="truth", block_size=4)[0]
    kw = {"classes": "truth", "camera": "truth", "horizons_s": [0.0, 120.0]}
    ds = [xr.open_zarr(forecast_block(url, "tiny", "cam", block, domain=d,
                                      scratch_dir=str(tmp_path / name), **kw)["path"],
                       consolidated=False).load()
          for d, name in ((dom, "enu"), (str(tmp_path / "geo.yaml"), "geo"))]
    assert list(ds[1]["target"].values) == list(ds[0]["target"].values)
    a, b = ds[0]["ghi"].values, ds[1]["ghi"].values
    assert np.isfinite(a).mean() > 0.9 and np.isfinite(b).mean() > 0.9
    np.testing.assert_allclose(b, a, rtol=0.02, atol=5.0)  # W m-2


def test_blocks_sharing_their_inputs_equal_blocks_reading_their_own(twin, tmp_path):
    """Blocks of one run reading the sensors, heights, motion and classes once (``shared``)
    give the very cubes of blocks that read them each (each block slices its own window)."""
    import xarray as xr

    from skycast.tasks.forecast import forecast_block, load_sensor_span, plan_forecast

    url, dom = twin
    blocks = plan_forecast(url, "tiny", "cam", classes="truth", block_size=5)[:3]
    assert len(blocks) == 3
    kw = {"classes": "truth", "camera": "truth", "horizons_s": [0.0, 120.0]}
    shared = {"sensors": load_sensor_span(url, "tiny", blocks)}
    for k, b in enumerate(blocks):
        own = forecast_block(url, "tiny", "cam", b, domain=dom,
                             scratch_dir=str(tmp_path / f"own{k}"), **kw)
        sh = forecast_block(url, "tiny", "cam", b, domain=dom,
                            scratch_dir=str(tmp_path / f"sh{k}"), shared=shared, **kw)
        a, c = (xr.open_zarr(r["path"], consolidated=False).load() for r in (own, sh))
        assert set(a.data_vars) == set(c.data_vars) and a.attrs == c.attrs
        for v in a.data_vars:
            np.testing.assert_array_equal(c[v].values, a[v].values, err_msg=v)
        assert own["flags"] == sh["flags"]
    assert ("motion", "cam", True) in shared  # read once for the three blocks


@pytest.mark.slow
def test_blocks_held_in_memory_write_the_product_of_blocks_in_scratch_stores(twin, tmp_path):
    """``run_forecast_local`` keeps its blocks in memory (no scratch store written and read
    back per block): the product equals the one written from the blocks' stores, every
    variable, coordinate and attribute (bench/compare_archives.py's comparison)."""
    import shutil
    import sys
    from pathlib import Path

    from skycast.tasks.forecast import finish_forecast, forecast_block
    from skycast.tasks.forecast_run import (
        forecast_provenance,
        plan_forecast_run,
        run_forecast_local,
    )

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    from compare_archives import compare_products

    url, dom = twin
    a, b = str(tmp_path / "a.zarr"), str(tmp_path / "b.zarr")
    shutil.copytree(url, a)
    shutil.copytree(url, b)
    kw = {"classes": "truth", "camera": "truth", "horizons_s": [0.0, 120.0, 300.0]}
    mem = run_forecast_local(a, "tiny", "cam", dom, block_size=7, **kw)
    opts = {**kw}
    blocks = plan_forecast_run(b, "tiny", "cam", None, None, opts, block_size=7)
    assert len(blocks) >= 2
    res = [forecast_block(b, "tiny", "cam", blk, domain=dom,
                          scratch_dir=str(tmp_path / "scratch"), **opts) for blk in blocks]
    assert all(Path(r["path"]).is_dir() for r in res)
    disk = finish_forecast(b, "tiny", "cam", res, provenance=forecast_provenance(
        "tiny", "cam", dom, None, None, opts))
    assert mem == disk
    name = mem["product"]
    assert compare_products(Archive(a, "r").product("tiny", name).load(),
                            Archive(b, "r").product("tiny", name).load()) == []


def test_class_rasters_keep_the_last_rasters_read(twin):
    """:class:`ClassRasters` hands a kept raster out again without reading its chunk (the
    steering re-maps the image a few minutes before an issue when the height changed), equal
    to a fresh read and read-only; the oldest is dropped beyond ``KEEP``."""
    from skycast.tasks import forecast_inputs as fi

    url, _ = twin
    arc = Archive(url, "r")
    site = arc.sites()[0]
    inst = "cam"
    r = fi.ClassRasters(arc, site, inst, "truth", truth=True)
    fresh = fi.ClassRasters(arc, site, inst, "truth", truth=True)
    times = fi.frame_times(arc, site, inst, "truth", truth=True)
    a = r.at(int(times[0]))
    reads = []
    name, dim, t, var = r._open

    class Counting:  # the product variable, counting its reads
        def isel(self, *args, **kw):
            reads.append(1)
            return var.isel(*args, **kw)

    r._open = (name, dim, t, Counting())
    assert r.at(int(times[0])) is a and not reads
    np.testing.assert_array_equal(a, fresh.at(int(times[0])))
    with pytest.raises(ValueError):
        a[0, 0] = 7  # kept rasters are read-only
    for x in times[1: r.KEEP + 1]:
        r.at(int(x))
    assert len(reads) == r.KEEP and int(times[0]) not in r._kept
    r.at(int(times[0]))
    assert len(reads) == r.KEEP + 1
