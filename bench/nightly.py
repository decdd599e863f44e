"""Benchmark: one twin site-day through the nightly run (``docs/NIGHTLY.md``).

The demo twin scene (``configs/twin/demo.yaml``: two USI-like HDR cameras and a TSI) is
rescaled to ``--hours`` of daylight at ``--cadence-s`` and ``--size`` pixels, rendered once into
a source archive (timed, not counted), then:

1. ``decode_write_bound``: every stored image is read (decoded) from the source archive and
   written (encoded) into a fresh Zarr array with the archive's codec and chunks: the cost no
   ingest of those images can go below;
2. ``nightly``: ``run_nightly_local`` over a copy of the source archive (the ingest stage finds
   the images finished and only rewrites the sensors), stages ``calibrate, detect, motion,
   height, report``: wall-clock per stage, per image and in total;
3. ``memory_peak_MB``: the peak resident size of this process (the local engine runs in it);
4. ``--scaling``: the same day as two sites on the Prefect engine with 1 and then 2 local Dask
   workers (efficiency = t1 / (2 t2)).

Prints one JSON object, fails nothing. ``--quick``: 10 minutes at 60 s, 96 px (CI smoke run).
The full day of the closing note: ``--hours 12 --cadence-s 30 --size 1000`` (1,440 images per
camera; height every 5 minutes is the height stage's default ``every_s``).
"""

from __future__ import annotations

import argparse
import atexit
import json
import platform
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _scene(tmp: Path, hours: float, cadence_s: float, size: int, site: str = "twin-ucsd"
           ) -> Path:
    from skycast.storage.configs import default_configs_dir

    sc = yaml.safe_load((default_configs_dir() / "twin" / "demo.yaml").read_text())
    sc["hours"], sc["cadence_s"] = hours, cadence_s
    sc["start_hour_utc"] = 20.0 - hours / 2  # centred on the solar noon (about 19:50 UTC)
    sc["site"]["id"] = site
    sc["id"] = f"bench-{site}"
    for cam in sc["cameras"]:
        w, h = cam["image_size"]
        scale = size / max(w, h)
        cam["image_size"] = [round(w * scale), round(h * scale)]
        if "center_xy_px" in cam:
            cam["center_xy_px"] = [c * scale for c in cam["center_xy_px"]]
    p = tmp / f"{site}.yaml"
    p.write_text(yaml.safe_dump(sc))
    return p


def _config(tmp: Path, scenes: dict[str, Path], stages: list[str]) -> Path:
    from skycast.storage.configs import default_configs_dir

    pair = yaml.safe_load((default_configs_dir() / "pairs" / "twin-demo.yaml").read_text())
    sites = []
    for sid, scene in scenes.items():
        pp = tmp / f"pair-{sid}.yaml"
        pair["site"] = sid
        pp.write_text(yaml.safe_dump(pair))
        sites.append({"id": sid, "sources": [{"kind": "twin", "scene": str(scene)}],
                      "options": {"height": {"pairs": [str(pp)]},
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
    windows too short for a sun-track fit (seed chapter 3 wants most of a day's arc)."""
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
                          metrics={"rmse_px": 0.3}, source="twin truth (benchmark seed)")
        out.append(inst)
    return out


def _decode_write(url: str, site: str) -> dict:
    import zarr

    from skycast.storage.archive import IMAGE_COMPRESSORS, Archive

    arc = Archive(url, "r")
    out = {}
    tmp = Path(tempfile.mkdtemp(prefix="skycast-bench-dw-"))
    try:
        for inst in arc.instruments(site):
            src = arc.root[f"{site}/images/{inst}/image"]
            dst = zarr.create_array(str(tmp / f"{inst}.zarr"), shape=src.shape,
                                    chunks=src.chunks, dtype=src.dtype, fill_value=65535,
                                    compressors=IMAGE_COMPRESSORS, zarr_format=3)
            t0 = time.perf_counter()
            for i in range(src.shape[0]):
                dst[i] = src[i]
            sec = time.perf_counter() - t0
            out[inst] = {"images": int(src.shape[0]), "seconds": round(sec, 2),
                         "ms_per_image": round(sec / max(1, src.shape[0]) * 1e3, 1)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=12.0)
    ap.add_argument("--cadence-s", type=float, default=30.0)
    ap.add_argument("--size", type=int, default=1000)
    ap.add_argument("--day", default="2014-05-13")
    ap.add_argument("--scaling", action="store_true", help="also 1 -> 2 Dask workers")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed-calibration", action="store_true",
                    help="store the twin's true cameras as calibrations first (windows too "
                    "short for the calibration stage to fit one)")
    ap.add_argument("--render-workers", type=int, default=1,
                    help="Dask workers rendering the input day (not counted)")
    a = ap.parse_args(argv)
    if a.quick:
        a.hours, a.cadence_s, a.size = 10 / 60, 60.0, 96
    from skycast.flows.nightly import run_nightly_local
    from skycast.flows.twin import run_twin_generate_local
    from skycast.storage import nightly_state as state
    from skycast.storage.archive import Archive

    tmp = Path(tempfile.mkdtemp(prefix="skycast-bench-nightly-"))
    res: dict = {"bench": "nightly", "hours": a.hours, "cadence_s": a.cadence_s,
                 "size_px": a.size, "machine": platform.node()}
    try:
        scene = _scene(tmp, a.hours, a.cadence_s, a.size)
        src = str(tmp / "src.zarr")
        t0 = time.perf_counter()
        if a.render_workers > 1:
            from skycast.flows.twin import run_twin_generate

            r = run_twin_generate(str(scene), src, a.day, 1, workers=a.render_workers)
        else:
            r = run_twin_generate_local(str(scene), src, a.day, 1)
        res["render_s_not_counted"] = round(time.perf_counter() - t0, 1)
        res["images_per_camera"] = r["times"]
        res["decode_write_bound"] = _decode_write(src, "twin-ucsd")
        work = str(tmp / "work.zarr")
        shutil.copytree(src, work)
        if a.seed_calibration:
            res["calibration_seeded_from_truth"] = _seed_calibrations(work, "twin-ucsd", a.day)
        stages = ["ingest", "calibrate", "detect", "motion", "height", "forecast", "verify",
                  "report"]
        cfg = _config(tmp, {"twin-ucsd": scene}, stages)
        t0 = time.perf_counter()
        out = run_nightly_local(work, str(cfg), a.day, a.day)
        res["nightly_s"] = round(time.perf_counter() - t0, 1)
        cps = state.checkpoints(Archive(work, "r"), "twin-ucsd", a.day)
        n = max(1, r["times"])
        res["stages"] = {s: {"status": out["site_days"][0]["stages"].get(s),
                             "seconds": cps.get(s, {}).get("seconds"),
                             "ms_per_image_per_camera": round(cps[s]["seconds"] / n * 1e3, 1)
                             if s in cps else None} for s in stages}
        res["memory_peak_MB"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
        if a.scaling:
            from skycast.flows.nightly import run_nightly

            scenes = {"twin-ucsd": scene, "twin-b": _scene(tmp, a.hours, a.cadence_s, a.size,
                                                           "twin-b")}
            cfg2 = _config(tmp, scenes, stages)
            times = {}
            for w in (1, 2):
                url = str(tmp / f"scale{w}.zarr")
                t0 = time.perf_counter()
                run_nightly(url, str(cfg2), a.day, a.day, n_workers=w)
                times[w] = time.perf_counter() - t0
            res["scaling"] = {"seconds_1_worker": round(times[1], 1),
                              "seconds_2_workers": round(times[2], 1),
                              "efficiency": round(times[1] / (2 * times[2]), 2),
                              "note": "two sites, rendering included"}
    finally:
        print(json.dumps(res, indent=1), flush=True)
        # removed at exit: icechunk may still be pre-loading manifests of open sessions
        atexit.register(shutil.rmtree, tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
