"""Speed of the motion stage: one NCC and one dense-flow estimate at the cloud-map grid size
(256 x 256, the forecast's grid) on one core, and ``motion-folder`` over a folder of synthetic
fisheye JPEGs on 2 worker processes. Prints one JSON object; fails nothing.

    python bench/motion.py            # 360 images, 640 px
    python bench/motion.py --quick    # 40 images (CI)
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def _timeit(fn, n: int) -> tuple[float, float]:
    """(wall, CPU) milliseconds per call; CPU time of this single-threaded process is the
    figure that survives a shared machine (wall time grows with the other jobs' load)."""
    fn()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        fn()
    return ((time.perf_counter() - t0) / n * 1e3, (time.process_time() - c0) / n * 1e3)


def estimate_speed(grid_px: int, reps: int) -> dict:
    import cv2

    from skycast.motion.interface import get_method
    from skycast.twin.clouds import synthesize_field

    cv2.setNumThreads(1)
    f = synthesize_field(2 * grid_px, 40.0, 3000.0, seed=1)
    a = f[:grid_px, :grid_px]
    b = np.roll(f, (2, 3), axis=(0, 1))[:grid_px, :grid_px]
    yy, xx = np.mgrid[0:grid_px, 0:grid_px] - grid_px / 2
    circ = np.hypot(xx, yy) > grid_px / 2
    a, b = a.copy(), b.copy()
    a[circ] = np.nan
    b[circ] = np.nan
    out = {}
    for m, kw in (("ncc", {}), ("ncc", {"step_px": 16}), ("dis", {}), ("farneback", {})):
        wall, cpu = _timeit(lambda m=m, kw=kw: get_method(m)(a, b, 30.0, spacing_m=44.0, **kw),
                            reps)
        key = m + ("_step16" if kw else "")
        out[f"{key}_wall_ms"] = round(wall, 1)
        out[f"{key}_cpu_ms"] = round(cpu, 1)
    return out


def make_folder(folder: Path, n: int, size_px: int = 640) -> None:
    """n fisheye JPEGs (equisolid, 30 s apart) of a k^-5/3 cloud field moving at (6, 3) m/s."""
    import cv2

    from skycast.camera.model import CameraModel
    from skycast.geometry.rays import layer_intersection
    from skycast.twin.clouds import synthesize_field

    f = synthesize_field(1024, 25.0, 4000.0, seed=5)
    m = CameraModel.simple(projection="equisolid", image_size=(size_px, size_px),
                           center_xy_px=((size_px - 1) / 2, (size_px - 1) / 2),
                           radius_px=0.47 * size_px)
    zen, az = m.view_directions(size_px, size_px)
    e, nn = layer_intersection((0, 0, 0), zen, az, 1500.0, max_zenith_deg=85.0)
    inside = np.isfinite(zen)
    for i in range(n):
        t = 30.0 * i
        col = ((e - 6.0 * t) / 25.0) % 1024
        row = ((nn - 3.0 * t) / 25.0) % 1024
        g = cv2.remap(f, np.nan_to_num(col).astype(np.float32),
                      np.nan_to_num(row).astype(np.float32), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_WRAP)
        cloud = np.clip((g - 0.4) * 2.0, 0, 1)
        r = 90 + 150 * cloud
        gg = 140 + 100 * cloud
        bl = 220 + 25 * cloud
        img = np.stack([bl, gg, r], axis=-1)  # BGR
        img[~inside] = 0
        ts = np.datetime64("2024-05-01T18:00:00") + np.timedelta64(30 * i, "s")
        name = str(ts).replace("T", "_").replace(":", "-") + ".jpg"
        cv2.imwrite(str(folder / name), img.astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 90])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--images", type=int, default=None)
    args = ap.parse_args()
    n = args.images or (40 if args.quick else 360)
    res = {"grid_px": 256, **estimate_speed(256, 3 if args.quick else 10)}
    from skycast.tasks.motion_folder import run_motion_folder

    with tempfile.TemporaryDirectory() as tmp:
        make_folder(Path(tmp), n)
        import resource

        t0 = time.perf_counter()
        c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        s0 = time.process_time()
        out = run_motion_folder(tmp, "%Y-%m-%d_%H-%M-%S.jpg", [1, 2, 5, 10], workers=2)
        c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (c1.ru_utime - c0.ru_utime + c1.ru_stime - c0.ru_stime
               + time.process_time() - s0)
        res.update({"folder_images": n, "folder_image_px": 640,
                    "folder_wall_s": round(time.perf_counter() - t0, 1),
                    "folder_cpu_s_all_processes": round(cpu, 1),
                    "folder_advected_agreement": out["advected_agreement"],
                    "folder_persistence_agreement": out["persistence_agreement"]})
    res["load_average_1min"] = round(os.getloadavg()[0], 2)
    res["cores"] = os.cpu_count()
    print(json.dumps(res))


if __name__ == "__main__":
    main()
