"""Advected (blended), advection-only and persistence agreement curves of ``motion-folder``.

Cases (``skycast.motion.synthetic.evolving_sequence``, 1-min JPEGs of an ideal equisolid
fisheye, 240 px, 70 images, detector masks as in folder mode):

- ``rigid``: a layer moving rigidly at (6, 2) m/s at 1500 m that barely evolves (advection
  must gain clearly);
- ``evolving``: the hard case: slow large-scale motion (2.5 m/s), the large scales decorrelating
  over an hour and a quarter of the variance in small fragments that live two minutes (truth
  persistence calibrated toward the real day's 0.864 / 0.822 / 0.769 / 0.739);
- ``shear``: the evolving case with ``du/dnorth`` = 1 m/s per km (not a rigid shift);
- ``two-layer``: the evolving case plus an independent layer at 4000 m moving at (-4, 6) m/s;
- ``boiling``: the hardest: clouds that barely drift (0.3 m/s) while 60 % of the variance lives
  in fragments of 2.5 min, the large scales decorrelating over 20 min, a fixed whitish haze band
  toward the horizon that the detector calls cloud, and an equidistant lens where folder mode
  assumes an equisolid one;
- ``calibrated``: two layers with their own wind, tuned so that the persistence of the
  detector's masks follows the real day's 0.864 / 0.822 / 0.769 / 0.739: small cumulus (outer
  scale 2 km, cover 0.35) at 1500 m moving at (5, 2) m/s, decorrelating over 15 min with a
  fifth of the variance in fragments of 2.5 min, under a nearly still (0.3, 0.1) m/s deck at
  4000 m (cover 0.55) that lives two hours, and the fixed haze band (the dynamic part has lost
  its memory by 5 min, the deck and the band hold the plateau).

``--twin-dir DIR`` adds the demo twin day's usi1 previews (as in bench/motion_skill.py; the
archive ``DIR/demo.zarr`` is generated when missing); ``--twin-scenes demo,motion-calibrated``
names the archive-twin scenes so run (``configs/twin/<id>.yaml``; ``motion-calibrated`` is the
archive twin's hard scene: short-lived cumulus under a slow deck).

    python bench/motion_curves.py [--cases rigid,evolving] [--twin-dir DIR] [--keep DIR]

``--keep DIR`` leaves each case's JPEGs in ``DIR/<case>`` (to run another version of
``skycast motion-folder`` on the same images).

Prints one JSON object: per case (synthetic cases) the truth persistence curve and the truth
advection curve (the truth mask carried along the true motion of each layer, evolution frozen:
what perfect vectors would score against the truth), and the
``motion-folder`` curves ``persistence``, ``advected`` (the blend), ``advection_only`` and
``advected - persistence`` per horizon.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

HORIZONS = [1, 2, 5, 10]
EVOLVING = dict(velocity_ms=(2.5, 0.8), evolution_s=4500.0, outer_scale_m=6000.0,
                inner_scale_m=600.0, fast_share=0.25, fast_evolution_s=120.0)
CASES = {
    "rigid": dict(velocity_ms=(6.0, 2.0), evolution_s=36000.0, outer_scale_m=4000.0),
    "evolving": EVOLVING,
    "shear": {**EVOLVING, "shear_per_s": 1e-3},
    "two-layer": {**EVOLVING, "cover": 0.55, "second_height_m": 4000.0,
                  "second_velocity_ms": (-4.0, 6.0), "second_cover": 0.3},
    "boiling": {**EVOLVING, "velocity_ms": (0.3, 0.1), "evolution_s": 1200.0,
                "fast_share": 0.6, "fast_evolution_s": 150.0, "haze_band": 0.9,
                "projection": "equidistant"},
    "calibrated": {**EVOLVING, "velocity_ms": (5.0, 2.0), "cover": 0.35, "outer_scale_m": 2000.0,
                   "inner_scale_m": 200.0, "evolution_s": 900.0, "fast_share": 0.2,
                   "fast_evolution_s": 150.0, "second_height_m": 4000.0,
                   "second_velocity_ms": (0.3, 0.1), "second_cover": 0.55,
                   "second_evolution_s": 7200.0, "haze_band": 0.9},
}


def _truth_persistence(seq, step: int = 1, advected: bool = False) -> list[float]:
    """Mean agreement of the truth mask at ``t + h`` with the truth at ``t`` (persistence) or,
    with ``advected``, with the truth at ``t`` carried along the true motion (perfect-vector
    advection, ``SyntheticSequence.truth_advected``), within 75 deg zenith."""
    from skycast.motion.synthetic import _layer_coords

    zen = _layer_coords(seq.truth[0].shape[0], 1500.0)[0]
    sel = np.isfinite(zen) & (zen <= 75.0)
    out = []
    for lag in HORIZONS:
        k = int(round(lag * 60 / (seq.times_s[1] - seq.times_s[0])))
        src = seq.truth_advected[60.0 * lag] if advected else seq.truth
        a = [np.mean(src[i][sel] == seq.truth[i + k][sel])
             for i in range(0, len(seq.truth) - k, step)]
        out.append(round(float(np.mean(a)), 4))
    return out


def _curves(r: dict) -> dict:
    adv, per = r["advected_agreement"], r["persistence_agreement"]
    return {"persistence": [round(x, 4) for x in per],
            "advected": [round(x, 4) for x in adv],
            "advection_only": [round(x, 4) for x in r["advection_only_agreement"]],
            "advected_minus_persistence": [round(a - p, 4) for a, p in zip(adv, per,
                                                                           strict=True)],
            "blend_weight_mean": [round(x, 3) for x in r["blend_weight_mean"]],
            "n_pairs": r["n_pairs"], "mean_cloud_fraction": round(r["mean_cloud_fraction"], 3),
            "n_qc_screened": r["n_qc_screened"],
            "median_motion_cells_per_min": round(r["median_motion_cells_per_min"], 2),
            "share_pairs_two_layers": round(r["share_pairs_two_layers"], 3),
            "median_layer_speeds_cells_per_min": [round(x, 2) for x in
                                                  r["median_layer_speeds_cells_per_min"]],
            "seconds": r["seconds"]}


def apparent_speeds_cells_per_min(name: str) -> list[float]:
    """Each layer's true speed as folder mode sees it: on its map at 1000 m (``H / H'`` times
    the wind, eq. 6.1) in cells per minute of that map (first layer first)."""
    from skycast.motion.cloudmap import CloudMapGrid
    from skycast.motion.folder import ASSUMED_HEIGHT_M, MAX_ZENITH_DEG
    from skycast.motion.synthetic import evolving_sequence

    kw = CASES[name]
    dx = CloudMapGrid.covering(ASSUMED_HEIGHT_M, max_zenith_deg=MAX_ZENITH_DEG, n=256).spacing_m
    h1 = evolving_sequence.__kwdefaults__["height_m"]
    out = [float(np.hypot(*kw["velocity_ms"])) * ASSUMED_HEIGHT_M / h1 * 60.0 / dx]
    if kw.get("second_height_m"):
        out.append(float(np.hypot(*kw["second_velocity_ms"])) * ASSUMED_HEIGHT_M
                   / kw["second_height_m"] * 60.0 / dx)
    return [round(float(x), 2) for x in out]


def synthetic_case(name: str, n_frames: int, seed: int, keep: str | None = None) -> dict:
    import cv2

    from skycast.motion.synthetic import evolving_sequence
    from skycast.tasks.motion_folder import run_motion_folder

    seq = evolving_sequence(n_frames, 60.0, image_px=240, seed=seed,
                            truth_advection_s=tuple(60.0 * h for h in HORIZONS), **CASES[name])
    with tempfile.TemporaryDirectory() as tmp:
        if keep:
            tmp = str(Path(keep) / name)
            Path(tmp).mkdir(parents=True, exist_ok=True)
        for t, img in zip(seq.times_s, seq.images, strict=True):
            s = int(t)
            name_t = f"2024-05-01_{12 + s // 3600:02d}_{s // 60 % 60:02d}_{s % 60:02d}.jpg"
            cv2.imwrite(str(Path(tmp) / name_t), img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
        r = run_motion_folder(tmp, "%Y-%m-%d_%H_%M_%S.jpg", HORIZONS)
    tm = [m[m != 255] for m in seq.truth]
    return {"truth_persistence": _truth_persistence(seq),
            "truth_advection": _truth_persistence(seq, advected=True),
            "true_apparent_speeds_cells_per_min": apparent_speeds_cells_per_min(name),
            "truth_cloud_fraction": round(float(np.mean([np.mean(m == 1) for m in tm])), 3),
            **_curves(r)}


def twin_case(twin_dir: Path, scene: str = "demo") -> dict:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import cv2
    import pandas as pd
    from motion_skill import SITE, _archive

    from skycast.storage.archive import Archive
    from skycast.tasks.motion_folder import run_motion_folder

    arc = Archive(_archive(twin_dir, scene), "r")
    ds = arc.previews(SITE, "usi1")
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(ds.sizes["time"]):
            img = ds["preview"].isel(time=i).values
            name = pd.Timestamp(ds["time"].values[i]).strftime("%Y-%m-%d_%H_%M_%S.jpg")
            cv2.imwrite(str(Path(tmp) / name), img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
        r = run_motion_folder(tmp, "%Y-%m-%d_%H_%M_%S.jpg", HORIZONS)
    return {"images": int(ds.sizes["time"]), **_curves(r)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--twin-dir", default=None)
    ap.add_argument("--twin-scenes", default="demo",
                    help="Archive-twin scenes (configs/twin/<id>.yaml) run with --twin-dir")
    ap.add_argument("--frames", type=int, default=70)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--keep", default=None, help="Keep the cases' JPEGs under this folder")
    args = ap.parse_args()
    out: dict = {"horizons_min": HORIZONS, "frames": args.frames, "seed": args.seed,
                 "cases": {}}
    for c in [c for c in args.cases.split(",") if c]:
        out["cases"][c] = synthetic_case(c, args.frames, args.seed, args.keep)
        print(json.dumps({c: out["cases"][c]}), file=sys.stderr, flush=True)
    if args.twin_dir:
        for scene in [s for s in args.twin_scenes.split(",") if s]:
            out["cases"][f"twin-{scene}"] = twin_case(Path(args.twin_dir), scene)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
