"""``skycast twin generate``: archive layout, idempotent reruns, the Prefect flow and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from skycast.flows.cli import app
from skycast.flows.twin import run_twin_generate_local
from skycast.storage.archive import Archive

TINY = {
    "id": "tiny",
    "site": {"id": "tiny-site", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120},
    "cadence_s": 60, "start_hour_utc": 19.0, "hours": 0.1, "seed": 3,
    "cameras": [
        {"id": "u1", "kind": "usi", "image_size": [64, 64]},
        {"id": "t1", "kind": "tsi", "image_size": [64, 48], "position_enu_m": [300, 0, 0]},
    ],
    "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.4, "grid_size": 256,
                "seed": 1}],
    "stations": [{"id": "s1", "position_enu_m": [0, 0, 0]}],
    "plants": [{"id": "pl", "vertices_enu_m": [[0, 0], [200, 0], [200, 200]],
                "capacity_w": 1e5}],
    "ceilometers": [{"id": "c1"}],
}


@pytest.fixture
def scene_file(tmp_path):
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(TINY))
    return str(p)


def test_local_generation_archive_layout_and_rerun(scene_file, tmp_path):
    url = str(tmp_path / "a.zarr")
    res = run_twin_generate_local(scene_file, url, "2024-05-01", 1)
    assert res["times"] == 7 and res["images_written"] == 14
    arc = Archive(url, "r")
    site = "tiny-site"
    assert arc.instruments(site) == ["t1", "u1"]
    img = arc.images(site, "u1")
    assert img.sizes["time"] == 7 and img["image"].shape[1:] == (64, 64, 3)
    assert np.all(img["scale_factor"].values > 0)
    cls = arc.product(site, "truth_cloud_class/u1")["cloud_class"].values
    assert set(np.unique(cls)) <= {0, 1, 2, 255} and (cls == 2).any()
    base = arc.product(site, "truth_cloud_base/u1")["cloud_base_height"].values
    assert np.all(np.isnan(base[cls == 0])) and np.all(base[cls == 2] == 1500.0)
    sun = arc.product(site, "truth_sun_px/u1")
    assert np.isfinite(sun["sun_x"].values).all()
    sens = arc.sensors(site, "twin")
    assert sens["ghi"].attrs["units"] == "W m-2"
    assert set(sens["station"].values) == {"s1", "pl", "c1"}
    lay = arc.product(site, "truth_layers")
    assert float(lay["cloud_base_height"].isel(time=0, layer=0)) == 1500.0
    tsi = arc.images(site, "t1")["image"].values
    assert tsi.max() <= 255  # 8-bit codes stored unchanged
    # rerun: the ledger says every image is done
    again = run_twin_generate_local(scene_file, url, "2024-05-01", 1)
    assert again["images_written"] == 0
    # a second day extends the cubes and the truth products; day-1 truth is kept
    more = run_twin_generate_local(scene_file, url, "2024-05-01", 2)
    assert more["images_written"] == 14
    arc = Archive(url, "r")
    cls2 = arc.product(site, "truth_cloud_class/u1")["cloud_class"].values
    assert cls2.shape[0] == 14 and np.array_equal(cls2[:7], cls)
    t = arc.product(site, "truth_sun_px/u1")["time"].values
    assert np.array_equal(t, arc.images(site, "u1")["time"].values)


def test_prefect_flow_writes_the_same_archive(scene_file, tmp_path):
    from prefect.testing.utilities import prefect_test_harness

    from skycast.flows.twin import _flow

    url = str(tmp_path / "p.zarr")
    with prefect_test_harness(server_startup_timeout=180):
        res = _flow()(scene_file, url, "2024-05-01", 1, block_size=4)
    assert res["images_written"] == 14 and res["blocks"] == 2
    arc = Archive(url, "r")
    assert arc.image_ledger("tiny-site", "u1").count() == 7


def test_cli_generate_and_errors(scene_file, tmp_path):
    runner = CliRunner()
    url = str(tmp_path / "c.zarr")
    r = runner.invoke(app, ["twin", "generate", scene_file, "--start", "2024-05-01",
                            "--out", url, "--engine", "local", "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["images_written"] == 14  # stdout holds only the JSON object
    r = runner.invoke(app, ["twin", "generate", str(tmp_path / "missing.yaml"), "--start",
                            "2024-05-01", "--out", url, "--engine", "local"])
    assert r.exit_code == 2 and "missing.yaml" in r.output and "no such file" in r.output
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**TINY, "colour": 1}))
    r = runner.invoke(app, ["twin", "generate", str(bad), "--start", "2024-05-01",
                            "--out", url, "--engine", "local"])
    assert r.exit_code == 1 and "unknown key 'colour'" in r.output
