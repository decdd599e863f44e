"""A camera without images in the day is a gap of the detect stage, not a success (issue
"every verb" item 3: no silent gaps, per stage, camera and day)."""

from __future__ import annotations

import logging
from types import SimpleNamespace

import pandas as pd

import skycast.tasks.detect as detect_tasks
from skycast.flows.nightly_gaps import site_day_gaps
from skycast.tasks import nightly_image_stages as stages


def _ctx(monkeypatch, n_images: int):
    calls = []
    monkeypatch.setattr(detect_tasks, "plan_detect", lambda *a, **k: {
        "method": "rbr", "product": "cloud_class/cam", "blocks": [[0]] if n_images else [],
        "n": 1 if n_images else 0, "n_images": n_images, "shape": [8, 8]})
    monkeypatch.setattr(detect_tasks, "detect_slots",
                        lambda *a, **k: calls.append("slots") or {"written": 1})
    monkeypatch.setattr(detect_tasks, "finish_detect", lambda *a, **k: calls.append("finish")
                        or {"csl_version": -1, "calibration_id": None,
                            "product": "cloud_class/cam"})
    opt = SimpleNamespace(csl_refresh=False, method="rbr", block_size=20)
    ctx = SimpleNamespace(
        archive="unused", site=SimpleNamespace(id="syn", options=SimpleNamespace(detect=opt)),
        day="2024-06-02", start=pd.Timestamp("2024-06-02"), end=pd.Timestamp("2024-06-03"),
        start_iso="2024-06-02T00:00:00", cfg=SimpleNamespace(threads=1),
        log=logging.getLogger("test"), instruments=lambda: ["cam"])
    return ctx, calls


def test_a_day_without_images_is_a_detect_gap(monkeypatch):
    ctx, calls = _ctx(monkeypatch, n_images=0)
    res = stages.stage_detect(ctx)
    assert res["cam"]["status"] == "skipped"
    assert "no images" in res["cam"]["reason"]
    assert calls == []  # nothing written, nothing finished
    gaps = site_day_gaps([{"site": "syn", "day": "2024-06-02",
                           "stages": {"detect": {"status": "done", "result": res}}}])
    assert len(gaps) == 1 and gaps[0]["stage"] == "detect"
    assert "no images" in gaps[0]["reason"]


def test_a_day_already_detected_is_no_gap(monkeypatch):
    # a rerun: every image of the day detected before (n 0, n_images > 0) is done, not a gap
    ctx, calls = _ctx(monkeypatch, n_images=5)
    res = stages.stage_detect(ctx)
    assert "status" not in res["cam"] and res["cam"]["written"] == 1
    assert site_day_gaps([{"site": "syn", "day": "2024-06-02",
                           "stages": {"detect": {"status": "done", "result": res}}}]) == []
