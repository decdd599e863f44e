"""Compare the stored forecasts of several comparison experiments as one (merged states).

The days of one comparison can be processed in separate archives (each a copy of the rendered
archive, one per process, so that no two processes write to one archive: ``python
bench/compare_forecasts.py EXPERIMENT LABEL --archive COPY --start DAY --end DAY``); each
``--part ARCHIVE:START:END`` is the experiment over that archive and those days, and this merges
their per-hour block states (``skycast.flows.compare.merge_comparisons``) and prints the summary
JSON; the intervals, paired curves, table 6.3 and figure go to ``--out``.

    python docs/compare_merge.py EXPERIMENT.yaml --part A1:2014-11-03:2014-11-03 \
        --part A2:2014-11-04:2014-11-04 --out OUT
"""

from __future__ import annotations

import argparse
import json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiment")
    ap.add_argument("--part", action="append", default=[],
                    help="ARCHIVE:START:END (default: the experiment as it is)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    from skycast.flows.compare import merge_comparisons
    from skycast.tasks.compare import load_experiment

    exp = load_experiment(a.experiment)
    parts = []
    for p in a.part:
        arc, start, end = p.rsplit(":", 2)
        parts.append(type(exp).model_validate({**exp.model_dump(), "archive": arc,
                                               "start": start, "end": end,
                                               "id": f"{exp.id}-{start}"}))
    print(json.dumps(merge_comparisons(parts or [exp], a.out), indent=1))


if __name__ == "__main__":
    main()
