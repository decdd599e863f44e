"""Speed of one forecast issue (seed section 6.5.1 sizes): prints one JSON object, fails nothing.

One issue of the ray-trace forecast: a 256 x 256 class cloud map at 1,500 m advected with a
dense motion field (or a uniform velocity, ``--uniform``) to 31 horizons (0-15 min at 30 s), a
1,600 x 1,600 shadow map of 2.5 m cells per horizon (the seed's Copper Mountain grid), the
clear / thin / thick / unknown fractions of 1,000 polygon targets (inverter footprints of
16 x 16 cells, 256,000 ground points), the kt modes of two hours of measurements, kt, GHI, POA
and PVWatts power of every target and the product cube. Run on one core (thread pools of
OpenCV, BLAS and OpenMP set to one before import).

    python bench/forecast.py            # the full issue
    python bench/forecast.py --quick    # 7 horizons, 400 x 400 map, 100 targets (CI)

Printed: wall and CPU seconds of the issue (median of ``--repeat`` runs) split into ray trace
(advection + shadow maps + fractions) and the rest, the peak resident memory of the process
(``ru_maxrss``, includes the interpreter and imports) and the peak of Python allocations
during the issue (tracemalloc), and the machine's load average at start.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def _setup(quick: bool, uniform: bool):
    import cv2

    from skycast.config import TargetPolygon
    from skycast.forecast.baselines import ClearSky
    from skycast.forecast.interface import ForecastInputs
    from skycast.forecast.raytrace import CloudObservation, horizons_grid
    from skycast.forecast.targets import ShadowGrid, polygon_targets
    from skycast.motion.cloudmap import CloudMapGrid

    cv2.setNumThreads(1)
    n_grid = 400 if quick else 1600
    n_side = 10 if quick else (40, 25)
    horizons = horizons_grid(180.0 if quick else 900.0, 30.0)
    sg = ShadowGrid((-2000.0, -2000.0), 2.5 if not quick else 10.0, (n_grid, n_grid), 0.0)
    cell = sg.spacing_m
    polys = []
    nx, ny = (n_side, n_side) if quick else n_side
    for i in range(nx):
        for j in range(ny):
            e0 = -1000.0 + i * 16 * cell * 1.25
            n0 = -1000.0 + j * 16 * cell * 1.25
            polys.append(TargetPolygon(id=f"inv{i:02d}_{j:02d}", vertices_enu_m=(
                (e0, n0), (e0 + 16 * cell, n0), (e0 + 16 * cell, n0 + 16 * cell),
                (e0, n0 + 16 * cell)), capacity_w=5e5, tilt_deg=25, azimuth_deg=180))
    targets = polygon_targets(polys, sg)
    grid = CloudMapGrid.covering(1500.0, max_zenith_deg=75.0, n=256)
    rng = np.random.default_rng(0)
    import cv2 as _cv2

    noise = _cv2.GaussianBlur(rng.standard_normal(grid.shape).astype(np.float32), (0, 0), 6)
    cmap = np.where(noise > 0.3 * noise.std(), 2, np.where(noise > 0, 1, 0)).astype(np.uint8)
    if uniform:
        vel = np.array([7.0, 2.0])
    else:
        yy, xx = np.mgrid[0:grid.shape[0], 0:grid.shape[1]].astype(np.float32)
        vel = np.stack([7.0 + 0.002 * xx, 2.0 + 0.001 * yy]).astype(np.float64)
    issue = pd.Timestamp("2011-11-13T19:00Z")
    obs = CloudObservation(issue, cmap, grid, 1500.0, vel, 0.4)
    times = pd.date_range(issue - pd.Timedelta(hours=2), issue, freq="1s").as_unit("ns")
    kt = np.clip(0.75 + 0.3 * np.sin(np.arange(times.size) / 60.0), 0.3, 1.1)
    hist = np.tile(kt[:, None], (1, targets.n_targets))
    hist[:, 1:] = np.nan  # one measured target (the plant), the rest pooled
    inputs = ForecastInputs(pd.DatetimeIndex([issue]), times, hist, {int(issue.value): obs})
    cs = ClearSky(35.78, -115.0, 572.0, linke_turbidity=3.0)
    return inputs, targets, horizons, cs, sg


def _issue(inputs, targets, horizons, cs, sg):
    from skycast.forecast.cube import forecast_dataset
    from skycast.forecast.interface import get_method

    t0 = time.perf_counter()
    c0 = time.process_time()
    fc = get_method("raytrace")(inputs, targets, horizons, clear_sky=cs, shadow_grid=sg,
                                snapshot_issues=[0])
    t1 = time.perf_counter()
    c1 = time.process_time()
    ds = forecast_dataset(fc, inputs, targets, horizons, clear_sky=cs,
                          kt_basis=["power"] * targets.n_targets, shadow_grid=sg)
    t2 = time.perf_counter()
    c2 = time.process_time()
    return ds, (t1 - t0, c1 - c0, t2 - t1, c2 - c1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--uniform", action="store_true", help="uniform velocity (exact advection)")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    load = os.getloadavg()[0]
    setup = _setup(a.quick, a.uniform)
    _issue(*setup)  # warm-up: imports, pvlib tables, the solar-position code path
    runs = []
    tracemalloc.start()
    for _ in range(max(1, a.repeat)):
        tracemalloc.reset_peak()
        ds, t = _issue(*setup)
        runs.append((*t, tracemalloc.get_traced_memory()[1]))
    tracemalloc.stop()
    r = np.median(np.array(runs), axis=0)
    inputs, targets, horizons, cs, sg = setup
    out = {
        "bench": "forecast-issue", "quick": a.quick,
        "motion": "uniform" if a.uniform else "dense field",
        "horizons": int(horizons.size), "targets": targets.n_targets,
        "target_points": targets.n_points, "shadow_grid": list(sg.shape),
        "cloud_map": [256, 256],
        "raytrace_wall_s": round(float(r[0]), 3), "raytrace_cpu_s": round(float(r[1]), 3),
        "products_wall_s": round(float(r[2]), 3), "products_cpu_s": round(float(r[3]), 3),
        "issue_wall_s": round(float(r[0] + r[2]), 3),
        "issue_cpu_s": round(float(r[1] + r[3]), 3),
        "peak_python_alloc_mb_during_issue": round(float(r[4]) / 2**20, 1),
        "peak_rss_mb_process": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                                     1),
        "cube_mb": round(ds.nbytes / 2**20, 1),
        "repeats": len(runs), "load_average_at_start": round(load, 2),
        "threads": "1 (OpenCV, BLAS, OpenMP)",
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
