"""How irradiance varies in the twin against real networks: station-GHI memory and ramp rates.

Prints JSON: for a twin scene (default ``configs/twin/cumulus.yaml``: broken cumulus over a 7x7
pyranometer grid of 2 x 2 km at 10 s; sensor records only, no images are rendered) the mean
station-GHI autocorrelation at 30, 60 and 120 s and the 50th/90th/99th percentiles of the
absolute clear-sky-index change over 10 s and 60 s; the same for the 50 HOPE-Melpitz
pyranometers (1 Hz, broken cumulus, 2013-09-08; clear-sky index against pvlib Ineichen) and,
for the ramps, the PV plant's 221 combiner currents (10 s, normalised by their 99th percentile,
per window). Measures, fails nothing.

Sources: HOPE-Melpitz (Macke et al. 2017, ACP 17, 4887) and the PV plant, both as
redistributed by jranalli/solarspatialtools (BSD-3-Clause), ../shared/data/irradiance/.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from skycast.storage.configs import default_configs_dir
from skycast.times import to_utc

DATA = Path(os.environ.get("SKYCAST_SHARED_DATA",
                           Path(__file__).resolve().parents[1].parent / "shared" / "data"))
LAGS_S = (30, 60, 120)
RAMP_S = (10, 60)
PCTS = (50, 90, 99)


def autocorrelation(x: np.ndarray, lag: int) -> float:
    """Sample autocorrelation of a series at an integer lag (NaN-aware)."""
    x = np.asarray(x, float) - np.nanmean(x)
    return float(np.nanmean(x[:-lag] * x[lag:]) / np.nanvar(x))


def memory(series: np.ndarray, step_s: float) -> list[float]:
    """Mean over stations of the autocorrelation at LAGS_S; ``series`` is (time, station)."""
    r = [[autocorrelation(series[:, j], int(round(k / step_s))) for k in LAGS_S]
         for j in range(series.shape[1])]
    return [round(float(v), 3) for v in np.nanmean(r, axis=0)]


def ramps(kt: np.ndarray, step_s: float, parts=None) -> dict[str, list[float] | None]:
    """Percentiles of |kt(t + dt) - kt(t)| for dt in RAMP_S, within each part of the record."""
    parts = parts if parts is not None else [slice(None)]
    out = {}
    for dt in RAMP_S:
        k = int(round(dt / step_s))
        if k < 1 or abs(k * step_s - dt) > 1e-6:  # the record's cadence cannot resolve dt
            out[f"{dt}s"] = None
            continue
        d = np.concatenate([np.abs(kt[p][k:] - kt[p][:-k]).ravel() for p in parts])
        d = d[np.isfinite(d)]
        out[f"{dt}s"] = [round(float(np.percentile(d, q)), 3) for q in PCTS]
    return out


def twin(scene: Path, day: str) -> dict:
    from skycast.tasks.twin import load_scene
    from skycast.twin.generate import sensor_records
    from skycast.twin.world import TwinWorld

    sc = load_scene(str(scene))
    world = TwinWorld(sc)
    ds = sensor_records(world, world.daylight_times(day))
    ds = ds.isel(station=(ds["station_kind"] == "pyranometer").values)
    ghi = ds["ghi"].transpose("time", "station").values
    kt = (ds["ghi"] / ds["ghi_clear"]).transpose("time", "station").values
    step = float(sc.cadence_s)
    return {"scene": scene.name, "day": day, "stations": int(ghi.shape[1]),
            "autocorrelation": memory(ghi, step), "kt_ramp_percentiles": ramps(kt, step)}


def hope_melpitz() -> dict | None:
    path = DATA / "irradiance" / "hope-melpitz" / "hope_melpitz_1s.h5"
    if not path.is_file():
        return None
    import pvlib

    from skycast.storage.readers import read_sensor_file

    ds = read_sensor_file(path, format="hope-melpitz")
    ghi = ds["ghi"].transpose("time", "station").values
    t = to_utc(ds["time"].values, source=str(path), timezone="UTC")
    loc = pvlib.location.Location(float(ds["latitude"].mean()), float(ds["longitude"].mean()))
    cs = loc.get_clearsky(t, model="ineichen")["ghi"].to_numpy()
    return {"stations": int(ghi.shape[1]), "autocorrelation": memory(ghi, 1.0),
            "kt_ramp_percentiles": ramps(ghi / cs[:, None], 1.0)}


def pv_plant() -> dict | None:
    path = DATA / "irradiance" / "pv-plant" / "sample_plant_1.h5"
    if not path.is_file():
        return None
    from skycast.storage.readers import read_sensor_file

    ds = read_sensor_file(path, format="pv-plant", skip_bad=True)
    c = ds["current"].transpose("time", "station").values
    c = c / np.nanpercentile(c, 99)
    win = ds["window"].values
    parts = [np.flatnonzero(win == w) for w in np.unique(win)]
    return {"combiners": int(c.shape[1]), "current_ramp_percentiles": ramps(c, 10.0, parts)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, action="append",
                    help="twin scene YAML (repeatable; default: cumulus and demo)")
    ap.add_argument("--day", default="2014-05-13")
    ap.add_argument("--quick", action="store_true", help="the demo scene only")
    args = ap.parse_args(argv)
    cfg = default_configs_dir() / "twin"
    scenes = args.scene or ([cfg / "demo.yaml"] if args.quick else
                            [cfg / "cumulus.yaml", cfg / "demo.yaml"])
    out = {"lags_s": list(LAGS_S), "ramp_steps_s": list(RAMP_S), "percentiles": list(PCTS),
           "twin": [twin(s, args.day) for s in scenes],
           "hope_melpitz": hope_melpitz(), "pv_plant": pv_plant()}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
