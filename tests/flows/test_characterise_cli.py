"""``skycast characterise ...``: the --json contract on lab folders, errors as one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from skycast.flows.cli import app
from skycast.storage.lab_frames import write_lab_frame
from skycast.twin.scene import parse_scene
from skycast.twin.sensor import SensorModel, SensorSpec

SITE = {"id": "s", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}


def _cli(*args):
    return CliRunner().invoke(app, ["characterise", *map(str, args)])


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """Dark and flat series of a 64 x 64 plain sensor (gain 0.174, read noise 3.6)."""
    root = tmp_path_factory.mktemp("lab")
    cam = parse_scene({"id": "t", "site": SITE,
                       "cameras": [{"id": "c", "image_size": [64, 64]}]}).cameras[0]
    m = SensorModel.build(cam, SensorSpec(dark_current_e_per_s=50.0, hot_pixel_fraction=0.005),
                          seed=4)
    rng = np.random.default_rng(0)
    zero = np.zeros((64, 64), np.float32)
    for ms in (1, 10, 100, 1000):
        for r in range(4):
            write_lab_frame(root / "dark", ms, r, m.expose(zero, ms / 1e3, rng=rng))
    rate = np.full((64, 64), 2e5, np.float32) * m.optical_flat
    for ms in np.geomspace(0.05, 150, 14):
        for r in range(4):
            write_lab_frame(root / "flat", float(f"{ms:.4g}"), r,
                            m.expose(rate, float(f"{ms:.4g}") / 1e3, rng=rng))
    return root


def test_dark_json(folders):
    res = _cli("dark", folders / "dark", "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    for k in ("bias_counts", "dark_current_counts_per_s", "read_noise_counts", "hot_pixels"):
        assert k in out
    assert out["read_noise_counts"] == pytest.approx(3.6, rel=0.05)
    assert out["hot_pixels"] == pytest.approx(20, abs=2)  # 0.5 % of 4096


def test_ptc_json(folders):
    res = _cli("ptc", folders / "flat", "--json", "--dark", folders / "dark")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    for k in ("gain_e_per_count", "read_noise_counts", "full_well_e", "prnu_percent"):
        assert out[k] is not None
    assert out["gain_e_per_count"] == pytest.approx(1 / 0.174, rel=0.04)


def test_errors_are_one_line_naming_the_file(folders, tmp_path):
    d = tmp_path / "mixed"
    for r in range(2):
        write_lab_frame(d, 1, r, np.full((8, 8), 40, np.uint16))
    write_lab_frame(d, 2, 0, np.full((9, 8), 40, np.uint16))
    res = _cli("dark", d, "--json")
    assert res.exit_code == 1
    assert res.stdout == ""
    assert "2ms_00.png: frame is 8x9 px but the series is 8x8 px" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    (tmp_path / "empty").mkdir()
    res = _cli("ptc", tmp_path / "empty", "--json")
    assert res.exit_code == 1 and "no frames named" in res.stderr
    res = _cli("ptc", folders / "flat", "--bayer", "RGBG")
    assert res.exit_code == 2 and "unknown Bayer pattern" in res.stderr
    res = _cli("dark", folders / "dark", "--valid-from", "2024-13-45", "--archive", tmp_path / "x")
    assert res.exit_code == 2 and "--valid-from" in res.stderr


def test_all_on_the_twin_lab(twin_lab, tmp_path):
    res = _cli("all", twin_lab, "--json", "--ad-halves", "--archive", tmp_path / "a.zarr",
               "--valid-from", "2024-01-01", "--write-config", tmp_path / "inst.yaml")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    for k in ("gain_e_per_count", "read_noise_counts", "dark_current_counts_per_s",
              "hot_pixels", "prnu_percent", "linear_window_counts", "dynamic_range_db",
              "stray_light_mean_fraction", "color_correction_matrix"):
        assert out[k] is not None, k
    assert out["references"]["dark"] == "twin-lab/lab-usi/dark/2024-01-01T00:00:00Z"
    text = (tmp_path / "inst.yaml").read_text()
    assert "archive:dark" in text and "linear_window" in text


def test_ptc_json_on_a_short_series_with_bias_frames(tmp_path):
    """Bias frames at 0 ms first, flats below 15 % of full scale: accepted, the bias taken
    from the 0-ms frames, the gain within 3 % of 1 / 0.174 and a warning in the JSON."""
    rng = np.random.default_rng(3)
    for ms in (0, *np.linspace(0.3, 3.5, 9).round(2)):
        for r in range(4):
            e = rng.poisson(2e5 * ms / 1e3, (64, 64))
            c = 40 + 0.174 * e + rng.normal(0, 3.6, (64, 64))
            write_lab_frame(tmp_path, float(ms), r, np.rint(c).astype(np.uint16))
    res = _cli("ptc", tmp_path, "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["bias_counts"] == pytest.approx(40, abs=0.2)
    assert out["flat"]["dark_source"] == "bias frames (0 ms, 4 frames)"
    assert out["gain_e_per_count"] == pytest.approx(1 / 0.174, rel=0.03)
    assert out["warnings"] and "short range" in out["warnings"][0]
