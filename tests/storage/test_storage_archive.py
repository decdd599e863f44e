"""The Zarr v3 archive on a local path and on fsspec ``memory://``."""

from __future__ import annotations

import json
import pickle
import uuid

import numpy as np
import pandas as pd
import pytest
import xarray as xr
import zarr

from skycast.config import InstrumentConfig, SiteConfig
from skycast.errors import BadInputError, SkycastError
from skycast.storage.archive import LAYOUT_VERSION, TIME_CHUNK, Archive
from skycast.storage.integrity import changed_keys, stored_digests
from skycast.times import to_datetime64, to_naive_utc

SITE = SiteConfig(id="testsite", latitude=32.88, longitude=-117.23, altitude_m=100,
                  camera_timezone="America/Los_Angeles")
INST = InstrumentConfig(id="cam1", site="testsite", image_size=(10, 8))
T = pd.date_range("2024-06-01 18:00", periods=4, freq="30s", tz="UTC")
TN = to_naive_utc(T)  # the same times as the archive's naive-UTC coordinates


def _img(v):
    return np.full((8, 10, 3), v, np.uint16)


def test_layout_and_attrs(url):
    a = Archive(url, "w")
    a.ensure_site(SITE)
    slots = a.ensure_image_cube(SITE.id, INST, T, height=8, width=10, preview_size=(4, 5))
    np.testing.assert_array_equal(slots, [0, 1, 2, 3])
    assert a.root.attrs["layout_version"] == LAYOUT_VERSION == 2
    assert json.loads(a.root[SITE.id].attrs["site"])["camera_timezone"] == "America/Los_Angeles"
    assert a.site_config(SITE.id) == SITE
    img = a.root[f"{SITE.id}/images/cam1/image"]
    assert img.shape == (4, 8, 10, 3) and img.chunks == (1, 8, 10, 3) and img.dtype == np.uint16
    assert img.metadata.dimension_names == ("slot", "y", "x", "band")
    assert img.fill_value == 65535 and img.attrs["_FillValue"] == 65535
    assert a.root[f"{SITE.id}/previews/cam1/preview"].dtype == np.uint8
    g = a.root[f"{SITE.id}/images/cam1"]
    assert json.loads(g.attrs["instrument"])["id"] == "cam1"
    assert len(g.attrs["instrument_config_hash"]) == 16
    assert a.instrument_config(SITE.id, "cam1") == INST
    assert g["time"].attrs["timezone"] == "UTC" and g["time"].chunks == (TIME_CHUNK,)
    assert list(g["band"][:]) == ["R", "G", "B"]
    for path in ("", SITE.id, f"{SITE.id}/images/cam1", f"{SITE.id}/previews/cam1"):
        assert (a.root[path] if path else a.root).attrs["Conventions"] == "CF-1.10"
    # slots without images (here: planned outside a run) are not finished: readers skip them,
    # and their codes read as the fill value, not as a black image
    assert a.images(SITE.id, "cam1").sizes["time"] == 0
    full = a.images(SITE.id, "cam1", complete_only=False)
    assert full.sizes["time"] == 4 and int(full.image.isel(time=0).min()) == 65535


def test_write_read_idempotent_and_ledger(url):
    a = Archive(url, "w")
    a.ensure_site(SITE)
    a.ensure_image_cube(SITE.id, INST, T, height=8, width=10, preview_size=(4, 5))
    assert not a.has_image(SITE.id, "cam1", T[1])
    a.write_image(SITE.id, "cam1", T[1], _img(7), scale_factor=0.5,
                  preview=np.ones((4, 5, 3), np.uint8), provenance={"source_files": ["f1"]})
    a.write_image(SITE.id, "cam1", T[1], _img(9), scale_factor=0.25)  # rerun overwrites
    sgt = pd.Timestamp("2024-06-02T02:01:30+08:00")  # T[3] in Singapore time: any zone
    assert sgt == T[3]
    a.write_image(SITE.id, "cam1", sgt, _img(3))
    assert a.has_image(SITE.id, "cam1", T[1]) and not a.has_image(SITE.id, "cam1", T[0])
    ds = a.images(SITE.id, "cam1")
    assert ds.sizes["time"] == 2  # only finished slots
    np.testing.assert_array_equal(ds.time.values, TN[[1, 3]].to_numpy())
    assert int(ds.image.isel(time=0).max()) == 9
    assert float(ds.scale_factor[0]) == 0.25
    prov = json.loads(str(ds.provenance.values[0]))
    assert prov["code_version"] and "written" in prov
    full = a.images(SITE.id, "cam1", complete_only=False)
    assert full.sizes["time"] == 4 and isinstance(full.image.data, type(ds.image.data))
    assert a.image_ledger(SITE.id, "cam1").count() == 2
    assert a.previews(SITE.id, "cam1").sizes["time"] == 2
    codes = _img(9)
    codes[0, 0, 0] = 65535
    a.write_image(SITE.id, "cam1", T[1], codes, scale_factor=0.25)
    rad = a.radiance(SITE.id, "cam1", T[1])
    assert rad.dtype == np.float32 and np.isnan(rad[0, 0, 0]) and rad[1, 1, 1] == 2.25
    with pytest.raises(KeyError, match="not .completely. written"):
        a.radiance(SITE.id, "cam1", T[0])


def test_slot_reader_gives_each_slot_s_image_and_encoding(url):
    """A block's reader (scale factors and provenance read in one selection each) decodes
    every slot as radiance_slot does and names its encoding as image_encoding does."""
    a = Archive(url, "w")
    a.ensure_site(SITE)
    a.ensure_image_cube(SITE.id, INST, T, height=8, width=10, preview_size=(4, 5))
    a.write_image(SITE.id, "cam1", T[0], _img(7), scale_factor=0.5,
                  provenance={"method": "single-8bit"})
    a.write_image(SITE.id, "cam1", T[2], _img(9), scale_factor=0.125,
                  provenance={"method": "raw-hdr"})
    a.write_image(SITE.id, "cam1", T[3], _img(3), scale_factor=2.0)
    r = a.slot_reader(SITE.id, "cam1", [3, 0, 2])
    for s in (0, 2, 3):
        want = a.radiance_slot(SITE.id, "cam1", s)
        got = r.radiance(s)
        assert got.dtype == want.dtype and np.array_equal(got, want, equal_nan=True)
        assert r.encoding(s) == a.image_encoding(SITE.id, "cam1", slot=s)
    assert [r.encoding(s) for s in (0, 2, 3)] == ["display", "linear", "linear"]
    assert r.radiance(2)[0, 0, 0] == 9 * 0.125 and r.radiance(3)[0, 0, 0] == 6.0
    with pytest.raises(KeyError):
        r.radiance(1)  # not in the block


def test_late_images_appended_without_touching_stored_chunks(url):
    a = Archive(url, "w")
    a.ensure_site(SITE)
    with a.transaction("two images"):
        a.ensure_image_cube(SITE.id, INST, T[[2, 3]], height=8, width=10)
        a.write_image(SITE.id, "cam1", T[2], _img(2))
        a.write_image(SITE.id, "cam1", T[3], _img(3))
    before = stored_digests(a, f"{SITE.id}/images/cam1/image/c")
    assert len(before) == 2
    with a.transaction("late images"):
        slots = a.ensure_image_cube(SITE.id, INST, T[[1, 0, 3]], height=8, width=10)
        np.testing.assert_array_equal(slots, [3, 2, 1])  # new slots appended in time order
        a.write_image(SITE.id, "cam1", T[0], _img(0))
        a.write_image(SITE.id, "cam1", T[1], _img(1))
    after = stored_digests(a, f"{SITE.id}/images/cam1/image/c")
    assert changed_keys(before, after) == {"removed": [], "changed": [],
                                           "added": sorted(set(after) - set(before))}
    ds = a.images(SITE.id, "cam1")
    np.testing.assert_array_equal(ds.time.values, TN.values)
    np.testing.assert_array_equal(ds.image.values[:, 0, 0, 0], [0, 1, 2, 3])
    np.testing.assert_array_equal(ds.slot.values, [2, 3, 0, 1])
    with pytest.raises(BadInputError, match="does not match the cube"):
        a.ensure_image_cube(SITE.id, INST, T[[3]], height=9, width=10)


def test_failed_transaction_leaves_the_archive_as_it_was(url):
    a = Archive(url, "w")
    a.ensure_site(SITE)
    with a.transaction("one image"):
        a.ensure_image_cube(SITE.id, INST, T[:1], height=8, width=10)
        a.write_image(SITE.id, "cam1", T[0], _img(1))
    before, snap = stored_digests(a), a.snapshot_id
    with pytest.raises(KeyboardInterrupt), a.transaction("interrupted"):
        a.ensure_image_cube(SITE.id, INST, T[1:], height=8, width=10)
        a.write_image(SITE.id, "cam1", T[1], _img(2))
        a.write_image(SITE.id, "cam1", T[0], _img(9))  # an overwrite of a stored image
        raise KeyboardInterrupt("killed")
    assert stored_digests(a) == before and a.snapshot_id == snap
    assert Archive(url, "r").image_times(SITE.id, "cam1").size == 1
    np.testing.assert_array_equal(a.images(SITE.id, "cam1").image.values[:, 0, 0, 0], [1])
    with a.transaction("again"):  # and the rerun completes
        a.ensure_image_cube(SITE.id, INST, T[1:], height=8, width=10)
        for t in T[1:]:
            a.write_image(SITE.id, "cam1", t, _img(2))
    assert a.images(SITE.id, "cam1").sizes["time"] == 4


def test_run_with_forks_commits_once(url):
    a = Archive(url, "w")
    a.ensure_site(SITE)
    run = a.begin("parallel")
    run.archive.ensure_image_cube(SITE.id, INST, T, height=8, width=10)
    forks = [run.fork() for _ in T]
    # as a Dask worker gets it and hands it back (in-memory forks stay in their process)
    copy = (lambda f: f) if url.startswith("memory://") else (
        lambda f: pickle.loads(pickle.dumps(f)))
    for k, (t, f) in enumerate(zip(T, forks, strict=True)):
        w = Archive(url, "a", fork=copy(f))
        w.write_image(SITE.id, "cam1", t, _img(k))
        forks[k] = copy(w.fork)
    assert Archive(url, "r").instruments(SITE.id) == []  # nothing visible before the commit
    run.merge(forks)
    run.commit()
    ds = Archive(url, "r").images(SITE.id, "cam1")
    np.testing.assert_array_equal(ds.image.values[:, 0, 0, 0], [0, 1, 2, 3])
    assert a.history(1)[0]["message"] == "parallel"


def test_write_image_checks(url):
    a = Archive(url, "w")
    a.ensure_site(SITE)
    a.ensure_image_cube(SITE.id, INST, T[:1], height=8, width=10)
    with pytest.raises(BadInputError, match="dtype uint8"):
        a.write_image(SITE.id, "cam1", T[0], np.zeros((8, 10, 3), np.uint8))
    with pytest.raises(BadInputError, match="shape"):
        a.write_image(SITE.id, "cam1", T[0], np.zeros((8, 9, 3), np.uint16))
    with pytest.raises(KeyError, match="no slot"):
        a.write_image(SITE.id, "cam1", T[2], _img(1))
    with pytest.raises(BadInputError, match="timezone-aware"):
        a.write_image(SITE.id, "cam1", "2024-06-01 18:00", _img(1))  # naive text is refused
    assert a.has_image(SITE.id, "cam1", TN[0].to_datetime64()) is False


def _sensors(times, stations, vals):
    ds = xr.Dataset({"ghi": (("time", "station"), np.asarray(vals, float))},
                    coords={"time": to_datetime64(times),
                            "station": np.asarray(stations, dtype=object)})
    ds.ghi.attrs.update(units="W m-2", long_name="global horizontal irradiance",
                        standard_name="surface_downwelling_shortwave_flux_in_air")
    ds.attrs["source_files"] = ["x.csv"]
    return ds


def test_sensors_merge_idempotent(url):
    a = Archive(url, "w")
    d1 = _sensors(T[:3], ["a", "b"], [[1, 2], [3, 4], [5, 6]])
    a.write_sensors("s2", "net", d1)
    a.write_sensors("s2", "net", d1)
    got = a.sensors("s2", "net").load()
    xr.testing.assert_equal(got.ghi, d1.ghi)
    assert got.ghi.attrs["units"] == "W m-2"
    d2 = _sensors(T[2:], ["b", "c"], [[60, 70], [80, 90]])
    d2.attrs["quarantine"] = [{"source": "y.csv", "reason": "NaN value in 'ghi'"}]
    a.write_sensors("s2", "net", d2)
    got = a.sensors("s2", "net").load()
    assert got.sizes == {"time": 4, "station": 3}
    assert float(got.ghi.sel(station="b", time=TN[2])) == 60  # newer file wins
    assert float(got.ghi.sel(station="a", time=TN[0])) == 1
    assert np.isnan(float(got.ghi.sel(station="c", time=TN[0])))
    assert a.quarantined("s2")[0]["reason"] == "NaN value in 'ghi'"
    d3 = d2.rename({"ghi": "dni"})  # a file with another variable only
    d3.dni.attrs.update(units="W m-2", long_name="direct normal irradiance")
    d3.attrs.pop("quarantine")
    a.write_sensors("s2", "net", d3)
    got = a.sensors("s2", "net")
    assert set(got.data_vars) == {"ghi", "dni"} and got.ghi.attrs["units"] == "W m-2"
    assert got.dni.attrs["long_name"] == "direct normal irradiance"
    a.write_sensors("s2", "net", d1)  # and back: the table keeps both
    assert set(a.sensors("s2", "net").data_vars) == {"ghi", "dni"}


def test_products_regions_and_summary(url):
    a = Archive(url, "w")
    a.ensure_site(SITE)
    n = 6
    tmpl = xr.Dataset({"cloud_fraction": (("time",), np.full(n, np.nan))},
                      coords={"time": pd.date_range("2024-06-01", periods=n, freq="min")})
    tmpl.cloud_fraction.attrs.update(units="1", long_name="cloud fraction")
    a.write_product_template(SITE.id, "cloud_fraction", tmpl.chunk({"time": 2}))
    part = tmpl.isel(time=slice(2, 4)).copy()
    part["cloud_fraction"] = ("time", np.array([0.2, 0.3]))
    a.write_product(SITE.id, "cloud_fraction", part, region={"time": slice(2, 4)})
    a.write_product(SITE.id, "cloud_fraction", part, region={"time": slice(2, 4)})
    got = a.product(SITE.id, "cloud_fraction").cloud_fraction.values
    np.testing.assert_array_equal(a.product_ledger(SITE.id, "cloud_fraction").done_mask(),
                                  [False, True, False])
    assert "ledger" not in a.product(SITE.id, "cloud_fraction")
    with pytest.raises(ValueError, match="not aligned"):
        a.write_product(SITE.id, "cloud_fraction", part.isel(time=[0]), region={"time": slice(3, 4)})
    np.testing.assert_array_equal(np.isnan(got), [True, True, False, False, True, True])
    assert got[3] == 0.3
    a.write_calibration(SITE.id, "cam1", xr.Dataset({"f_px": ((), 100.0)}))
    assert float(a.calibration(SITE.id, "cam1").f_px) == 100.0
    a.ensure_image_cube(SITE.id, INST, pd.DatetimeIndex(list(T) + [T[-1] + pd.Timedelta("5min")]),
                        height=8, width=10)
    for t in a.image_times(SITE.id, "cam1"):
        a.write_image(SITE.id, "cam1", t, _img(1))
    a.quarantine(SITE.id, "bad.jpg", "truncated")
    a.quarantine(SITE.id, "bad.jpg", "truncated")  # no duplicate
    rows = {(r["kind"], r["name"]): r for r in a.summary()}
    img = rows[("images", "cam1")]
    assert img["count"] == 5 and img["gaps"] == 1 and img["start"] == TN[0]
    assert rows[("quarantine", "")]["count"] == 1
    prod = rows[("products", "cloud_fraction")]
    assert prod["count"] == 6 and prod["start"] == pd.Timestamp("2024-06-01")
    assert prod["detail"] == "cloud_fraction; 1/3 chunks finished"
    assert ("calibrations", "cam1") in rows


def test_read_only_and_missing(tmp_path):
    with pytest.raises(SkycastError, match="no skycast archive"):
        Archive(str(tmp_path / "none.zarr"), "r")
    a = Archive(str(tmp_path / "a.zarr"), "w")
    a.ensure_site("x")
    ro = Archive(str(tmp_path / "a.zarr"), "r")
    assert ro.sites() == ["x"]
    with pytest.raises(SkycastError, match="read-only"):
        ro.ensure_site("y")
    a.ensure_site("y")
    assert ro.sites() == ["x"]  # a reader keeps the snapshot it opened
    assert Archive(str(tmp_path / "a.zarr"), "r").sites() == ["x", "y"]
    (tmp_path / "file.zarr").write_text("x")
    with pytest.raises(SkycastError, match="is a file"):
        Archive(str(tmp_path / "file.zarr"), "a")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    with pytest.raises(SkycastError, match="not empty"):
        Archive(str(tmp_path / "other"), "a")


def test_v1_archive_is_named_with_the_migration_command(tmp_path):
    p = tmp_path / "v1.zarr"
    zarr.open_group(str(p), mode="w", zarr_format=3, attributes={"layout_version": 1})
    with pytest.raises(SkycastError, match="layout version 1.*skycast migrate"):
        Archive(str(p), "r")


def test_sensor_rows_late_and_new_stations_leave_stored_chunks(url):
    from skycast.storage import sensor_tables

    a = Archive(url, "w")
    t = pd.date_range("2024-06-02", periods=4, freq="1min", tz="UTC")
    a.write_sensors("s", "net", _sensors(t, ["a", "b"], np.arange(8.).reshape(4, 2)))
    # yesterday's file after today's, with a new station
    late = _sensors(t - pd.Timedelta("1D"), ["a", "c"], np.full((4, 2), 5.0))
    out = a.write_sensors("s", "net", late)
    got = a.sensors("s", "net").load()
    assert got.sizes == {"time": 8, "station": 3}
    assert (np.diff(got.time.values.astype("int64")) > 0).all()
    np.testing.assert_array_equal(got.ghi.sel(station="a").values, [5] * 4 + [0, 2, 4, 6])
    assert np.isnan(got.ghi.sel(station="c").values[4:]).all()
    xr.testing.assert_identical(out.ghi, got.ghi)
    # with full chunks (here 4 rows), late rows and a new station only add chunks
    old = sensor_tables.MAX_ROWS
    sensor_tables.MAX_ROWS = 4
    try:
        b = Archive(f"memory://{uuid.uuid4().hex}", "w")
        b.write_sensors("s", "net", _sensors(t, ["a", "b"], np.arange(8.).reshape(4, 2)))
    finally:
        sensor_tables.MAX_ROWS = old
    before = stored_digests(b, "s/sensors/net")
    b.write_sensors("s", "net", _sensors(t - pd.Timedelta("1D"), ["a", "b", "c"],
                                         np.ones((4, 3))))
    diff = changed_keys(before, stored_digests(b, "s/sensors/net"))
    assert diff["removed"] == [] and diff["added"]
    assert all(k.endswith("zarr.json") for k in diff["changed"]), diff["changed"]
    assert b.sensors("s", "net").ghi.sel(station="b").values.tolist() == [1] * 4 + [1, 3, 5, 7]


def test_sensor_times_of_any_datetime64_resolution_round_trip():
    """pandas 3 date ranges are datetime64[us]; they must not be stored as NaT."""
    import numpy as np
    import pandas as pd
    import xarray as xr

    from skycast.storage.archive import Archive

    arc = Archive("memory://sensor-us.zarr", "a")
    arc.ensure_site("s")
    t = pd.date_range("2020-01-01", periods=3, freq="1s").as_unit("us")
    ds = xr.Dataset({"ghi": (("time", "station"), np.ones((3, 1)), {"units": "W m-2"})},
                    coords={"time": t.values, "station": ["a"]})
    arc.write_sensors("s", "n", ds)
    got = arc.sensors("s", "n")["time"].values
    assert got.dtype == np.dtype("datetime64[ns]")
    assert (got == t.as_unit("ns").values).all()


def test_sensor_table_started_empty_takes_string_coordinates_later():
    """A twin scene without stations writes an empty table; a later scene's station kinds are
    text (an empty coordinate must not fix the dtype)."""
    a = Archive(f"memory://{uuid.uuid4().hex}", "w")
    t = pd.date_range("2024-06-02", periods=3, freq="1min", tz="UTC")
    empty = _sensors(t, [], np.zeros((3, 0))).assign_coords(
        station_kind=("station", np.asarray([])))
    a.write_sensors("s", "net", empty)
    full = _sensors(t, ["a", "b"], np.ones((3, 2))).assign_coords(
        station_kind=("station", np.asarray(["pyranometer", "pv_plant"], object)))
    got = a.write_sensors("s", "net", full)
    assert got.station_kind.values.tolist() == ["pyranometer", "pv_plant"]


def test_groups_made_ahead_of_parallel_writers_and_removed_when_left_empty(tmp_path):
    from skycast.storage.archive import Archive

    arc = Archive(str(tmp_path / "a.zarr"), "a")
    arc.ensure_site("s")
    made = arc.ensure_groups(["s/products", "s/products/motion", "s/products/forecast"])
    assert made == ["s/products", "s/products/motion", "s/products/forecast"]
    assert arc.ensure_groups(["s/products/motion"]) == []  # already there
    import xarray as xr

    arc.write_product("s", "motion/cam", xr.Dataset({"u": ("time", [1.0, 2.0])}))
    gone = Archive(arc.url, "a").remove_empty_groups(made)
    assert gone == ["s/products/forecast"]  # motion holds a product, products holds motion
    again = Archive(arc.url, "r")
    assert again._has("s/products/motion/cam") and not again._has("s/products/forecast")
    assert float(again.product("s", "motion/cam")["u"][1]) == 2.0
