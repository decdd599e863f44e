"""Compare the products of two archives of one site, array by array (the equality check of a
change that must leave its products unchanged: run the same stages on copies of one source,
before and after, then compare).

    python bench/compare_archives.py A.zarr B.zarr --site twin-ucsd --prefix forecast/ \
        --prefix verification --prefix calibrations

``--prefix`` (repeatable) keeps the products whose name starts with it (default: every
product of either archive); ``--sensors`` also compares every sensor network's records;
``--calibrations`` also compares the stored calibrations (models
and metrics). Every data variable and coordinate is compared for dims, dtype and values (NaN
equal to NaN), and the attributes of each; a product present in only one archive is a
difference. Prints one JSON object: ``equal`` (true when nothing differs), the products compared
and, per differing product, what differs. Exit status 1 when something differs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _same(a, b) -> bool:
    import numpy as np

    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def compare_products(da, db) -> list[str]:
    """What differs between two datasets (empty: equal)."""
    out = []
    for kind, va, vb in (("variable", da.data_vars, db.data_vars),
                         ("coordinate", da.coords, db.coords)):
        for k in sorted(set(va) | set(vb)):
            if k not in va or k not in vb:
                out.append(f"{kind} {k} in one only")
                continue
            x, y = va[k], vb[k]
            if x.dims != y.dims:
                out.append(f"{kind} {k}: dims {x.dims} != {y.dims}")
            elif not _same(x.values, y.values):
                out.append(f"{kind} {k}: values differ")
            if x.attrs != y.attrs:
                out.append(f"{kind} {k}: attributes differ")
    if da.attrs != db.attrs:
        keys = sorted(k for k in set(da.attrs) | set(db.attrs)
                      if da.attrs.get(k) != db.attrs.get(k))
        out.append(f"attributes differ: {keys}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--site", required=True)
    ap.add_argument("--prefix", action="append", default=[])
    ap.add_argument("--calibrations", action="store_true")
    ap.add_argument("--sensors", action="store_true")
    a = ap.parse_args(argv)
    from skycast.storage.archive import Archive

    arcs = [Archive(a.a, mode="r"), Archive(a.b, mode="r")]
    names = [set(x.products(a.site)) for x in arcs]
    allp = sorted(n for n in names[0] | names[1]
                  if not a.prefix or any(n.startswith(p) for p in a.prefix))
    diffs: dict[str, list[str]] = {}
    for n in allp:
        if n not in names[0] or n not in names[1]:
            diffs[n] = ["in one archive only"]
            continue
        d = compare_products(arcs[0].product(a.site, n).load(),
                             arcs[1].product(a.site, n).load())
        if d:
            diffs[n] = d
    res: dict = {"a": a.a, "b": a.b, "site": a.site, "products_compared": allp}
    if a.sensors:
        nets = [set(x.networks(a.site)) for x in arcs]
        for n in sorted(nets[0] | nets[1]):
            if n not in nets[0] or n not in nets[1]:
                diffs[f"sensors/{n}"] = ["in one archive only"]
                continue
            d = compare_products(arcs[0].sensors(a.site, n).load(),
                                 arcs[1].sensors(a.site, n).load())
            if d:
                diffs[f"sensors/{n}"] = d
        res["sensors_compared"] = sorted(nets[0] | nets[1])
    if a.calibrations:
        from skycast.storage.calibrations import list_calibrations, load_calibration

        cal = {}
        for inst in sorted(set(arcs[0].instruments(a.site)) | set(arcs[1].instruments(a.site))):
            ea, eb = (list_calibrations(x, a.site, inst) for x in arcs)
            if not ea and not eb:
                continue
            same = len(ea) == len(eb) and all(
                x.get("metrics") == y.get("metrics") and x.get("valid_from") == y.get("valid_from")
                for x, y in zip(ea, eb, strict=True))
            if same and ea:
                ma, _ = load_calibration(arcs[0], a.site, inst)
                mb, _ = load_calibration(arcs[1], a.site, inst)
                same = ma.to_dict() == mb.to_dict()
            cal[inst] = {"n": [len(ea), len(eb)], "equal": same,
                         "metrics": ea[-1].get("metrics") if ea else None}
            if not same:
                diffs[f"calibrations/{inst}"] = ["calibrations differ"]
        res["calibrations"] = cal
    res["equal"] = not diffs
    res["differences"] = diffs
    print(json.dumps(res, indent=1, default=str))
    return 0 if not diffs else 1


if __name__ == "__main__":
    sys.exit(main())
