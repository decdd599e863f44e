"""``skycast forecast-folder`` on twin days: export images and station GHI, forecast, score.

For every day of a twin archive: the camera's images (the tone-mapped previews of an HDR
camera, the JPEG codes of a TSI-like camera) are written as JPEGs named
``%Y-%m-%d_%H-%M-%S.jpg``, one station's measured GHI as ``time_utc,ghi`` CSV and the site as
YAML; the folder forecast is run on them (no calibration, no archive: the command's contract)
and its in-sample verification against the same series is printed (RMSE skill against smart
persistence and against the two-hour mean clear-sky index, per horizon) as one JSON object.
Fails nothing.

    python bench/forecast_folder_twin.py ARCHIVE --site twin-plant --instrument usi \
        --station p03 --horizons 5,10,15 [--days 2014-11-03,2014-11-04] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from skycast.times import to_datetime64


def export_day(archive: str, site: str, instrument: str, station: str, day: str,
               out: Path, *, network: str = "twin", measurement_every_s: float = 0.0) -> dict:
    """Write ``out/images/*.jpg``, ``out/ghi.csv`` and ``out/site.yaml`` of one twin day
    (``measurement_every_s``: keep only the GHI samples at whole multiples of it, e.g. 300
    for the 5-min series of a real site)."""
    import cv2
    import yaml

    from skycast.storage.archive import Archive

    arc = Archive(archive, "r")
    inst = arc.instrument_config(site, instrument)
    d0 = to_datetime64(day, source="day", timezone="UTC")[0]
    d1 = d0 + np.timedelta64(1, "D")
    img_dir = out / "images"
    img_dir.mkdir(parents=True, exist_ok=True)
    if inst is not None and inst.kind == "tsi":
        ds = arc.images(site, instrument)
        var = "image"
    else:
        ds = arc.previews(site, instrument)
        var = "preview"
    t = np.asarray(ds["time"].values, "datetime64[ns]")
    sel = np.flatnonzero((t >= d0) & (t < d1))
    for i in sel:
        rgb = np.asarray(ds[var].isel(time=int(i)).values)
        rgb = np.clip(rgb, 0, 255).astype(np.uint8)
        name = pd.Timestamp(t[i]).strftime("%Y-%m-%d_%H-%M-%S.jpg")
        cv2.imwrite(str(img_dir / name), rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
    sens = arc.sensors(site, network)
    g = sens["ghi"].sel(station=station).sel(time=slice(d0, d1)).load()
    if measurement_every_s:
        ts = np.asarray(g["time"].values, "datetime64[ns]").astype(np.int64)
        g = g.isel(time=np.flatnonzero(ts % int(measurement_every_s * 1e9) == 0))
    tt = pd.DatetimeIndex(g["time"].values).strftime("%Y-%m-%dT%H:%M:%SZ")
    pd.DataFrame({"time_utc": tt, "ghi": np.round(g.values, 2)}).to_csv(out / "ghi.csv",
                                                                      index=False)
    cfg = arc.site_config(site)
    (out / "site.yaml").write_text(yaml.safe_dump({"id": cfg.id, "latitude": cfg.latitude,
                                                   "longitude": cfg.longitude,
                                                   "altitude": cfg.altitude_m}))
    return {"images": int(sel.size), "measurements": int(g.size)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archive")
    ap.add_argument("--site", default="twin-plant")
    ap.add_argument("--instrument", default="usi")
    ap.add_argument("--station", default="p03")
    ap.add_argument("--horizons", default="5,10,15")
    ap.add_argument("--days", default=None, help="comma-separated UTC days (default: all)")
    ap.add_argument("--out", default=None, help="keep the exported folders here")
    ap.add_argument("--measurement-every-s", type=float, default=0.0,
                    help="keep only the GHI samples at multiples of this [s] (300: the 5-min "
                    "series of a real site)")
    ap.add_argument("--class-kt", default="modes", choices=("modes", "learned"))
    ap.add_argument("--export-only", action="store_true",
                    help="write the folders, GHI CSV and site YAML; forecast nothing")
    a = ap.parse_args()
    from skycast.storage.archive import Archive
    from skycast.tasks.forecast_folder import run_forecast_folder

    arc = Archive(a.archive, "r")
    t = pd.DatetimeIndex(arc.images(a.site, a.instrument)["time"].values)
    days = a.days.split(",") if a.days else sorted(set(t.strftime("%Y-%m-%d")))
    hz = [float(x) for x in a.horizons.split(",")]
    base = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="skycast-ff-"))
    per_day = []
    for day in days:
        d = base / f"{a.instrument}-{day}"
        t0 = time.perf_counter()
        ex = export_day(a.archive, a.site, a.instrument, a.station, day, d,
                        measurement_every_s=a.measurement_every_s)
        if a.export_only:
            per_day.append({"day": day, "folder": str(d), **ex})
            continue
        res = run_forecast_folder(str(d / "images"), "%Y-%m-%d_%H-%M-%S.jpg",
                                  str(d / "site.yaml"), str(d / "ghi.csv"), hz,
                                  class_kt=a.class_kt)
        per_day.append({"day": day, **ex, "seconds": round(time.perf_counter() - t0, 1),
                        "fallbacks": res["fallbacks"], "camera": res["camera_geometry"],
                        "blend_weight_images": res["blend_weight_images"],
                        "verification": res["verification"]["horizons"]})
    if a.export_only:
        print(json.dumps({"bench": "forecast-folder-twin", "exported": per_day}))
        return
    # pooled over the days: weighted by n
    pooled = []
    for k, h in enumerate(hz):
        rows = [d["verification"][k] for d in per_day if d["verification"][k]["n"] > 0]
        n = sum(r["n"] for r in rows)
        agg = {"horizon_min": h, "n": n}
        for key in ("forecast", "images_only", "smart_persistence", "mean_kt_2h"):
            agg[f"rmse_{key}"] = float(np.sqrt(sum(r[f"rmse_{key}"] ** 2 * r["n"]
                                                   for r in rows) / n)) if n else None
        for b in ("smart_persistence", "mean_kt_2h"):
            for key in ("forecast", "images_only"):
                agg[f"skill_{key}_vs_{b}"] = (1 - agg[f"rmse_{key}"] / agg[f"rmse_{b}"]
                                              if n else None)
        pooled.append(agg)
    print(json.dumps({"bench": "forecast-folder-twin", "archive": a.archive,
                      "instrument": a.instrument, "station": a.station, "days": per_day,
                      "pooled": pooled}, default=str))


if __name__ == "__main__":
    main()
