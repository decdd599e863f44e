"""Accuracy of the sun-based calibration on real data; prints JSON, fails nothing.

1. Stanford SKIPP'D sun track (``shared/data/sun-tracks``; yuhao-nie/Cloud-dection-in-sky-images,
   MIT): 461 sun centres on 4 clear days of 2017, 64 x 64 px images, positions rounded to whole
   pixels. Reported: RMSE/MAE/STD (eq. 3.25) of every stage on all days; the held-out day
   2017-10-22 (fit on the other three days, error on it; never used for tuning); the
   leave-one-day-out errors of all four days; and the measurement error STD_m / RMSD_m of the
   per-day 9th-order polynomial (eq. 3.19).
2. WAHRSIS 4 (``shared/data/wahrsis-stereo``; Savoy et al., BSD-3): the sun detected in the low
   exposure versus the sun pixel predicted from the published geometry (``geometry.yaml``:
   circle centre and radius, equisolid lens, rotation and translation, used as in the authors'
   code: north-east-down world, camera ray R^T (ray - t)), in pixels and degrees.

``--figures DIR`` also writes ``calib_real_residuals.png`` (fitted versus detected sun track and
residuals per day).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from skycast.times import to_utc

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
DATA = Path(os.environ.get("SKYCAST_SHARED_DATA", ROOT.parent / "shared" / "data"))
STANFORD = (37.424107, -122.174199, 30.0)
HOLDOUT = "2017-10-22"


def stanford(figures: Path | None) -> dict:
    from skycast.camera.calibrate import calibrate
    from skycast.camera.solar import solar_hour_angle, sun_position
    from skycast.camera.track import error_metrics, measurement_error

    d = DATA / "sun-tracks"
    c = np.load(d / "csl_sun_center.npy")
    t = pd.DatetimeIndex(np.load(d / "csl_times.npy", allow_pickle=True))
    tu = to_utc(t, source="csl_times.npy", timezone="America/Los_Angeles")
    days = np.array([str(v)[:10] for v in t])
    x, y = c[:, 1].astype(float), c[:, 0].astype(float)  # stored as (row, col)
    zen, az = sun_position(tu, *STANFORD)
    out: dict = {"n_points": int(x.size), "days": sorted(set(days))}
    res = {}
    for name, kw in (("stage1_plain", {"stages": 1}), ("stage2", {"stages": 2,
                                                                  "select": "full"}),
                     ("stage3_full", {"select": "full"}), ("selected_bic", {})):
        r = calibrate(x, y, zen, az, image_size=(64, 64), **kw)
        res[name] = r
        m = r.model
        out[name] = {"rmse_px": r.rmse_px, "mae_px": r.mae_px, "std_px": r.std_px,
                     "stage": r.stage, "alpha_x_px": m.alpha_x_px, "alpha_y_px": m.alpha_y_px,
                     "x0_px": m.x0_px, "y0_px": m.y0_px, "tilt_deg": m.tilt_deg,
                     "tilt_azimuth_deg": m.tilt_azimuth_deg, "rotation_deg": m.rotation_deg}
    me = measurement_error(x, y, solar_hour_angle(tu, STANFORD[1]), days)
    out["measurement_error_eq_3_19"] = me
    lodo = {}
    for hold in sorted(set(days)):
        tr = days != hold
        lodo[hold] = {}
        for name, kw in (("stage1_plain", {"stages": 1}), ("selected_bic", {})):
            f = calibrate(x[tr], y[tr], zen[tr], az[tr], image_size=(64, 64), **kw)
            px, py = f.model.project(zen[~tr], az[~tr])
            lodo[hold][name] = {"holdout_rmse_px": error_metrics(px - x[~tr],
                                                                 py - y[~tr])["rmse_px"],
                                "train_rmse_px": f.rmse_px, "stage": f.stage}
    out["held_out_day"] = {"day": HOLDOUT, **lodo[HOLDOUT]}
    out["leave_one_day_out"] = lodo
    out["leave_one_day_out_mean_rmse_px"] = {
        k: float(np.mean([v[k]["holdout_rmse_px"] for v in lodo.values()]))
        for k in ("stage1_plain", "selected_bic")}
    if figures is not None:
        _figure(figures, x, y, days, res["selected_bic"], res["stage1_plain"])
    return out


def _figure(folder: Path, x, y, days, best, plain) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.6))
    ax = axs[0]
    for i, d in enumerate(sorted(set(days))):
        s = days == d
        ax.plot(x[s], y[s], "o", ms=3, color=f"C{i}", label=f"{d} detected")
        ax.plot(best.predicted_x_px[s], best.predicted_y_px[s], "-", color=f"C{i}", lw=1)
    ax.set_xlim(0, 63)
    ax.set_ylim(63, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("x = column [px]")
    ax.set_ylabel("y = row [px]")
    ax.set_title(f"Stanford sun track, stage {best.stage} model")
    ax.legend(fontsize=7)
    for ax, r, title in ((axs[1], plain, "plain equisolid (stage 1)"),
                         (axs[2], best, f"selected (stage {best.stage})")):
        dx, dy = r.predicted_x_px - x, r.predicted_y_px - y
        for i, d in enumerate(sorted(set(days))):
            s = days == d
            ax.plot(np.flatnonzero(s), np.hypot(dx[s], dy[s]), ".", ms=3, color=f"C{i}")
        ax.axhline(r.rmse_px, color="k", lw=1, label=f"RMSE {r.rmse_px:.3f} px")
        ax.axhline(0.41, color="C3", ls=":", lw=1, label="rounding alone 0.41 px")
        ax.set_xlabel("point index (days in order)")
        ax.set_ylabel("|model - detected| [px]")
        ax.set_title(title)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "calib_real_residuals.png", dpi=100)


def wahrsis() -> dict:
    import cv2
    import yaml

    from skycast.camera.solar import sun_position
    from skycast.camera.sun import detect_sun

    d = DATA / "wahrsis-stereo"
    geo = yaml.safe_load((d / "geometry.yaml").read_text())
    w3, w4 = geo["imagers"]["wahrsis3"], geo["imagers"]["wahrsis4"]
    img = cv2.imread(str(d / "wahrsis4" / "2015-10-29-12-58-01-wahrsis4-low.jpg"))[:, :, ::-1]
    det = detect_sun(img, kind="jpeg")
    t = pd.DatetimeIndex([pd.Timestamp(geo["capture_time_local"], tz="Asia/Singapore")])
    zen, az = sun_position(t, w3["latitude_deg"], w3["longitude_deg"], w3["altitude_m"])
    alt, a = np.radians(90.0 - zen[0]), np.radians(az[0])
    ray = np.array([np.cos(alt) * np.cos(a), np.cos(alt) * np.sin(a), -np.sin(alt)])
    R = np.asarray(w4["rotation_published"])
    c = R.T @ (ray - np.asarray(w4["translation_published"]))
    c = c / np.linalg.norm(c)
    (cr, cc), rad = w4["circle_center_px"], w4["circle_radius_px"]
    phi, theta = np.arctan2(c[0], c[1]), np.arccos(-c[2])
    r = rad / np.sin(np.pi / 4) * np.sin(theta / 2)
    px, py = cc + r * np.cos(phi), cr + r * np.sin(phi)
    # the detected pixel's ray under the same published model
    m1, m2 = det.y_px - cr, det.x_px - cc
    th = 2 * np.arcsin(np.hypot(m1, m2) / (rad / np.sin(np.pi / 4)))
    ph = np.arctan2(m1, m2)
    cd = np.array([np.sin(th) * np.sin(ph), np.sin(th) * np.cos(ph), -np.cos(th)])
    ang = float(np.degrees(np.arccos(np.clip(cd @ c, -1, 1))))
    return {"detected_x_px": det.x_px, "detected_y_px": det.y_px, "confidence": det.confidence,
            "sun_zenith_deg": float(zen[0]), "sun_azimuth_deg": float(az[0]),
            "published_prediction_x_px": float(px), "published_prediction_y_px": float(py),
            "offset_px": float(np.hypot(det.x_px - px, det.y_px - py)),
            "offset_deg": ang}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--figures", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="(same work; it takes seconds)")
    args = ap.parse_args()
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, fn in (("stanford_sun_track", lambda: stanford(args.figures)),
                         ("wahrsis4_sun", wahrsis)):
            try:
                out[name] = fn()
            except Exception as exc:  # a benchmark reports, it does not fail
                out[name] = {"error": f"{type(exc).__name__}: {exc}"}
    print(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
