"""Benchmark: one twin site-day through the nightly run (``docs/NIGHTLY.md``).

The demo twin scene (``configs/twin/demo.yaml``: two USI-like HDR cameras and a TSI) is
rescaled to ``--hours`` of daylight at ``--cadence-s`` and ``--size`` pixels, rendered once into
a source archive (timed, not counted; ``--work-dir`` keeps it for the next run), then:

1. ``decode_write_bound``: every stored image is read (decoded) from the source archive and
   written (encoded) into a fresh Zarr array with the archive's codec and chunks: the cost no
   ingest of those images can go below (measured before the run, so it reads what the page
   cache does not hold from disk; ``--bound-after`` measures it again after the run);
2. ``nightly``: ``run_nightly_local`` in a fresh process over a branch of the source archive
   (``<tag>-src.zarr#branch=bench-nightly-t<threads>[-seeded]``, made at the source's tip: it
   shares the images, nothing is copied, and the source's ``main`` branch is never written; a
   rerun deletes the old branch and the chunks only it held, then starts from a fresh one;
   ``work_branch`` in the JSON checks the source's snapshot before and after; the ingest stage
   finds the images finished and only rewrites the sensors), every stage
   (``ingest, calibrate, detect, motion, height, forecast, verify, report``; forecasts of every
   image of both HDR cameras over the demo domain, heights every 5 minutes, the height stage's
   default), the config's ``threads`` set by ``--threads``: wall-clock per stage, per image and
   in total, and each stage's result summary;
3. ``memory_peak_MB``: the peak resident size of that process (the local engine runs in it);
   ``cpu``: the CPU seconds (user + system, all threads) of that process in total and per stage,
   and beside the wall clock of ``nightly_s`` the fixed per-day costs the code can isolate:
   process start, imports, numba compilation (what the run compiled or loaded from the cache,
   and the same kernels compiled in fresh processes with an empty and then a filled cache),
   the clear-sky library builds and the calibration drift check (the loaded machine makes
   wall-clock times vary; CPU seconds compare contended runs);
   ``disk_MB``: the source folder before and after the run, and what the snapshots of ``main``
   and of the run's branch store per group and instrument;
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

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.nightly_archive import (  # noqa: E402, F401 (re-exported: bench/nightly_stages.py)
    _decode_write,
    _drop_branch,
    _du_mb,
    _fresh_branch,
    _stored_mb,
)
from bench.nightly_cpu import (  # noqa: E402
    PROBE_DIR_ENV,
    _CompileTimer,
    _cpu_now,
    _install_probes,
    _numba_cold_and_cached,
    _numba_kernels,
    merged_worker_kernels,
    merged_worker_probes,
)
from bench.nightly_inputs import (  # noqa: E402, F401 (re-exported: bench/nightly_stages.py)
    _config,
    _domain,
    _render,
    _scene,
    _seed_calibrations,
    _threads,
)


def _nightly_child(work: str, cfg: str, day: str, out_path: str,
                   spawned_at: float | None = None) -> None:
    """The measured run, in a fresh process: its own memory peak and CPU are the run's."""
    entered = time.time()
    u_entry, s_entry = _cpu_now()
    t_imp = time.perf_counter()
    from skycast.flows.nightly import run_nightly_local
    from skycast.tasks.instrument_workers import WORKER_HOOK_ENV, worker_usage

    probe_dir = Path(out_path).with_suffix(".probes")
    shutil.rmtree(probe_dir, ignore_errors=True)
    probe_dir.mkdir()
    os.environ[WORKER_HOOK_ENV] = "bench.nightly_cpu:worker_probes"  # instrument workers
    os.environ[PROBE_DIR_ENV] = str(probe_dir)
    stages, fixed, missing = _install_probes()
    compiles = _CompileTimer()
    compiles.install()
    import_s = time.perf_counter() - t_imp
    u_imp, s_imp = _cpu_now()
    before = set(sys.modules)
    t0 = time.perf_counter()
    out = run_nightly_local(work, cfg, day, day)
    sec = time.perf_counter() - t0
    u_end, s_end = _cpu_now()
    kernels = merged_worker_kernels(_numba_kernels(), probe_dir)
    own_mb = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    workers = worker_usage()
    Path(out_path + ".numba").write_bytes(__import__("pickle").dumps(kernels))
    Path(out_path).write_text(json.dumps({
        "seconds": sec, "stages": out["site_days"][0]["stages"],
        # the site-day's process and its instrument workers, each at its own peak (an upper
        # bound of the memory in use at once)
        "memory_peak_MB": own_mb + sum(workers["peak_MB"].values()),
        "memory_peak_MB_parts": {"site_day_process": own_mb,
                                 "instrument_workers": sorted(workers["peak_MB"].values())},
        "cpu": {
            "process_start": {"wall_s": None if spawned_at is None else
                              round(entered - spawned_at, 2),
                              "cpu_s": round(u_entry + s_entry, 2)},
            "imports": {"wall_s": round(import_s, 2),
                        "cpu_s": round(u_imp + s_imp - u_entry - s_entry, 2)},
            "nightly": {"cpu_s": round(u_end + s_end - u_imp - s_imp, 2),
                        "user_s": round(u_end - u_imp, 2), "sys_s": round(s_end - s_imp, 2)},
            "stages": {k: v.summary() for k, v in stages.items() if v.calls},
            "fixed": merged_worker_probes({k: v.summary() for k, v in fixed.items()},
                                          probe_dir),
            "instrument_workers": {k: v for k, v in workers.items() if k != "peak_MB"},
            "fixed_not_found": missing,
            "numba_in_run": {
                "kernels": len(kernels), "signatures_loaded_from_cache":
                sum(k[3] for k in kernels), "signatures_compiled": sum(k[4] for k in kernels),
                "compilations": compiles.n, "compile_wall_s": round(compiles.wall_s, 2),
                "compile_thread_cpu_s": round(compiles.cpu_s, 2)},
            "modules_imported_during_run": sorted(m for m in set(sys.modules) - before
                                                  if m.startswith("skycast.")),
        }}))










def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=12.0)
    ap.add_argument("--cadence-s", type=float, default=30.0)
    ap.add_argument("--size", type=int, default=1000)
    ap.add_argument("--day", default="2014-05-13")
    ap.add_argument("--threads", type=int, default=2,
                    help="the nightly config's threads (instruments of a stage at once)")
    ap.add_argument("--scaling", action="store_true", help="also 1 -> 2 Dask workers")
    ap.add_argument("--bound-after", action="store_true",
                    help="measure the decode-and-write bound again after the run "
                    "(decode_write_bound_after, nightly_over_bound_after): the bound is first "
                    "measured before the run, with whatever of the source the page cache held")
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
    ap.add_argument("--no-numba-probe", action="store_true",
                    help="skip compiling the run's numba kernels in fresh processes (empty "
                    "and filled cache)")
    ap.add_argument("--height-working-size", type=int, default=None,
                    help="the nightly height stage's working_size_px (0: the dp method's own "
                    "512 px; default: the nightly config's default)")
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
            bound_s = sum(v["seconds"] for v in res["decode_write_bound"].values())
            branch = f"bench-nightly-t{a.threads}" + ("-seeded" if a.seed_calibration else "")
            work, wb = _fresh_branch(src, branch)
            src_mb = _du_mb(src)  # after an earlier run's branch and its chunks went
            res["work_branch"] = {"url": work, **wb}
            if a.seed_calibration:
                res["calibration_seeded_from_truth"] = _seed_calibrations(work, "twin-ucsd",
                                                                          a.day)
                res["truth_assisted"] = ["calibration"]  # the products mapped with it too
                res["truth_note"] = ("TRUTH-ASSISTED: calibrations seeded from the twin's true "
                                     "cameras; every product mapped with them is named "
                                     "*_truth")
            cfg = _threads(_config(tmp, {"twin-ucsd": scene}, stages, a.height_working_size),
                           a.threads)
            out_path = str(tmp / "nightly-child.json")
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t_spawn = time.time()
            p = mp.get_context("spawn").Process(target=_nightly_child,
                                                args=(work, str(cfg), a.day, out_path, t_spawn))
            p.start()
            p.join()
            process_s = time.time() - t_spawn
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            child = json.loads(Path(out_path).read_text())
            res["nightly_s"] = round(child["seconds"], 1)
            res["nightly_over_bound"] = round(child["seconds"] / bound_s, 2) if bound_s else None
            res["memory_peak_MB"] = child["memory_peak_MB"]
            res["memory_peak_MB_parts"] = child["memory_peak_MB_parts"]
            cpu = child["cpu"]
            cpu_total = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
            bound_cpu = sum(v["cpu_s"] for v in res["decode_write_bound"].values())
            res["cpu"] = {
                "note": "CPU seconds (user + system, every thread) of the nightly process and "
                        "of its instrument worker processes' calls (config parallel: "
                        "processes; instrument_workers); "
                        "stages: the process's CPU while the stage function ran; fixed: the "
                        "process's CPU while a call of the probed function ran (cpu_s, an "
                        "upper bound where it overlapped other work) and the calling "
                        "threads' own (thread_cpu_s, a lower bound), part of their stage's; "
                        "numba_in_run: compilations during the run (part of their stages); "
                        "numba_fresh_process: the run's kernels compiled in a fresh process "
                        "with an empty cache and then loaded from it in another; fixed and "
                        "numba_in_run sum the nightly process's and its workers' (wall_s "
                        "then sums process-seconds), fixed.numba_compilations being the "
                        "workers' compilations",
                "cpu_s": round(cpu_total, 1),
                "process_s": round(process_s, 1),
                "nightly_cpu_s": cpu["nightly"]["cpu_s"],
                "nightly_cpu_over_bound_cpu": round(cpu["nightly"]["cpu_s"] / bound_cpu, 2)
                if bound_cpu else None,
                "process_start": cpu["process_start"], "imports": cpu["imports"],
                "stages": cpu["stages"], "fixed": cpu["fixed"],
                "instrument_workers": cpu["instrument_workers"],
                "numba_in_run": cpu["numba_in_run"]}
            if cpu["fixed_not_found"]:
                res["cpu"]["fixed_not_found"] = cpu["fixed_not_found"]
            if not a.no_numba_probe and cpu["numba_in_run"]["kernels"]:
                res["cpu"]["numba_fresh_process"] = _numba_cold_and_cached(
                    out_path + ".numba", tmp)
            res["cpu"]["modules_imported_during_run"] = len(cpu["modules_imported_during_run"])
            res["disk_MB"] = {"source_folder": src_mb, "folder_after_run": _du_mb(src)}
            res["disk_MB"]["run_added_to_folder"] = round(
                res["disk_MB"]["folder_after_run"] - src_mb, 1)
            res["disk_MB"]["stored_source_main"] = _stored_mb(src, "twin-ucsd")
            res["disk_MB"]["stored_work_branch"] = _stored_mb(work, "twin-ucsd")
            cps = state.checkpoints(Archive(work, "r"), "twin-ucsd", a.day)
            res["stages"] = {s: {"status": child["stages"].get(s),
                                 "seconds": cps.get(s, {}).get("seconds"),
                                 "ms_per_image_per_camera": round(cps[s]["seconds"] / n * 1e3,
                                                                  1) if s in cps else None}
                             for s in stages}
            res["results"] = {s: cps.get(s, {}).get("result") for s in
                              ("calibrate", "detect", "height", "forecast", "verify")}
            res["work_branch"]["source_unchanged"] = (
                Archive(src, "r").snapshot_id == res["work_branch"]["source_snapshot"])
            if a.bound_after:  # the same pass again, with the page cache as the run left it
                res["decode_write_bound_after"] = _decode_write(src, "twin-ucsd")
                after_s = sum(v["seconds"] for v in res["decode_write_bound_after"].values())
                res["nightly_over_bound_after"] = (round(child["seconds"] / after_s, 2)
                                                   if after_s else None)
            if not keep:
                _drop_branch(src, branch)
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
                url, _ = _fresh_branch(src, f"bench-scaling-w{w}")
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
                _drop_branch(src, f"bench-scaling-w{w}")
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
