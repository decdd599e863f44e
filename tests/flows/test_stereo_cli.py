"""``skycast stereo --pair PAIR.yaml --time T --json``: the contract, bad input, real WAHRSIS data.

Real data: the WAHRSIS pair (Savoy et al. 2017, FSavoy/cloud-base-reconstruction, BSD-3-Clause)
in ../shared/data/wahrsis-stereo with the poses published in its geometry.yaml.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from stereo_pair_files import TIME, write_twin_pair
from typer.testing import CliRunner

from skycast.flows.cli import app
from skycast.storage.configs import default_configs_dir

KEYS = {"height_p20_m", "height_p50_m", "height_p80_m", "n_points", "method", "seconds"}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return write_twin_pair(tmp_path_factory.mktemp("cli"))


def _run(files, *extra, pair=None):
    args = ["stereo", "--pair", str(pair or files["pair"]), "--time", TIME, "--json",
            "--data", str(files["data"]), "--configs", str(files["configs"]), *extra]
    return CliRunner().invoke(app, args)


def test_stereo_json_contract(files):
    res = _run(files)
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 1
    out = json.loads(lines[0])
    assert KEYS <= set(out) and out["method"] == "dp" and out["n_points"] > 1000
    assert out["height_p50_m"] == pytest.approx(files["height_m"], rel=0.03)
    assert out["height_p20_m"] <= out["height_p50_m"] <= out["height_p80_m"]
    assert out["time"] == TIME and out["cameras"] == ["cam1", "cam2"]
    res = _run(files, "--method", "gpm")
    assert res.exit_code == 0, res.output
    g = json.loads(res.stdout)
    assert g["method"] == "gpm" and g["height_p20_m"] == g["height_p80_m"]
    assert g["height_p50_m"] == pytest.approx(files["height_m"], rel=0.05)


def test_stereo_usage_errors_exit_2(files, tmp_path):
    res = _run(files, "--method", "nope")
    assert res.exit_code == 2 and "sgbm" in res.output
    from skycast.flows.cli_stereo import Method
    from skycast.height.interface import METHODS

    assert {m.value for m in Method} == set(METHODS.names())
    for t in ("yesterday", "2024-05-01T18:30:00"):  # unparseable; naive (no UTC offset)
        r = CliRunner().invoke(app, ["stereo", "--pair", str(files["pair"]), "--time", t,
                                     "--json"])
        assert r.exit_code == 2 and "Traceback" not in r.output
    r = CliRunner().invoke(app, ["stereo", "--pair", str(tmp_path / "none.yaml"), "--time",
                                 TIME])
    assert r.exit_code == 2 and "none.yaml" in r.output


def _variant(files, tmp_path, fn):
    d = yaml.safe_load(files["pair"].read_text())
    fn(d)
    p = tmp_path / "variant.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def test_stereo_data_errors_exit_1_naming_the_file(files, tmp_path):
    p = _variant(files, tmp_path, lambda d: d["cameras"][0]["calibration"].update(
        path="calibrations/missing.json"))
    r = _run(files, pair=p)
    assert r.exit_code == 1 and "missing.json" in r.output and "Traceback" not in r.output
    assert r.stdout.strip() == ""  # errors on stderr only
    p = _variant(files, tmp_path, lambda d: d["cameras"][1].update(
        position_enu_m=[40000.0, 0.0, 0.0]))
    r = _run(files, pair=p)
    assert r.exit_code == 1 and "no common sky" in r.output and "variant.yaml" in r.output


@pytest.mark.data
def test_wahrsis_real_pair(shared_data, tmp_path):
    """The real WAHRSIS pair at a quarter of full resolution: dense DP heights against the
    published sparse result (365 SIFT points, mean 725 m, 10th percentile 405 m). The published
    poses are uncertain by degrees (test_storage_stereo: the sun lies 1.3 and 3.3 deg from
    where they put it), which at a 101 m baseline moves heights by tens of percent, so the
    comparison is loose: the same cloud deck within a factor of 1.5."""
    d = yaml.safe_load((default_configs_dir() / "pairs" / "wahrsis.yaml").read_text())
    for cam in d["cameras"]:
        cam["images"]["reduce"] = 4
    p = tmp_path / "wahrsis.yaml"
    p.write_text(yaml.safe_dump(d))
    res = CliRunner().invoke(app, ["stereo", "--pair", str(p), "--time", "2015-10-29T04:58:01Z",
                                   "--json", "--data", str(shared_data)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["n_points"] > 10_000  # dense: thousands of times the published 365 points
    assert 725.0 / 1.5 < out["height_p50_m"] < 725.0 * 1.5
    assert 405.0 / 1.5 < out["height_p20_m"] < out["height_p50_m"]
    assert out["time_difference_s"] == 0.0 and out["images"]["wahrsis4"][0].endswith("low.jpg")


@pytest.fixture(scope="module")
def twin_archive(tmp_path_factory):
    from stereo_pair_files import write_twin_archive

    root = tmp_path_factory.mktemp("arc")
    return {**write_twin_archive(str(root / "twin.zarr"), pair_yaml=root / "pair.yaml"),
            "root": root}


def test_stereo_from_an_archive(twin_archive):
    """Images, instrument configs, calibrations and truth masks from an archive (the twin's
    layout); the site given by id."""
    res = CliRunner().invoke(app, ["stereo", "--pair", str(twin_archive["pair_path"]), "--time",
                                   twin_archive["times"][1], "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["height_p50_m"] == pytest.approx(twin_archive["height_m"], rel=0.03)
    assert out["calibrations"]["cam1"].startswith("twin-stereo/cam1/2024-05-01")


@pytest.mark.slow
def test_stereo_days_flow_writes_the_height_product(twin_archive):
    from skycast.storage.archive import Archive
    from skycast.storage.heights import read_heights

    out_url = str(twin_archive["root"] / "heights.zarr")
    args = ["stereo-days", "--pair", str(twin_archive["pair_path"]), "--start", "2024-05-01",
            "--end", "2024-05-01", "--archive", out_url, "--workers", "1", "--json"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["pairs"] == 2 and summary["failed"] == []
    ds = read_heights(Archive(out_url, "r"), twin_archive["site"], "twin-archive")
    assert ds.sizes["time"] == 2
    assert np.allclose(ds["height_p50_m"].values, twin_archive["height_m"], rtol=0.03)
    again = json.loads(CliRunner().invoke(app, args).stdout.strip().splitlines()[-1])
    assert again["pairs"] == 0 and again["skipped"] == 2  # a rerun resumes: nothing left


def test_demo_heights_and_report_section(twin_archive, tmp_path):
    """The functions the demo calls: heights of a twin pair in an archive and the report
    section (title, text, DataFrames, captioned figures); the real part is skipped here."""
    from PIL import Image

    from skycast.report import ReportFigure
    from skycast.tasks.height_report import demo_heights, height_report_section

    res = demo_heights(twin_archive["root"] / "twin.zarr", None, n_times=2,
                       twin_pair=str(twin_archive["pair_path"]))
    rows = res.summary["twin"]
    assert len(rows) == 2
    assert rows[0]["height_p50_m"] == pytest.approx(twin_archive["height_m"], rel=0.03)
    assert "skipped" in res.summary["wahrsis"]
    sec = height_report_section(res)
    assert sec["title"] and "Twin" in sec["text"] and "skipped" in sec["text"]
    fig = sec["figures"]["stereo_twin"]
    assert isinstance(fig, ReportFigure) and fig.width_px > 0
    assert "height of every matched point above the reference camera [m]" in fig.caption
    assert "red lines the twin's true layer bases (evaluation only)" in fig.caption
    (tmp_path / "f.png").write_bytes(fig.png)
    with Image.open(tmp_path / "f.png") as im:
        assert im.size == (fig.width_px, fig.height_px)
    df = sec["tables"]["twin pair usi1/usi2"]
    assert len(df) == 2 and "P50 [m]" in df
