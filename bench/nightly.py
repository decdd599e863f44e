"""Benchmark: one twin site-day through the nightly run (``docs/NIGHTLY.md``).

The demo twin scene (``configs/twin/demo.yaml``: two USI-like HDR cameras and a TSI) is
rescaled to ``--hours`` of daylight at ``--cadence-s`` and ``--size`` pixels, rendered once into
a source archive (timed, not counted; ``--work-dir`` keeps it for the next run), then:

1. ``decode_write_bound``: every stored image is read (decoded) from the source archive and
   written (encoded) into a fresh Zarr array with the archive's codec and chunks: the cost no
   ingest of those images can go below;
2. ``nightly``: ``run_nightly_local`` over a copy of the source archive in a fresh process (the
   ingest stage finds the images finished and only rewrites the sensors), every stage
   (``ingest, calibrate, detect, motion, height, forecast, verify, report``; forecasts of every
   image of both HDR cameras over the demo domain, heights every 5 minutes, the height stage's
   default), the config's ``threads`` set by ``--threads``: wall-clock per stage, per image and
   in total, and each stage's result summary;
3. ``memory_peak_MB``: the peak resident size of that process (the local engine runs in it);
4. ``--scaling``: two sites of ``--scaling-hours`` each (rendered beforehand, calibrations
   seeded from the twin's truth) on the Prefect engine with 1 and then 2 local Dask workers
   (efficiency = t1 / (2 t2)).

``--seed-calibration`` stores the twin's true cameras as calibrations first, for windows too
short for the calibration stage to fit one (a full day fits its own). Those calibrations are
truth (``truth_assisted: [calibration]``), so everything the run computes through them is
written under ``_truth`` names (``cloud_class/<id>_truth``, ``csl/<id>_truth``,
``motion/<id>_truth``, ``height/<pair>_truth``, ``forecast/<id>_truth``,
``forecast_verification/<id>_truth``) and marked ``truth_assisted`` in its attributes and the
stages' answers; the TSI (never seeded, nominal geometry) keeps the blind names.
Prints one JSON object, fails nothing. ``--quick``: 10 minutes at 60 s, 96 px (CI smoke run).
The full day of the closing note: ``--hours 12 --cadence-s 30 --size 1000`` (1,440 images per
camera).
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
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


def _nightly_child(work: str, cfg: str, day: str, out_path: str) -> None:
    """The measured run, in a fresh process: its own memory peak is the run's."""
    from skycast.flows.nightly import run_nightly_local

    t0 = time.perf_counter()
    out = run_nightly_local(work, cfg, day, day)
    sec = time.perf_counter() - t0
    Path(out_path).write_text(json.dumps({
        "seconds": sec, "stages": out["site_days"][0]["stages"],
        "memory_peak_MB": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}))


def _threads(cfg: Path, threads: int) -> Path:
    c = yaml.safe_load(cfg.read_text())
    c["threads"] = threads
    cfg.write_text(yaml.safe_dump(c))
    return cfg


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=12.0)
    ap.add_argument("--cadence-s", type=float, default=30.0)
    ap.add_argument("--size", type=int, default=1000)
    ap.add_argument("--day", default="2014-05-13")
    ap.add_argument("--threads", type=int, default=2,
                    help="the nightly config's threads (instruments of a stage at once)")
    ap.add_argument("--scaling", action="store_true", help="also 1 -> 2 Dask workers")
    ap.add_argument("--scaling-hours", type=float, default=1.0,
                    help="daylight hours of each of the two sites of the scaling run")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--skip-day", action="store_true", help="only the scaling run")
    ap.add_argument("--render-only", action="store_true",
                    help="render the inputs into --work-dir and stop (the measured runs reuse "
                    "them)")
    ap.add_argument("--seed-calibration", action="store_true",
                    help="store the twin's true cameras as calibrations first (windows too "
                    "short for the calibration stage to fit one)")
    ap.add_argument("--render-workers", type=int, default=1,
                    help="Dask workers rendering the input day (not counted)")
    ap.add_argument("--work-dir", default=None,
                    help="keep the rendered input here and reuse it on the next run")
    a = ap.parse_args(argv)
    if a.quick:
        a.hours, a.cadence_s, a.size, a.scaling_hours = 10 / 60, 60.0, 96, 10 / 60
    import multiprocessing as mp

    from skycast.storage import nightly_state as state
    from skycast.storage.archive import Archive

    keep = a.work_dir is not None
    tmp = Path(a.work_dir) if keep else Path(tempfile.mkdtemp(prefix="skycast-bench-nightly-"))
    tmp.mkdir(parents=True, exist_ok=True)
    res: dict = {"bench": "nightly", "hours": a.hours, "cadence_s": a.cadence_s,
                 "size_px": a.size, "threads": a.threads, "machine": platform.node(),
                 "cpu_count": os.cpu_count(),
                 "load_average_1min_at_start": round(os.getloadavg()[0], 2)}
    stages = ["ingest", "calibrate", "detect", "motion", "height", "forecast", "verify",
              "report"]
    try:
        if not a.skip_day:
            tag = f"day-{a.hours:g}h-{a.cadence_s:g}s-{a.size}"
            scene = _scene(tmp, a.hours, a.cadence_s, a.size)
            src = str(tmp / f"{tag}-src.zarr")
            if not (tmp / f"{tag}-src.done").exists():
                shutil.rmtree(src, ignore_errors=True)
                t0 = time.perf_counter()
                _render({"twin-ucsd": scene}, src, a.day, a.render_workers)
                res["render_s_not_counted"] = round(time.perf_counter() - t0, 1)
                (tmp / f"{tag}-src.done").write_text("rendered\n")
            n = int(Archive(src, "r").images("twin-ucsd", "usi1").sizes["time"])
            res["images_per_camera"] = n
        if not a.skip_day and not a.render_only:
            res["decode_write_bound"] = _decode_write(src, "twin-ucsd")
            work = str(tmp / f"{tag}-work.zarr")
            shutil.rmtree(work, ignore_errors=True)
            shutil.copytree(src, work)
            if a.seed_calibration:
                res["calibration_seeded_from_truth"] = _seed_calibrations(work, "twin-ucsd",
                                                                          a.day)
                res["truth_assisted"] = ["calibration"]  # the products mapped with it too
                res["truth_note"] = ("TRUTH-ASSISTED: calibrations seeded from the twin's true "
                                     "cameras; every product mapped with them is named "
                                     "*_truth")
            cfg = _threads(_config(tmp, {"twin-ucsd": scene}, stages), a.threads)
            out_path = str(tmp / "nightly-child.json")
            p = mp.get_context("spawn").Process(target=_nightly_child,
                                                args=(work, str(cfg), a.day, out_path))
            p.start()
            p.join()
            child = json.loads(Path(out_path).read_text())
            res["nightly_s"] = round(child["seconds"], 1)
            res["memory_peak_MB"] = child["memory_peak_MB"]
            cps = state.checkpoints(Archive(work, "r"), "twin-ucsd", a.day)
            res["stages"] = {s: {"status": child["stages"].get(s),
                                 "seconds": cps.get(s, {}).get("seconds"),
                                 "ms_per_image_per_camera": round(cps[s]["seconds"] / n * 1e3,
                                                                  1) if s in cps else None}
                             for s in stages}
            res["results"] = {s: cps.get(s, {}).get("result") for s in
                              ("calibrate", "detect", "height", "forecast", "verify")}
            if not keep:
                shutil.rmtree(work, ignore_errors=True)
        if a.scaling:
            from skycast.flows.nightly import run_nightly

            h = a.scaling_hours
            scenes = {sid: _scene(tmp, h, a.cadence_s, a.size, sid)
                      for sid in ("twin-ucsd", "twin-b")}
            tag = f"scale-{h:g}h-{a.cadence_s:g}s-{a.size}"
            src = str(tmp / f"{tag}-src.zarr")
            if not (tmp / f"{tag}-src.done").exists():
                shutil.rmtree(src, ignore_errors=True)
                t0 = time.perf_counter()
                _render(scenes, src, a.day, a.render_workers)
                res["scaling_render_s_not_counted"] = round(time.perf_counter() - t0, 1)
                (tmp / f"{tag}-src.done").write_text("rendered\n")
        if a.scaling and not a.render_only:
            cfg2 = _threads(_config(tmp, scenes, stages), 1)
            import pandas as pd

            times: dict[int, float] = {}
            spans: dict[int, dict] = {}
            for w in (1, 2):
                url = str(tmp / f"{tag}-w{w}.zarr")
                shutil.rmtree(url, ignore_errors=True)
                shutil.copytree(src, url)
                for sid in scenes:
                    _seed_calibrations(url, sid, a.day)
                t0 = time.perf_counter()
                run_nightly(url, str(cfg2), a.day, a.day, n_workers=w)
                times[w] = time.perf_counter() - t0
                spans[w] = {}
                for sid in scenes:  # when each site-day ran: its stages' finishing times
                    cps = state.checkpoints(Archive(url, "r"), sid, a.day)
                    fin = sorted((pd.Timestamp(c["finished"]), float(c["seconds"]))
                                 for c in cps.values())
                    t_start = fin[0][0] - pd.Timedelta(seconds=fin[0][1])
                    spans[w][sid] = {"start": t_start.isoformat(),
                                     "end": fin[-1][0].isoformat(),
                                     "stage_seconds": round(sum(x for _, x in fin), 1)}
                shutil.rmtree(url, ignore_errors=True)
            res["scaling"] = {"hours_per_site": h, "sites": 2,
                              "seconds_1_worker": round(times[1], 1),
                              "seconds_2_workers": round(times[2], 1),
                              "efficiency": round(times[1] / (2 * times[2]), 2),
                              "site_days": spans,
                              "note": "two site-days on a local Dask cluster (Prefect engine), "
                                      "inputs rendered beforehand, calibrations seeded from "
                                      "the twin's truth, one thread per site-day"}
    finally:
        res["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
        print(json.dumps(res, indent=1), flush=True)
        if not keep:  # removed at exit: icechunk may still be pre-loading manifests
            atexit.register(shutil.rmtree, tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
