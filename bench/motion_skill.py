"""Skill of the motion methods on the synthetic twin (the figures of docs/MOTION.md).

1. **Velocity against truth** on the single-layer twin scenes (``configs/twin/motion-*.yaml``)
   and the two-layer demo scene: cloud maps of the HDR red-blue ratio at the true layer height
   through the true camera model; median |speed error| [%] and |direction error| [deg] of each
   method's per-pair vector over the day; the NCC vectors' two-layer split (pooled over five
   pairs) on the demo scene against both truth layers, with tiles every 8 cells and every
   ``skycast.motion.layers.LAYER_VECTOR_STEP_PX`` (``layers_by_step_px``; ``layers`` is the
   latter, the motion stage's).
2. **Filter** (eq. 4.2): standard deviation of raw and filtered u, v over the steady part of
   the cumulus day, and the time the filtered series takes to cover 63 % of a 3 m/s step
   (synthetic step added to the measured raw series).
3. **Advection against persistence**, per method and horizon, with masks from the detector
   (``skycast.detect`` default method, no truth): the demo scene's usi1 previews exported as
   JPEGs and run through ``skycast motion-folder`` (no calibration, assumed equisolid
   geometry). The detector's masks are also scored against the truth class rasters (the
   ceiling mask errors put on any agreement score).

    python bench/motion_skill.py --twin-dir /tmp/motion_twin     # generates missing archives
    python bench/motion_skill.py --quick                          # fewer pairs, fast methods

Prints one JSON object; fails nothing.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SITE = "twin-ucsd"
SCENES = {"motion-cumulus": "single cumulus 1500 m (7, -4) m/s",
          "motion-altocumulus": "single altocumulus 3500 m (-9, 12) m/s",
          "demo": "cumulus 1400 m (6, 3) m/s under cirrus 7000 m (14, 4) m/s"}


def _archive(twin_dir: Path, scene: str) -> str:
    path = twin_dir / f"{scene}.zarr"
    if not path.exists():
        subprocess.run([sys.executable, "-m", "skycast.flows.cli", "twin", "generate",
                        str(ROOT / "configs" / "twin" / f"{scene}.yaml"), "--start",
                        "2024-05-01", "--days", "1", "--out", str(path), "--engine", "local"],
                       check=True, stdout=subprocess.DEVNULL)
    return str(path)


def _on_time(da):
    """A truth product aligned with the image cube (dim ``slot``, coordinate ``time``) on
    ``time``, as the images are."""
    return da.swap_dims(slot="time") if "slot" in da.dims else da


def _maps(archive: str, n_pairs: int, height_m: float | None = None):
    from skycast.camera.model import CameraModel
    from skycast.detect.frame import red_blue_ratio
    from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector
    from skycast.storage.archive import Archive
    from skycast.storage.image_cube import decode_radiance

    arc = Archive(archive, "r")
    model = CameraModel.from_dict(json.loads(
        arc.product(SITE, "truth_camera/usi1").attrs["camera_model"]))
    lay = arc.product(SITE, "truth_layers").load()
    H = float(height_m or lay["cloud_base_height"].values[0, 0])
    proj = CloudMapProjector(model, H, CloudMapGrid.covering(H, max_zenith_deg=75, n=256))
    ds = arc.images(SITE, "usi1")
    cls = _on_time(arc.product(SITE, "truth_cloud_class/usi1")["cloud_class"])
    n = min(ds.sizes["time"], n_pairs + 1)
    maps = []
    for i in range(n):
        img = decode_radiance(ds["image"].isel(time=i).values,
                              ds["scale_factor"].isel(time=i).values)
        rbr = red_blue_ratio(img, encoding="linear")
        rbr[cls.sel(time=ds["time"].values[i]).values == 255] = np.nan
        maps.append(proj.to_map(rbr))
    t = (ds["time"].values[:n] - ds["time"].values[0]) / np.timedelta64(1, "s")
    return maps, t.astype(float), proj.grid.spacing_m, H, lay


def _err(u, v, ut, vt):
    sp = np.abs(np.hypot(u, v) / np.hypot(ut, vt) - 1) * 100
    dd = np.abs((np.degrees(np.arctan2(u, v) - np.arctan2(ut, vt)) + 180) % 360 - 180)
    return sp, dd


def velocity_skill(twin_dir: Path, methods: list[str], n_pairs: int) -> dict:
    import cv2

    from skycast.motion.filter import filter_series
    from skycast.motion.interface import get_method

    cv2.setNumThreads(1)
    out: dict = {}
    for scene in SCENES:
        maps, t, dx, H, lay = _maps(_archive(twin_dir, scene), n_pairs)
        ut, vt = float(lay["u"].values[0, 0]), float(lay["v"].values[0, 0])
        res = {}
        for m in methods:
            fn = get_method(m)
            t0 = time.perf_counter()
            est = [fn(maps[i], maps[i + 1], t[i + 1] - t[i], spacing_m=dx)
                   for i in range(len(maps) - 1)]
            ms = (time.perf_counter() - t0) / len(est) * 1e3
            u = np.array([e.u_ms for e in est])
            v = np.array([e.v_ms for e in est])
            sp, dd = _err(u, v, ut, vt)
            row = {"median_speed_err_pct": round(float(np.nanmedian(sp)), 2),
                   "median_dir_err_deg": round(float(np.nanmedian(dd)), 2),
                   "p90_speed_err_pct": round(float(np.nanpercentile(sp, 90)), 2),
                   "pairs": len(est), "ms_per_pair_contended": round(ms, 1)}
            if scene == "motion-cumulus":
                n = np.array([e.n_vectors for e in est])
                cf = np.full(len(est), 0.4)
                uf, vf, _ = filter_series(t[1:], u, v, n_raw=n, cloud_fraction=cf)
                steady = t[1:] > 600
                row["std_u_raw"] = round(float(np.nanstd(u[steady])), 3)
                row["std_u_filtered"] = round(float(np.nanstd(uf[steady])), 3)
                row["std_v_raw"] = round(float(np.nanstd(v[steady])), 3)
                row["std_v_filtered"] = round(float(np.nanstd(vf[steady])), 3)
                # lag: the measured raw series with a 3 m/s step in u at its middle
                k = len(u) // 2
                us = u + np.where(np.arange(len(u)) >= k, 3.0, 0.0)
                uf2, _, _ = filter_series(t[1:], us, v, n_raw=n, cloud_fraction=cf,
                                          min_step_tolerance_ms=4.0)
                base = np.nanmean(uf2[max(0, k - 10):k])
                hit = np.flatnonzero(uf2[k:] >= base + 0.63 * 3.0)
                row["step_63pct_s"] = float(t[1:][k + hit[0]] - t[1:][k]) if hit.size else None
            res[m] = row
        out[scene] = {"truth": SCENES[scene], "map_height_m": H, "spacing_m": round(dx, 1),
                      "methods": res}
        if scene == "demo":
            from skycast.motion.layers import LAYER_VECTOR_STEP_PX

            by_step = {str(s): _layer_split(maps, t, dx, H, lay, step_px=s)
                       for s in sorted({8, LAYER_VECTOR_STEP_PX})}
            out[scene]["layers"] = by_step[str(LAYER_VECTOR_STEP_PX)]
            out[scene]["layers_by_step_px"] = by_step
    return out


def _layer_split(maps, t, dx, H, lay, *, step_px: int) -> dict:
    """The two-layer split of NCC vectors (tiles every ``step_px`` cells) pooled over five
    pairs, against both truth layers."""
    from skycast.motion.cloudmap import smooth_map
    from skycast.motion.layers import resolve_layers
    from skycast.motion.ncc import TileVectors, ncc_vectors

    vecs = [ncc_vectors(smooth_map(maps[i], 1.0), smooth_map(maps[i + 1], 1.0),
                        t[i + 1] - t[i], spacing_m=dx, step_px=step_px)
            for i in range(len(maps) - 1)]
    hs = lay["cloud_base_height"].values[0]
    truth = [(lay["u"].values[0, k] * H / hs[k], lay["v"].values[0, k] * H / hs[k])
             for k in range(len(hs))]
    found2 = 0
    errs = {str(lay["layer"].values[k]): [] for k in range(len(hs))}
    for i in range(2, len(vecs) - 2):
        w = vecs[i - 2: i + 3]
        f = {k: np.concatenate([getattr(v, k) for v in w]) for k in
             ("row", "col", "d_row", "d_col", "u_ms", "v_ms", "corr", "flags")}
        cat = TileVectors(**f, n_tiles=0, dt_s=30.0, spacing_m=dx)
        L = resolve_layers(cat)
        if len(L) == 2:
            found2 += 1
        for k, (ut, vt) in enumerate(truth):
            best = min(L, key=lambda x: np.hypot(x.u_ms - ut, x.v_ms - vt), default=None)
            if best is not None:
                sp, dd = _err(best.u_ms, best.v_ms, ut, vt)
                errs[str(lay["layer"].values[k])].append((float(sp), float(dd)))
    return {"windows": len(vecs) - 4, "two_layers_found": found2,
            "truth_apparent_ms": [[round(a, 2), round(b, 2)] for a, b in truth],
            "median_err": {k: {"speed_pct": round(float(np.median([e[0] for e in v])), 1),
                               "dir_deg": round(float(np.median([e[1] for e in v])), 1)}
                           for k, v in errs.items() if v}}


def advection_skill(twin_dir: Path, methods: list[str], quick: bool) -> dict:
    """Folder mode on the demo twin's usi1 previews (detector masks) per method and horizon."""
    import cv2
    import pandas as pd

    from skycast.storage.archive import Archive
    from skycast.tasks.motion_folder import run_motion_folder

    arc = Archive(_archive(twin_dir, "demo"), "r")
    ds = arc.previews(SITE, "usi1")
    n = 60 if quick else ds.sizes["time"]
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n):
            img = ds["preview"].isel(time=i).values
            name = pd.Timestamp(ds["time"].values[i]).strftime("%Y-%m-%d_%H_%M_%S.jpg")
            cv2.imwrite(str(Path(tmp) / name), img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
        for m in methods:
            t0 = time.perf_counter()
            r = run_motion_folder(tmp, "%Y-%m-%d_%H_%M_%S.jpg", [1, 2, 5, 10], method=m)
            out[m] = {"advected": [round(x, 4) for x in r["advected_agreement"]],
                      "persistence": [round(x, 4) for x in r["persistence_agreement"]],
                      "n_pairs": r["n_pairs"], "mean_cloud_fraction":
                      round(r["mean_cloud_fraction"], 3),
                      "seconds_contended": round(time.perf_counter() - t0, 1)}
        out["detector_vs_truth"] = _mask_accuracy(tmp, arc, ds, n)
    return {"images": n, "horizons_min": [1, 2, 5, 10], "methods": out}


def _mask_accuracy(folder: str, arc, ds, n: int) -> dict:
    """Agreement of the folder-mode detector masks with the truth (thin + thick = cloud)."""
    import cv2

    from skycast.motion.folder import estimate_geometry, prepare_frame
    from skycast.storage.image_folder import list_timed_images, read_rgb

    paths = [im.path for im in list_timed_images(folder, "%Y-%m-%d_%H_%M_%S.jpg").images]
    geom = estimate_geometry([read_rgb(p) for p in paths[:: max(1, len(paths) // 15)]])
    cls = _on_time(arc.product(SITE, "truth_cloud_class/usi1")["cloud_class"]).sortby("time")
    acc, cf_det, cf_true = [], [], []
    for i in range(0, n, max(1, n // 20)):
        fr = prepare_frame(read_rgb(paths[i]), geom)
        truth = cls.isel(time=i).values
        tr = cv2.resize(truth, fr.mask.shape[::-1], interpolation=cv2.INTER_NEAREST)
        sel = (fr.mask != 255) & (tr != 255)
        acc.append(float(np.mean(fr.mask[sel] == (tr[sel] > 0))))
        cf_det.append(float(np.mean(fr.mask[sel] == 1)))
        cf_true.append(float(np.mean(tr[sel] > 0)))
    return {"pixel_agreement": round(float(np.mean(acc)), 3),
            "cloud_fraction_detector": round(float(np.mean(cf_det)), 3),
            "cloud_fraction_truth": round(float(np.mean(cf_true)), 3), "frames": len(acc)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--twin-dir", default=None, help="Folder of the twin archives (made if "
                    "missing)")
    ap.add_argument("--methods", default=None, help="Comma-separated (default: all fast ones)")
    ap.add_argument("--skip-advection", action="store_true")
    args = ap.parse_args()
    from skycast.motion.interface import method_names

    fast = ["ncc", "dis", "farneback"]
    methods = args.methods.split(",") if args.methods else (
        fast if args.quick else fast + ["pysteps-lucaskanade"])
    assert set(methods) <= set(method_names())
    twin_dir = Path(args.twin_dir or tempfile.mkdtemp(prefix="motion_twin_"))
    twin_dir.mkdir(parents=True, exist_ok=True)
    res = {"velocity": velocity_skill(twin_dir, methods, 12 if args.quick else 80)}
    if not args.skip_advection:
        res["advection"] = advection_skill(twin_dir, [m for m in methods if m in fast],
                                           args.quick)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
