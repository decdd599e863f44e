"""Compare the detection products of two archives: every ``cloud_class/*`` and ``csl/*``
product of a site, array by array (bit for bit), e.g. the work archives of two
``bench/nightly_stages.py --stages ingest,calibrate,detect`` runs of the same window before and
after a change of the detect stage.

Usage::

    python bench/detect_compare.py ARCHIVE_A ARCHIVE_B [--site twin-ucsd]

Prints one JSON object: per product, per variable, whether the arrays are identical
(``equal``, NaN equal to NaN), the number of differing elements and, for ``cloud_class``, the
largest change of a per-image cloud fraction; ``all_equal`` over everything. Exits 1 when a
product differs or is missing on one side.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _products(arc, site: str) -> list[str]:
    out = []
    for group in ("cloud_class", "csl"):
        try:
            names = arc._members(site, f"products/{group}")
        except KeyError:
            names = []
        out += [f"{group}/{n}" for n in names]
    return sorted(out)


def _compare_var(a: np.ndarray, b: np.ndarray) -> dict:
    if a.shape != b.shape:
        return {"equal": False, "shape": [list(a.shape), list(b.shape)]}
    if a.dtype.kind == "f":
        same = (a == b) | (np.isnan(a) & np.isnan(b))
    else:
        same = a == b
    return {"equal": bool(same.all()), "n_differ": int((~same).sum()), "size": int(a.size)}


def compare(url_a: str, url_b: str, site: str) -> dict:
    from skycast.storage.archive import Archive

    arc_a, arc_b = Archive(url_a, "r"), Archive(url_b, "r")
    pa, pb = _products(arc_a, site), _products(arc_b, site)
    res: dict = {"site": site, "products": {}, "only_in_a": sorted(set(pa) - set(pb)),
                 "only_in_b": sorted(set(pb) - set(pa))}
    ok = not res["only_in_a"] and not res["only_in_b"]
    for name in sorted(set(pa) & set(pb)):
        da, db = arc_a.product(site, name), arc_b.product(site, name)
        per: dict = {}
        for v in sorted(set(da.data_vars) | set(db.data_vars)):
            if v not in da or v not in db:
                per[v] = {"equal": False, "missing": "a" if v not in da else "b"}
            else:
                per[v] = _compare_var(np.asarray(da[v].values), np.asarray(db[v].values))
            ok &= per[v]["equal"]
        if name.startswith("cloud_class/") and "cloud_fraction" in da and "cloud_fraction" in db:
            fa = np.asarray(da["cloud_fraction"].values, float)
            fb = np.asarray(db["cloud_fraction"].values, float)
            d = np.abs(fa - fb)
            per["max_abs_cloud_fraction_change"] = float(np.nanmax(d)) if np.isfinite(d).any() \
                else 0.0
            per["images_detected"] = int(np.isfinite(fa).sum())
        if name.startswith("csl/"):
            for k in ("version", "q_sum", "q_n", "source_days"):
                per[f"attr_{k}_equal"] = da.attrs.get(k) == db.attrs.get(k)
                ok &= per[f"attr_{k}_equal"]
        res["products"][name] = per
    res["all_equal"] = bool(ok)
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archive_a")
    ap.add_argument("archive_b")
    ap.add_argument("--site", default="twin-ucsd")
    a = ap.parse_args(argv)
    res = compare(a.archive_a, a.archive_b, a.site)
    print(json.dumps(res, indent=1))
    return 0 if res["all_equal"] else 1


if __name__ == "__main__":
    sys.exit(main())
