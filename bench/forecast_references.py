"""The folder forecast's table against the statistics-only references, per horizon.

Reads the ``--csv`` table of ``skycast forecast-folder`` and the GHI CSV and site YAML it was
made from, and prints one JSON object with, per horizon, the RMSE [W m-2] on the same samples
(observed present, sun zenith below 80 deg at the valid time, as ``score_folder_forecast``) of:

- ``forecast`` (the final blend), ``images`` (the image forecast alone), ``statistics`` (the
  statistics-only predictor the forecast falls back to), ``smart_persistence``;
- ``best_fixed_blend``: ``w kt_now + (1 - w) mean kt of the last 2 h`` with ``w`` in 0, 0.01,
  .., 1 **chosen on the scored samples themselves** (an upper bound for any fixed blend of the
  two: it has seen the outcomes), kt from the Ineichen-Perez clear sky of
  :class:`skycast.forecast.baselines.ClearSky` (pvlib), ``kt_now`` the latest measurement at
  or before the issue (within two cadences) and the 2-h mean of the measurements in
  ``(issue - 2 h, issue]``;
- the skills ``1 - RMSE / RMSE_ref`` of the forecast against the best fixed blend and smart
  persistence, and the images' contribution ``1 - RMSE_forecast / RMSE_statistics``;
- the number of issues whose forecast is missing (NaN) per horizon.

    python bench/forecast_references.py TABLE.csv GHI.csv SITE.yaml

Fails nothing; prints what it measured.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pandas as pd


def references(table: pd.DataFrame, meas_t_ns: np.ndarray, ghi: np.ndarray, *, latitude: float,
               longitude: float, altitude_m: float, max_zenith_deg: float = 80.0) -> list[dict]:
    """The per-horizon records of the module docstring."""
    from skycast.forecast.baselines import ClearSky, carried_kt, clear_sky_index

    cs = ClearSky(latitude, longitude, altitude_m)
    kt = clear_sky_index(ghi, cs.ghi(meas_t_ns.astype("datetime64[ns]")))
    cad = float(np.median(np.diff(meas_t_ns)) / 1e9) if meas_t_ns.size > 1 else 60.0
    out = []
    for h, g in table.groupby("horizon_s", sort=True):
        issue = pd.DatetimeIndex(pd.to_datetime(g["issue_time_utc"], utc=True)).as_unit(
            "ns").asi8
        valid = pd.DatetimeIndex(pd.to_datetime(g["time_utc"], utc=True)).as_unit("ns").asi8
        k_now = carried_kt("smart_persistence", meas_t_ns, kt, issue,
                           max_age_s=max(60.0, 2 * cad))
        k_2h = carried_kt("window_mean_kt", meas_t_ns, kt, issue)
        k_2h = np.where(np.isfinite(k_2h), k_2h, k_now)
        gc = cs.ghi(valid.astype("datetime64[ns]"))
        obs = g["observed"].to_numpy(float)
        sel = np.isfinite(obs) & (g["sun_zenith_deg"].to_numpy(float) < max_zenith_deg) \
            & np.isfinite(k_now)
        cols = {"forecast": g["forecast"], "images": g["forecast_images"],
                "statistics": g["forecast_statistics"], "smart_persistence": g["reference"]}
        arr = {k: v.to_numpy(float) for k, v in cols.items()}
        # images alone: where they say nothing, the forecast falls back (as score_folder_forecast)
        arr["images"] = np.where(np.isfinite(arr["images"]), arr["images"],
                                 arr["smart_persistence"])
        for v in arr.values():
            sel &= np.isfinite(v)

        def rmse(x: np.ndarray, sel=sel, obs=obs) -> float:
            return float(np.sqrt(np.mean((x[sel] - obs[sel]) ** 2))) if sel.any() else np.nan

        rec = {"horizon_min": float(h) / 60.0, "n": int(sel.sum()),
               "missing_forecasts": int((~np.isfinite(arr["forecast"])).sum())}
        for k, v in arr.items():
            rec[f"rmse_{k}"] = rmse(v)
        best = (np.inf, np.nan)
        for w in np.linspace(0.0, 1.0, 101):
            r = rmse((w * k_now + (1 - w) * k_2h) * gc)
            if r < best[0]:
                best = (r, float(w))
        rec["rmse_best_fixed_blend"], rec["best_fixed_blend_w"] = best
        f = rec["rmse_forecast"]
        rec["skill_vs_best_fixed_blend"] = 1 - f / best[0]
        rec["skill_vs_smart_persistence"] = 1 - f / rec["rmse_smart_persistence"]
        rec["images_contribution"] = 1 - f / rec["rmse_statistics"]
        out.append(rec)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table")
    ap.add_argument("measurements")
    ap.add_argument("site")
    a = ap.parse_args()
    from skycast.config import SiteConfig
    from skycast.storage.configs import load_config
    from skycast.storage.measurement_csv import read_ghi_csv

    cfg = load_config(a.site, SiteConfig)
    m = read_ghi_csv(a.measurements)
    tab = pd.read_csv(a.table)
    recs = references(tab, np.asarray(m.time_ns, np.int64), np.asarray(m.ghi, float),
                      latitude=cfg.latitude, longitude=cfg.longitude, altitude_m=cfg.altitude_m)
    print(json.dumps({"bench": "forecast-references", "table": a.table, "horizons": recs}))


if __name__ == "__main__":
    main()
