"""Cloud-detection speed: the csl method, the learned method, and the archive detect flow.

Usage::

    python bench/detect.py [--quick] [--archive A --site S --instrument I] [--engine prefect]

- ``csl``: one 1748 x 1748 USI-size image with the per-camera geometry precomputed
  (:class:`skycast.detect.csl.CslClassifier`), one thread; ms per image (numba and numpy).
- ``csl_build``: the clear-sky library build's per-image step (``add_image``) on 40 synthetic
  clear 1000 x 1000 images, with the compiled sums and with ``np.bincount``, and the whole
  filled table once (:func:`bench_csl_build`); CPU ms per image.
- ``learned``: the shipped model on a 1748 x 1748 image (runs at 400 px longest side) and on a
  600 x 600 patch, one thread (LightGBM ``num_threads=1``); s per image.
- ``learned_hdr``: the shipped HDR model on a twin HDR frame of 320 x 320 (its run size) and
  on the same frame replicated to 1748 x 1748 (run at 320 px), one thread; s per image.
- ``adaptive``: the adaptive method (``auto``'s choice for 8-bit images) on a real WAHRSIS
  frame (Savoy et al., BSD-3-Clause; ``--data``) area-resized to 1748 px longest side, with its
  sky region given (the method alone) and with the region found from the image first (all
  that folder mode does per image, PNG writing aside), one thread; s per image.
- ``flow``: with ``--archive``, the detect flow over every finished image of an instrument
  (``--overwrite``), images/s; ``--engine prefect`` on a local Dask cluster of ``--workers``
  (default 2) single-threaded workers, else in this process.

Prints one JSON object with the machine's load average (contended figures are marked
``"contended": true`` when the 1-minute load exceeds the core count); the per-image figures
give wall time and this process's CPU time (``cpu_*``: what one core spends, less sensitive to
other jobs on a shared machine). Fails nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _load() -> dict:
    la = os.getloadavg()
    n = os.cpu_count() or 1
    return {"load_1min": round(la[0], 2), "cores": n, "contended": la[0] > n}


def _camera(size: int):
    from skycast.camera.model import CameraModel

    c = (size - 1) / 2.0
    m = CameraModel.simple(projection="equisolid", image_size=(size, size), center_xy_px=(c, c),
                           radius_px=0.49 * size)
    zen, az = m.view_directions(size, size)
    ok = np.isfinite(zen) & (zen < 90)
    return np.where(ok, zen, np.nan).astype(np.float32), np.where(ok, az, np.nan).astype(
        np.float32)


def _timed(fn, repeats: int, *, ms: bool = False) -> dict:
    """Wall and CPU time per call of ``fn`` over ``repeats`` calls after one warm-up call
    (compiling, caches): the median and minimum wall time and the median CPU time, in
    milliseconds to 0.1 (``ms``) or seconds to 0.001."""
    fn()
    ts, cs = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    u, k, nd = ("ms", 1e3, 1) if ms else ("s", 1.0, 3)
    return {f"{u}_per_image_median": round(k * float(np.median(ts)), nd),
            f"{u}_per_image_min": round(k * float(np.min(ts)), nd),
            f"cpu_{u}_per_image_median": round(k * float(np.median(cs)), nd)}


def bench_csl(size: int, repeats: int) -> dict:
    from skycast.detect._kernels import HAVE_NUMBA
    from skycast.detect.csl import CslClassifier, empty_library
    from skycast.twin.sky import clear_sky_rbr

    zen, az = _camera(size)
    lib = empty_library("bench", "linear")
    ns, nz, nc = lib.shape
    zc = (np.arange(nz) + 0.5) * lib.zenith_step_deg
    cc = (np.arange(nc) + 0.5) * lib.scattering_step_deg
    tab = clear_sky_rbr(zc[:, None], cc[None, :], haze=0.2)
    lib.count[:] = 10.0
    lib.rbr_sum[:] = 10.0 * tab[None]
    lib.rbr_sumsq[:] = 10.0 * tab[None] ** 2
    rng = np.random.default_rng(0)
    img = rng.uniform(0.2, 1.0, (size, size, 3)).astype(np.float32)
    out = {}
    for use in ([True, False] if HAVE_NUMBA else [False]):
        t0 = time.perf_counter()
        clf = CslClassifier(lib, zen, az, use_numba=use)
        prep = time.perf_counter() - t0
        out["numba" if use else "numpy"] = {  # the warm-up call compiles
            **_timed(lambda clf=clf: clf(img, 30.0, 150.0), repeats, ms=True),
            "geometry_precompute_s": round(prep, 2)}
    return {"image_px": [size, size], "sky_pixels": int(np.isfinite(zen).sum()), **out}


def bench_csl_build(size: int, n_images: int) -> dict:
    """The clear-sky library build's per-image step (:meth:`skycast.detect.csl.
    ClearSkyLibrary.add_image`): ``n_images`` synthetic clear images of ``size`` px, the sun
    moving through the solar-zenith bins, added with the compiled sums and with
    ``np.bincount`` (the same library, checked), and the whole filled table once
    (:meth:`filled_mean`, what every image paid before 7da02d2; now only the slice an image
    goes to is filled again)."""
    from skycast.detect._kernels import HAVE_NUMBA
    from skycast.detect.csl import empty_library
    from skycast.geometry.rays import scattering_angle_deg

    zen, az = _camera(size)
    rng = np.random.default_rng(3)
    suns = [(20.0 + 40.0 * k / max(n_images - 1, 1), 90.0 + 3.0 * k) for k in range(n_images)]
    chis = [scattering_angle_deg(zen, az, z, a) for z, a in suns]
    imgs = [rng.uniform(0.05, 0.3, (size, size, 3)).astype(np.float32) for _ in suns]
    out, libs = {}, {}
    for use in ([True, False] if HAVE_NUMBA else [False]):
        warm = empty_library("bench", "linear")
        warm.add_image(imgs[0], zen, az, *suns[0], scattering_deg=chis[0], use_numba=use)
        lib = empty_library("bench", "linear")
        c0 = time.process_time()
        for img, chi, (z, a) in zip(imgs, chis, suns, strict=True):
            lib.add_image(img, zen, az, z, a, scattering_deg=chi, use_numba=use)
        out["compiled" if use else "bincount"] = {
            "cpu_ms_per_image": round((time.process_time() - c0) / n_images * 1e3, 1)}
        libs[use] = lib
    lib = libs[False]
    c0 = time.process_time()
    for _ in range(5):
        lib.filled_mean()
    out["filled_mean_cpu_ms_per_call"] = round((time.process_time() - c0) / 5 * 1e3, 1)
    if len(libs) == 2:
        a, b = libs[True], libs[False]
        out["same_library"] = bool(
            all(np.array_equal(getattr(a, k), getattr(b, k))
                for k in ("count", "rbr_sum", "rbr_sumsq")) and a.q_sum == b.q_sum)
    return {"image_px": [size, size], "images": n_images, **out}


def bench_learned(repeats: int) -> dict:
    import cv2

    from skycast.detect.learned import detect_learned
    from skycast.storage.models import load_learned_model

    cv2.setNumThreads(1)
    m = load_learned_model()
    rng = np.random.default_rng(1)
    res = {"run_px": m.run_px}
    for name, (h, w) in {"fisheye_1748": (1748, 1748), "patch_600": (600, 600)}.items():
        img = np.clip(rng.normal((90, 130, 200), 30, (h, w, 3)), 0, 255).astype(np.uint8)
        res[name] = _timed(lambda img=img: detect_learned(img, model=m), repeats)
    return res


def bench_learned_hdr(repeats: int) -> dict:
    """``learned_hdr`` on a twin HDR frame (320 x 320, the run size) and on the same frame
    brought to 1748 x 1748 by pixel replication (run at 320 px again), one thread."""
    import cv2

    from skycast.detect.learned import detect_learned_hdr
    from skycast.detect.training_hdr import hdr_twin_frames
    from skycast.storage.models import SHIPPED_HDR_MODEL, load_learned_model

    cv2.setNumThreads(1)
    m = load_learned_model(name=SHIPPED_HDR_MODEL)
    img, truth, zen, az, sz, saz = next(hdr_twin_frames(1, seed=7, year=2024))
    up = {"frame_320": (img, zen, az)}
    big = [cv2.resize(a, (1748, 1748), interpolation=cv2.INTER_NEAREST) for a in (img, zen, az)]
    up["fisheye_1748"] = tuple(big)
    res = {"run_px": m.run_px, "rounds": int(m.meta.get("rounds", 0))}
    for name, (im, ze, azi) in up.items():
        def run(im=im, ze=ze, azi=azi):
            return detect_learned_hdr(im, model=m, zenith_deg=ze, azimuth_deg=azi,
                                      sun_zenith_deg=sz, sun_azimuth_deg=saz)
        res[name] = {**_timed(run, repeats),
                     "sky_pixels_at_run_size": int(np.isfinite(zen).sum())}
    return res


def bench_flow(archive: str, site: str, instrument: str, engine: str, workers: int,
               method: str) -> dict:
    from skycast.flows.detect import run_detect, run_detect_local

    t0 = time.perf_counter()
    if engine == "prefect":
        r = run_detect(archive, site, instrument, method=method, overwrite=True,
                       workers=workers)
    else:
        r = run_detect_local(archive, site, instrument, method=method, overwrite=True)
    wall = time.perf_counter() - t0
    return {"engine": engine, "workers": workers if engine == "prefect" else 1,
            "images": r["written"], "method": r["method"], "flow_seconds": r["seconds"],
            "wall_seconds": round(wall, 1),
            "images_per_s": round(r["written"] / wall, 2) if wall else None}


def bench_adaptive(repeats: int, data: str) -> dict:
    import cv2

    from skycast.detect.interface import detect
    from skycast.detect.transfer import folder_region

    cv2.setNumThreads(1)
    src = Path(data) / "wahrsis-stereo" / "wahrsis4" / "2015-10-29-12-58-01-wahrsis4-med.jpg"
    img = cv2.imread(str(src), cv2.IMREAD_COLOR)
    if img is None:
        return {"error": f"{src}: not found"}
    h, w = img.shape[:2]
    s = 1748 / max(h, w)
    img = cv2.resize(img, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)[..., ::-1]
    img = np.ascontiguousarray(img)
    reg = folder_region(img)
    res = {"image_px": list(img.shape[:2]), "sky_pixels": int(reg.sky.sum())}
    for name, fn in {"method": lambda: detect(img, "adaptive", sky=reg.sky, sun_mask=reg.sun),
                     "with_region": lambda: detect(img, "adaptive", sky=folder_region(img).sky)
                     }.items():
        res[name] = _timed(fn, repeats)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, few repeats (CI)")
    ap.add_argument("--archive")
    ap.add_argument("--site")
    ap.add_argument("--instrument")
    ap.add_argument("--method", default="auto")
    ap.add_argument("--engine", default="prefect", choices=["prefect", "local"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-speed", action="store_true", help="only the flow")
    ap.add_argument("--only", default="csl,csl_build,learned,learned_hdr,adaptive",
                    help="comma-separated parts to time")
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    a = ap.parse_args(argv)
    out = {"machine": _load()}
    only = set(a.only.split(","))
    if not a.skip_speed and "adaptive" in only:
        try:
            out["adaptive"] = bench_adaptive(2 if a.quick else 7, a.data)
        except Exception as exc:  # noqa: BLE001 - a benchmark reports, never fails
            out["adaptive"] = {"error": str(exc)}
    if not a.skip_speed and only & {"csl", "csl_build", "learned", "learned_hdr"}:
        for part, fn in (("csl", lambda: bench_csl(256 if a.quick else 1748,
                                                    2 if a.quick else 7)),
                         ("csl_build", lambda: bench_csl_build(256 if a.quick else 1000,
                                                               4 if a.quick else 40)),
                         ("learned", lambda: bench_learned(1 if a.quick else 3)),
                         ("learned_hdr", lambda: bench_learned_hdr(1 if a.quick else 3))):
            if part not in only:
                continue
            try:
                out[part] = fn()
            except Exception as exc:  # noqa: BLE001 - a benchmark reports, never fails
                out[part] = {"error": str(exc)}
    if a.archive:
        try:
            out["flow"] = bench_flow(a.archive, a.site, a.instrument, a.engine, a.workers,
                                     a.method)
        except Exception as exc:  # noqa: BLE001
            out["flow"] = {"error": str(exc)}
    out["machine_after"] = _load()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
