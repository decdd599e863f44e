"""Inputs of the nightly benchmark (``bench/nightly.py``): the demo twin scene rescaled to a
window, the nightly config and forecast domain of its sites, the rendered source archive, and
calibrations seeded from the twin's true cameras (``--seed-calibration``)."""

from __future__ import annotations

from pathlib import Path

import yaml


def _scene(tmp: Path, hours: float, cadence_s: float, size: int, site: str = "twin-ucsd"
           ) -> Path:
    from skycast.storage.configs import default_configs_dir
    from skycast.twin.scene import rescale_cameras

    sc = yaml.safe_load((default_configs_dir() / "twin" / "demo.yaml").read_text())
    sc["hours"], sc["cadence_s"] = hours, cadence_s
    sc["start_hour_utc"] = 20.0 - hours / 2  # centred on the solar noon (about 19:50 UTC)
    sc["site"]["id"] = site
    sc["id"] = f"bench-{site}"
    rescale_cameras(sc, size)
    p = tmp / f"{site}.yaml"
    p.write_text(yaml.safe_dump(sc))
    return p


def _config(tmp: Path, scenes: dict[str, Path], stages: list[str],
            height_working_size: int | None = None) -> Path:
    from skycast.storage.configs import default_configs_dir

    pair = yaml.safe_load((default_configs_dir() / "pairs" / "twin-demo.yaml").read_text())
    sites = []
    height_size = ({} if height_working_size is None else
                   {"working_size_px": height_working_size if height_working_size > 0 else None})
    for sid, scene in scenes.items():
        pp = tmp / f"pair-{sid}.yaml"
        pair["site"] = sid
        pp.write_text(yaml.safe_dump(pair))
        sites.append({"id": sid, "sources": [{"kind": "twin", "scene": str(scene)}],
                      "options": {"height": {"pairs": [str(pp)], **height_size},
                                  "forecast": {"domain": str(_domain(tmp, sid))}}})
    p = tmp / "nightly.yaml"
    p.write_text(yaml.safe_dump({"sites": sites, "stages": stages}))
    return p


def _domain(tmp: Path, site: str) -> Path:
    """The demo site's forecast domain (configs/domains/twin-ucsd-demo.yaml) for ``site``."""
    from skycast.storage.configs import default_configs_dir

    d = yaml.safe_load((default_configs_dir() / "domains" / "twin-ucsd-demo.yaml").read_text())
    d["site"], d["id"] = site, f"{site}-domain"
    p = tmp / f"domain-{site}.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def _seed_calibrations(url: str, site: str, day: str) -> list[str]:
    """Store each HDR camera's true model as its calibration (valid from the day's start), for
    windows too short for a sun-track fit (seed chapter 3 wants most of a day's arc). Stored
    with ``truth_assisted=["calibration"]``: what is mapped with it is named ``*_truth``
    (:mod:`skycast.truth`). Returns the instruments seeded."""
    import json as _json

    import pandas as pd

    from skycast.camera.model import CameraModel
    from skycast.storage.archive import Archive
    from skycast.storage.calibrations import store_calibration

    arc = Archive(url, "a")
    out = []
    for inst in arc.instruments(site):
        cfg = arc.instrument_config(site, inst)
        if cfg is None or cfg.kind == "tsi":
            continue
        ds = arc.product(site, f"truth_camera/{inst}")
        model = CameraModel.from_dict(_json.loads(ds.attrs["camera_model"]))
        store_calibration(arc, site, inst, model, valid_from=pd.Timestamp(day, tz="UTC"),
                          metrics={"rmse_px": 0.3}, source="twin truth (benchmark seed)",
                          truth_assisted=["calibration"])
        out.append(inst)
    return out


def _render(scenes: dict[str, Path], url: str, day: str, workers: int) -> int:
    """Render the twin scenes into one archive (not counted); returns images per camera."""
    from skycast.flows.twin import run_twin_generate, run_twin_generate_local

    n = 0
    for scene in scenes.values():
        if workers > 1:
            r = run_twin_generate(str(scene), url, day, 1, workers=workers)
        else:
            r = run_twin_generate_local(str(scene), url, day, 1)
        n = r["times"]
    return n


def _threads(cfg: Path, threads: int) -> Path:
    c = yaml.safe_load(cfg.read_text())
    c["threads"] = threads
    cfg.write_text(yaml.safe_dump(c))
    return cfg
