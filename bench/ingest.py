"""Benchmark: HDR composite + demosaic + archive write of synthetic USI-like raw brackets.

Each image is a synthetic 1748 x 1748, 12-bit, three-exposure (t, 4t, 16t) RGGB bracket with
the seed's noise numbers (gain 0.174 counts/e-, read noise 3.6 counts, dark bias 40 counts with
a column pattern, 1 % PRNU) and a saturated sun. Timed per image:

1. ``process_raw_bracket``: dark subtraction, flat correction, HDR composite (sec. 2.5.5),
   bilinear demosaic;
2. ``to_uint16`` (automatic scale factor, about 1 count per code);
3. (with ``--preview``) a 512 px Reinhard preview;
4. the archive write: ``skycast.storage.archive.Archive.write_image`` (one (1, 1748, 1748, 3) uint16
   chunk of the site's image cube, scale factor, provenance, ledger mark; ``--writer archive``,
   the default) into the worker's fork of one run, which the parent merges and commits once
   after the workers finish (the commit is timed, ``commit_s``, and counted in the wall time);
   or a bare chunk write into a Zarr v3 array with a chosen codec (``--writer zarr --codec
   ...``) for codec comparisons. The write of image i overlaps the processing of image i + 1.

Runs with 1 worker process (numba using all cores) and with one single-threaded worker process
per core, and prints JSON: images per second, per-stage milliseconds, peak resident memory per
worker, each worker's CPU time (user, system) and minor page faults per image, and the
machine's load average (the timings are wall-clock and suffer from any other load on the
cores). The seed's camera computer managed 0.77 HDR images/s (sec. 2.4.1). Measures, fails
nothing. ``--quick`` processes fewer images.

"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import resource
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SIZE = 1748
TIMES_S = (0.0015, 0.006, 0.024)
FULL_SCALE = 4095


def make_bracket(seed: int, size: int = SIZE):
    """One synthetic raw bracket (3, size, size) uint16, its dark frame and flat map."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size] / size
    # sky: 300..40000 counts at 16t, smooth gradients + cloud texture, and a saturated sun
    base = 300 * np.exp(4.5 * (0.5 + 0.5 * np.sin(3 * xx + 2 * yy + seed)))
    clouds = 1 + 0.6 * np.cos(17 * xx - 11 * yy + seed) * np.sin(9 * yy + 5 * xx)
    rad = base * clouds
    r2 = (yy - 0.3) ** 2 + (xx - 0.6) ** 2
    rad = rad + 2e6 * np.exp(-r2 / 2e-5)
    bias = 40 + 3 * np.cos(np.linspace(-np.pi, np.pi, size))[None, :] + rng.normal(0, 0.5, (size, size))
    gain = 1 + rng.normal(0, 0.01, (size, size))
    frames = []
    for tk in TIMES_S:
        s = rad * tk / TIMES_S[-1] * gain
        c = rng.poisson(np.minimum(s, 1e7) / 0.174) * 0.174 + bias + rng.normal(0, 3.6, s.shape)
        frames.append(np.clip(np.rint(c), 0, FULL_SCALE).astype(np.uint16))
    return np.stack(frames), bias.astype(np.float32), gain.astype(np.float32)


CODECS = ("zstd", "blosc-lz4-shuffle", "blosc-lz4-bitshuffle", "none")


def _compressors(codec: str):
    from zarr.codecs import BloscCodec, ZstdCodec

    if codec == "zstd":
        return ZstdCodec(level=1)
    if codec == "blosc-lz4-shuffle":
        return BloscCodec(cname="lz4", clevel=5, shuffle="shuffle")
    if codec == "blosc-lz4-bitshuffle":
        return BloscCodec(cname="lz4", clevel=5, shuffle="bitshuffle")
    if codec == "none":
        return ()
    raise SystemExit(f"unknown codec {codec!r}; choose from {CODECS}")


def _open_array(store: str, n_images: int, codec: str, create: bool = False):
    import zarr

    if not create:
        return zarr.open_array(store, mode="r+")
    return zarr.create_array(
        store,
        shape=(n_images, SIZE, SIZE, 3),
        chunks=(1, SIZE, SIZE, 3),
        dtype="uint16",
        fill_value=65535,
        compressors=_compressors(codec),
        dimension_names=("time", "y", "x", "band"),
        overwrite=True,
    )


def _worker(wid, n_threads, indices, store, n_images, n_brackets, opts, barrier, results,
            fork=None):
    try:
        results.put(_work(wid, n_threads, indices, store, n_images, n_brackets, opts, barrier,
                          fork))
    except BaseException as exc:  # report instead of leaving the parent waiting
        barrier.abort()
        results.put({"worker": wid, "error": f"{type(exc).__name__}: {exc}"})


def _work(wid, n_threads, indices, store, n_images, n_brackets, opts, barrier, fork=None):
    os.environ["NUMBA_NUM_THREADS"] = str(n_threads)
    import cv2

    cv2.setNumThreads(n_threads)
    import numba

    numba.set_num_threads(min(n_threads, numba.config.NUMBA_NUM_THREADS))
    from skycast.imaging.encode import to_uint16
    from skycast.imaging.pipeline import process_raw_bracket
    from skycast.imaging.tonemap import preview

    brackets = [make_bracket(s) for s in range(n_brackets)]
    times = _times(n_images)
    if opts["writer"] == "archive":
        from skycast.storage.archive import Archive

        archive = Archive(store, "a", fork=fork)
    else:
        arr = _open_array(store, n_images, opts["codec"])
    # warm-up (numba compile / cache load) outside the timing
    f, d, g = brackets[0]
    process_raw_bracket(f, TIMES_S, bayer_pattern="RGGB", full_scale=FULL_SCALE, dark=d, flat=g)
    stages = {"process_ms": [], "encode_ms": [], "write_ms": []}
    if opts["preview"]:
        stages["preview_ms"] = []

    def write(i, codes, scale, prev):
        t0 = time.perf_counter()
        if opts["writer"] == "archive":
            archive.write_image(
                SITE, INSTRUMENT, times[i], codes, scale_factor=scale, preview=prev,
                provenance={"source_files": [f"synthetic-bracket-{i % n_brackets}"]},
            )
        else:
            arr[i] = codes  # one whole chunk: a chunk-aligned region write
        stages["write_ms"].append((time.perf_counter() - t0) * 1e3)

    # write-behind: image i is compressed and written while image i + 1 is processed (numba
    # kernels and blosc release the GIL); at most one write is pending, bounding memory
    pool = ThreadPoolExecutor(max_workers=1)
    pending = None
    barrier.wait()  # all workers start timing together, after their set-up
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    t_start = time.perf_counter()
    for i in indices:
        f, d, g = brackets[i % n_brackets]
        t0 = time.perf_counter()
        rgb = process_raw_bracket(
            f, TIMES_S, bayer_pattern="RGGB", full_scale=FULL_SCALE, dark=d, flat=g
        )
        t1 = time.perf_counter()
        codes, scale = to_uint16(rgb)
        t2 = time.perf_counter()
        prev = None
        if opts["preview"]:
            prev = preview(rgb, size=(PREVIEW[1], PREVIEW[0]))
            stages["preview_ms"].append((time.perf_counter() - t2) * 1e3)
        del rgb
        stages["process_ms"].append((t1 - t0) * 1e3)
        stages["encode_ms"].append((t2 - t1) * 1e3)
        if pending is not None:
            pending.result()
        pending = pool.submit(write, i, codes, scale, prev)
    if pending is not None:
        pending.result()
    pool.shutdown()
    t_end = time.perf_counter()
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    peak_mb = ru1.ru_maxrss / 1024
    n = max(len(indices), 1)
    return {
        "worker": wid,
        "fork": archive.fork if opts["writer"] == "archive" else None,
        "n": len(indices),
        "start": t_start,
        "end": t_end,
        "peak_rss_mb": round(peak_mb, 1),
        # CPU of the whole worker process (all its threads) per image, and its page faults
        "cpu_user_ms_per_image": round((ru1.ru_utime - ru0.ru_utime) / n * 1e3, 1),
        "cpu_sys_ms_per_image": round((ru1.ru_stime - ru0.ru_stime) / n * 1e3, 1),
        "minor_faults_per_image": round((ru1.ru_minflt - ru0.ru_minflt) / n),
        **{k: round(float(np.median(v)), 2) for k, v in stages.items()},
        **{k.replace("_ms", "_min_ms"): round(float(np.min(v)), 2) for k, v in stages.items()},
    }


SITE = "bench-site"
INSTRUMENT = "usi-bench"
PREVIEW = (512, 512)  # (height, width)


def _times(n_images: int):
    import pandas as pd

    return list(pd.date_range("2013-05-23T22:00:00", periods=n_images, freq="30s", tz="UTC"))


def _make_store(store: str, n_images: int, opts: dict):
    """The template (the run's plan), created once before the workers start; returns the run."""
    if opts["writer"] == "zarr":
        _open_array(store, n_images, opts["codec"], create=True)
        return None
    from skycast.config import InstrumentConfig, SiteConfig
    from skycast.storage.archive import Archive

    archive = Archive(store, "w")
    archive.ensure_site(SiteConfig(id=SITE, latitude=32.88, longitude=-117.23, altitude_m=120))
    inst = InstrumentConfig(
        id=INSTRUMENT, site=SITE, kind="usi", image_size=(SIZE, SIZE), bit_depth=12,
        bayer_pattern="RGGB", exposure_times_s=TIMES_S,
    )
    run = archive.begin("bench ingest")
    run.archive.ensure_image_cube(SITE, inst, _times(n_images), height=SIZE, width=SIZE,
                                  preview_size=PREVIEW)
    return run


def run(n_workers, n_threads, n_images, n_brackets, store, opts) -> dict:
    run_ = _make_store(store, n_images, opts)
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(n_workers)
    results = ctx.Queue()
    chunks = [list(range(w, n_images, n_workers)) for w in range(n_workers)]
    procs = [
        ctx.Process(
            target=_worker,
            args=(w, n_threads, chunks[w], store, n_images, n_brackets, opts, barrier, results,
                  run_.fork() if run_ is not None else None),
        )
        for w in range(n_workers)
    ]
    for p in procs:
        p.start()
    res = sorted((results.get() for _ in procs), key=lambda r: r["worker"])
    for p in procs:
        p.join()
    errors = [r["error"] for r in res if "error" in r]
    if errors:
        return {"workers": n_workers, "threads_per_worker": n_threads, "errors": errors}
    forks = [r.pop("fork", None) for r in res]
    commit_s = 0.0
    if run_ is not None:
        t0 = time.perf_counter()
        run_.merge(forks)
        run_.commit()
        commit_s = time.perf_counter() - t0
    wall = max(r["end"] for r in res) - min(r["start"] for r in res) + commit_s
    return {
        "commit_s": round(commit_s, 3),
        "workers": n_workers,
        "threads_per_worker": n_threads,
        "images": n_images,
        "wall_s": round(wall, 3),
        "images_per_s": round(n_images / wall, 2),
        "per_worker": res,
        "peak_rss_mb_max": max(r["peak_rss_mb"] for r in res),
    }


def _archive_codec() -> str:
    from skycast.storage.archive import IMAGE_COMPRESSORS

    return "archive: " + ", ".join(str(c.to_dict()) for c in IMAGE_COMPRESSORS)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="few images (CI smoke run)")
    ap.add_argument("--images", type=int, default=None)
    ap.add_argument("--store", default=None, help="zarr store path (default: a temp dir)")
    ap.add_argument("--writer", default="archive", choices=("archive", "zarr"))
    ap.add_argument("--codec", default="zstd", choices=CODECS, help="with --writer zarr")
    ap.add_argument("--preview", action="store_true", help="also make and store a preview")
    args = ap.parse_args(argv)
    n_images = args.images or (8 if args.quick else 48)
    n_brackets = 2 if args.quick else 4
    cores = os.cpu_count() or 1
    out = {
        "benchmark": "ingest_hdr",
        "image": f"{SIZE}x{SIZE} RGGB, 3 x 12-bit exposures (t, 4t, 16t), dark + flat",
        "machine": {"cpus": cores, "python": platform.python_version(), "node": platform.node(),
                    "load_average_before": [round(v, 2) for v in os.getloadavg()]},
        "writer": args.writer,
        "codec": args.codec if args.writer == "zarr" else _archive_codec(),
        "preview": args.preview,
        "target_images_per_s": 8.0,
        "target_rss_mb_per_worker": 1024,
        "seed_camera_computer_images_per_s": 0.77,
        "runs": [],
    }
    with tempfile.TemporaryDirectory() as tmp:
        configs = [(1, cores)] + ([(cores, 1)] if cores > 1 else [])
        for n_workers, n_threads in configs:
            store = args.store or str(Path(tmp) / f"bench_{n_workers}w.zarr")
            opts = {"writer": args.writer, "codec": args.codec, "preview": args.preview}
            r = run(n_workers, n_threads, n_images, n_brackets, store, opts)
            r["load_average_after"] = [round(v, 2) for v in os.getloadavg()]
            if "errors" in r:
                out["runs"].append(r)
                continue
            du = sum(f.stat().st_size for f in Path(store).rglob("*") if f.is_file())
            r["stored_mb_per_image"] = round(du / n_images / 1e6, 2)
            out["runs"].append(r)
    ok = [r for r in out["runs"] if "errors" not in r]
    if not ok:
        print(json.dumps(out, indent=2))
        return 0
    best = max(ok, key=lambda r: r["images_per_s"])
    out["best_images_per_s"] = best["images_per_s"]
    out["best_config"] = f"{best['workers']} worker(s) x {best['threads_per_worker']} thread(s)"
    # what the stages allow when nothing else competes for the cores: the fastest observed
    # per-image stage times of the 1-worker run (compute and write overlap, so the slower of
    # compute and write bounds the rate)
    one = ok[0]["per_worker"][0]
    compute = one["process_min_ms"] + one["encode_min_ms"] + one.get("preview_min_ms", 0.0)
    out["uncontended_estimate_images_per_s"] = round(1e3 / max(compute, one["write_min_ms"]), 2)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
