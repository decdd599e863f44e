"""How far each instrument's geometry in a comparison is from the twin's true camera.

For each instrument and camera source (``calibration``, ``nominal``), prints one JSON object
with the angle [deg] between the direction the source assigns to each sky pixel (zenith < 80
deg) and the direction the twin's true camera assigns to it: median, 95th percentile and
maximum, and the same at the cloud height as a ground distance [m] at the sky point
(evaluation only: it reads ``truth_camera``; no stage of the comparison does).

    python docs/compare_geometry_error.py ARCHIVE --site twin-plant --height-m 1600 \\
        --camera usi=calibration --camera tsi=nominal
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def _unit(zen_deg, az_deg):
    z, a = np.radians(zen_deg), np.radians(az_deg)
    return np.stack([np.sin(z) * np.sin(a), np.sin(z) * np.cos(a), np.cos(z)], axis=-1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archive")
    ap.add_argument("--site", required=True)
    ap.add_argument("--height-m", type=float, default=1600.0)
    ap.add_argument("--camera", action="append", required=True, help="INSTRUMENT=SOURCE")
    a = ap.parse_args()
    from skycast.storage.archive import Archive
    from skycast.tasks.forecast_inputs import camera_model

    arc = Archive(a.archive, "r")
    out = {}
    for spec in a.camera:
        inst, src = spec.split("=")
        truth, _ = camera_model(arc, a.site, inst, "truth")
        model, desc = camera_model(arc, a.site, inst, src)
        h, w = truth.image_size[1], truth.image_size[0]
        zt, at = truth.view_directions(h, w)
        zm, am = model.view_directions(h, w)
        ok = np.isfinite(zt) & np.isfinite(zm) & (zt < 80)
        ang = np.degrees(np.arccos(np.clip(np.sum(_unit(zt[ok], at[ok]) * _unit(zm[ok], am[ok]),
                                                  axis=-1), -1, 1)))
        # ground distance between the two sky points at the cloud height
        dt = a.height_m * np.tan(np.radians(zt[ok]))
        dm = a.height_m * np.tan(np.radians(zm[ok]))
        pt = np.stack([dt * np.sin(np.radians(at[ok])), dt * np.cos(np.radians(at[ok]))], -1)
        pm = np.stack([dm * np.sin(np.radians(am[ok])), dm * np.cos(np.radians(am[ok]))], -1)
        dist = np.hypot(*(pt - pm).T)
        out[f"{inst}={src}"] = {
            "source": desc, "pixels": int(ok.sum()),
            "angle_deg": {"median": round(float(np.median(ang)), 3),
                          "p95": round(float(np.percentile(ang, 95)), 3),
                          "max": round(float(ang.max()), 3)},
            f"distance_at_{a.height_m:g}_m": {"median": round(float(np.median(dist)), 1),
                                              "p95": round(float(np.percentile(dist, 95)), 1)}}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
