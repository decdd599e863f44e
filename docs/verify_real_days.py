"""Print the real-data figures of docs/VERIFY.md ("Checked against" and the clear-sky model).

    python docs/verify_real_days.py [--table OUT.csv]

On the recorded days of ``../shared/data/irradiance`` (or ``$SKYCAST_SHARED_DATA/irradiance``),
through the same calls as ``tests/skycast/verify/test_verify_real_data.py`` (which checks them
against pandas, pvlib, numpy and scipy):

- per 1-min day: persistence (smart persistence as the reference) issued every 3 min at solar
  zenith < 80 deg, verified through :func:`skycast.verify.cube.verify_cube`: nMAE and Pearson at
  5 / 10 / 15 min; the clear-sky index modes (:func:`skycast.forecast.kt_modes.kt_modes`);
- the clear Alamosa day's clear mode with and without the seed's ``exp(0.01 m**1.8)`` factor;
- HOPE-Melpitz (50 stations, 1 Hz, observations 30-s centred means): persistence RMSE and
  Pearson at 0, 5 and 15 min; the kt density peaks and modes of one station.

``--table OUT.csv`` also writes the ``skycast evaluate-table`` example of VERIFY.md: persistence
against the two-hour mean kt on ARM SGP C1 2004-01-01, issues every minute 14:30-22:00 UTC,
horizons 5 and 15 min (then run ``skycast evaluate-table OUT.csv --json``).
Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from skycast.times import to_utc

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests" / "skycast" / "verify"), str(ROOT / "tests" / "flows")]
DATA = Path(os.environ.get("SKYCAST_SHARED_DATA", ROOT.parent / "shared" / "data")) / "irradiance"
DAYS = {  # file: (label, latitude, longitude, altitude)
    "pvlib-tests/surfrad-slv16001.dat": ("SURFRAD Alamosa 2016-01-01", 37.70, -105.92, 2317.0),
    "arm/sgpsirsC1.b1.20040101.000000.cdf": ("ARM SGP C1 2004-01-01", 36.605, -97.485, 318.0),
    "arm/sgpsirsE13.b1.20190101.000000.cdf": ("ARM SGP E13 2019-01-01", 36.605, -97.485, 318.0),
    "pvlib-tests/SRML-day-EUPO1801.txt": ("SRML Eugene 2018-01-01", 44.0467, -123.0743, 150.0),
}
HOPE = "hope-melpitz/hope_melpitz_1s.h5"
HOPE_SITE = (51.525, 12.93, 87.0)


def _r(x, d=3):
    return None if x is None or not np.isfinite(x) else round(float(x), d)


def _modes(m) -> dict:
    return {"clear_kt": _r(m.clear_kt), "cloud_kt": _r(m.cloud_kt), "thick_kt": _r(m.thick_kt),
            "source": dict(m.source)}


def one_day(name: str) -> dict:
    from skycast.camera.solar import sun_position
    from skycast.forecast.baselines import ClearSky, persistence, smart_persistence
    from skycast.forecast.kt_modes import kt_modes
    from skycast.storage.sensors import read_sensor_file
    from skycast.verify.accumulate import records
    from skycast.verify.cube import verify_cube

    label, lat, lon, alt = DAYS[name]
    ghi = read_sensor_file(DATA / name, skip_bad=True).isel(station=0)["ghi"]
    t = ghi["time"].values
    zen, _ = sun_position(to_utc(t, source=name, timezone="UTC"), lat, lon, alt)
    issue = t[zen < 80][::3]
    h = np.arange(60, 901, 60)
    cs = ClearSky(lat, lon, alt)
    fc = persistence(t, ghi.values, issue, h, clear_sky=cs)
    fc["ref"] = smart_persistence(t, ghi.values, issue, h, clear_sky=cs)["ghi"]
    res, _ = verify_cube(fc, ghi, reference="ref", zenith_site=(lat, lon, alt),
                         metrics=("errors", "pearson"), block=37)
    by_h = {rec["horizon_s"]: rec for rec in records(res)}
    csk = cs.ghi(t)
    sel = (zen < 80) & (csk >= 20)
    out = {"day": label,
           "persistence_nmae_5_10_15min": [_r(by_h[s]["nmae"]) for s in (300, 600, 900)],
           "pearson_5_10_15min": [_r(by_h[s]["pearson"]) for s in (300, 600, 900)],
           "kt_modes": _modes(kt_modes(ghi.values[sel] / csk[sel]))}
    if "surfrad" in name:
        plain = ClearSky(lat, lon, alt, perez_enhancement=False).ghi(t)
        sel2 = (zen < 80) & (plain >= 20)
        out["clear_kt_without_exp_factor"] = _r(kt_modes(ghi.values[sel2] / plain[sel2]).clear_kt)
    return out


def hope() -> dict:
    from scipy.signal import find_peaks
    from test_verify_real_data import hope_persistence

    from skycast.forecast.baselines import ClearSky
    from skycast.forecast.kt_modes import kt_density, kt_modes

    ds, _, h, _, res = hope_persistence(DATA.parent)
    t = ds["time"].values
    cs = ClearSky(*HOPE_SITE)
    allc = res.sel(sky_condition="all")
    pick = [int(np.flatnonzero(h == s)[0]) for s in (0, 300, 900)]
    csk = cs.ghi(t)
    kt_all = ds["ghi"].values / csk[:, None]

    def peaks(kt) -> list:
        grid, d, _ = kt_density(kt)
        p, _ = find_peaks(d, prominence=0.1 * float(np.max(d)))
        return [_r(grid[i], 2) for i in p]

    kt0 = kt_all[:, 0]
    return {"persistence_rmse_0_5_15min_wm2": [_r(allc["rmse"].values[k], 1) for k in pick],
            "pearson_0_5_15min": [_r(allc["pearson"].values[k], 2) for k in pick],
            "max_ghi_wm2": _r(float(np.nanmax(ds["ghi"].values)), 0),
            "kt_density_peaks_all_stations": peaks(kt_all),
            "kt_modes_all_stations": _modes(kt_modes(kt_all.ravel())),
            "kt_density_peaks_station0": peaks(kt0),
            "kt_modes_station0": _modes(kt_modes(kt0))}


def write_table(path: str) -> int:
    from test_evaluate_cli import sgp_persistence_table

    return sgp_persistence_table(DATA.parent, path, (300, 900), shuffle=False,
                                 missing_every=None)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", help="also write the evaluate-table example CSV here")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        print(f"error: {DATA}: real data folder not present (set SKYCAST_SHARED_DATA)",
              file=sys.stderr)
        return 1
    out = {"days": [one_day(n) for n in DAYS], "hope_melpitz": hope()}
    if args.table:
        out["table"] = {"path": args.table, "rows": write_table(args.table)}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
