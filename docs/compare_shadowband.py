"""The seed's shadowband finding, measured: the TSI's forecast while its band hides the plant.

Seed chapter 7 (section 7.4): the TSI's nowcast degrades while its shadowband lies over the
clouds between the plant and the sun. For a comparison experiment whose forecasts are stored
(``skycast compare``), the issues are split by the share of the target's ground points whose sun
ray at horizon 0 meets sky the TSI does not see (its forecast cube's ``unknown_fraction``: the
band, or outside the view): ``hidden`` where it is at least ``--hidden`` (0.5), ``seen``
otherwise. For each instrument, on the same two sets of issues, prints one JSON object with the
RMSE, MAE and Pearson correlation of the forecast and of persistence per horizon, and the RMSE
skill against persistence.

    python docs/compare_shadowband.py EXPERIMENT.yaml --band-label TSI [--hidden 0.5]
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def _metrics(f: np.ndarray, o: np.ndarray, p: np.ndarray) -> dict:
    ok = np.isfinite(f) & np.isfinite(o) & np.isfinite(p)
    f, o, p = f[ok], o[ok], p[ok]
    if f.size < 3:
        return {"n": int(f.size)}
    rmse, rmse_p = float(np.sqrt(np.mean((f - o) ** 2))), float(np.sqrt(np.mean((p - o) ** 2)))
    return {"n": int(f.size), "rmse": round(rmse, 4), "rmse_persistence": round(rmse_p, 4),
            "mae": round(float(np.mean(np.abs(f - o))), 4),
            "mae_persistence": round(float(np.mean(np.abs(p - o))), 4),
            "pearson": round(float(np.corrcoef(f, o)[0, 1]), 4),
            "pearson_persistence": round(float(np.corrcoef(p, o)[0, 1]), 4),
            "skill": round(1.0 - rmse / rmse_p, 4) if rmse_p > 0 else None}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiment")
    ap.add_argument("--band-label", default="TSI")
    ap.add_argument("--hidden", type=float, default=0.5)
    ap.add_argument("--horizons-s", default="0,30,60,120,300,600,900")
    a = ap.parse_args(argv)
    from skycast.storage.archive import Archive
    from skycast.tasks.compare import load_experiment
    from skycast.tasks.forecast_eval import forecast_window, observations_for
    from skycast.verify.cube import chunk_samples

    exp = load_experiment(a.experiment)
    hz = [int(x) for x in a.horizons_s.split(",")]
    start, end = exp.start.isoformat(), exp.end.isoformat()
    insts = {i.label: i for i in exp.instruments}
    band = insts[a.band_label]
    arc = Archive(exp.archive_of(band), "r")
    fcb = forecast_window(arc, exp.site_of(band), band.instrument, start, end)
    target = (exp.targets or [str(fcb["target"].values[0])])[0]
    unk0 = fcb["unknown_fraction"].sel(target=target).isel(horizon=0).load()
    it0 = np.asarray(unk0["issue_time"].values, "datetime64[ns]").astype(np.int64)
    hidden_t = np.unique(it0[unk0.values >= a.hidden])
    out: dict = {"experiment": exp.id, "target": target, "band_instrument": a.band_label,
                 "hidden_threshold": a.hidden,
                 "issues_hidden": int(hidden_t.size), "issues_total": int(unk0.size),
                 "instruments": {}}
    var = exp.variable
    for label, inst in insts.items():
        arc_i = Archive(exp.archive_of(inst), "r")
        fc = forecast_window(arc_i, exp.site_of(inst), inst.instrument, start, end)
        obs, _ = observations_for(arc_i, exp.site_of(inst), fc, var)
        hs = np.asarray(fc["horizon_s"].values, float)
        keep = [int(np.argmin(np.abs(hs - h))) for h in hz]
        ref = f"{var}_persistence"
        sub = fc[[var, ref]].isel(horizon=keep).sel(target=[target]).load()
        it = np.asarray(sub["issue_time"].values, "datetime64[ns]").astype(np.int64)
        res = {}
        for name, mask in (("hidden", np.isin(it, hidden_t)), ("seen", ~np.isin(it, hidden_t))):
            if not mask.any():
                continue
            cols, _ = chunk_samples(sub.isel(issue_time=np.flatnonzero(mask)),
                                    obs.sel(target=[target]).load(), variable=var,
                                    reference=ref, observed_average_s=exp.observed_average_s)
            res[name] = {int(h): _metrics(cols["forecast"][cols["horizon_s"] == h],
                                          cols["observed"][cols["horizon_s"] == h],
                                          cols["reference"][cols["horizon_s"] == h])
                         for h in hz}
        out["instruments"][label] = res
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
