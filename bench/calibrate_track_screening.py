"""Sun-track screening of the calibrate stage, scored against the twin's true sun pixel.

The calibrate stage (:mod:`skycast.tasks.calibrate`) detects the sun in every HDR image of a
day, keeps the detections that lie on the day's smooth track
(:func:`skycast.camera.track.track_inliers`: the size-based cap of
:func:`~skycast.camera.track.track_threshold_px`, then narrowed to ``noise_sigmas`` of the
kept points' noise with a 1 px floor; CALIBRATION.md "Track screening") and fits the camera
model to them (seed section 3.3, eqs. 3.13-3.19). This bench runs that path blind on a twin
archive and only afterwards reads the twin's ``truth_sun_px/<instrument>`` product **to score
it** (nothing the stage uses comes from the truth):

- ``detections``: per screening case, the detections kept and their RMS / median / largest
  distance from the true sun pixel [px];
- ``calibration``: the camera fitted to the kept detections (``reject_outliers`` 5, the Hough
  image circle as the stage uses it), its fit RMSE on the points it used, and its projection of
  the true sun direction against the true sun pixel over every image of the day [px].

Cases: ``cap_only`` (``noise_sigmas=None``, the screening before 0fee77d) and ``narrowed``
(the default, ``noise_sigmas=3``), plus fixed thresholds with ``--thresholds``.

    python bench/calibrate_track_screening.py --archive /work/nday/day-4h-30s-1748-src.zarr \\
        --instruments usi1
    python bench/calibrate_track_screening.py --archive /work/nday/day-12h-30s-1000-src.zarr \\
        --instruments usi1 usi2

Prints one JSON object per instrument; fails nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def _errors(x: np.ndarray, y: np.ndarray, tx: np.ndarray, ty: np.ndarray) -> dict[str, float]:
    e = np.hypot(x - tx, y - ty)
    e = e[np.isfinite(e)]
    if not e.size:
        return {"n": 0}
    return {"n": int(e.size), "rms_px": round(float(np.sqrt(np.mean(e ** 2))), 3),
            "median_px": round(float(np.median(e)), 3), "max_px": round(float(e.max()), 3)}


def screen(archive: str, instrument: str, *, thresholds: tuple[float, ...] = ()) -> dict:
    """One instrument's screening cases, detections and calibrations scored against truth."""
    from skycast.camera.calibrate import calibrate
    from skycast.camera.solar import solar_day_labels, solar_hour_angle, sun_position
    from skycast.camera.track import track_inliers, track_threshold_px
    from skycast.storage.archive import Archive
    from skycast.tasks.calibrate import detect_sun_window_fn, image_circle_fn
    from skycast.times import to_ns, to_utc

    arc = Archive(archive, mode="r")
    site = arc.sites()[0]
    cfg = arc.site_config(site)
    icfg = arc.instrument_config(site, instrument)
    times = to_utc(arc.image_times(site, instrument), timezone="UTC", source="image times")
    day = times[0].strftime("%Y-%m-%d")
    t0 = time.perf_counter()
    recs = detect_sun_window_fn(archive, site, instrument, day, day)
    circle = image_circle_fn(archive, site, instrument, day, day)
    detect_s = time.perf_counter() - t0
    df = pd.DataFrame(recs)
    t = to_utc(list(df["time_utc"]), source="sun detections")
    x, y = df["x_px"].to_numpy(float), df["y_px"].to_numpy(float)
    # the truth, read only to score what the blind path produced
    truth = arc.product(site, f"truth_sun_px/{instrument}").load()
    truth_ns = to_ns(truth["time"].values, timezone="UTC", source="truth_sun_px time")
    row = {v: i for i, v in enumerate(truth_ns)}
    ii = np.array([row[v] for v in to_ns(t)])
    sx, sy = np.asarray(truth["sun_x"], float), np.asarray(truth["sun_y"], float)
    seen = np.isfinite(sx)
    zen_true, az_true = sun_position(to_utc(truth["time"].values[seen], timezone="UTC"),
                                     cfg.latitude, cfg.longitude, cfg.altitude_m)
    hour = solar_hour_angle(t, cfg.longitude)
    labels = solar_day_labels(t, cfg.longitude)
    cap = track_threshold_px(tuple(icfg.image_size))
    cases: list[tuple[str, float, float | None]] = [("cap_only", cap, None),
                                                    ("narrowed", cap, 3.0)]
    cases += [(f"fixed_{v:g}px", float(v), None) for v in thresholds]
    out: dict = {"archive": Path(archive).name, "instrument": instrument,
                 "images": int(len(times)), "detections": int(len(df)),
                 "cap_px": round(float(cap), 3), "detect_s": round(detect_s, 1),
                 "truth_used": "to score only (truth_sun_px)", "cases": {}}
    for name, thr, sigmas in cases:
        keep = track_inliers(x, y, hour, labels, threshold_px=thr, noise_sigmas=sigmas)
        zen, az = sun_position(t[keep], cfg.latitude, cfg.longitude, cfg.altitude_m)
        res = calibrate(x[keep], y[keep], zen, az, projection=icfg.projection,
                        image_size=tuple(icfg.image_size), mirrored=icfg.mirrored,
                        reject_outliers=5.0,
                        center_xy_px=None if circle is None else (circle[0], circle[1]),
                        radius_px=None if circle is None else circle[2])
        px, py = res.model.project(zen_true, az_true)
        out["cases"][name] = {
            "kept": int(keep.sum()),
            "detections_vs_truth": _errors(x[keep], y[keep], sx[ii][keep], sy[ii][keep]),
            "calibration": {"n_used": int(res.n_used),
                            "fit_rmse_used_px": round(float(res.rmse_used_px), 3),
                            "projection_vs_truth_all_day": _errors(
                                np.asarray(px, float), np.asarray(py, float), sx[seen],
                                sy[seen])}}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--archive", required=True, help="a twin archive with truth_sun_px")
    ap.add_argument("--instruments", nargs="+", default=["usi1"])
    ap.add_argument("--thresholds", nargs="*", type=float, default=[],
                    help="fixed screening thresholds [px] to add as cases")
    a = ap.parse_args(argv)
    for inst in a.instruments:
        print(json.dumps(screen(a.archive, inst, thresholds=tuple(a.thresholds))), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
