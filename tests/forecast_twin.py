"""A small twin archive for the forecast stage's task, flow and command-line tests."""

from __future__ import annotations

from pathlib import Path

import yaml

SITE = {"id": "tiny", "latitude": 32.88, "longitude": -117.23, "altitude": 120}
STATIONS = [(0, 0), (400, 200), (-300, 500), (-600, -400), (700, -500), (100, -800)]
PLANT = [[-200, -200], [200, -200], [200, 200], [-200, 200]]
SCENE = {
    "id": "forecast-tiny", "site": SITE,
    "cadence_s": 30, "start_hour_utc": 18.0, "hours": 1.0 / 3.0, "min_sun_elevation_deg": 10,
    "cameras": [{"id": "cam", "kind": "usi", "image_size": [96, 96], "projection": "equisolid"},
                {"id": "tsi", "kind": "tsi", "image_size": [96, 72],
                 "projection": "equidistant", "position_enu_m": [30.0, -20.0, 0.0]}],
    "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.4,
                "texture_scale_m": 4000, "inner_scale_m": 500, "velocity_ms": [7.0, -4.0],
                "grid_size": 512, "grid_spacing_m": 30, "evolution_timescale_s": 3600,
                "seed": 4}],
    "stations": [{"id": f"s{i}", "position_enu_m": [e, n, 0.0]} for i, (e, n) in
                 enumerate(STATIONS)],
    "plants": [{"id": "plant", "vertices_enu_m": PLANT, "capacity_w": 1.0e6, "tilt_deg": 20,
                "azimuth_deg": 180}],
    "ceilometers": [{"id": "ceil", "position_enu_m": [0, 0, 0]}],
    "seed": 7,
}
DOMAIN = {"id": "tiny-domain", "site": "tiny", "kind": "targets",
          "origin_enu_m": [-1000, -1000], "spacing_m": 10.0, "shape": [200, 200],
          "targets": [{"id": "plant", "vertices_enu_m": PLANT, "capacity_w": 1.0e6,
                       "tilt_deg": 20, "azimuth_deg": 180}],
          "points": [{"id": f"s{i}", "position_enu_m": [e, n, 0.0]} for i, (e, n) in
                     enumerate(STATIONS)]}


def build_forecast_twin(d: Path) -> tuple[str, str, Path]:
    from skycast.flows.twin import run_twin_generate_local
    from skycast.tasks.motion import estimate_block, finish_motion, plan_motion

    scene = d / "scene.yaml"
    scene.write_text(yaml.safe_dump(SCENE))
    url = str(d / "a.zarr")
    run_twin_generate_local(str(scene), url, "2024-05-01", 1)
    for cam in ("cam", "tsi"):  # blind: no calibration, so the nominal camera
        recs = [r for b in plan_motion(url, "tiny", cam, block_size=60)
                for r in estimate_block(url, "tiny", cam, b, method="dis", height_m=1500.0,
                                        camera="auto")]
        finish_motion(url, "tiny", cam, recs, method="dis", height_m=1500.0,
                      height_source="configured", camera="auto")
    dom = d / "domain.yaml"
    dom.write_text(yaml.safe_dump(DOMAIN))
    return url, str(dom), d
