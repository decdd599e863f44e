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

import pytest
import report_browser  # tests/report_browser.py
from PIL import Image

from skycast.storage.archive import Archive
from skycast.storage.configs import load_config
from skycast.tasks.demo_report import build_demo_report, write_demo_report
from skycast.tasks.ingest import ingest_capture, ingest_sensor_file, plan_images, record_results

pytestmark = pytest.mark.data

REDUCE = 8
SECTIONS = ["Stages", "Calibration: evaluation against truth (the twin's true cameras)", "Archive", "Quarantine",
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
    assert len(parsed.imgs) == 4 and parsed.tables == 5  # stages, 2 calibration, archive, quarantine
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
    st = tables[("stages", "")]
    assert st["headers"] == ["stage", "status", "time [s]", "result"]
    assert st["body_rows"] == len(stages)
    assert st["first_row"][:3] == ["images/wahrsis3", "done", f"{stages['images/wahrsis3']['seconds']:.1f}"]
    acc = tables[("calibration-against-the-twin-s-true-cameras", "Accuracy")]
    assert acc["first_row"][:6] == ["usi1", "72", "0", "0.116", "0.069", "0.173"]
    assert acc["headers"][3:5] == ["fit RMSE [px]", "true RMSE to 75 deg zenith [px]"]
    par = tables[("calibration-against-the-twin-s-true-cameras", "Fitted a")]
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
