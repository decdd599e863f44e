"""How much of the twin detection gap is the truth rule (docs/DETECT.md, docs/TWIN.md).

    python docs/compare_truth_rules.py [--times 4]

Renders the acceptance scenes (``configs/twin/detect-partly-cloudy.yaml`` on 2024-05-01,
``detect-thin-cirrus.yaml`` on 2024-05-02) for the TSI-like and a USI-like camera and scores
the fixed-threshold method ``rbr`` outside 5 deg of the sun against two truths of the same
frames: the visibility rule of :mod:`skycast.twin.truth` (contrast >= 3 %) and the former
optical-depth rule (thin where tau >= 0.1). Prints JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    from skycast.detect.evaluate import confusion, scores
    from skycast.detect.interface import detect
    from skycast.geometry.rays import scattering_angle_deg
    from skycast.imaging.pipeline import process_raw_bracket
    from skycast.twin.generate import render_frame
    from skycast.twin.render import prepare_camera, shadowband_mask, trace_radiance
    from skycast.twin.scene import parse_scene
    from skycast.twin.truth import class_raster
    from skycast.twin.world import TwinWorld

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--times", type=int, default=4)
    a = ap.parse_args(argv)
    out = {}
    for cfg, day in (("detect-partly-cloudy.yaml", "2024-05-01"),
                     ("detect-thin-cirrus.yaml", "2024-05-02")):
        path = ROOT / "configs" / "twin" / cfg
        sc = parse_scene(path.read_text(), source=str(path))
        world = TwinWorld(sc)
        t0 = pd.Timestamp(day, tz="UTC") + pd.Timedelta(hours=sc.start_hour_utc)
        times = [t0 + pd.Timedelta(hours=sc.hours) * k / max(a.times - 1, 1)
                 for k in range(a.times)]
        for cam in sc.cameras:
            if cam.id not in ("usi1", "tsi1"):
                continue
            v = prepare_camera(cam)
            fixed = None
            if cam.kind == "usi":
                from skycast.twin.sensor import fixed_pattern

                fixed = fixed_pattern(cam, seed=sc.seed)
            conf = {"visible": np.zeros((3, 3), np.int64), "tau": np.zeros((3, 3), np.int64)}
            changed = []
            for t in times:
                st = world.state(t)
                fr = render_frame(v, st, sc, fixed=fixed)
                if cam.kind == "usi":
                    dark, prnu = fixed
                    img = process_raw_bracket(np.stack(fr.raw), cam.exposure_times_s,
                                              bayer_pattern="RGGB", full_scale=4095,
                                              dark=dark, flat=prnu)
                    enc = "linear"
                else:
                    img, enc = fr.raw.astype(np.float32), "display"
                tr = trace_radiance(v, st, haze=sc.aerosol.haze)
                band = shadowband_mask(v, st.sun_azimuth_deg) if cam.kind == "tsi" else None
                old = class_raster(v, dataclasses.replace(tr, clear_rgb=None),
                                   thin_max=sc.thin_max_optical_depth, band=band)
                new = fr.cloud_class
                chi = scattering_angle_deg(v.zenith_deg, v.azimuth_deg, st.sun_zenith_deg,
                                           st.sun_azimuth_deg)
                m = (new != 255) & (old != 255) & (chi >= 5)
                p = detect(img, "rbr", sky=new != 255, encoding=enc)
                conf["visible"] += confusion(new, p, m)
                conf["tau"] += confusion(old, p, m)
                changed.append(float((new[m] != old[m]).mean()))
            res = {k: {"binary_accuracy": round(scores(c)["binary_accuracy"], 3),
                       "accuracy": round(scores(c)["accuracy"], 3),
                       "cloud_fraction": round(float(c[1:].sum() / c.sum()), 3)}
                   for k, c in conf.items()}
            res["pixels_changed"] = round(float(np.mean(changed)), 3)
            out[f"{cam.id} {day}"] = res
            print(cam.id, day, json.dumps(res), flush=True)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
