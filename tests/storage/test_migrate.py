"""``skycast migrate``: an archive written by the layout-1 code (a frozen copy of that writer,
``tests/storage/data/v1_writer.py``) becomes a layout-2 archive with every value kept."""

from __future__ import annotations

import hashlib
import importlib.util
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from typer.testing import CliRunner

from skycast.config import InstrumentConfig, SiteConfig
from skycast.errors import SkycastError
from skycast.flows.cli import app
from skycast.storage.archive import Archive
from skycast.storage.migrate import migrate_v1

_spec = importlib.util.spec_from_file_location(
    "skycast_v1_writer", Path(__file__).parent / "data" / "v1_writer.py")
v1 = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(v1)

SITE = SiteConfig(id="s1", latitude=32.88, longitude=-117.23, altitude_m=100)
INST = InstrumentConfig(id="cam", site="s1", image_size=(10, 8))
T = pd.date_range("2024-06-01 18:00", periods=4, freq="30s")  # layout 1 took naive as UTC


def build_v1(path: Path) -> dict:
    """A small layout-1 archive of every group kind, written by the old code."""
    a = v1.Archive(str(path), "w")
    a.ensure_site(SITE)
    a.ensure_image_cube(SITE.id, INST, T, height=8, width=10, preview_size=(4, 5))
    imgs = {}
    for k in (0, 1, 3):  # slot 2 stays unfinished
        imgs[k] = np.random.default_rng(k).integers(0, 60000, (8, 10, 3), dtype=np.uint16)
        a.write_image(SITE.id, "cam", T[k], imgs[k], scale_factor=0.5 + k,
                      preview=np.full((4, 5, 3), k, np.uint8), provenance={"k": k})
    sens = xr.Dataset({"ghi": (("time", "station"), np.arange(8.).reshape(4, 2),
                               {"units": "W m-2", "long_name": "ghi"})},
                      coords={"time": T.values, "station": np.asarray(["a", "b"], object)})
    sens["ghi"][1, 1] = np.nan
    sens.attrs["source_files"] = ["x.csv"]
    a.write_sensors(SITE.id, "net", sens)
    tmpl = xr.Dataset({"cf": (("time",), np.full(4, np.nan), {"units": "1"})},
                      coords={"time": pd.date_range("2024-06-01", periods=4, freq="min")})
    a.write_product_template(SITE.id, "cf", tmpl.chunk({"time": 2}))
    a.write_product(SITE.id, "cf", tmpl.isel(time=slice(0, 2)).assign(cf=("time", [1., 2.])),
                    region={"time": slice(0, 2)})
    truth = xr.Dataset({"cloud_class": (("time", "y", "x"), np.ones((4, 8, 10), np.uint8))},
                       coords={"time": ("time", T.values.astype("datetime64[ns]"),
                                        {"timezone": "UTC"})})
    truth["time"].encoding = {"units": "nanoseconds since 1970-01-01", "dtype": "int64"}
    a.write_product(SITE.id, "truth_cloud_class/cam", truth)
    a.write_calibration(SITE.id, "cam", xr.Dataset({"rmse_px": (("valid_from",), [1.5])},
                                                   coords={"valid_from": T.values[:1]},
                                                   attrs={"calibrations": "[]"}))
    a.quarantine(SITE.id, "bad.jpg", "truncated")
    a.root.attrs.update({"twin_scene": {"id": "tiny", "seed": 3}})
    a.consolidate()
    return {"images": imgs, "sensors": sens}


def _tree_digest(path: Path) -> dict[str, str]:
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(path.rglob("*")) if p.is_file()}


def check_migrated(url: str, built: dict) -> None:
    a = Archive(url, "r")
    assert a.root.attrs["layout_version"] == 2 and a.root.attrs["migrated_from_layout"] == 1
    assert a.site_config("s1") == SITE
    assert json.loads(a.root.attrs["twin_scene"]) == {"id": "tiny", "seed": 3}
    ds = a.images("s1", "cam")
    np.testing.assert_array_equal(ds.time.values, T.values[[0, 1, 3]])
    for j, k in enumerate((0, 1, 3)):
        np.testing.assert_array_equal(ds.image.values[j], built["images"][k])
        assert float(ds.scale_factor.values[j]) == 0.5 + k
        assert json.loads(str(ds.provenance.values[j]))["k"] == k
    assert a.image_times("s1", "cam").size == 4  # the unfinished slot keeps its index
    assert a.previews("s1", "cam").preview.values[:, 0, 0, 0].tolist() == [0, 1, 3]
    xr.testing.assert_equal(a.sensors("s1", "net").ghi.load(), built["sensors"].ghi)
    cf = a.product("s1", "cf")
    assert cf.cf.values[:2].tolist() == [1, 2] and np.isnan(cf.cf.values[2:]).all()
    assert a.product_ledger("s1", "cf").done_mask().tolist() == [True, False]
    truth = a.product("s1", "truth_cloud_class/cam")
    assert truth.cloud_class.dims == ("slot", "y", "x")  # aligned with the cube's slots
    np.testing.assert_array_equal(truth.time.values, a.image_times("s1", "cam"))
    assert float(a.calibration("s1", "cam").rmse_px[0]) == 1.5
    assert a.quarantined("s1")[0]["reason"] == "truncated"


def test_migrate_in_place_keeps_every_value(tmp_path):
    p = tmp_path / "a.zarr"
    built = build_v1(p)
    with pytest.raises(SkycastError, match="layout version 1.*skycast migrate"):
        Archive(str(p), "r")
    before = _tree_digest(p)
    report = migrate_v1(str(p))
    assert report["images"] == 3 and report["unfinished_slots"] == 1
    assert report["values_checked"] > 0 and report["values_differing"] == 0
    assert _tree_digest(Path(report["backup"])) == before  # the old archive, untouched
    check_migrated(str(p), built)
    with pytest.raises(SkycastError, match="nothing to migrate"):
        migrate_v1(str(p))


def test_migrate_cli_into_out_and_errors(tmp_path):
    p = tmp_path / "a.zarr"
    built = build_v1(p)
    out = tmp_path / "b.zarr"
    r = CliRunner().invoke(app, ["migrate", str(p), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["values_differing"] == 0
    check_migrated(str(out), built)
    r = CliRunner().invoke(app, ["migrate", str(p), "--out", str(out)])
    assert r.exit_code == 2 and "already holds an archive" in r.output
    r = CliRunner().invoke(app, ["migrate", str(out)])
    assert r.exit_code == 1 and "not an archive of layout version 1" in r.output


def test_migrate_killed_between_the_renames_is_finished(tmp_path):
    p = tmp_path / "a.zarr"
    built = build_v1(p)
    report = migrate_v1(str(p))
    Path(report["archive"]).rename(str(p) + ".v2-migrating")  # as if killed before the 2nd
    assert migrate_v1(str(p))["resumed_switch"]
    check_migrated(str(p), built)
