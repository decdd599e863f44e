"""Calibration flows under Prefect (slow: Prefect's temporary server and a Dask cluster start)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from skycast.camera.model import CameraModel
from skycast.camera.solar import sun_position
from skycast.config import InstrumentConfig, SiteConfig
from skycast.flows.cli import app
from skycast.storage.archive import Archive
from skycast.storage.calibrations import load_calibration

W = H = 120


@pytest.mark.slow
def test_calibrate_command_end_to_end(tmp_path):
    site = SiteConfig(id="sgp", latitude=36.604043, longitude=-97.484856, altitude_m=318.0)
    truth = CameraModel.simple(image_size=(W, H), center_xy_px=(60.4, 59.7), radius_px=52.0,
                               rotation_deg=120.0, tilt_deg=1.5, tilt_azimuth_deg=45.0)
    times = pd.date_range("2013-05-13 11:30", "2013-05-14 00:30", freq="20min", tz="UTC")
    inst = InstrumentConfig(id="cam", site="sgp", image_size=(W, H))
    (tmp_path / "instruments").mkdir()
    (tmp_path / "instruments" / "cam.yaml").write_text(
        f"id: cam\nsite: sgp\nimage_size: [{W}, {H}]\nprojection: equisolid\n")
    url = str(tmp_path / "a.zarr")
    a = Archive(url, "a")
    a.ensure_site(site)
    zen, az = sun_position(times, site.latitude, site.longitude, site.altitude_m)
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    with a.transaction("test images"):
        a.ensure_image_cube("sgp", inst, times, height=H, width=W)
        for t, z, s in zip(times, zen, az, strict=True):
            x, y = truth.project(z, s)
            img = 300.0 + 100.0 * yy / H
            if np.isfinite(x):
                d = np.hypot(xx - x, yy - y)
                img = img + 60000.0 * np.clip(3.0 - d, 0, 1) + 1500.0 * np.exp(-d / 3.0)
            a.write_image("sgp", "cam", t, np.repeat(np.clip(img, 0, 65000).astype(np.uint16)
                                                     [:, :, None], 3, axis=2))
    res = CliRunner().invoke(app, ["calibrate", "--archive", url, "--site", "sgp", "--start",
                                   "2013-05-13", "--end", "2013-05-14", "--configs",
                                   str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)  # --json: stdout holds exactly one JSON object
    assert out["calibration_id"] == "sgp/cam/2013-05-13T00:00:00Z"
    assert out["rmse_px"] < 0.3
    model, _ = load_calibration(url, "sgp", "cam")
    assert model.rotation_deg == pytest.approx(120.0, abs=0.3)


@pytest.mark.slow
def test_monte_carlo_flow_small(tmp_path):
    from skycast.flows.calibrate import run_monte_carlo

    summ = run_monte_carlo([0.75, 5.2], n_trials=8, chunk=4, n_workers=2, out_dir=str(tmp_path))
    assert [s["n_trials"] for s in summ] == [8, 8]
    assert summ[1]["true_rmse_px"]["mean"] <= 0.45
    assert (tmp_path / "calib_fig3_4_rmse.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "calib_monte_carlo.json").read_text())[0]["sigma_px"] == 0.75
