"""Benchmark: the effect of noise-bounded HDR storage on the whole blind chain (prints JSON,
fails nothing).

Renders the tiny twin of ``bench/truth_removal_tiny.py`` (a clear sun-track day to calibrate two
USI cameras on, and a cloudy 12-minute window with a TSI, two pyranometers and a ceilometer)
twice: once with the USIs stored losslessly, once with ``quantisation: {noise_fraction: F}``
(:mod:`skycast.imaging.quantise`). The USI images are rendered at ``--size`` px (default 192;
the tiny twin's own 96 px hold too few pixels per cloud for the stereo stage). Both archives
then run the nightly calibrate stage and ``detect, motion, height, forecast, verify`` in this
process (no truth read). Printed per product array common to both: the largest absolute and the
RMS difference (and the reference's RMS), for cloud fractions, motion, heights, forecast GHI
and verification metrics; plus the arrays equal in both and the bytes of the USI images.

    nice -n 10 python bench/noise_bounded_forecast.py [--fraction 1] [--size 192] [--work DIR]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STAGES = ["detect", "motion", "height", "forecast", "verify"]


def _files(d: Path, fraction: float | None, size: int) -> dict[str, str]:
    from bench import truth_removal_tiny as tiny

    f = tiny.write_files(d)
    for key in ("sun_track", "scene"):
        scene = yaml.safe_load(Path(f[key]).read_text())
        cams = copy.deepcopy(scene["cameras"])
        for c in cams:
            if c["kind"] == "usi":
                c["image_size"] = [size, size]
                if fraction is not None:
                    c["quantisation"] = {"noise_fraction": fraction}
        scene["cameras"] = cams
        Path(f[key]).write_text(yaml.safe_dump(scene))
    return f


def _bytes(url: str) -> int:
    return sum(p.stat().st_size for p in Path(url).rglob("*") if p.is_file())


def run(work: Path, fraction: float, size: int) -> dict:
    from bench import truth_removal_tiny as tiny
    from skycast.flows.nightly import run_nightly_local
    from skycast.flows.twin import run_twin_generate_local
    from skycast.storage.archive import Archive
    from skycast.storage.truth import product_arrays

    out: dict = {"benchmark": "noise_bounded_forecast", "noise_fraction": fraction,
                 "usi_px": size, "cpu_count": os.cpu_count(),
                 "load_average_1min_at_start": round(os.getloadavg()[0], 2)}
    arrays, states = {}, {}
    t0 = time.perf_counter()
    for name, frac in (("lossless", None), ("noise_bounded", fraction)):
        d = work / name
        shutil.rmtree(d, ignore_errors=True)
        f = _files(d / "configs", frac, size)
        url = str(d / "a.zarr")
        run_twin_generate_local(f["sun_track"], url, tiny.CAL_DAY, 1)
        run_twin_generate_local(f["scene"], url, tiny.DAY, 1)
        out[f"archive_bytes_{name}"] = _bytes(url)
        run_nightly_local(url, f["config"], tiny.CAL_DAY, tiny.CAL_DAY, stages=["calibrate"])
        res = run_nightly_local(url, f["config"], tiny.DAY, tiny.DAY, stages=STAGES)
        states[name] = res["site_days"][0]["stages"]
        arrays[name] = product_arrays(Archive(url, "r"), tiny.SITE)
    out["stages"] = states
    a, b = arrays["lossless"], arrays["noise_bounded"]
    common = sorted(set(a) & set(b))
    rows, equal = {}, 0
    for p in common:
        x, y = np.asarray(a[p]), np.asarray(b[p])
        if x.shape != y.shape or x.dtype.kind not in "fiu":
            continue
        xf, yf = x.astype(float), y.astype(float)
        both = np.isfinite(xf) & np.isfinite(yf)
        if np.array_equal(xf[both], yf[both]) and np.array_equal(np.isfinite(xf),
                                                                  np.isfinite(yf)):
            equal += 1
            continue
        d = (yf - xf)[both]
        rows[p] = {"max_abs_diff": round(float(np.abs(d).max()), 6) if d.size else None,
                   "rms_diff": round(float(np.sqrt(np.mean(d ** 2))), 6) if d.size else None,
                   "rms_reference": round(float(np.sqrt(np.mean(xf[both] ** 2))), 6)
                   if d.size else None,
                   "finite_mismatch": int((np.isfinite(xf) != np.isfinite(yf)).sum())}
    out.update({"arrays_common": len(common), "arrays_equal": equal,
                "only_lossless": sorted(set(a) - set(b)),
                "only_noise_bounded": sorted(set(b) - set(a)), "different": rows,
                "seconds": round(time.perf_counter() - t0, 1)})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fraction", type=float, default=1.0)
    ap.add_argument("--size", type=int, default=192)
    ap.add_argument("--work", default="out/noise-bounded-forecast")
    a = ap.parse_args()
    print(json.dumps(run(Path(a.work), a.fraction, a.size), indent=1))


if __name__ == "__main__":
    main()
