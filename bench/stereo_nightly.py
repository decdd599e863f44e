"""Benchmark: the nightly height stage's per-pair path on a twin archive (prints JSON, fails nothing).

The nightly run's height stage (``skycast.tasks.nightly_product_stages.stage_height``) calls
:func:`skycast.tasks.height.stereo_once` for every pair time: the pair file is read, both
cameras' images, calibrations and cloud masks are read from the archive
(``skycast.storage.stereo.load_camera_inputs``) and the dp method runs (seed chapter 5:
pseudo-images, 41 x 41 NCC, Algorithm 5, triangulation). This bench runs that path on the pair
times of a rendered nightly source archive (``bench/nightly.py --render-only``; the archive is
only read), every ``--every-s`` seconds as the nightly default, once per working size
(``--sizes``: the nightly ``height.working_size_px``; 512 is the dp method's own default), and
reports per pair:

- ``cpu_s``: process CPU time of ``stereo_once`` (single-threaded: OpenCV, numba and the BLAS
  pinned to one thread), split into ``load_cpu_s`` (reading the inputs: the same reads timed
  apart) and the method's own ``seconds`` (wall) and ``info`` timings;
- accuracy against the twin's truth: for every triangulated point, the truth base height of
  the lowest cloud on camera 1's ray through its fisheye pixel (``truth_cloud_base/<camera 1>``
  at the image's slot); ``median_abs_rel`` is the median of ``|h - h_true| / h_true`` over the
  points of a pair, ``median_abs_m`` the same in metres.

The pair is the demo pair (``configs/pairs/twin-demo.yaml``) with the twin's true cameras
(``truth_camera/{camera}``) and true classes (``truth_cloud_class/{camera}``) instead of the
archived calibrations and detected classes, so that the archive needs no calibrate or detect
stage and is never written: truth-assisted inputs, the same reads and the same method as the
nightly run. The first pair of each size also loads the compiled kernels and fills the
geometry cache (``skycast.height.pair.GEOMETRY_CACHE``); ``first_pair_cpu_s`` reports it apart
and the means leave it out.

    python bench/stereo_nightly.py --archive /work/nday/day-2h-30s-1000-src.zarr \\
        [--sizes 512 256] [--every-s 300] [--max-pairs N] [--profile]
"""

from __future__ import annotations

import os

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
for _v in _THREAD_VARS:
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _pair_file(tmp: Path, site: str) -> Path:
    from skycast.storage.configs import default_configs_dir

    pair = yaml.safe_load((default_configs_dir() / "pairs" / "twin-demo.yaml").read_text())
    pair["site"] = site
    pair["cloud_mask"] = {"source": "product", "name": "truth_cloud_class/{camera}"}
    for cam in pair["cameras"]:
        cam["calibration"] = {"source": "product", "name": "truth_camera/{camera}"}
    p = tmp / "pair-truth.yaml"
    p.write_text(yaml.safe_dump(pair))
    return p


def _truth_errors(res, inputs, archive: str, site: str) -> dict:
    """Point-wise error against the twin's truth base height on camera 1's rays."""
    from skycast.height.pair import fisheye_pixels
    from skycast.storage.archive import Archive
    from skycast.times import to_utc

    a = inputs[0]
    if res.points_enu_m.shape[0] == 0 or res.rectified is None:
        return {"n_points": 0}
    ds = Archive(archive, "r").product(site, f"truth_cloud_base/{a.camera.id}")
    tt = to_utc(ds["time"].values, source="truth", timezone="UTC")
    slot = int(np.flatnonzero(tt == a.time)[-1])
    truth = np.asarray(ds["cloud_base_height"].isel(slot=slot).values, float)
    x, y = fisheye_pixels(res.rectified.pair, a.camera.model, res.cols.astype(float),
                          res.rows.astype(float))
    xi = np.clip(np.round(x).astype(int), 0, truth.shape[1] - 1)
    yi = np.clip(np.round(y).astype(int), 0, truth.shape[0] - 1)
    ht = truth[yi, xi]
    ok = np.isfinite(ht) & (ht > 0)
    err = res.heights_m[ok] - ht[ok]
    if not ok.any():
        return {"n_points": int(res.points_enu_m.shape[0]), "n_with_truth": 0}
    return {"n_points": int(res.points_enu_m.shape[0]), "n_with_truth": int(ok.sum()),
            "median_abs_rel": float(np.median(np.abs(err) / ht[ok])),
            "median_abs_m": float(np.median(np.abs(err))),
            "median_truth_m": float(np.median(ht[ok])),
            "height_p50_m": float(np.median(res.heights_m))}


def run_size(pair_path: Path, archive: str, times: list[str], size: int | None,
             profile: bool) -> dict:
    from skycast.storage.stereo import load_camera_inputs, load_pair
    from skycast.tasks.height import run_stereo

    defaults = {} if size is None else {"max_size_px": int(size)}  # working_size_defaults
    rows = []
    prof = None
    for k, t in enumerate(times):
        p0 = time.process_time()
        pair, site, cdir = load_pair(pair_path, archive=archive)
        a = load_camera_inputs(pair, site, cdir, 0, t)
        load_camera_inputs(pair, site, cdir, 1, a.time)
        load_cpu = time.process_time() - p0
        if profile and k == 1:
            import cProfile

            prof = cProfile.Profile()
            prof.enable()
        w0, p0 = time.perf_counter(), time.process_time()
        rec, res, inputs = run_stereo(str(pair_path), t, archive=archive,
                                      keep_rectified=True,
                                      **({"defaults": defaults} if defaults else {}))
        cpu, wall = time.process_time() - p0, time.perf_counter() - w0
        if prof is not None and k == 1:
            prof.disable()
        row = {"time": t, "cpu_s": cpu, "wall_s": wall, "load_cpu_s": load_cpu,
               "method_s": rec["seconds"],
               "info": {k2: v for k2, v in res.info.items() if k2.startswith("seconds")
                        or k2 in ("pseudo_image_px", "nominal_height_m", "n_cloud_pixels")},
               **_truth_errors(res, inputs, archive, site.id)}
        rows.append(row)
        print(f"# {size} {json.dumps(_clean(row))}", file=sys.stderr, flush=True)
    rest = rows[1:] or rows
    meds = [r["median_abs_rel"] for r in rows if r.get("median_abs_rel") is not None]
    meds_m = [r["median_abs_m"] for r in rows if r.get("median_abs_m") is not None]
    out = {"working_size_px": size, "method_options": defaults, "pairs": len(rows),
           "first_pair_cpu_s": rows[0]["cpu_s"] if rows else None,
           "mean_cpu_s_per_pair": float(np.mean([r["cpu_s"] for r in rest])) if rows else None,
           "mean_load_cpu_s_per_pair": float(np.mean([r["load_cpu_s"] for r in rest]))
           if rows else None,
           "mean_wall_s_per_pair": float(np.mean([r["wall_s"] for r in rest])) if rows else None,
           "median_abs_rel_error": float(np.median(meds)) if meds else None,
           "worst_pair_median_abs_rel_error": max(meds) if meds else None,
           "median_abs_error_m": float(np.median(meds_m)) if meds_m else None,
           "rows": rows}
    if prof is not None:
        import io
        import pstats

        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(15)
        out["profile_second_pair_tottime"] = s.getvalue().splitlines()[:40]
    return out


def _clean(v):
    """JSON-safe, floats to 5 decimals."""
    from skycast.jsonable import clean_json

    return clean_json(v, digits=5)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--archive", required=True, help="a rendered nightly source archive "
                    "(bench/nightly.py --render-only); only read")
    ap.add_argument("--site", default="twin-ucsd")
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 256],
                    help="working sizes [px] (longest pseudo-image side)")
    ap.add_argument("--every-s", type=float, default=300.0,
                    help="one pair per this many seconds (the nightly default)")
    ap.add_argument("--max-pairs", type=int, default=None)
    ap.add_argument("--profile", action="store_true", help="cProfile the second pair")
    a = ap.parse_args(argv)
    import cv2
    import pandas as pd

    from skycast.tasks.height import pair_times_in

    cv2.setNumThreads(1)
    tmp = Path(tempfile.mkdtemp(prefix="skycast-bench-stereo-nightly-"))
    pair_path = _pair_file(tmp, a.site)
    out: dict = {"bench": "stereo_nightly", "archive": a.archive,
                 "cpu_count": os.cpu_count(), "threads": 1,
                 "load_average_1min_at_start": round(os.getloadavg()[0], 2),
                 "inputs": "truth_camera calibrations and truth_cloud_class masks (read-only)"}
    allt = pair_times_in(str(pair_path), "2000-01-01", "2100-01-01", archive=a.archive)
    times, last = [], None
    for t in allt:
        ts = pd.Timestamp(t)
        if last is None or (ts - last).total_seconds() >= a.every_s:
            times.append(t)
            last = ts
    times = times[:a.max_pairs] if a.max_pairs else times
    out["pair_times"] = len(times)
    session = getattr(importlib.import_module("skycast.storage.stereo"), "reading_session",
                      None)
    out["reading_session"] = session is not None
    out["sizes"] = []
    for s in a.sizes:  # the archive read as the nightly stage reads it (one session a pair)
        with session() if session is not None else contextlib.nullcontext():
            out["sizes"].append(run_size(pair_path, a.archive, times,
                                         None if s == 512 else s, a.profile))
    out["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(_clean(out), indent=1))


if __name__ == "__main__":
    main()
