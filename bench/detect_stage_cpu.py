"""CPU time of the nightly detect stage's parts on an archive that has been through it, read only.

Usage::

    python bench/detect_stage_cpu.py ARCHIVE --day 2014-05-13 [--site twin-ucsd]
        [--instruments usi1,usi2,tsi] [--images 60] [--profile OUT.prof]

``ARCHIVE`` is e.g. the work archive of ``bench/nightly_stages.py --stages
ingest,calibrate,detect`` (calibrations and a clear-sky library stored). Per instrument, in
this process, one thread, ``time.process_time()``:

- ``csl_build_cpu_s``: :func:`skycast.tasks.detect.build_csl` over the day as on a first night
  (the library is built under another product name that is never written: the stored one is
  neither read nor changed), with the library's and obstruction mask's fingerprints
  (``csl_sha1``: count, sums, q, mask bytes) to check that a change leaves them identical;
- ``detect_cpu_s``: :func:`skycast.tasks.detect.detect_slots` over the first ``--images``
  images of the day in blocks of 10, with the product writes left out (classes kept in memory,
  fingerprint ``classes_sha1``), and ms per image.

Prints one JSON object with the load average (the figures are CPU time: comparable across
loads, wall time is not).
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _csl_build(archive: str, site: str, inst: str, day: str) -> dict:
    import skycast.tasks.detect as td
    from skycast.storage.archive import Archive

    captured: dict = {}
    orig_name, orig_write = td.csl_product_name, Archive.write_product

    def name(instrument, assisted=()):
        return orig_name(instrument, assisted) + "_bench"

    def write(self, site_, product, ds, **kw):  # noqa: ARG001 - the library, kept in memory
        captured["ds"] = ds.load()

    td.csl_product_name, Archive.write_product = name, write
    try:
        c0 = time.process_time()
        r = td.build_csl(archive, site, inst, day, day)
        cpu = time.process_time() - c0
    finally:
        td.csl_product_name, Archive.write_product = orig_name, orig_write
    ds = captured["ds"]
    h = hashlib.sha1()
    for v in ("count", "rbr_sum", "rbr_sumsq", "static_obstruction"):
        h.update(np.ascontiguousarray(ds[v].values).tobytes())
    h.update(repr((ds.attrs["q_sum"], ds.attrs["q_n"])).encode())
    return {"csl_build_cpu_s": round(cpu, 3), "images_added": r["images_added"],
            "clear_source": r["clear_source"], "obstruction_images": r["obstruction"]["images"],
            "csl_sha1": h.hexdigest()}


def _detect(archive: str, site: str, inst: str, day: str, n_images: int) -> dict:
    import pandas as pd

    import skycast.tasks.detect as td
    from skycast.storage.archive import Archive

    arc = Archive(archive, "r")
    t = pd.DatetimeIndex(arc.image_times(site, inst))
    day0 = pd.Timestamp(day)
    slots = [int(i) for i in np.flatnonzero((t >= day0) & (t < day0 + pd.Timedelta(days=1)))]
    slots = slots[:n_images]
    h = hashlib.sha1()
    orig_run, orig_tx = td._write_run, Archive.transaction

    def run(arc_, site_, name, rows):  # noqa: ARG001 - the rows, fingerprinted, not written
        for _, part in rows:
            h.update(np.ascontiguousarray(part["cloud_class"].values).tobytes())
            h.update(np.asarray(part["cloud_fraction"].values).tobytes())
        return len(rows)

    td._write_run = run
    Archive.transaction = lambda self, msg: contextlib.nullcontext()  # noqa: ARG005
    # the method the nightly run used (recorded on its product by finish_detect)
    prod = next(f"cloud_class/{n}" for n in arc._members(site, "products/cloud_class")
                if n == inst or n == f"{inst}_truth")
    plan_method = arc.product(site, prod).attrs["method"]
    try:
        c0 = time.process_time()
        n = sum(td.detect_slots(archive, site, inst, slots[i:i + 10], method=plan_method)
                ["written"] for i in range(0, len(slots), 10))
        cpu = time.process_time() - c0
    finally:
        td._write_run, Archive.transaction = orig_run, orig_tx
    return {"detect_cpu_s": round(cpu, 3), "images": n, "method": plan_method,
            "detect_ms_per_image": round(1000 * cpu / max(n, 1), 1),
            "classes_sha1": h.hexdigest()}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archive")
    ap.add_argument("--site", default="twin-ucsd")
    ap.add_argument("--day", default="2014-05-13")
    ap.add_argument("--instruments", default="usi1,usi2,tsi")
    ap.add_argument("--images", type=int, default=60)
    ap.add_argument("--parts", default="csl,detect")
    ap.add_argument("--profile", default=None)
    a = ap.parse_args(argv)
    res: dict = {"bench": "detect_stage_cpu", "archive": a.archive,
                 "load_average_1min_at_start": round(os.getloadavg()[0], 2), "instruments": {}}
    pr = cProfile.Profile(time.process_time)
    if a.profile:
        pr.enable()
    parts = a.parts.split(",")
    for inst in a.instruments.split(","):
        r: dict = {}
        if "csl" in parts:
            r.update(_csl_build(a.archive, a.site, inst, a.day))
        if "detect" in parts:
            r.update(_detect(a.archive, a.site, inst, a.day, a.images))
        res["instruments"][inst] = r
        print(inst, r, file=sys.stderr, flush=True)
    if a.profile:
        pr.disable()
        pr.dump_stats(a.profile)
    for k in ("csl_build_cpu_s", "detect_cpu_s"):
        res[f"total_{k}"] = round(sum(r.get(k, 0.0) for r in res["instruments"].values()), 3)
    res["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
