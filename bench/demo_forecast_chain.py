"""The demo's chain for one camera in one process, and its forecast table, as one JSON object.

On a demo twin archive (``skycast twin generate demo --start 2014-05-13 --out A`` and
``skycast twin generate demo-sun-track --start 2014-05-12 --out A``), for ``usi1``: the
calibration from the sun-track day (blind, then compared with the twin's true camera), the
default detector, the motion stage (ceilometer height), then the demo's forecast stage
(:func:`skycast.flows.forecast.demo_forecast_stage`, engine local) and its evaluation: per
horizon 0 / 1 / 5 / 10 / 15 min the clear-sky index RMSE and Pearson correlation (eq. 7.2) of
the image forecast (``kt``), persistence, the statistics-only predictor and the blend, pooled
over the plant and the six pyranometers. The same stage functions as ``skycast demo``, without
Prefect or Dask (for a loaded machine). Fails nothing.

    python bench/demo_forecast_chain.py ARCHIVE [--steps cal,det,mot,fc]
"""

from __future__ import annotations

import argparse
import json
import time

SITE, DAY, CAL_DAY, CAM = "twin-ucsd", "2014-05-13", "2014-05-12", "usi1"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archive")
    ap.add_argument("--steps", default="cal,det,mot,fc")
    a = ap.parse_args()
    arch, steps, out = a.archive, a.steps.split(","), {}
    w0, w1 = DAY + "T00:00:00Z", DAY + "T23:59:59Z"
    if "cal" in steps:
        import pandas as pd

        from skycast.storage.archive import Archive
        from skycast.tasks.calibrate import detect_sun_window_fn, fit_and_store_fn, image_circle_fn
        from skycast.tasks.report import calibration_vs_truth

        t = time.perf_counter()
        arc = Archive(arch, "r")
        sc, ic = arc.site_config(SITE), arc.instrument_config(SITE, CAM)
        recs = detect_sun_window_fn(arch, SITE, CAM, CAL_DAY, CAL_DAY, kind="hdr")
        fit_and_store_fn(arch, SITE, CAM, recs, projection=ic.projection,
                         image_size=ic.image_size, mirrored=ic.mirrored, latitude=sc.latitude,
                         longitude=sc.longitude, altitude=sc.altitude_m,
                         valid_from=pd.Timestamp(CAL_DAY, tz="UTC").isoformat(),
                         source=f"sun detections {CAL_DAY}..{CAL_DAY}",
                         circle=image_circle_fn(arch, SITE, CAM, CAL_DAY, CAL_DAY))
        out["calibration"] = {**calibration_vs_truth(arch, SITE, CAM),
                              "seconds": round(time.perf_counter() - t, 1)}
    if "det" in steps:
        from skycast.flows.detect import run_detect_local

        t = time.perf_counter()
        r = run_detect_local(arch, SITE, CAM, DAY, DAY)
        out["detect"] = {"method": r.get("method"), "seconds": round(time.perf_counter() - t, 1)}
    if "mot" in steps:
        from skycast.motion.interface import DEFAULT_METHOD
        from skycast.storage.archive import Archive
        from skycast.tasks.motion import (
            estimate_block,
            finish_motion,
            layer_height_for,
            plan_motion,
        )

        t = time.perf_counter()
        h, src = layer_height_for(Archive(arch, "r"), SITE, w0, w1, None)
        recs = [r for b in plan_motion(arch, SITE, CAM, w0, w1, block_size=30)
                for r in estimate_block(arch, SITE, CAM, b, method=DEFAULT_METHOD, height_m=h,
                                        camera="auto")]
        r = finish_motion(arch, SITE, CAM, recs, method=DEFAULT_METHOD, height_m=h,
                          height_source=src, camera="auto")
        out["motion"] = {"height_m": h, "seconds": round(time.perf_counter() - t, 1)}
    if "fc" in steps:
        import numpy as np

        from skycast.flows.forecast import demo_forecast_stage
        from skycast.storage.archive import Archive

        t = time.perf_counter()
        r = demo_forecast_stage(arch, None, start=w0, end=w1, engine="local")
        ev = r["evaluation"]
        rows = {x["horizon_s"]: x for x in ev["horizons"]}
        comps = {k: {x["horizon_s"]: x for x in v} for k, v in ev.get("components", {}).items()}
        tab = []
        for hs in (0, 60, 300, 600, 900):
            x = rows[hs]
            row = {"horizon_min": hs / 60, "n": x["n"], "rmse_images": x["rmse"],
                   "rmse_persistence": x["reference_rmse"], "pearson_images": x["pearson"],
                   "pearson_persistence": x["reference_pearson"], "skill": x["skill"]}
            for k, c in comps.items():
                row[f"rmse_{k}"], row[f"pearson_{k}"] = c[hs]["rmse"], c[hs]["pearson"]
            tab.append(row)
        ds = Archive(arch, "r").product(SITE, f"forecast/{CAM}")
        choice = np.bincount(ds["motion_choice"].values, minlength=3).tolist() \
            if "motion_choice" in ds else None
        out["forecast"] = {"camera": r["camera"], "classes": r["classes"],
                           "motion_choice_pooled_slow_fast": choice,
                           "seconds": round(time.perf_counter() - t, 1), "table": tab}
    print(json.dumps(out, default=str))


if __name__ == "__main__":
    main()
