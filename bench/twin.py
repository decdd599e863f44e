"""Benchmark: twin images generated per second per core (prints JSON, fails nothing).

Measures, in one process (one core, BLAS and OpenCV limited to one thread), the time to render
one image with its truth: the USI-like camera at the full 1748x1748 ROI (three 12-bit raw
exposures) plus its HDR merge by ``skycast.imaging.pipeline.process_raw_bracket``, and the
TSI-like 640x480 JPEG. Scene: broken cumulus under thin cirrus (``configs/twin/full.yaml``).
Archive writes are not included.

    python bench/twin.py [--quick]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--no-path-cache", action="store_true",
                    help="recompute the air's path transmittance to each layer every frame "
                    "(the cost CameraView.path_to_height saves)")
    args = ap.parse_args()
    if args.no_path_cache:
        from skycast.twin import render as _render
        from skycast.twin.sky import path_to_height as _p2h

        def _uncached(self, height_m, haze):
            zen = self.zenith_deg[self.valid]
            return _p2h(np.full(zen.size, height_m, np.float32), zen, haze=haze)

        _render.CameraView.path_to_height = _uncached
    import cv2

    cv2.setNumThreads(1)
    from skycast.imaging.pipeline import process_raw_bracket
    from skycast.twin.generate import render_frame
    from skycast.twin.render import fixed_pattern, prepare_camera
    from skycast.twin.scene import parse_scene
    from skycast.twin.world import TwinWorld

    scene = parse_scene((ROOT / "configs" / "twin" / "full.yaml").read_text())
    t0 = time.perf_counter()
    world = TwinWorld(scene)
    t_world = time.perf_counter() - t0
    reps = 2 if args.quick else 5
    times = world.daylight_times("2024-05-01")
    pick = times[len(times) // 2: len(times) // 2 + reps]
    out = {"benchmark": "twin", "quick": args.quick, "repetitions": reps,
           "cpu": platform.processor() or platform.machine(), "cores_used": 1,
           "world_build_s": round(t_world, 3),
           "load_average_1min_at_start": round(os.getloadavg()[0], 2),
           "cpu_count": os.cpu_count()}
    for cam_id in ("usi1", "tsi1"):
        cam = scene.camera(cam_id)
        t0 = time.perf_counter()
        view = prepare_camera(cam)
        fixed = fixed_pattern(cam, seed=scene.seed) if cam.kind == "usi" else None
        t_prep = time.perf_counter() - t0
        states = [world.state(t) for t in pick]
        if cam.kind == "usi":  # warm the numba kernels of the merge outside the timing
            f = render_frame(view, states[0], scene, fixed=fixed)
            process_raw_bracket(np.stack(f.raw), cam.exposure_times_s, bayer_pattern="RGGB",
                                full_scale=4095, dark=fixed[0], flat=fixed[1])
        t_render = t_merge = 0.0
        for st in states:
            t0 = time.perf_counter()
            f = render_frame(view, st, scene, fixed=fixed)
            t_render += time.perf_counter() - t0
            if cam.kind == "usi":
                t0 = time.perf_counter()
                process_raw_bracket(np.stack(f.raw), cam.exposure_times_s,
                                    bayer_pattern="RGGB", full_scale=4095, dark=fixed[0],
                                    flat=fixed[1])
                t_merge += time.perf_counter() - t0
        w, h = cam.image_size
        per = (t_render + t_merge) / reps
        out[f"{cam.kind}_{w}x{h}"] = {
            "camera_prepare_s": round(t_prep, 3),
            "render_s_per_image": round(t_render / reps, 3),
            "hdr_merge_s_per_image": round(t_merge / reps, 3) if cam.kind == "usi" else None,
            "images_per_second_per_core": round(1.0 / per, 3),
        }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
