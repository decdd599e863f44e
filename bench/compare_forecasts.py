"""Make one instrument's forecasts of a comparison experiment (``skycast compare``'s first half).

``skycast compare`` prepares (detection, motion where missing) and forecasts its instruments one
after the other, then verifies them. On a machine with spare cores the instruments can be
prepared and forecast in separate processes with this script, one per label, and compared
afterwards by ``skycast compare`` on a copy of the experiment with ``run_forecast: false`` (it
verifies the stored forecast products). Prints one JSON object (the stage summaries and their
seconds); fails nothing it can report.

    python bench/compare_forecasts.py configs/experiments/usi-vs-tsi-twin.yaml USI &
    python bench/compare_forecasts.py configs/experiments/usi-vs-tsi-twin.yaml TSI &

``--archive``, ``--start`` and ``--end`` override the experiment's: the days of a comparison can
be processed in copies of the archive, one process per (copy, instrument), and compared
together by ``docs/compare_merge.py`` with the same ``--part`` values.
"""

from __future__ import annotations

import argparse
import json
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiment")
    ap.add_argument("label", help="instrument label of the experiment")
    ap.add_argument("--issue-every-s", type=float, default=None,
                    help="override the experiment's issue_every_s")
    ap.add_argument("--archive", default=None, help="override the experiment's archive")
    ap.add_argument("--start", default=None, help="override the first day (YYYY-MM-DD)")
    ap.add_argument("--end", default=None, help="override the last day (YYYY-MM-DD)")
    a = ap.parse_args()
    from skycast.flows.compare import forecast_instrument, prepare_instrument
    from skycast.tasks.compare import clean_json, load_experiment

    exp = load_experiment(a.experiment)
    if a.issue_every_s is not None:
        exp = exp.model_copy(update={"issue_every_s": a.issue_every_s})
    over = {k: v for k, v in (("archive", a.archive), ("start", a.start), ("end", a.end))
            if v is not None}
    if over:  # validated as the experiment file would be
        exp = type(exp).model_validate({**exp.model_dump(), **over})
    inst = {i.label: i for i in exp.instruments}.get(a.label)
    if inst is None:
        raise SystemExit(f"no instrument labelled {a.label!r} in {a.experiment}")
    out: dict = {"experiment": exp.id, "label": a.label, "issue_every_s": exp.issue_every_s}
    t0 = time.perf_counter()
    out["prepared"] = prepare_instrument(exp, inst)
    out["prepare_seconds"] = round(time.perf_counter() - t0, 1)
    t1 = time.perf_counter()
    fc = forecast_instrument(exp, inst)
    out["forecast"] = {k: v for k, v in fc.items() if k != "notes"}
    out["forecast_seconds"] = round(time.perf_counter() - t1, 1)
    print(json.dumps(clean_json(out), indent=1, default=str))


if __name__ == "__main__":
    main()
