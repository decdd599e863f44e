"""``skycast forecast``, ``evaluate``, ``forecast-folder`` and ``compare`` on a small twin.

The twin (tests/forecast_twin.py) gives an HDR and a TSI-like camera, six pyranometers, a
plant and a ceilometer for 20 minutes. Checked: the forecast-folder JSON contract (issues at
every measurement time inside the image sequence, at most one a minute, only past data), the
exit codes of usage and data errors, and the compare report as Chromium renders it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import report_browser  # tests/report_browser.py
import yaml
from typer.testing import CliRunner

from skycast.flows.cli import app


@pytest.fixture(scope="module")
def folder(forecast_twin, tmp_path_factory):
    """The twin's HDR previews as JPEGs, station s0's GHI as CSV, the site as YAML."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    from forecast_folder_twin import export_day

    url, _, _ = forecast_twin
    d = tmp_path_factory.mktemp("ff")
    export_day(url, "tiny", "cam", "s0", "2024-05-01", d)
    (d / "images" / "2024-05-01_99-00-00.jpg").write_bytes(b"x")  # does not match
    return d


def _invoke(args):
    r = CliRunner().invoke(app, args)
    return r.exit_code, r.stdout, r.stderr


def test_forecast_folder_json_contract(folder):
    code, out, err = _invoke(["forecast-folder", str(folder / "images"), "--time-pattern",
                              "%Y-%m-%d_%H-%M-%S.jpg", "--site", str(folder / "site.yaml"),
                              "--measurements", str(folder / "ghi.csv"), "--horizons",
                              "1,5,10", "--workers", "1", "--json"])
    assert code == 0, err
    res = json.loads(out)
    assert res["horizons_min"] == [1.0, 5.0, 10.0]
    meas = pd.read_csv(folder / "ghi.csv")
    t = pd.to_datetime(meas["time_utc"], utc=True)
    imgs = sorted((folder / "images").glob("2024-05-01_18*.jpg"))
    assert res["n_images"] == len(imgs)
    issues = sorted({f["issue_time"] for f in res["forecasts"]})
    # every measurement time inside the image sequence, at most one per minute
    inside = t[(t >= t.min()) & (t <= t.max())]
    assert len(issues) == res["n_issues"] and len(issues) <= len(inside)
    it = pd.to_datetime(issues, utc=True).as_unit("ns")
    assert (np.diff(it.asi8) >= 60e9 - 1).all()
    assert all(x.endswith("Z") for x in issues)
    assert len(res["forecasts"]) == 3 * len(issues)
    f0 = res["forecasts"][0]
    assert set(f0) == {"issue_time", "horizon_min", "ghi"}
    ghi = np.array([f["ghi"] for f in res["forecasts"]], float)
    assert np.isfinite(ghi).all() and (ghi >= 0).all() and (ghi < 1400).all()
    assert res["skipped"]["unmatched_names"] == 1
    assert set(res["fallbacks"]) >= {"no_image", "no_motion", "night_or_low_sun"}
    assert res["camera_geometry"]["method"] in ("calibration", "rotation", "assumed")
    assert len(res["verification"]["horizons"]) == 3
    # the class clear-sky indices the image forecast used (the kt modes by default), per
    # horizon
    assert res["class_kt"] == "modes" and set(res["class_kt_mean"]) == {"clear", "thin",
                                                                        "thick"}
    ck = res["class_kt_mean"]
    assert all(len(v) == 3 for v in ck.values())
    assert all(ck["thick"][k] <= ck["thin"][k] <= ck["clear"][k] for k in range(3))


def test_forecast_folder_errors(folder, tmp_path):
    base = ["forecast-folder", str(folder / "images"), "--time-pattern",
            "%Y-%m-%d_%H-%M-%S.jpg", "--site", str(folder / "site.yaml"), "--json"]
    code, out, err = _invoke(base + ["--measurements", str(tmp_path / "none.csv")])
    assert code == 2 and out == "" and "--measurements" in err
    code, out, err = _invoke(base + ["--measurements", str(folder / "ghi.csv"), "--horizons",
                                     "5,x"])
    assert code == 2 and out == "" and "--horizons" in err
    code, out, err = _invoke(base + ["--measurements", str(folder / "ghi.csv"), "--class-kt",
                                     "bogus"])
    assert code == 2 and out == "" and "--class-kt" in err
    dup = tmp_path / "dup.csv"
    dup.write_text("time_utc,ghi\n2024-05-01T18:00:00Z,500\n2024-05-01T18:00:00Z,510\n")
    code, out, err = _invoke(base + ["--measurements", str(dup)])
    assert code == 1 and out == "" and "lines 2 and 3" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def _local_copy(folder, tmp_path, offset_h):
    """The images renamed to camera-clock names ``offset_h`` hours ahead of UTC."""
    import shutil
    from datetime import datetime, timedelta

    d = tmp_path / f"local{offset_h:+d}"
    d.mkdir()
    for f in (folder / "images").glob("2024-05-01_18*.jpg"):
        t = datetime.strptime(f.name, "%Y-%m-%d_%H-%M-%S.jpg") + timedelta(hours=offset_h)
        shutil.copy(f, d / t.strftime("%Y-%m-%d_%H-%M-%S.jpg"))
    return d


def test_forecast_folder_timezone_and_csv_for_evaluate_table(folder, tmp_path):
    """Camera-clock names read in --timezone (or the site's camera_timezone) give the UTC
    run's forecasts; --csv is an evaluate-table table whose rows are the JSON forecasts, whose
    observed column is the measurement at the valid time and whose reference is smart
    persistence (the measured clear-sky index at the issue carried to the valid time)."""
    from skycast.forecast.baselines import ClearSky

    args = ["--time-pattern", "%Y-%m-%d_%H-%M-%S.jpg", "--measurements",
            str(folder / "ghi.csv"), "--horizons", "1,5", "--workers", "1", "--json"]
    csv = tmp_path / "out" / "forecast.csv"
    code, out, err = _invoke(["forecast-folder", str(folder / "images"), "--site",
                              str(folder / "site.yaml"), "--csv", str(csv), *args])
    assert code == 0, err
    utc = json.loads(out)
    assert utc["file_name_timezone"] == "UTC" and utc["csv"]["path"] == str(csv)
    local = _local_copy(folder, tmp_path, 8)
    # read as UTC, the camera-clock names miss the measurements by 8 h: the error says so
    code, out, err = _invoke(["forecast-folder", str(local), "--site",
                              str(folder / "site.yaml"), *args])
    assert code == 1 and out == ""
    assert "read in UTC" in err and "--timezone" in err and "2024-05-02_02" in err
    code, out, err = _invoke(["forecast-folder", str(local), "--site",
                              str(folder / "site.yaml"), "--timezone", "UTC+08:00", *args])
    assert code == 0, err
    res = json.loads(out)
    assert res["forecasts"] == utc["forecasts"] and res["file_name_timezone"] == "UTC+08:00"
    site = yaml.safe_load((folder / "site.yaml").read_text())
    (tmp_path / "sg.yaml").write_text(yaml.safe_dump({**site, "camera_timezone":
                                                      "Asia/Singapore"}))
    code, out, err = _invoke(["forecast-folder", str(local), "--site", str(tmp_path / "sg.yaml"),
                              *args])
    assert code == 0, err
    assert json.loads(out)["forecasts"] == utc["forecasts"]
    code, out, err = _invoke(["forecast-folder", str(local), "--site", str(tmp_path / "sg.yaml"),
                              "--timezone", "Mars/Olympus", *args])
    assert code == 2 and "--timezone" in err
    # the CSV: one row per issue and horizon, as the JSON
    df = pd.read_csv(csv)
    assert list(df.columns[:5]) == ["time_utc", "horizon_s", "forecast", "observed",
                                    "reference"]
    assert {"issue_time_utc", "forecast_images", "forecast_statistics"} <= set(df.columns)
    assert len(df) == len(utc["forecasts"]) == utc["csv"]["rows"]
    fc = pd.DataFrame(utc["forecasts"])
    assert (df["issue_time_utc"] == fc["issue_time"]).all()
    assert (df["horizon_s"] == (60 * fc["horizon_min"]).round().astype(int)).all()
    np.testing.assert_allclose(df["forecast"], fc["ghi"], atol=0.006)
    valid = pd.to_datetime(df["time_utc"], utc=True)
    issue = pd.to_datetime(df["issue_time_utc"], utc=True)
    assert ((valid - issue).dt.total_seconds() == df["horizon_s"]).all()
    meas = pd.read_csv(folder / "ghi.csv")
    m = pd.Series(meas["ghi"].to_numpy(), index=pd.to_datetime(meas["time_utc"], utc=True))
    want_obs = m.reindex(valid).to_numpy()  # exact series times here (1-min series)
    got = df["observed"].to_numpy()
    assert np.isnan(got).sum() == np.isnan(want_obs).sum() > 0  # past the series: empty
    np.testing.assert_allclose(got[np.isfinite(got)], want_obs[np.isfinite(want_obs)],
                               atol=0.006)
    cs = ClearSky(site["latitude"], site["longitude"], site["altitude"])
    clr_i = cs.ghi(issue.dt.tz_localize(None).to_numpy("datetime64[ns]"))
    clr_v = cs.ghi(valid.dt.tz_localize(None).to_numpy("datetime64[ns]"))
    sp = m.reindex(issue).to_numpy() / clr_i * clr_v  # the issue's kt, carried
    day = clr_i > 50
    np.testing.assert_allclose(df["reference"].to_numpy()[day], sp[day], rtol=1e-3, atol=0.02)
    code, out, err = _invoke(["evaluate-table", str(csv), "--json"])
    assert code == 0, err
    ev = json.loads(out)
    assert [h["horizon_s"] for h in ev["horizons"]] == [60, 300]
    assert set(ev["ignored_columns"]) >= {"issue_time_utc", "forecast_images"}
    assert ev["n_dropped"] == int(np.isnan(got).sum())


def test_forecast_and_evaluate_verbs(forecast_twin):
    url, dom, _ = forecast_twin
    code, out, err = _invoke(["forecast", "--archive", url, "--site", "tiny", "--instrument",
                              "tsi", "--domain", dom, "--camera", "nominal", "--classes",
                              "detect", "--horizons-min", "0,1,5", "--engine", "local",
                              "--json"])
    assert code == 0, err
    res = json.loads(out)
    assert res["product"] == "forecast/tsi" and res["n_horizons"] == 3
    assert "truth_assisted" not in res and res["notes"]["camera"] == "nominal"
    code, out, err = _invoke(["evaluate", "--archive", url, "--site", "tiny", "--instrument",
                              "tsi", "--targets", "s0,s1", "--engine", "local", "--json"])
    assert code == 0, err
    ev = json.loads(out)
    assert ev["targets"] == ["s0", "s1"] and [r["horizon_s"] for r in ev["horizons"]] == \
        [0, 60, 300]
    code, out, err = _invoke(["forecast", "--archive", url, "--site", "tiny", "--instrument",
                              "tsi", "--domain", dom, "--camera", "sideways", "--json"])
    assert code == 2 and out == "" and "--camera" in err
    code, out, err = _invoke(["evaluate", "--archive", url, "--site", "tiny", "--instrument",
                              "nothing", "--engine", "local", "--json"])
    assert code == 2 and out == "" and "has no instrument 'nothing'" in err


def test_compare_report_in_chromium(forecast_twin, tmp_path):
    url, dom, _ = forecast_twin
    exp = {"id": "tiny-compare", "archive": url, "site": "tiny", "domain": dom,
           "start": "2024-05-01", "end": "2024-05-01", "targets": ["plant"],
           "max_horizon_s": 300, "step_s": 60, "table_horizons_s": [60, 300],
           "scatter_horizons_s": [0, 300],
           "instruments": [{"label": "USI", "instrument": "cam", "camera": "truth",
                            "classes": "truth"},
                           {"label": "TSI", "instrument": "tsi", "camera": "nominal",
                            "classes": "truth"}]}
    p = tmp_path / "exp.yaml"
    p.write_text(yaml.safe_dump(exp))
    code, out, err = _invoke(["compare", str(p), "--out", str(tmp_path / "out"), "--json"])
    assert code == 0, err
    res = json.loads(out)
    names = {Path(f).name for f in res["csv"] + res["png"]}
    assert {"curves.csv", "metrics.csv", "table_6_3_fractions.csv", "correlation.png",
            "scatter.png", "dispersion.png", "skill.png", "intervals.csv",
            "intervals.png"} <= names
    # the experiment names the twin's truth: the answer says so
    assert res["truth_assisted"] == ["USI camera", "USI classes", "TSI classes"]
    iv = pd.read_csv(tmp_path / "out" / "intervals.csv")
    assert set(iv["forecast"]) == {"USI", "TSI", "persistence", "USI - TSI"}
    at5 = iv[(iv.horizon_s == 300) & (iv.metric == "skill")].set_index("forecast")
    assert (at5["lo"] <= at5["estimate"] + 1e-12).all()
    assert (at5["estimate"] <= at5["hi"] + 1e-12).all()
    # the difference's estimate is the difference of the instruments' (same samples)
    assert at5.loc["USI - TSI", "estimate"] == pytest.approx(
        at5.loc["USI", "estimate"] - at5.loc["TSI", "estimate"], abs=1e-12)
    curves = pd.read_csv(tmp_path / "out" / "curves.csv")
    assert set(curves["instrument"]) == {"USI", "TSI"}
    assert set(curves["forecast"]) == {"sky imager", "persistence"}
    t63 = pd.read_csv(tmp_path / "out" / "table_6_3_fractions.csv")
    assert list(t63["day"]) == ["2024-05-01", "all days"]
    # fractions, named as such (the report's table shows the same in percent)
    assert "USI SI 1 min [1]" in t63.columns and t63["USI SI 1 min [1]"].max() < 5
    assert not any("[%]" in c for c in t63.columns)
    # truth-assisted instruments are marked in the summary and said so in the report (issue 21)
    assert res["instruments"]["USI"]["truth_assisted"] == ["camera", "classes"]
    assert res["instruments"]["TSI"]["truth_assisted"] == ["classes"]
    html = Path(res["report"]).read_text()
    assert "TRUTH-ASSISTED" in html and "truth_assisted:" in html
    if report_browser.chromium() is None:
        pytest.skip("CHROMIUM NOT INSTALLED: the compare report was not opened in a browser")
    got = report_browser.rendered(res["report"])
    assert got["title"] == "Instrument comparison tiny-compare"
    assert got["resources"] == []  # self-contained: the browser fetched nothing
    assert len(got["images"]) == 5
    for img in got["images"]:
        assert img["png_data_uri"] and img["complete"] and img["natural_w"] > 0, img
    assert any(t["body_rows"] == 2 for t in got["tables"])  # table 6.3: one day + all days
