"""The demo's report.html on a small real archive, checked as a browser renders it.

The archive holds what the demo ingests, cut small: the WAHRSIS stereo pair (both cameras, one
HDR bracket each, decimated 8x; Savoy et al., BSD-3-Clause), the HOPE-Melpitz network (50
pyranometers at 1 Hz) and the sample PV plant (221 combiner boxes, whose NaN values are
quarantined). Headless Chromium opens the written page and reports what it laid out.
"""

from __future__ import annotations

import io
import json
import re
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import report_browser  # tests/report_browser.py
from PIL import Image

from skycast.storage.archive import Archive
from skycast.storage.configs import load_config
from skycast.tasks.demo_report import build_demo_report, write_demo_report
from skycast.tasks.ingest import ingest_capture, ingest_sensor_file, plan_images, record_results

pytestmark = pytest.mark.data

REDUCE = 8
SECTIONS = ["At a glance", "Stages", "Calibration: evaluation against truth (the twin's true cameras)", "Archive", "Quarantine",
            "Camera previews", "Station time series"]
# A calibration stage's result as skycast.tasks.report.calibration_vs_truth returns it (input
# of the rendering test: the twin and its calibration are too slow for the default suite; the
# slow demo test renders real ones).
CALIBRATION = {
    "calibration_id": "twin-ucsd/usi1/2014-05-12T00:00:00Z", "fit_rmse_px": 0.11592,
    "n_points": 72, "n_off_track": 0, "true_rmse_px": 0.068569, "true_max_px": 0.17318,
    "fitted": {"x0_px": 159.5684, "y0_px": 159.6863, "alpha_x_px": 110.7888,
               "rotation_deg": 1.98676, "tilt_deg": 0.49277},
    "truth": {"x0_px": 159.5, "y0_px": 159.5, "alpha_x_px": 110.8743, "rotation_deg": 2.0,
              "tilt_deg": 0.6},
    "model_stage": 2, "seconds": 6.9}


@pytest.fixture(scope="module")
def small_demo(shared_data, configs_dir, tmp_path_factory):
    """(archive URL, stages) of a small demo-like run."""
    url = str(tmp_path_factory.mktemp("demo") / "demo.zarr")
    stages: dict[str, dict] = {}
    site = load_config(configs_dir / "sites" / "wahrsis-ntu.yaml", "site")
    for name in ("wahrsis3", "wahrsis4"):
        t0 = time.perf_counter()
        inst = load_config(configs_dir / "instruments" / f"{name}.yaml", "instrument")
        plan = plan_images(url, site, inst, str(shared_data / "wahrsis-stereo" / name),
                           reduce=REDUCE)
        fork = plan.fork()  # one run (transaction) per instrument, as the CLI does it
        res = [ingest_capture(url, site.id, inst.model_dump_json(), c, fork=fork,
                              reduce=REDUCE) for c in plan.captures]
        record_results(plan, res, skip_bad=False)
        stages[f"images/{name}"] = {"written": sum(r["status"] == "written" for r in res),
                                    "seconds": round(time.perf_counter() - t0, 1)}
    stages["calibrate/usi1"] = CALIBRATION
    stages["calibrate/tsi1"] = {"skipped": "the shadowband always covers the sun"}
    for site_id, net, rel in (("melpitz", "hope-melpitz", "hope-melpitz/hope_melpitz_1s.h5"),
                              ("pv-plant-1", "pv-plant", "pv-plant/sample_plant_1.h5")):
        t0 = time.perf_counter()
        cfg = load_config(configs_dir / "sensors" / f"{net}.yaml", "sensors")
        res = ingest_sensor_file(url, site_id, net, str(shared_data / "irradiance" / rel),
                                 format=net, skip_bad=True, network_json=cfg.model_dump_json())
        stages[f"sensors/{site_id}/{net}"] = {"stations": res["n_station"],
                                             "times": res["n_time"],
                                             "seconds": round(time.perf_counter() - t0, 1)}
    return url, stages


class _Page(HTMLParser):
    """Tags of a page: img attributes, table count, external references."""

    def __init__(self) -> None:
        super().__init__()
        self.imgs: list[dict] = []
        self.tables = 0
        self.refs: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a)
        if tag == "table":
            self.tables += 1
        if tag in ("script", "link", "iframe") or (tag != "a" and "href" in a):
            self.refs.append(f"<{tag}>")
        src = a.get("src") or ""
        if src and not src.startswith("data:"):
            self.refs.append(src)


def test_demo_report_files_and_structure(small_demo, tmp_path):
    url, stages = small_demo
    files = write_demo_report(url, str(tmp_path), stages, 42.0)
    page = Path(files["html"]).read_text(encoding="utf-8")
    parsed = _Page()
    parsed.feed(page)
    assert parsed.refs == []  # nothing outside the page: opens offline
    names = sorted(Path(f).name for f in files["figures"])
    assert names == ["preview_wahrsis-ntu_wahrsis3.png", "preview_wahrsis-ntu_wahrsis4.png",
                     "series_melpitz_hope-melpitz.png", "series_pv-plant-1_pv-plant.png"]
    # stages and their results, 2 calibration, archive, quarantine (no forecast: no headline table)
    assert len(parsed.imgs) == 4 and parsed.tables == 6
    md = Path(files["markdown"]).read_text()
    assert sorted(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)) == names
    for sec in SECTIONS:
        assert f"## {sec}" in md
    assert "| images/wahrsis3 | done |" in md
    # readable numbers, not a JSON dump of the stage results
    assert '"fit_rmse_px"' not in page and "{" not in md.split("## Stages")[1]


def test_demo_report_without_twin_says_so(small_demo):
    url, stages = small_demo
    rep = build_demo_report(url, {k: v for k, v in stages.items()
                                  if not k.startswith("calibrate/")}, 1.0)
    sec = {s.title: s for s in rep.sections}["Calibration: evaluation against truth (the twin's true cameras)"]
    assert "--no-twin" in sec.text and not sec.tables


@pytest.mark.skipif(report_browser.chromium() is None, reason=(
    "CHROMIUM NOT INSTALLED: the demo report was not checked in a browser (apt-get install -y "
    "chromium; .ci/run installs it)"))
def test_demo_report_renders_in_chromium(small_demo, tmp_path, capsys):
    """Tables and images as Chromium lays them out; a screenshot for the reader."""
    url, stages = small_demo
    files = write_demo_report(url, str(tmp_path), stages, 42.0)
    got = report_browser.rendered(files["html"])
    assert got["title"] == "skycast demo report"
    assert got["sections"] == SECTIONS
    assert got["resources"] == []  # the browser fetched nothing
    pngs = {Path(f).name: f for f in files["figures"]}
    assert sorted(i["name"] for i in got["images"]) == sorted(pngs)
    for img in got["images"]:
        with Image.open(pngs[img["name"]]) as im:
            size = im.size
        assert img["png_data_uri"] and img["complete"], img
        assert (img["natural_w"], img["natural_h"]) == size and min(size) > 0, img
        assert img["shown_w"] > 0 and img["shown_h"] > 0, img
    tables = {(t["section"], t["caption"][:8]): t for t in got["tables"]}
    assert all(t["shown_h"] > 0 and t["shown_w"] > 0 for t in got["tables"])
    st = tables[("stages", "Every st")]
    assert st["headers"] == ["stage", "status", "time [s]", "note"]
    assert st["body_rows"] == len(stages)
    assert st["first_row"][:3] == ["images/wahrsis3", "done", f"{stages['images/wahrsis3']['seconds']:.1f}"]
    acc = tables[("calibration-evaluation-against-truth-the-twin-s-true-cameras", "Accuracy")]
    assert acc["first_row"][:6] == ["usi1", "72", "0", "0.116", "0.069", "0.173"]
    assert acc["headers"][3:5] == ["fit RMSE [px]", "true RMSE to 75 deg zenith [px]"]
    par = tables[("calibration-evaluation-against-truth-the-twin-s-true-cameras", "Fitted a")]
    assert par["first_row"] == ["usi1", "principal point x0", "px", "159.568", "159.500",
                                "+0.068"]
    arc = tables[("archive", "")]
    assert arc["body_rows"] == len(Archive(url, "r").summary())
    q = tables[("quarantine", "")]
    assert q["body_rows"] >= 1 and q["first_row"][:2] == ["pv-plant-1", "sensors"]
    assert "NaN value" in q["first_row"][3]
    shot = report_browser.screenshot(files["html"],
                                     report_browser.artifact_path(tmp_path, "small_demo_report.png"),
                                     height_px=min(int(got["page_h"]), 6000))
    with Image.open(io.BytesIO(shot.read_bytes())) as im:
        assert im.size[0] == 1280 and im.size[1] > 1000
    with capsys.disabled():
        print(f"\nscreenshot of the demo report: {shot}\nrendered: "
              f"{json.dumps({'images': len(got['images']), 'tables': len(got['tables'])})}")


# a forecast evaluation as skycast.tasks.forecast_report.forecast_summary returns it: skill
# positive at every horizon, correlation negative at 10 and 15 min (the case the headline must
# say in words)
FORECAST = {"site": "twin-ucsd", "instrument": "usi1", "targets": ["plant", "p01"],
            "horizons": [{"horizon_s": h, "n": 170, "rmse": r, "reference_rmse": rr,
                          "skill": 1 - r / rr, "pearson": p, "reference_pearson": pp}
                         for h, r, rr, p, pp in ((60, 0.10, 0.12, 0.61, 0.80),
                                                 (300, 0.14, 0.18, 0.35, 0.22),
                                                 (600, 0.16, 0.186, -0.10, 0.05),
                                                 (900, 0.17, 0.193, -0.10, -0.02))]}


def _motion_content(n=180):
    t = pd.date_range("2014-05-13T18:00Z", periods=n, freq="30s")
    df = pd.DataFrame({"u": np.sin(np.arange(n) / 9), "v": np.cos(np.arange(n) / 9),
                       "raw_speed_err_pct": np.linspace(-5, 5, n)}, index=t)
    return {"title": "Cloud motion (seed section 4.3)", "text": "Motion.",
            "tables": {"motion per time": df, "truth": df.iloc[:2]}, "figures": {}}


def test_headline_says_what_ran_and_the_correlation_in_words(small_demo, tmp_path):
    url, stages = small_demo
    rep = build_demo_report(url, {**stages, "twin": {"seconds": 1.0}}, 5.0,
                            sections={"headline/forecast": FORECAST})
    head = rep.sections[0]
    assert head.title == "At a glance"
    real = head.text.split("Real recorded data found and ingested: ")[1].split("\n")[0]
    assert "wahrsis-ntu/wahrsis3 (1 images)" in real and "melpitz/hope-melpitz (3601 times)" in real
    assert "A synthetic twin day: nothing stored" in head.text  # every row here is real data
    assert ("At 10 and 15 min the forecast's correlation with the measurement is -0.10 and "
            "-0.10, not positive") in head.text
    assert "At 1 min the forecast correlates less with the measurement than persistence" \
        in head.text
    (tab,) = head.tables
    assert [c[0] for c in tab.cells()[2]] == ["10", "170", "0.160", "0.186", "+0.14", "-0.10",
                                              "+0.05"]
    assert tab.headers[:3] == ["horizon [min]", "forecasts", "RMSE [kt]"]


def test_no_real_data_is_said_plainly(small_demo):
    url, stages = small_demo
    twin_only = {k: v for k, v in stages.items() if not k.startswith(("images/", "sensors/"))}
    rep = build_demo_report(url, twin_only, 1.0)
    assert "no real recorded data was found" in rep.intro
    assert "the real recorded data" not in rep.intro
    assert "No real recorded data was found" in rep.sections[0].text
    assert "Forecast: None in this run" in rep.sections[0].text
    secs = {s.title: s for s in rep.sections}
    for title, what in (("Camera previews", "images"), ("Station time series", "sensor files")):
        assert f"No real recorded {what} were found" in secs[title].text
        assert all("synthetic twin" in f.caption for f in secs[title].figures)
    with_real = {s.title: s for s in build_demo_report(url, stages, 1.0).sections}
    assert "No real recorded" not in with_real["Camera previews"].text
    assert all("(real recorded data)" in f.caption
               for f in with_real["Station time series"].figures)


def test_stage_results_are_a_table_of_short_cells(small_demo):
    url, stages = small_demo
    height = {"twin": {"usi1-usi2": {"median_m": 2012.5, "n": 40, "truth_m": 2000.0,
                                     "per_image": list(range(40))}},
              "wahrsis": {"skipped": "no real data folder"}, "seconds": 12.0}
    rep = build_demo_report(url, {**stages, "height": height}, 1.0)
    sec = {s.title: s for s in rep.sections}["Stages"]
    status, results = sec.tables
    cells = [c[0] for row in results.cells() for c in row]
    assert max(len(c) for c in cells) < 80  # no 600-character row
    rows = [(r["stage"], r["quantity"]) for r in results.rows]
    assert ("height", "twin / usi1-usi2 / median m") in rows
    assert ("height", "wahrsis / skipped") in rows
    assert {"stage": "height", "quantity": "twin / usi1-usi2 / per image",
            "value": "40 values"} in results.rows


def test_long_tables_become_figures_with_the_csv_linked(small_demo, tmp_path):
    url, stages = small_demo
    files = write_demo_report(url, str(tmp_path), stages, 1.0,
                              sections={"motion": _motion_content()})
    page = Path(files["html"]).read_text(encoding="utf-8")
    csv = tmp_path / "cloud-motion-seed-section-4-3_motion-per-time.csv"
    assert str(csv) in files["data_files"]
    back = pd.read_csv(csv, index_col=0)
    assert len(back) == 180 and list(back.columns) == ["u", "v", "raw_speed_err_pct"]
    assert f'href="{csv.name}"' in page  # linked from the section's text
    assert "motion per time: 180 rows from 18:00 to 19:29 UTC" in page  # the figure's caption
    assert "raw_speed_err_pct [%]" in page
    # the two-row table stays a table; the 180-row one is not one
    parsed = _Page()
    parsed.feed(page)
    assert page.count("<tbody>") == parsed.tables


def test_default_detector_note_reads_the_registry(small_demo):
    from skycast.detect.interface import DEFAULT_METHOD

    url, stages = small_demo
    rep = build_demo_report(url, stages, 1.0, sections={"detect": {
        "title": "Cloud detection", "text": "x", "tables": {}, "figures": {}}})
    sec = {s.title: s for s in rep.sections}["Cloud detection"]
    (note,) = [n for n in sec.notes if "default detector" in n]
    assert f"The default detector is `{DEFAULT_METHOD}`" in note and "docs/DETECT.md" in note
    if DEFAULT_METHOD == "hyta":  # docs/DETECT.md, 'Why hyta is the default'
        assert "needs no calibration" in note and "real labelled sky patches" in note


def test_time_axis_reads_hour_minute():
    from matplotlib.figure import Figure

    from skycast.report.figures import utc_time_axis

    fig = Figure()
    ax = fig.subplots()
    t = pd.date_range("2014-05-13T18:00Z", periods=90, freq="60s").tz_localize(None).values
    ax.plot(t, np.arange(90))
    utc_time_axis(ax, t)
    fig.canvas.draw()
    ticks = [x.get_text() for x in ax.get_xticklabels() if x.get_text()]
    assert ticks and all(re.fullmatch(r"\d\d:\d\d", x) for x in ticks), ticks
    assert ax.get_xlabel() == "time (UTC, hour:minute) on 2014-05-13"


@pytest.mark.skipif(report_browser.chromium() is None, reason=(
    "CHROMIUM NOT INSTALLED: the report's headline and long-table figures were not checked in "
    "a browser (apt-get install -y chromium; .ci/run installs it)"))
def test_story_renders_in_chromium(small_demo, tmp_path):
    """The headline table first, a long table as a captioned figure with its CSV linked, the
    detector note: as Chromium lays them out."""
    url, stages = small_demo
    files = write_demo_report(url, str(tmp_path), {**stages, "twin": {"seconds": 1.0}}, 5.0,
                              sections={"headline/forecast": FORECAST,
                                        "motion": _motion_content()})
    got = report_browser.rendered(files["html"])
    assert got["sections"][:2] == ["At a glance", "Stages"]
    assert got["resources"] == []
    head = [t for t in got["tables"] if t["section"] == "at-a-glance"]
    assert len(head) == 1 and head[0]["shown_w"] > 0 and head[0]["body_rows"] == 4
    assert head[0]["headers"][:5] == ["horizon [min]", "forecasts", "RMSE [kt]",
                                      "RMSE persistence [kt]", "skill"]
    assert head[0]["first_row"][:2] == ["1", "170"]
    motion = "cloud-motion-seed-section-4-3"
    caps = [c["text"] for c in got["captions"] if c["section"] == motion]
    assert any(c.startswith("motion per time: 180 rows from 18:00 to 19:29 UTC") for c in caps)
    links = [a for a in got["links"] if a["section"] == motion]
    assert [a["href"] for a in links] == [f"{motion}_motion-per-time.csv"]
    assert (tmp_path / links[0]["href"]).is_file()
    # the 180-row table is not laid out as a table; the 2-row one is
    assert [t["body_rows"] for t in got["tables"] if t["section"] == motion] == [2]
