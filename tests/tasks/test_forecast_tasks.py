"""Forecast and evaluation tasks over a tiny twin archive (seed chapter 6, sections 6.5.2, 7.3).

The twin gives images, the true cloud classes and camera, a ceilometer, stations and a plant;
the motion task writes ``motion/cam``. The forecast task must write the cube, the evaluation
must verify it per horizon against the stations' measured clear-sky index, and every missing
input must be an error naming what to run or pass.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from skycast.errors import BadInputError
from skycast.storage.archive import Archive

SITE = {"id": "tiny", "latitude": 32.88, "longitude": -117.23, "altitude": 120}
SCENE = {
    "id": "forecast-tiny", "site": SITE,
    "cadence_s": 30, "start_hour_utc": 18.0, "hours": 0.25, "min_sun_elevation_deg": 10,
    "cameras": [{"id": "cam", "kind": "usi", "image_size": [96, 96],
                 "projection": "equisolid"}],
    "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.4,
                "texture_scale_m": 4000, "inner_scale_m": 500, "velocity_ms": [7.0, -4.0],
                "grid_size": 512, "grid_spacing_m": 30, "evolution_timescale_s": 3600,
                "seed": 4}],
    "stations": [{"id": f"s{i}", "position_enu_m": [e, n, 0.0]} for i, (e, n) in enumerate(
        [(0, 0), (400, 200), (-300, 500), (-600, -400), (700, -500), (100, -800)])],
    "plants": [{"id": "plant", "vertices_enu_m": [[-200, -200], [200, -200], [200, 200],
                                                  [-200, 200]], "capacity_w": 1.0e6,
                "tilt_deg": 20, "azimuth_deg": 180}],
    "ceilometers": [{"id": "ceil", "position_enu_m": [0, 0, 0]}],
    "seed": 7,
}
DOMAIN = {"id": "tiny-domain", "site": "tiny", "kind": "targets", "origin_enu_m": [-1000, -1000],
          "spacing_m": 10.0, "shape": [200, 200],
          "targets": [{"id": "plant", "vertices_enu_m": [[-200, -200], [200, -200], [200, 200],
                                                         [-200, 200]], "capacity_w": 1.0e6,
                       "tilt_deg": 20, "azimuth_deg": 180}],
          "points": [{"id": f"s{i}", "position_enu_m": [e, n, 0.0]} for i, (e, n) in enumerate(
              [(0, 0), (400, 200), (-300, 500), (-600, -400), (700, -500), (100, -800)])]}


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    from skycast.flows.twin import run_twin_generate_local
    from skycast.tasks.motion import estimate_block, finish_motion, plan_motion

    d = tmp_path_factory.mktemp("fc")
    scene = d / "scene.yaml"
    scene.write_text(yaml.safe_dump(SCENE))
    url = str(d / "a.zarr")
    run_twin_generate_local(str(scene), url, "2024-05-01", 1)
    recs = [r for b in plan_motion(url, "tiny", "cam", block_size=40)
            for r in estimate_block(url, "tiny", "cam", b, method="dis", height_m=1500.0,
                                    camera="truth")]
    finish_motion(url, "tiny", "cam", recs, method="dis", height_m=1500.0,
                  height_source="configured", camera="truth")
    dom = d / "domain.yaml"
    dom.write_text(yaml.safe_dump(DOMAIN))
    return url, str(dom)


def test_forecast_and_evaluate(twin, tmp_path):
    from skycast.flows.forecast import run_forecast
    from skycast.tasks.forecast_eval import evaluate_forecast

    url, dom = twin
    out = run_forecast(url, "tiny", "cam", dom, engine="local", classes="truth",
                       camera="truth", horizons_s=[0.0, 60.0, 120.0, 300.0], block_size=12)
    assert out["product"] == "forecast/cam" and out["n_targets"] == 7
    ds = Archive(url, "r").product("tiny", "forecast/cam").load()
    assert ds["ghi"].dims == ("issue_time", "horizon", "target")
    assert list(ds["kt_basis"].values) == ["power"] + ["ghi"] * 6
    assert np.isfinite(ds["ghi"].values).mean() > 0.95
    assert (ds["flags"].values & 1).sum() == 0  # every issue had its cloud map
    assert ds["cloud_height"].values == pytest.approx(1500, abs=60)  # the ceilometer
    ev = evaluate_forecast(url, "tiny", "cam", variable="kt", block=10)
    rec = {r["horizon_s"]: r for r in ev["horizons"]}
    assert set(rec) == {0, 60, 120, 300}
    assert rec[0]["n"] > 0 and np.isfinite(rec[0]["mae"]) and rec[0]["mae"] < 0.3
    assert ev["written"] == "forecast_verification/cam"
    assert ev["clear_fraction"] is not None
    print({h: (r["mae"], r["reference_mae"]) for h, r in rec.items()})
    gh = evaluate_forecast(url, "tiny", "cam", variable="ghi", block=10, write=False)
    assert gh["targets"] == [f"s{i}" for i in range(6)]


def test_missing_inputs_are_named(twin):
    from skycast.tasks.forecast import forecast_block, plan_forecast

    url, dom = twin
    with pytest.raises(BadInputError, match="skycast detect"):
        plan_forecast(url, "tiny", "cam", classes="product")
    blocks = plan_forecast(url, "tiny", "cam", classes="truth", block_size=5)
    with pytest.raises(BadInputError, match="no calibration stored"):
        forecast_block(url, "tiny", "cam", blocks[0], domain=dom, scratch_dir="/tmp/x",
                       classes="truth", camera="calibration")
    with pytest.raises(BadInputError, match="no such domain"):
        forecast_block(url, "tiny", "cam", blocks[0], domain="nowhere", scratch_dir="/tmp/x",
                       classes="truth", camera="truth")
    with pytest.raises(BadInputError, match="no product motion/other: run .skycast motion"):
        from skycast.tasks.forecast_inputs import MotionSource

        MotionSource(Archive(url, "r"), "tiny", "other")
