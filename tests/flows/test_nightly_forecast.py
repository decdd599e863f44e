"""The forecast and verify stages through the nightly run, end to end (seed chapter 6).

A tiny twin site-day too short for a sun-track calibration: the stages map the images with the
twin's true camera (the nightly run's fallback on a twin archive without a calibration, the same
as the motion stage's), forecast every image for a point target at the twin's station, and
verify the forecasts against the station's record against persistence.
"""

from __future__ import annotations

import logging
import math

import pytest
import yaml

from skycast.flows.nightly import run_nightly_local
from skycast.storage import nightly_state as state
from skycast.storage.archive import Archive
from skycast.tasks.forecast_inputs import open_product
from tests.flows.nightly_helpers import DAY, SITE, TINY, stage_context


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


def test_threads_give_the_products_of_one_thread(tmp_path, caplog):
    """``threads: 2`` runs a stage's instruments at once, in worker processes (``parallel:
    processes``, the default) or on threads; the products are those of a run on one thread,
    bit for bit, and the workers' warnings reach the site-day's log."""
    scene = dict(TINY, cameras=[{"id": "u1", "kind": "usi", "image_size": [64, 64]},
                                {"id": "u2", "kind": "usi", "image_size": [64, 64],
                                 "position_enu_m": [300.0, 0.0, 0.0]}])
    (tmp_path / "two.yaml").write_text(yaml.safe_dump(scene))
    digests = []
    for threads, parallel in ((1, "threads"), (2, "processes")):
        cfg = {"sites": [{"id": SITE, "sources": [{"kind": "twin",
                                                   "scene": str(tmp_path / "two.yaml")}]}],
               "stages": ["ingest", "calibrate", "detect", "motion", "report"],
               "threads": threads, "parallel": parallel}
        p = tmp_path / f"n{threads}{parallel}.yaml"
        p.write_text(yaml.safe_dump(cfg))
        url = str(tmp_path / f"t{threads}{parallel}.zarr")
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            out = run_nightly_local(url, str(p), DAY, DAY)
        st = out["site_days"][0]["stages"]
        assert all(v == "done" for v in st.values()), st
        res = state.read_state(Archive(url, "r"), SITE, DAY)["checkpoints"]
        assert set(res["motion"]["result"]) == {"u1", "u2"}
        digests.append(state.content_digest(Archive(url, "r"), SITE))
        if parallel == "processes":  # the tiny day is too short to calibrate: each camera's
            # worker warns, and the warning is the site-day's
            assert "u1: calibration due" in caplog.text and "u2: calibration due" in caplog.text
    assert any("motion/u2" in k for k in digests[0])
    assert digests[0] == digests[1]


def _instruments_in_order(url: str, parallel: str) -> None:
    """Results by instrument, the first exception raised as itself, on ``parallel``."""
    from skycast.tasks.nightly_context import per_instrument

    ctx = stage_context(url, parallel)

    def one(inst: str) -> dict:
        if inst == "b":
            raise ValueError(f"instrument {inst} failed")
        ctx.log.warning("instrument %s ran", inst)
        return {"inst": inst, "site": ctx.site.id}

    try:
        assert per_instrument(ctx, ["a"], one) == {"a": {"inst": "a", "site": SITE}}
        out = per_instrument(ctx, ["c", "a"], one)
        assert list(out) == ["c", "a"]
        assert out == {"a": {"inst": "a", "site": SITE}, "c": {"inst": "c", "site": SITE}}
        with pytest.raises(ValueError, match="instrument b failed"):
            per_instrument(ctx, ["a", "b", "c"], one)
    finally:
        ctx.close()


@pytest.mark.parametrize("parallel", ["threads", "processes"])
def test_instruments_run_at_once_in_order(tmp_path, parallel, caplog):
    with caplog.at_level(logging.WARNING, logger="t"):
        _instruments_in_order(str(tmp_path / "a.zarr"), parallel)
    assert "instrument c ran" in caplog.text  # from the worker process, too


def test_instruments_on_a_dask_worker_go_to_the_cluster(tmp_path):
    """Inside a Dask worker (which may not start processes) ``parallel: processes`` submits
    the instruments to the cluster."""
    from distributed import Client

    from skycast.tasks import instrument_workers

    with Client(processes=False, n_workers=1, threads_per_worker=2,
                dashboard_address=None) as client:
        assert client.submit(instrument_workers.in_dask_worker).result()
        client.submit(_instruments_in_order, str(tmp_path / "d.zarr"), "processes",
                      pure=False).result()


def test_two_cameras_verified_at_once_give_the_one_thread_results(tmp_path):
    """The verify stage runs the cameras' verifications at once (each its own product and
    commit): with ``threads: 2`` in worker processes the stage's answer and the verification
    products equal a run on one thread's."""
    cfg = yaml.safe_load(open(_config(tmp_path, ["ingest", "calibrate", "detect", "motion",
                                                 "forecast", "verify"])))
    scene = yaml.safe_load((tmp_path / "tiny.yaml").read_text())
    scene["cameras"] = [{"id": "u1", "kind": "usi", "image_size": [64, 64]},
                        {"id": "u2", "kind": "usi", "image_size": [64, 64],
                         "position_enu_m": [300.0, 0.0, 0.0]}]
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(scene))
    answers, digests = [], []
    for threads, parallel in ((1, "threads"), (2, "processes")):
        p = tmp_path / f"v{threads}.yaml"
        p.write_text(yaml.safe_dump({**cfg, "threads": threads, "parallel": parallel}))
        url = str(tmp_path / f"v{threads}.zarr")
        out = run_nightly_local(url, str(p), DAY, DAY)
        assert all(v == "done" for v in out["site_days"][0]["stages"].values())
        res = state.read_state(Archive(url, "r"), SITE, DAY)["checkpoints"]
        answers.append(res["verify"]["result"])
        digests.append({k: v for k, v in state.content_digest(Archive(url, "r"), SITE).items()
                        if "forecast_verification" in k})
    assert set(answers[0]) == {"u1", "u2"}
    assert all(a["n_issue_times"] >= 15 for a in answers[0].values()), answers[0]
    assert answers[0] == answers[1]
    assert any("forecast_verification/u2" in k for k in digests[0]), list(digests[0])
    assert digests[0] == digests[1]
