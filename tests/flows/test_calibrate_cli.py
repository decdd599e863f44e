"""``skycast calibrate-track``: the JSON contract on the real Stanford sun track and on errors.

Sun track: SKIPP'D camera, yuhao-nie/Cloud-dection-in-sky-images (MIT); (row, col) pairs.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from skycast.camera.model import CameraModel
from skycast.camera.uncertainty import synthetic_arc
from skycast.flows.cli import app
from skycast.storage.calibrations import write_sun_track

KEYS = {"rmse_px", "mae_px", "std_px", "n_points", "predicted_x_px", "predicted_y_px",
        "alpha_x_px", "alpha_y_px", "skew", "x0_px", "y0_px", "tilt_deg", "tilt_azimuth_deg",
        "rotation_deg"}


@pytest.fixture()
def site_file(tmp_path):
    p = tmp_path / "site.yaml"
    p.write_text("id: skippd\nlatitude: 37.424107\nlongitude: -122.174199\naltitude: 30\n")
    return p


def _run(*args):
    res = CliRunner().invoke(app, ["calibrate-track", *map(str, args)])
    return res


@pytest.mark.data
def test_calibrate_track_real(shared_data, site_file, tmp_path):
    d = shared_data / "sun-tracks"
    c = np.load(d / "csl_sun_center.npy")
    t = pd.DatetimeIndex(np.load(d / "csl_times.npy", allow_pickle=True))
    t = t.tz_localize("America/Los_Angeles")
    order = np.random.default_rng(0).permutation(len(t))  # any row order
    track = tmp_path / "track.csv"
    write_sun_track(track, t[order], c[order, 1], c[order, 0])
    res = _run(track, "--site", site_file, "--projection", "equisolid", "--image-size", 64, 64,
               "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert KEYS <= out.keys()
    assert out["n_points"] == 461 == len(out["predicted_x_px"]) == len(out["predicted_y_px"])
    assert out["rmse_px"] < 0.6
    # predictions follow the input order: residuals against the shuffled input are small
    dx = np.array(out["predicted_x_px"]) - c[order, 1]
    dy = np.array(out["predicted_y_px"]) - c[order, 0]
    assert np.sqrt(np.mean(dx**2 + dy**2)) == pytest.approx(out["rmse_px"], rel=1e-9)
    assert 0 <= out["tilt_deg"] < 90 and 0 <= out["rotation_deg"] < 360
    # the last hour of the 2017-05-20 local day (12 positions after 00:00 UTC) is too short
    late = t.tz_convert("UTC").strftime("%Y-%m-%d") == "2017-05-21"
    short = tmp_path / "short.csv"
    write_sun_track(short, t[late], c[late, 1], c[late, 0])
    res = _run(short, "--site", site_file, "--image-size", 64, 64, "--json")
    assert res.exit_code == 1 and "spans only" in res.output and "short.csv" in res.output


def test_calibrate_track_synthetic_contract(site_file, tmp_path):
    """Known camera: the printed parameters are the truth (mirrored imager included)."""
    for mirrored in (False, True):
        truth = CameraModel.simple(image_size=(640, 480), center_xy_px=(321.0, 238.5),
                                   radius_px=230.0, rotation_deg=75.0, tilt_deg=4.0,
                                   tilt_azimuth_deg=300.0, mirrored=mirrored)
        site = dict(latitude=37.424107, longitude=-122.174199, altitude_m=30.0)
        arc = synthetic_arc(truth, date="2017-06-01", step_s=300, site=site)
        track = tmp_path / "syn.csv"
        write_sun_track(track, arc["time"], arc["x_px"], arc["y_px"])
        args = [track, "--site", site_file, "--image-size", 640, 480, "--json"]
        res = _run(*args, *(["--mirrored"] if mirrored else []))
        assert res.exit_code == 0, res.output
        out = json.loads(res.stdout)
        assert out["rmse_px"] < 0.01
        assert out["x0_px"] == pytest.approx(321.0, abs=0.05)
        assert out["y0_px"] == pytest.approx(238.5, abs=0.05)
        assert out["alpha_x_px"] == pytest.approx(230.0 / np.sqrt(2), abs=0.05)
        assert out["rotation_deg"] == pytest.approx(75.0, abs=0.01)
        assert out["tilt_deg"] == pytest.approx(4.0, abs=0.01)
        assert out["tilt_azimuth_deg"] == pytest.approx(300.0, abs=0.2)
        # the wrong handedness is refused with a hint
        res = _run(*args, *([] if mirrored else ["--mirrored"]))
        assert res.exit_code == 1 and "handedness" in res.output


def test_calibrate_track_bad_inputs(site_file, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,x,y\n2017-05-20T15:00:00Z,1,2\n")
    res = _run(bad, "--site", site_file, "--image-size", 64, 64, "--json")
    assert res.exit_code == 1 and "missing column" in res.output
    res = _run(tmp_path / "none.csv", "--site", site_file, "--image-size", 64, 64)
    assert res.exit_code == 2 and "does not exist" in res.output  # a usage error
    site2 = tmp_path / "s2.yaml"
    site2.write_text("id: x\nlatitude: 95\nlongitude: 0\naltitude: 0\n")
    write_sun_track(bad, pd.date_range("2017-05-20 15:00", periods=20, freq="10min", tz="UTC"),
                    np.arange(20.0), np.arange(20.0))
    res = _run(bad, "--site", site2, "--image-size", 64, 64)
    assert res.exit_code == 1 and "latitude" in res.output
