"""Verification of a month of 30 s forecasts (31 horizons) for 10 and 1,000 targets on Dask.

A synthetic forecast product is generated lazily, block by block inside the Dask workers (it is
never held whole: 1,000 targets make 1.34e9 samples per variable): 30 days x 1,440 daylight
issue times (every 30 s, 12 h a day), horizons 0..900 s every 30 s, float32 GHI at 0.1 W m-2
resolution (what loggers and stored products hold) for the forecast, the reference (persistence
of the issue-time value with the clear-sky change) and the observations (30 s table). Then
:func:`skycast.verify.cube.verify_cube` runs both accumulator passes (errors, Pearson, Spearman,
1:1 dispersion, every metric also split by sky condition, daylight filter from the solar
zenith) on a ``distributed.LocalCluster`` and merges the states.

Prints JSON: wall time and the workers' CPU time of the verification and of generating the same
blocks alone (a pass that only builds and sums the forecast blocks; verification builds every
block twice, so about twice that is generation), samples per second, and result figures as a
sanity check (the forecast noise is uniform +-30 W m-2: RMSE 17.3 W m-2). On a shared machine
the CPU seconds are the steadier figure. Measures, fails nothing. ``--quick``: 2 days, 10
targets.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

STEP_S = 30
DAY_STEPS = 1440  # 12 h of issues per day
HORIZONS = 31
SITE = (36.605, -97.485, 318.0)  # ARM SGP; 12:00-24:00 UTC is daylight there in June
START = np.datetime64("2024-06-01T12:00:00", "ns")


def _clear(step_in_day: np.ndarray) -> np.ndarray:
    d = step_in_day / DAY_STEPS
    return 950.0 * np.sin(np.pi * np.clip(d, 0, 1)) + 20.0


def observed_day(day: int, n_t: int) -> np.ndarray:
    """Observed GHI [W m-2], shape (DAY_STEPS + HORIZONS - 1, n_t), float32 at 0.1 W m-2:
    the clear-sky shape times piecewise-constant cloud states (2 to 10 min), seeded by day."""
    rng = np.random.default_rng([day, n_t])
    n = DAY_STEPS + HORIZONS - 1
    seg = 4 + np.arange(n_t) % 16
    states = rng.random((n // 4 + 2, n_t))
    kt = np.where(states < 0.5, 1.0, 0.3 + 0.8 * (states - 0.5))
    rows = np.arange(n)[:, None] // seg[None, :]
    k = np.take_along_axis(kt, rows, axis=0)
    g = _clear(np.arange(n))[:, None] * k
    return (np.round(g * 10) / 10).astype(np.float32)


def _block_fc(day: int, i0: int, n_issue: int, n_t: int) -> tuple[np.ndarray, np.ndarray]:
    """Forecast and reference (issue, horizon, target) of issues i0 .. i0 + n_issue - 1 of a
    day: the observation at the valid time plus uniform noise of +-30 W m-2, and persistence
    of the issue-time observation scaled by the clear-sky change (both at 0.1 W m-2)."""
    obs = observed_day(day, n_t)
    win = np.lib.stride_tricks.sliding_window_view(obs[i0:i0 + n_issue + HORIZONS - 1],
                                                   HORIZONS, axis=0)  # (issue, target, h)
    truth = win.transpose(0, 2, 1)
    rng = np.random.default_rng([day, i0, n_t, 1])
    noise = rng.random(truth.shape, dtype=np.float32)
    fc = np.round((truth + np.float32(60.0) * (noise - np.float32(0.5))) * 10) / 10
    steps = np.arange(i0, i0 + n_issue)
    ratio = (_clear(steps[:, None] + np.arange(HORIZONS)[None, :]) / _clear(steps)[:, None])
    ref = np.round(obs[i0:i0 + n_issue][:, None, :] * ratio[:, :, None].astype(np.float32)
                   * 10) / 10
    return fc.astype(np.float32), ref.astype(np.float32)


def build(days: int, n_targets: int, block: int):
    """The lazy forecast Dataset, observation DataArray and cloud fraction."""
    import dask
    import dask.array as da
    import xarray as xr

    if DAY_STEPS % block:
        raise SystemExit(f"block {block} must divide {DAY_STEPS}")
    n_issue = days * DAY_STEPS
    idx = np.arange(n_issue)
    issue_t = START + (idx // DAY_STEPS) * np.timedelta64(1, "D") + (
        idx % DAY_STEPS) * np.timedelta64(STEP_S, "s")
    fcs, refs = [], []
    for day in range(days):
        for a in range(0, DAY_STEPS, block):
            d = dask.delayed(_block_fc, pure=True, nout=2)(day, a, block, n_targets)
            shape = (block, HORIZONS, n_targets)
            fcs.append(da.from_delayed(d[0], shape, dtype=np.float32))
            refs.append(da.from_delayed(d[1], shape, dtype=np.float32))
    fc = xr.Dataset(
        {"ghi": (("issue_time", "horizon", "target"), da.concatenate(fcs)),
         "ghi_persistence": (("issue_time", "horizon", "target"), da.concatenate(refs))},
        coords={"issue_time": issue_t,
                "horizon": np.arange(HORIZONS) * np.timedelta64(STEP_S * 10**9, "ns"),
                "target": [f"t{j:04d}" for j in range(n_targets)]})
    per_day = DAY_STEPS + HORIZONS - 1
    obs_t = (START + np.repeat(np.arange(days), per_day) * np.timedelta64(1, "D")
             + np.tile(np.arange(per_day), days) * np.timedelta64(STEP_S, "s"))
    obs = da.concatenate([da.from_delayed(dask.delayed(observed_day, pure=True)(d, n_targets),
                                          (per_day, n_targets), dtype=np.float32)
                          for d in range(days)])
    ob = xr.DataArray(obs, dims=("time", "target"),
                      coords={"time": obs_t, "target": fc["target"].values})
    rng = np.random.default_rng(7)
    cf = xr.DataArray(np.repeat(rng.random(n_issue // 40 + 1), 40)[:n_issue],
                      dims="issue_time", coords={"issue_time": issue_t})
    return fc, ob, cf


def _warm() -> None:
    """Import what the tasks use (pvlib's solar position) before the clock starts."""
    import pvlib.solarposition  # noqa: F401

    import skycast.verify.cube  # noqa: F401


def _gen_only(fc) -> float:
    import dask

    return float(dask.compute(fc["ghi"].data.sum(dtype="float64"))[0])


def run(days: int, n_targets: int, block: int, workers: int) -> dict:
    from distributed import Client, LocalCluster

    from skycast.verify.cube import verify_cube

    fc, ob, cf = build(days, n_targets, block)
    samples = fc.sizes["issue_time"] * HORIZONS * n_targets
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      memory_limit="5GB", dashboard_address=None) as cl, Client(cl) as client:
        client.run(_warm)
        cpu0 = sum(client.run(time.process_time).values())
        t0 = time.perf_counter()
        _gen_only(fc)
        t_gen = time.perf_counter() - t0
        cpu1 = sum(client.run(time.process_time).values())
        t0 = time.perf_counter()
        d0 = time.process_time()
        res, counts = verify_cube(fc, ob, reference="ghi_persistence",
                                  metrics=("errors", "pearson", "spearman", "dispersion"),
                                  by_sky_condition=True, cloud_fraction=cf, zenith_site=SITE)
        t_ver = time.perf_counter() - t0
        d_ver = time.process_time() - d0
        cpu2 = sum(client.run(time.process_time).values())
    a = res.sel(sky_condition="all")
    return {
        "days": days, "targets": n_targets, "issue_times": int(fc.sizes["issue_time"]),
        "horizons": HORIZONS, "samples": int(samples), "block_issue_times": block,
        "workers": workers,
        "wall_s_verify_two_passes": round(t_ver, 1),
        "wall_s_generate_blocks_once": round(t_gen, 1),
        "worker_cpu_s_verify": round(cpu2 - cpu1, 1),
        "driver_cpu_s_verify": round(d_ver, 1),
        "worker_cpu_s_generate_once": round(cpu1 - cpu0, 1),
        "samples_per_s": round(samples / t_ver),
        "n_used_h0": int(a["n"].values[0]), "n_zenith_excluded_h0":
            int(a["n_zenith_excluded"].values[0]),
        "rmse_h0_wm2": round(float(a["rmse"].values[0]), 3),
        "spearman_h15min": round(float(a["spearman"].values[-1]), 4),
        "reference_rmse_h15min_wm2": round(float(a["reference_rmse"].values[-1]), 2),
        "n_outside_observations": counts.n_outside_observations,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 days, 10 targets")
    ap.add_argument("--days", type=int, default=30)
    ap.add_argument("--targets", default="10,1000", help="comma-separated target counts")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args(argv)
    days = 2 if args.quick else args.days
    sizes = [10] if args.quick else [int(s) for s in args.targets.split(",")]
    out = {"benchmark": "verify", "machine_cpus": os.cpu_count(),
           "load_average_1min_at_start": round(os.getloadavg()[0], 1), "runs": []}
    for n in sizes:
        block = max(b for b in (1440, 720, 480, 360, 288, 240, 180, 160, 144, 120, 96, 90,
                                80, 72, 60, 48, 45, 40, 36, 32, 30, 24) if b * n <= 400_000
                    or b == 24)
        out["runs"].append(run(days, n, block, args.workers))
        print(json.dumps(out["runs"][-1]), file=sys.stderr)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
