"""CPU of the per-day kernels whose cost grew with the day's length, old way against new.

- ``blend``: :func:`skycast.forecast.folder.blend_weights` on a day of ``--issues`` issues at
  30 s, 7 targets (one fitted row per issue, as the archive forecast fits) and 31 horizons,
  from running sums (the default) and row by row (the reference it replaced), with the largest
  difference of their weights.
- ``shadow``: :func:`skycast.forecast.shadow.shadow_classes` per call on the ground points
  factored into their distinct (east, up) and (north, up) pairs (what the forecast passes,
  :class:`skycast.forecast.targets.FactoredPoints`), point by point (and as it was before
  3e0ebc2, a copy here), on the ground points of
  the nightly bench's forecast domain (``configs/domains/twin-ucsd-demo.yaml``: a plant
  polygon and six stations), and the ray crossings
  (:func:`skycast.geometry.rays.layer_intersection`) with the sun's zenith given once for all
  points (its tangent taken once, the default) and once per point (its tangent per point, as
  the crossings were computed before), equal to the bit or not.
- ``ledger`` (with ``--archive``, opened read-only): an image cube's whole ledger read in one
  batch (``ChunkLedger.done_mask``) and chunk by chunk through Zarr (what it did before
  6796515), against one block's span (``ChunkLedger.done_at``, 31 slots: what the motion
  stage's block look-up reads since 88f06a0, where it read the whole ledger), per look-up.

    python bench/forecast_kernels.py
    python bench/forecast_kernels.py --archive /work/nday/day-12h-30s-1000-src.zarr

Prints one JSON object; fails nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402


def _cpu(fn, repeat: int = 1) -> tuple[float, object]:
    c0 = time.process_time()
    for _ in range(repeat):
        out = fn()
    return (time.process_time() - c0) / repeat, out


def bench_blend(n_issue: int) -> dict:
    from skycast.forecast.folder import _blend_weights

    rng = np.random.default_rng(1)
    n_t, q = 7, 31
    issue = np.repeat(np.int64(1_400_000_000) * 10**9
                      + np.arange(n_issue, dtype=np.int64) * 30 * 10**9, n_t)
    p = issue.size
    valid = issue[:, None] + (np.arange(q) * 30.0 * 1e9).astype(np.int64)[None]
    comps = rng.uniform(0.2, 1.1, (p, q, 3))
    obs = 0.5 * comps[..., 2] + 0.5 * comps[..., 1] + rng.normal(0, 0.05, (p, q))
    wt = rng.uniform(1e4, 1e6, (p, q))
    prior = np.zeros((p, q, 2))
    prior[..., 1] = 1.0
    kw = dict(window_s=10800.0, min_pairs=20, ridge=0.1, prior=prior,
              rows=np.arange(n_issue) * n_t)
    fast_s, fast = _cpu(lambda: _blend_weights(comps, obs, issue, valid, wt, running_sums=True,
                                               **kw))
    rows_s, ref = _cpu(lambda: _blend_weights(comps, obs, issue, valid, wt, running_sums=False,
                                              **kw))
    return {"issues": n_issue, "targets": n_t, "horizons": q,
            "running_sums_cpu_s": round(fast_s, 3), "row_by_row_cpu_s": round(rows_s, 3),
            "max_abs_weight_difference": float(np.max(np.abs(fast - ref)))}


def bench_shadow(calls: int) -> dict:
    import yaml

    from skycast.config import ForecastDomainConfig
    from skycast.forecast.shadow import shadow_classes
    from skycast.forecast.targets import FactoredPoints, grid_from_domain, targets_from_domain
    from skycast.geometry.rays import sun_ray_layer_points
    from skycast.motion.cloudmap import CloudMapGrid
    from skycast.storage.configs import default_configs_dir

    cfg = ForecastDomainConfig(**yaml.safe_load(
        (default_configs_dir() / "domains" / "twin-ucsd-demo.yaml").read_text()))
    pts = targets_from_domain(cfg, grid_from_domain(cfg)).points_enu_m
    grid = CloudMapGrid.covering(1500.0, max_zenith_deg=80.0, n=256, center_enu_m=(0.0, 0.0))
    m = np.random.default_rng(0).integers(0, 3, grid.shape).astype(np.uint8)
    suns = [(20.0 + 50.0 * k / calls, 90.0 + 180.0 * k / calls) for k in range(calls)]
    n = pts.shape[0]

    def before(z: float, a: float) -> np.ndarray:
        """``shadow_classes`` as it was before 3e0ebc2: the zenith's tangent per point, the
        NaN tests and a boolean-mask gather."""
        from skycast.motion.cloudmap import NOT_SKY

        e, nn = sun_ray_layer_points(pts, 1500.0, np.full(n, z), a, max_zenith_deg=85.0)
        col, row = grid.cell_of(e, nn)
        with np.errstate(invalid="ignore"):
            ci, ri = np.rint(col), np.rint(row)
            ok = np.isfinite(ci) & np.isfinite(ri) & (ci >= 0) & (ri >= 0) & \
                (ci < grid.n_east) & (ri < grid.n_north)
        out = np.full(ok.shape, NOT_SKY, dtype=np.uint8)
        out[ok] = m[ri[ok].astype(np.int64), ci[ok].astype(np.int64)]
        return out

    def classes(fn):
        for z, a in suns:
            fn(z, a)

    def crossings(per_point: bool, keep: bool = False):
        out = []
        for z, a in suns:  # per point: the zenith's tangent taken per point, as before
            zz = np.full(n, z) if per_point else z
            e_n = sun_ray_layer_points(pts, 1500.0, zz, a, max_zenith_deg=85.0)
            if keep:
                out.append(e_n)
        return out

    fp = FactoredPoints.of(pts)
    fac_s, _ = _cpu(lambda: classes(lambda z, a: shadow_classes(m, grid, 1500.0, fp, z, a)))
    cls_s, _ = _cpu(lambda: classes(lambda z, a: shadow_classes(m, grid, 1500.0, pts, z, a)))
    old_s, _ = _cpu(lambda: classes(before))
    once_s, _ = _cpu(lambda: crossings(False))
    each_s, _ = _cpu(lambda: crossings(True))
    suns = suns[:50]  # the comparison on a tenth (kept in memory)
    same_cls = all(np.array_equal(before(z, a), shadow_classes(m, grid, 1500.0, pts, z, a))
                   for z, a in suns)
    same_fac = all(np.array_equal(shadow_classes(m, grid, 1500.0, fp, z, a),
                                  shadow_classes(m, grid, 1500.0, pts, z, a)) for z, a in suns)
    same = all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
               for a, b in zip(crossings(False, True), crossings(True, True), strict=True))
    return {"ground_points": int(n), "calls": calls,
            "distinct_east_up_north_up_pairs": [int(fp.east_up.shape[0]),
                                                int(fp.north_up.shape[0])],
            "factored_points_cpu_ms_per_call": round(fac_s / calls * 1e3, 3),
            "factored_equal_to_the_bit": bool(same_fac),
            "shadow_classes_cpu_ms_per_call": round(cls_s / calls * 1e3, 3),
            "shadow_classes_before_cpu_ms_per_call": round(old_s / calls * 1e3, 3),
            "classes_equal_to_the_bit": bool(same_cls),
            "crossings_sun_once_cpu_ms_per_call": round(once_s / calls * 1e3, 3),
            "crossings_sun_per_point_cpu_ms_per_call": round(each_s / calls * 1e3, 3),
            "crossings_equal_to_the_bit": bool(same)}


def bench_ledger(archive: str, repeat: int) -> dict:
    from skycast.storage.archive import Archive

    arc = Archive(archive, "r")
    site = arc.sites()[0]
    out = {}
    for inst in arc.instruments(site):
        led = arc.image_ledger(site, inst)
        mid = len(led) // 2
        block = np.arange(mid, min(mid + 31, len(led)))
        whole_s, mask = _cpu(led.done_mask, repeat)
        span_s, part = _cpu(lambda led=led, block=block: led.done_at(block), repeat)
        zarr_s, by_zarr = _cpu(lambda led=led: np.asarray(led.array[:]) > 0, repeat)
        out[inst] = {"slots": len(led), "whole_ledger_ms": round(whole_s * 1e3, 1),
                     "whole_ledger_chunk_by_chunk_ms": round(zarr_s * 1e3, 1),
                     "block_span_ms": round(span_s * 1e3, 2),
                     "same_answer": bool(np.array_equal(mask[block], part)
                                         and np.array_equal(mask, by_zarr))}
    return {"archive": archive, "instruments": out}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--issues", type=int, default=1411, help="issues of the blend's day")
    ap.add_argument("--shadow-calls", type=int, default=500)
    ap.add_argument("--archive", default=None, help="an archive for the ledger look-ups")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    res = {"bench": "forecast_kernels", "blend": bench_blend(a.issues),
           "shadow": bench_shadow(a.shadow_calls)}
    if a.archive:
        res["ledger"] = bench_ledger(a.archive, a.repeat)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
