"""Benchmark: CPU seconds of each nightly stage of a rendered twin window, one stage at a time.

Takes a source archive rendered by ``bench/nightly.py --render-only`` (``--src-dir`` holding
``<tag>-src.zarr`` and the scene ``twin-ucsd.yaml``; never written), copies it into
``--work-dir``, optionally seeds the HDR cameras' calibrations from the twin's truth (as
``bench/nightly.py --seed-calibration``; the products mapped through them are ``*_truth``), and
runs ``run_nightly_local`` once per stage group (``--stages``, comma-separated; ``a+b`` runs
``a`` and ``b`` in one call, e.g. ``forecast+verify``, whose verification reads the forecast
stage's answer) with ``threads: 1``, so each group's ``time.process_time()`` is the CPU time
of a single-threaded stage (comparable across loads, unlike wall time). ``--profile`` also
writes a cProfile (CPU-time clock) of each group into the work dir.

``--scene-hours H`` (with ``--cadence-s`` and ``--size``): the stages run with the demo scene
of that window (``bench/nightly.py``'s scene, written into ``--work-dir``) rather than the
``twin-ucsd.yaml`` beside the source, which ``bench/nightly.py`` rewrites for every window it
renders (a scene of another window makes the ingest render the missing times).

``--archive PATH``: start from a copy of this archive instead of the rendered source (e.g. one
that a run of ``--stages ingest,calibrate`` left, to time ``--stages detect`` alone on the same
inputs before and after a change; its calibrations are kept, ``--seed-calibration`` seeds them
again).

``--sensor-day HOURS``: instead, the twin's sensor records and layer truth of a ``HOURS``-long
day of the demo scene at ``--cadence-s`` (what the ingest stage of a twin source computes),
CPU-timed, with nothing written to an archive.

``--sun-window``: instead, the calibrate stage's sun detection
(:func:`skycast.tasks.calibrate.detect_sun_window_fn`) over every image of each HDR camera of
the source archive, opened read-only (nothing copied or written), CPU-timed per camera, with
the number of detections and a SHA-256 of their records (equal digests: the same detections
to the bit).

Prints one JSON object.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "bench") not in sys.path:
    sys.path.insert(0, str(ROOT / "bench"))
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _sensor_day(work: Path, hours: float, cadence_s: float, day: str) -> dict:
    import nightly as nb
    import xarray as xr

    from skycast.config import config_hash
    from skycast.tasks.twin import _world, load_scene, scene_times
    from skycast.twin.generate import sensor_records
    from skycast.twin.truth import layer_table

    scene = str(nb._scene(work, hours, cadence_s, 1000))
    sc = load_scene(scene)
    world = _world(scene, config_hash(sc))
    times = scene_times(sc, day, 1)
    c0 = time.process_time()
    sensor_records(world, times)
    c1 = time.process_time()
    tt = times[:: max(1, len(times) // 200)]  # the layer truth's times (write_twin_sensors)
    sol = world.solar_and_clearsky(tt)
    states = [world.state(t, solar=sol.loc[t], points=True) for t in tt]
    try:  # one dataset for all times (this tree's layer truth)
        from skycast.twin.truth import layer_tables
        tabs = layer_tables(states)
    except ImportError:  # a tree without it: the per-time tables
        tabs = xr.concat([layer_table(s) for s in states], dim="time")
    c2 = time.process_time()
    return {"times": len(times), "sensor_records_cpu_s": round(c1 - c0, 2),
            "layer_truth_times": int(tabs.sizes["time"]), "layer_truth_cpu_s": round(c2 - c1, 2)}


def _sun_window(src: Path, site: str, day: str) -> dict:
    import hashlib

    from skycast.storage.archive import Archive
    from skycast.tasks.calibrate import detect_sun_window_fn

    arc = Archive(str(src), mode="r")
    out = {}
    for inst in arc.instruments(site):
        cfg = arc.instrument_config(site, inst)
        if cfg is None or cfg.kind == "tsi":
            continue
        n_img = int(arc.images(site, inst).sizes.get("time", 0))
        c0 = time.process_time()
        recs = detect_sun_window_fn(str(src), site, inst, day, day)
        cpu = time.process_time() - c0
        out[inst] = {"images": n_img, "detections": len(recs), "cpu_s": round(cpu, 2),
                     "ms_per_image": round(1000 * cpu / max(n_img, 1), 1),
                     "records_sha256": hashlib.sha256(json.dumps(recs).encode()).hexdigest()}
        print(inst, out[inst]["cpu_s"], file=sys.stderr, flush=True)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src-dir", default="/work/nday")
    ap.add_argument("--tag", default="day-2h-30s-1000")
    ap.add_argument("--work-dir", required=True)
    ap.add_argument("--stages", default="ingest,calibrate,detect")
    ap.add_argument("--day", default="2014-05-13")
    ap.add_argument("--seed-calibration", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--sun-window", action="store_true")
    ap.add_argument("--scene-hours", type=float, default=None)
    ap.add_argument("--size", type=int, default=1000)
    ap.add_argument("--sensor-day", type=float, default=None, metavar="HOURS")
    ap.add_argument("--cadence-s", type=float, default=30.0)
    ap.add_argument("--archive", default=None, metavar="PATH")
    a = ap.parse_args(argv)
    work_dir = Path(a.work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    res: dict = {"bench": "nightly_stages", "load_average_1min_at_start":
                 round(os.getloadavg()[0], 2)}
    if a.sun_window:
        res["sun_window"] = _sun_window(Path(a.src_dir) / f"{a.tag}-src.zarr", "twin-ucsd", a.day)
        res["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
        print(json.dumps(res, indent=1))
        return
    if a.sensor_day is not None:
        res["sensor_day"] = {"hours": a.sensor_day, "cadence_s": a.cadence_s,
                             **_sensor_day(work_dir, a.sensor_day, a.cadence_s, a.day)}
        res["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
        print(json.dumps(res, indent=1))
        return
    import nightly as nb

    from skycast.flows.nightly import run_nightly_local

    src = Path(a.archive) if a.archive else Path(a.src_dir) / f"{a.tag}-src.zarr"
    work = work_dir / f"{a.tag}-work.zarr"
    shutil.rmtree(work, ignore_errors=True)
    shutil.copytree(src, work)
    if a.seed_calibration:
        res["calibration_seeded_from_truth"] = nb._seed_calibrations(str(work), "twin-ucsd",
                                                                     a.day)
    every = ["ingest", "calibrate", "detect", "motion", "height", "forecast", "verify",
             "report"]
    scene = (Path(a.src_dir) / "twin-ucsd.yaml" if a.scene_hours is None else
             nb._scene(work_dir, a.scene_hours, a.cadence_s, a.size))
    res["scene"] = str(scene)
    cfg = nb._threads(nb._config(work_dir, {"twin-ucsd": scene}, every), 1)
    res["stages"] = {}
    for group in a.stages.split(","):
        pr = cProfile.Profile(time.process_time)
        c0, w0 = time.process_time(), time.perf_counter()
        if a.profile:
            pr.enable()
        out = run_nightly_local(str(work), str(cfg), a.day, a.day, stages=group.split("+"))
        if a.profile:
            pr.disable()
            pr.dump_stats(str(work_dir / f"{group}.prof"))
            with open(work_dir / f"{group}.txt", "w") as f:
                pstats.Stats(pr, stream=f).sort_stats("cumulative").print_stats(80)
        st = out["site_days"][0]["stages"]  # stage -> status
        res["stages"][group] = {
            "cpu_s": round(time.process_time() - c0, 2),
            "wall_s": round(time.perf_counter() - w0, 2),
            "load_average_1min": round(os.getloadavg()[0], 2),
            "status": {s: st.get(s) for s in group.split("+")}}
        print(group, res["stages"][group]["cpu_s"], file=sys.stderr, flush=True)
    res["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(res, indent=1, default=str))


if __name__ == "__main__":
    main()
