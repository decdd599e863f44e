"""The forecast and verify stages through the nightly run, end to end (seed chapter 6).

A tiny twin site-day too short for a sun-track calibration: the stages map the images with the
twin's true camera (the nightly run's fallback on a twin archive without a calibration, the same
as the motion stage's), forecast every image for a point target at the twin's station, and
verify the forecasts against the station's record against persistence.
"""

from __future__ import annotations

import math

import yaml

from skycast.flows.nightly import run_nightly_local
from skycast.storage import nightly_state as state
from skycast.storage.archive import Archive
from skycast.tasks.forecast_inputs import open_product
from tests.flows.nightly_helpers import DAY, SITE, TINY


def _config(tmp_path, stages):
    scene = dict(TINY, hours=0.5)  # 31 images at 60 s: a 15-min horizon verifies at 15 issues
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(scene))
    domain = {"id": "tiny-domain", "site": SITE, "kind": "grid",
              "origin_enu_m": [-1000.0, -1000.0], "spacing_m": 25.0, "shape": [80, 80],
              "altitude_m": 0.0, "points": [{"id": "s1", "position_enu_m": [0.0, 0.0, 0.0]}]}
    (tmp_path / "domain.yaml").write_text(yaml.safe_dump(domain))
    cfg = {"sites": [{"id": SITE, "sources": [{"kind": "twin",
                                               "scene": str(tmp_path / "tiny.yaml")}],
                      "options": {"forecast": {"domain": str(tmp_path / "domain.yaml")}}}],
           "stages": stages}
    p = tmp_path / "nightly.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return str(p)


def test_forecast_and_verify_stages_through_the_nightly_run(tmp_path, caplog):
    import logging

    caplog.set_level(logging.WARNING, logger="skycast")
    stages = ["ingest", "calibrate", "detect", "motion", "forecast", "verify", "report"]
    cfg = _config(tmp_path, stages)
    url = str(tmp_path / "a.zarr")
    out = run_nightly_local(url, cfg, DAY, DAY)
    st = out["site_days"][0]["stages"]
    assert all(st[s] == "done" for s in stages), st
    arc = Archive(url, "r")
    res = state.read_state(arc, SITE, DAY)["checkpoints"]
    fc = res["forecast"]["result"]["u1"]
    assert fc["n_issues"] == 31, fc
    cube = open_product(arc, SITE, "forecast/u1")
    assert cube is not None and "s1" in [str(t) for t in cube["target"].values]
    assert cube.sizes["issue_time"] == 31 and float(cube["horizon_s"].max()) == 900.0
    # clear-sky index in (0, 1.5] and shadow fractions in [0, 1] wherever a value exists
    kt = cube["kt"].values
    assert ((kt[~(kt != kt)] > 0) & (kt[~(kt != kt)] <= 1.5)).all()
    ver = res["verify"]["result"]["u1"]
    assert ver["n_issue_times"] >= 15, ver
    skills = ver["skill_rmse"]
    assert set(skills) == {"300", "600", "900"}
    assert all(v is None or (math.isfinite(v) and v <= 1.0) for v in skills.values()), skills
    assert "forecast skipped" not in caplog.text and "verify skipped" not in caplog.text

    # a rerun resumes both stages and leaves the products bit for bit
    ref = state.content_digest(Archive(url, "r"), SITE)
    again = run_nightly_local(url, cfg, DAY, DAY)
    assert set(again["site_days"][0]["stages"].values()) == {"resumed"}
    assert state.content_digest(Archive(url, "r"), SITE) == ref


def test_threads_give_the_products_of_one_thread(tmp_path):
    """``threads: 2`` runs a stage's instruments at once; the products are those of a run on
    one thread, bit for bit."""
    scene = dict(TINY, cameras=[{"id": "u1", "kind": "usi", "image_size": [64, 64]},
                                {"id": "u2", "kind": "usi", "image_size": [64, 64],
                                 "position_enu_m": [300.0, 0.0, 0.0]}])
    (tmp_path / "two.yaml").write_text(yaml.safe_dump(scene))
    digests = []
    for threads in (1, 2):
        cfg = {"sites": [{"id": SITE, "sources": [{"kind": "twin",
                                                   "scene": str(tmp_path / "two.yaml")}]}],
               "stages": ["ingest", "calibrate", "detect", "motion", "report"],
               "threads": threads}
        p = tmp_path / f"n{threads}.yaml"
        p.write_text(yaml.safe_dump(cfg))
        url = str(tmp_path / f"t{threads}.zarr")
        out = run_nightly_local(url, str(p), DAY, DAY)
        st = out["site_days"][0]["stages"]
        assert all(v == "done" for v in st.values()), st
        res = state.read_state(Archive(url, "r"), SITE, DAY)["checkpoints"]
        assert set(res["motion"]["result"]) == {"u1", "u2"}
        digests.append(state.content_digest(Archive(url, "r"), SITE))
    assert any("motion/u2" in k for k in digests[0])
    assert digests[0] == digests[1]
