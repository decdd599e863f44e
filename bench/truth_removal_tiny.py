"""A tiny twin for the truth-removal check (``bench/truth_removal.py --quick`` and
tests/flows/test_truth_removal.py): a clear sun-track day to calibrate two HDR cameras on, and a
short cloudy day with a TSI as well; with a stereo pair, a domain and a nightly config."""

from __future__ import annotations

from pathlib import Path

import yaml

SITE = "tiny-site"
CAL_DAY = "2024-05-01"
DAY = "2024-05-02"
_SITE = {"id": SITE, "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}
_CAMS = [{"id": "u1", "kind": "usi", "image_size": [96, 96], "rotation_deg": 3.0,
          "tilt_deg": 0.8, "tilt_azimuth_deg": 140.0},
         {"id": "u2", "kind": "usi", "image_size": [96, 96], "rotation_deg": -2.0,
          "position_enu_m": [700.0, 150.0, 0.0]},
         {"id": "t1", "kind": "tsi", "image_size": [80, 60], "projection": "equidistant",
          "position_enu_m": [200.0, -300.0, 0.0]}]
SUN_TRACK = {"id": "tiny-sun", "site": _SITE, "cadence_s": 2400, "start_hour_utc": 0.0,
             "hours": 24.0, "min_sun_elevation_deg": 10, "seed": 5, "cameras": _CAMS[:2],
             "layers": [], "stations": [{"id": "s1", "position_enu_m": [0, 0, 0]}]}
CLOUDY = {"id": "tiny-cloudy", "site": _SITE, "cadence_s": 60, "start_hour_utc": 19.0,
          "hours": 0.2, "seed": 3, "cameras": _CAMS,
          "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.4,
                      "grid_size": 256, "seed": 1, "velocity_ms": [6.0, 2.0]}],
          "stations": [{"id": "s1", "position_enu_m": [0, 0, 0]},
                       {"id": "s2", "position_enu_m": [400, 100, 0]}],
          "ceilometers": [{"id": "c1"}]}


def write_files(d: Path) -> dict[str, str]:
    """Scenes, stereo pair, domain and nightly config under ``d``; returns their paths."""
    d.mkdir(parents=True, exist_ok=True)
    files = {"sun_track": d / "sun.yaml", "scene": d / "cloudy.yaml", "pair": d / "pair.yaml",
             "domain": d / "domain.yaml", "config": d / "nightly.yaml"}
    files["sun_track"].write_text(yaml.safe_dump(SUN_TRACK))
    files["scene"].write_text(yaml.safe_dump(CLOUDY))
    files["pair"].write_text(yaml.safe_dump({
        "id": "tiny-pair", "site": SITE, "time_tolerance_s": 1,
        "height_range_m": [250, 10000], "max_zenith_deg": 70, "method": "dp",
        "cloud_mask": {"source": "product", "name": "cloud_class/{camera}"},
        "cameras": [{"id": "u1", "position_enu_m": [0.0, 0.0, 0.0],
                     "calibration": {"source": "archive"}},
                    {"id": "u2", "position_enu_m": [700.0, 150.0, 0.0],
                     "calibration": {"source": "archive"}}]}))
    files["domain"].write_text(yaml.safe_dump({
        "id": "tiny-domain", "site": SITE, "kind": "grid", "origin_enu_m": [-1000.0, -1000.0],
        "spacing_m": 50.0, "shape": [40, 40], "altitude_m": 0.0,
        "points": [{"id": "s1", "position_enu_m": [0.0, 0.0, 0.0]},
                   {"id": "s2", "position_enu_m": [400.0, 100.0, 0.0]}]}))
    files["config"].write_text(yaml.safe_dump({
        "sites": [{"id": SITE, "sources": [{"kind": "twin", "scene": str(files["scene"])}],
                   "options": {"height": {"pairs": [str(files["pair"])], "every_s": 240},
                               "forecast": {"domain": str(files["domain"])}}}],
        "stages": ["ingest", "calibrate", "detect", "motion", "height", "forecast", "verify",
                   "report"]}))
    return {k: str(v) for k, v in files.items()}
