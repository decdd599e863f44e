"""A small twin site-day for the nightly-run tests (one HDR camera, 64x64, 7 images at 60 s)."""

from __future__ import annotations

import yaml

SITE = "tiny-site"
DAY = "2024-05-01"  # solar day at -117.23 deg: 2024-05-01T07:49Z .. 2024-05-02T07:49Z

TINY = {
    "id": "tiny",
    "site": {"id": SITE, "latitude": 32.88, "longitude": -117.23, "altitude_m": 120},
    "cadence_s": 60, "start_hour_utc": 19.0, "hours": 0.1, "seed": 3,
    "cameras": [{"id": "u1", "kind": "usi", "image_size": [64, 64]}],
    "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.4, "grid_size": 256,
                "seed": 1}],
    "stations": [{"id": "s1", "position_enu_m": [0, 0, 0]}],
    "ceilometers": [{"id": "c1"}],
}

STAGES = ["ingest", "calibrate", "detect", "motion", "height", "forecast", "verify", "report"]


def write_config(tmp_path, stages=STAGES, **extra) -> str:
    """Scene and nightly config files in ``tmp_path``; returns the config path."""
    scene = tmp_path / "tiny.yaml"
    scene.write_text(yaml.safe_dump(TINY))
    cfg = {"sites": [{"id": SITE, "sources": [{"kind": "twin", "scene": str(scene)}]}],
           "stages": list(stages), **extra}
    p = tmp_path / "nightly.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return str(p)


def stage_context(url: str, parallel: str, *, threads: int = 2):
    """A :class:`~skycast.tasks.nightly_context.StageContext` of :data:`SITE` and :data:`DAY` on a
    new archive at ``url``, the config's ``threads`` and ``parallel`` as given (no sources)."""
    import logging

    import pandas as pd

    from skycast.nightly_config import NightlyConfig
    from skycast.storage.archive import Archive
    from skycast.tasks.nightly_context import StageContext

    Archive(url, "a")
    cfg = NightlyConfig.model_validate({"sites": [{"id": SITE, "sources": []}],
                                        "threads": threads, "parallel": parallel})
    return StageContext(url, cfg, cfg.sites[0], DAY, pd.Timestamp(DAY), pd.Timestamp(DAY),
                        None, logging.getLogger("t"))
