"""Benchmark: stereo cloud heights, speed and accuracy against the twin (prints JSON, fails nothing).

1. Speed: one 1000 x 1000 rectified pseudo-image pair of the twin (two cameras 1 km apart,
   search range 250 m - 10 km, the default) matched by the seed's dynamic programming (41 x 41
   NCC volume + Algorithm 5 + filters + triangulation) on one core, and OpenCV StereoSGBM on the
   same rectified pair; their ratio. The rectification / pseudo-image sampling is timed apart,
   and so is the first call, which loads the compiled kernels (on a 200 x 200 pair).
2. Accuracy: DP, SGBM and GPM on twin pairs over baselines 0.1-2 km, heights 0.5-8 km and four
   textures (``skycast.height.twin_pairs``), plus one two-layer case: median and 80th-percentile
   absolute relative height error, points, seconds; ``b_over_h`` for the error against the
   base-to-height ratio.

    python bench/stereo.py [--quick] [--json-out FILE] [--skip-speed] [--skip-accuracy]

``--quick`` uses a 400 x 400 pair and a 2 x 2 x 1 sweep (CI). Wall times on a shared machine are
contended: the output records the load average and the process CPU times beside them.
"""

from __future__ import annotations

import os

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
for _v in _THREAD_VARS:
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


def _clean(v):
    """JSON-safe, floats to 5 decimals."""
    from skycast.jsonable import clean_json

    return clean_json(v, digits=5)


def speed(size: int) -> dict:
    """DP and SGBM on one size x size rectified pair of the twin (1 km baseline)."""
    import cv2

    cv2.setNumThreads(1)
    from skycast.height.dense import match_rectified, points_from_rows
    from skycast.height.filters import expected_slope, segment_filter
    from skycast.height.pair import prepare_rectified
    from skycast.height.pseudo_camera import PseudoView, auto_views
    from skycast.height.sgbm import sgbm_rows
    from skycast.height.twin_pairs import layer, render_pair, stereo_scene

    f1, f2 = render_pair(stereo_scene(1000.0, [layer(1500.0, "cumulus")], size_px=900))
    c1, c2 = f1.camera.position, f2.camera.position
    a, b = auto_views(c1, c2, height_range_m=(250.0, 10000.0), nominal_height_m=1500.0)
    fov = max(a.fov_h_deg, a.fov_v_deg)
    views = (PseudoView(0.0, a.azimuth_deg, fov, fov, size, size, a.offset),
             PseudoView(0.0, b.azimuth_deg, fov, fov, size, size, b.offset))
    kw = dict(cloud1=f1.cloud_class, cloud2=f2.cloud_class, views=views)
    # load (or compile) the numba kernels on a small pair first: timed apart as a one-off
    t0 = time.perf_counter()
    small = tuple(PseudoView(0.0, v.azimuth_deg, fov, fov, 200, 200, v.offset) for v in (a, b))
    match_rectified(prepare_rectified(f1.radiance, f2.radiance, f1.camera, f2.camera,
                                      **(kw | {"views": small})))
    t_warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    rect = prepare_rectified(f1.radiance, f2.radiance, f1.camera, f2.camera, **kw)
    t_rect = time.perf_counter() - t0
    band = rect.k_lo <= rect.k_hi
    t0, p0 = time.perf_counter(), time.process_time()
    m = match_rectified(rect)
    t_match, p_match = time.perf_counter() - t0, time.process_time() - p0
    t0, p0 = time.perf_counter(), time.process_time()
    keep = segment_filter(m, expected_slope(rect.k_mid), min_score=0.5) & rect.cloud1
    rows, cols = np.nonzero(keep)
    pts, *_ = points_from_rows(rect, rows, cols, m.row2[rows, cols])
    t_tri, p_tri = time.perf_counter() - t0, time.process_time() - p0
    t0, p0 = time.perf_counter(), time.process_time()
    row2 = sgbm_rows(rect)
    t_sgbm, p_sgbm = time.perf_counter() - t0, time.process_time() - p0
    ok = np.isfinite(row2) & rect.cloud1
    r2, c2_ = np.nonzero(ok)
    pts_s, *_ = points_from_rows(rect, r2, c2_, row2[r2, c2_])
    t_dp = t_match + t_tri
    return {
        "pseudo_image_px": list(rect.img1.shape),
        "band_shifts_px": int(rect.k_hi[band].max() - rect.k_lo[band].min() + 1),
        "median_band_px": float(np.median((rect.k_hi - rect.k_lo)[band] + 1)),
        "cloud_pixels": int(rect.cloud1.sum()),
        "rectify_and_sample_s": t_rect, "kernel_load_and_200px_pair_s": t_warm,
        "dp_match_s": t_match, "dp_filter_triangulate_s": t_tri, "dp_total_s": t_dp,
        "sgbm_s": t_sgbm, "dp_over_sgbm": t_dp / t_sgbm if t_sgbm > 0 else None,
        "cpu_seconds": {"dp_match": p_match, "dp_filter_triangulate": p_tri,
                        "dp_total": p_match + p_tri, "sgbm": p_sgbm,
                        "dp_over_sgbm": (p_match + p_tri) / p_sgbm if p_sgbm > 0 else None},
        "dp_points": int(pts.shape[0]), "sgbm_points": int(pts_s.shape[0]),
        "dp_median_height_m": float(np.median(pts[:, 2])) if len(pts) else None,
        "sgbm_median_height_m": float(np.median(pts_s[:, 2])) if len(pts_s) else None,
        "true_height_m": 1500.0,
        "threads": {"cv2": cv2.getNumThreads(),
                    **{v: os.environ.get(v) for v in _THREAD_VARS}},
    }


def _errors(res, truth) -> dict:
    h = res.heights_m
    if h.size == 0:
        return {"median_abs_rel": None, "p80_abs_rel": None, "n_points": 0,
                "seconds": res.seconds}
    e = np.abs(h - truth) / truth
    return {"median_abs_rel": float(np.median(e)), "p80_abs_rel": float(np.percentile(e, 80)),
            "median_rel": float(np.median((h - truth) / truth)), "n_points": int(h.size),
            "seconds": float(res.seconds)}


def accuracy(quick: bool, fisheye_px: int) -> dict:
    from skycast.errors import BadInputError
    from skycast.height.interface import get_method
    from skycast.height.twin_pairs import layer, render_pair, stereo_scene

    baselines = (250.0, 1000.0) if quick else (100.0, 500.0, 1000.0, 2000.0)
    heights = (1500.0, 4000.0) if quick else (500.0, 1500.0, 4000.0, 8000.0)
    textures = ("cumulus",) if quick else ("cumulus", "altocumulus", "stratocumulus", "cirrus")
    methods = ("dp", "sgbm", "gpm")
    rows = []
    for tex in textures:
        for b in baselines:
            for h in heights:
                f1, f2 = render_pair(stereo_scene(b, [layer(h, tex)], size_px=fisheye_px))
                for name in methods:
                    row = {"texture": tex, "baseline_m": b, "height_m": h, "b_over_h": b / h,
                           "method": name}
                    try:
                        res = get_method(name)(f1.radiance, f2.radiance, f1.camera, f2.camera,
                                               cloud1=f1.cloud_class, cloud2=f2.cloud_class)
                        row.update(_errors(res, h))
                    except BadInputError as exc:
                        row.update(error=str(exc))
                    rows.append(row)
                    print(f"# row {json.dumps(_clean(row))}", file=sys.stderr, flush=True)
    two = {}
    low = layer(1200.0, "cumulus", lid="low", seed=5) | {"cover_fraction": 0.3}
    high = layer(4500.0, "altocumulus", lid="high", seed=9)
    f1, f2 = render_pair(stereo_scene(800.0, [low, high], size_px=fisheye_px))
    for name in methods:
        res = get_method(name)(f1.radiance, f2.radiance, f1.camera, f2.camera,
                               cloud1=f1.cloud_class, cloud2=f2.cloud_class)
        two[name] = {"layers_m": [lay.height_m for lay in res.layers],
                     "fractions": [lay.fraction for lay in res.layers],
                     "seconds": res.seconds, "true_layers_m": [1200.0, 4500.0]}
    summary = {}
    for name in methods:
        sel = [r for r in rows if r["method"] == name and r.get("median_abs_rel") is not None]
        ok = [r for r in sel if r["b_over_h"] >= 0.1]
        lo = [r for r in sel if r["b_over_h"] < 0.1]
        summary[name] = {
            "pairs": len(sel),
            "b_over_h_ge_0.1": {
                "median_of_median_abs_rel": float(np.median([r["median_abs_rel"] for r in ok]))
                if ok else None,
                "worst_median_abs_rel": max((r["median_abs_rel"] for r in ok), default=None),
                "worst_p80_abs_rel": max((r["p80_abs_rel"] for r in ok), default=None),
                "pass_3pct_10pct": sum(r["median_abs_rel"] <= 0.03 and r["p80_abs_rel"] <= 0.10
                                       for r in ok), "n": len(ok)},
            "b_over_h_lt_0.1": {
                "median_of_median_abs_rel": float(np.median([r["median_abs_rel"] for r in lo]))
                if lo else None, "n": len(lo)},
            "mean_seconds": float(np.mean([r["seconds"] for r in sel])) if sel else None,
        }
    return {"fisheye_px": fisheye_px, "rows": rows, "two_layers": two, "summary": summary}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small pair and sweep (CI)")
    ap.add_argument("--json-out", type=Path, default=None, help="also write the JSON here")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-accuracy", action="store_true")
    args = ap.parse_args()
    out = {"benchmark": "stereo", "quick": args.quick,
           "cpu": platform.processor() or platform.machine(), "cores_used": 1,
           "cpu_count": os.cpu_count(),
           "load_average_1min_at_start": round(os.getloadavg()[0], 2)}
    if not args.skip_speed:
        out["speed"] = speed(400 if args.quick else 1000)
    if not args.skip_accuracy:
        out["accuracy"] = accuracy(args.quick, 240 if args.quick else 300)
    out["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
    text = json.dumps(_clean(out), indent=1)
    print(text)
    if args.json_out:
        args.json_out.parent.mkdir(parents=True, exist_ok=True)
        args.json_out.write_text(text + "\n")


if __name__ == "__main__":
    main()
