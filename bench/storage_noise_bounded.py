"""Benchmark: noise-bounded HDR storage on twin images; bytes, error against the noise, and its
effect on detection and motion (prints JSON, fails nothing).

Renders ``--images`` consecutive USI frames (1748 x 1748, three 12-bit raw exposures with the
twin sensor's shot, read and fixed-pattern noise, seed chapter 2) of ``configs/twin/full.yaml``
(broken cumulus under thin cirrus) around noon, merges them with
``skycast.imaging.pipeline.process_raw_bracket`` and stores each image

- losslessly (``skycast.imaging.encode.to_uint16``), and
- noise-bounded (:func:`skycast.imaging.pipeline.noise_bounded_codes`) at each
  ``--fractions`` (the step bound as a fraction of each pixel's predicted noise, eq. 2.7).

It prints, per variant: MB per image under the archive's lossless codec (Blosc LZ4 bit shuffle),
under the previous noise-bounded cubes' codec (Blosc Zstd 5 bit shuffle) and under the
predictive codec that noise-bounded cubes are now written with
(``skycast.storage.hdr_codec``, checked to decode bit for bit, with its encode and decode CPU
milliseconds per image); the largest and RMS error
as a fraction of the predicted pixel noise; GB per camera-month (43,200 images: 30 days x 12
daylight hours at 30 s); the share of sky pixels whose class (the detection default method,
sun disc left out) differs from the lossless image's; the cloud-fraction difference; and the
difference of the motion vectors (the motion default method on the red-blue ratio images of
consecutive frames) [px per frame]. Fails nothing.

    python bench/storage_noise_bounded.py [--images 4] [--fractions 0.5,1,2] [--quick]

``--quick``: 512 px frames, two images (a smoke run).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MONTH_IMAGES = 30 * 12 * 120  # 30 days x 12 daylight hours at 30 s


def _mb(codes: np.ndarray, cname: str) -> float:
    from numcodecs import Blosc

    b = Blosc(cname=cname, clevel=5, shuffle=Blosc.BITSHUFFLE)
    return len(b.encode(np.ascontiguousarray(codes))) / 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, default=4)
    ap.add_argument("--fractions", default="0.5,1,2")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    import cv2

    from skycast.config import QuantisationConfig
    from skycast.detect.frame import detect_frame
    from skycast.imaging import encode
    from skycast.imaging.pipeline import noise_bounded_codes, process_raw_bracket
    from skycast.imaging.quantise import pixel_noise_counts
    from skycast.motion.interface import DEFAULT_METHOD as MOTION_DEFAULT
    from skycast.motion.interface import get_method
    from skycast.storage.hdr_codec import decode_images, encode_images
    from skycast.twin.generate import render_frame
    from skycast.twin.render import fixed_pattern, prepare_camera
    from skycast.twin.scene import parse_scene
    from skycast.twin.world import TwinWorld

    text = (ROOT / "configs" / "twin" / "full.yaml").read_text()
    scene = parse_scene(text)
    n_img = 2 if args.quick else max(2, args.images)
    if args.quick:
        cams = [c.model_copy(update={"image_size": (512, 512)}) if c.id == "usi1" else c
                for c in scene.cameras]
        scene = scene.model_copy(update={"cameras": cams})
    fractions = [float(x) for x in args.fractions.split(",")]
    world = TwinWorld(scene)
    cam = scene.camera("usi1")
    view = prepare_camera(cam)
    fixed = fixed_pattern(cam, seed=scene.seed)
    times = world.daylight_times("2024-05-01")
    pick = times[len(times) // 2: len(times) // 2 + n_img]
    w, h = cam.image_size
    yy, xx = np.mgrid[0:h, 0:w]
    r0 = cam.horizon_radius_px
    cx, cy = cam.principal_point
    sky = (xx - cx) ** 2 + (yy - cy) ** 2 <= (0.95 * r0) ** 2
    rads = []
    for t in pick:
        fr = render_frame(view, world.state(t), scene, fixed=fixed)
        rads.append(process_raw_bracket(np.stack(fr.raw), cam.exposure_times_s,
                                        bayer_pattern=cam.bayer_pattern, full_scale=4095,
                                        dark=fixed[0], flat=fixed[1]))
    variants: dict[str, list] = {"lossless": []}
    t_q = {}
    noise = [pixel_noise_counts(r, cam.exposure_times_s, full_scale=4095,
                                bayer_pattern=cam.bayer_pattern) for r in rads]
    for r in rads:
        variants["lossless"].append(encode.to_uint16(r))
    for f in fractions:
        q = QuantisationConfig(noise_fraction=f)
        key = f"noise_bounded_{f:g}"
        variants[key] = []
        t0 = time.perf_counter()
        for r in rads:
            variants[key].append(noise_bounded_codes(r, cam.exposure_times_s, q, full_scale=4095,
                                                     bayer_pattern=cam.bayer_pattern))
        t_q[key] = (time.perf_counter() - t0) / len(rads)
    motion = get_method(MOTION_DEFAULT)

    def classify(codes, scale):
        rad = encode.from_uint16(codes, scale)
        return detect_frame(rad, encoding="linear", sky=sky, sun_px_per_deg=r0 / 90.0)

    def ratio_small(fr):
        rr = np.nan_to_num(fr.ratio, nan=0.0).astype(np.float32)
        return cv2.resize(rr, (256, 256), interpolation=cv2.INTER_AREA)

    base = [classify(c, s) for c, s in variants["lossless"]]
    base_uv = [motion(ratio_small(base[i]), ratio_small(base[i + 1]), 1.0, spacing_m=1.0)
               for i in range(len(base) - 1)]
    out = {"benchmark": "storage_noise_bounded", "quick": args.quick, "images": n_img,
           "image_px": [w, h], "scene": "configs/twin/full.yaml", "cpu": platform.processor()
           or platform.machine(), "cpu_count": os.cpu_count(),
           "load_average_1min_at_start": round(os.getloadavg()[0], 2), "variants": {}}
    for key, items in variants.items():
        mb_lz4 = float(np.mean([_mb(c, "lz4") for c, _ in items]))
        mb_zstd = float(np.mean([_mb(c, "zstd") for c, _ in items]))
        rel = []
        for (c, s), (c0, _), nz in zip(items, variants["lossless"], noise, strict=True):
            ok = c0 != encode.FILL_VALUE
            rel.append((np.abs(c.astype(float) - c0)[ok] * s) / nz[ok])
        rel = np.concatenate(rel)
        sizes, t_enc, t_dec = [], [], []
        for c, _ in items:
            t0 = time.process_time()
            blob = encode_images(c[None], cam.bayer_pattern)
            t1 = time.process_time()
            back = decode_images(blob, (1, *c.shape))
            t_dec.append(time.process_time() - t1)
            t_enc.append(t1 - t0)
            if not np.array_equal(back[0], c):
                raise SystemExit(f"{key}: the predictive codec did not round-trip")
            sizes.append(len(blob) / 1e6)
        mb_pred = float(np.mean(sizes))
        row = {"mb_per_image_predictive": round(mb_pred, 3),
               "gb_per_camera_month_predictive": round(mb_pred * MONTH_IMAGES / 1e3, 1),
               "predictive_encode_cpu_ms": round(1e3 * float(np.mean(t_enc)), 1),
               "predictive_decode_cpu_ms": round(1e3 * float(np.mean(t_dec)), 1),
               "mb_per_image_lz4": round(mb_lz4, 3), "mb_per_image_zstd5": round(mb_zstd, 3),
               "gb_per_camera_month_zstd5": round(mb_zstd * MONTH_IMAGES / 1e3, 1),
               "gb_per_camera_month_lz4": round(mb_lz4 * MONTH_IMAGES / 1e3, 1),
               "max_error_over_noise": round(float(rel.max()), 4),
               "rms_error_over_noise": round(float(np.sqrt(np.mean(rel ** 2))), 4)}
        if key != "lossless":
            row["quantise_ms_per_image"] = round(1e3 * t_q[key], 1)
            frs = [classify(c, s) for c, s in items]
            changed, dcf = [], []
            for a, b in zip(frs, base, strict=True):
                m = (a.classes != 255) & (b.classes != 255)
                changed.append(float((a.classes[m] != b.classes[m]).mean()))
                dcf.append(abs(a.total_cloud_fraction - b.total_cloud_fraction))
            duv = []
            for i in range(len(frs) - 1):
                e = motion(ratio_small(frs[i]), ratio_small(frs[i + 1]), 1.0, spacing_m=1.0)
                duv.append(float(np.hypot(e.u_ms - base_uv[i].u_ms, e.v_ms - base_uv[i].v_ms)))
            row.update({"class_changed_fraction": round(float(np.mean(changed)), 6),
                        "cloud_fraction_abs_diff": round(float(np.max(dcf)), 6),
                        "motion_vector_diff_px_per_frame": round(float(np.max(duv)), 4),
                        "motion_speed_lossless_px_per_frame": round(float(np.mean(
                            [e.speed_ms for e in base_uv])), 3)})
        out["variants"][key] = row
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
