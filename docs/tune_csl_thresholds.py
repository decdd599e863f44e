"""Grid of the clear-sky-library thresholds on the twin's tuning days (docs/DETECT.md).

    python docs/tune_csl_thresholds.py --archive T [--site twin-ucsd] [--library-day D]
        [--days D1,D2] [--max-images 8]

``T`` holds a clear day (the library) and the tuning days of ``configs/twin/detect-tune-*.yaml``
(other cloud fields and dates than the acceptance days). Prints, per camera and (thin, thick),
three-class and binary accuracy per day outside 5 deg of the sun, and the best pair by the mean
of both; writes nothing but the library it builds into ``T``.
"""

from __future__ import annotations

import argparse
import itertools
import json


def main(argv=None) -> int:
    from skycast.tasks.detect import build_csl
    from skycast.tasks.detect_report import method_table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--archive", required=True)
    ap.add_argument("--site", default="twin-ucsd")
    ap.add_argument("--library-day", default="2024-04-30")
    ap.add_argument("--days", default="2024-05-05,2024-05-06")
    ap.add_argument("--instruments", default="usi1,tsi1")
    ap.add_argument("--max-images", type=int, default=8)
    a = ap.parse_args(argv)
    insts = a.instruments.split(",")
    days = a.days.split(",")
    for inst in insts:
        build_csl(a.archive, a.site, inst, a.library_day, a.library_day)
    res: dict = {}
    for thin, thick in itertools.product((0.02, 0.035, 0.05, 0.08), (0.2, 0.3, 0.4, 0.55)):
        for inst in insts:
            acc, bacc = [], []
            for day in days:
                t = method_table(a.archive, a.site, inst, max_images=a.max_images,
                                 methods=["csl"], day=day,
                                 method_kw={"csl": {"thin": thin, "thick": thick}})
                acc.append(float(t.accuracy[0]))
                bacc.append(float(t.binary_accuracy[0]))
            score = (sum(acc) / len(acc) + sum(bacc) / len(bacc)) / 2
            res[f"{inst} thin={thin} thick={thick}"] = {"three_class": acc, "binary": bacc,
                                                        "score": score}
            print(inst, thin, thick, "3-class", acc, "binary", bacc, f"score {score:.4f}",
                  flush=True)
    for inst in insts:
        best = max((k for k in res if k.startswith(inst + " ")), key=lambda k: res[k]["score"])
        print("best", best, json.dumps(res[best]), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
