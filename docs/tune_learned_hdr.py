"""Training choices of the HDR learned classifier on the twin's tuning days (docs/DETECT.md).

    python docs/tune_learned_hdr.py --archive T [--site twin-ucsd] [--instrument usi1]
        [--days D1,D2] [--max-images 12]

``T`` holds the tuning days of ``configs/twin/detect-tune-*.yaml`` (other cloud fields and
dates than the acceptance days). Trains the shipped configuration of
:func:`skycast.detect.training_hdr.train_hdr_twin_model` and its variants (100 rounds at a
learning rate of 0.1; training frames of 192-384 px mixed; 400 frames), and prints one JSON
object: per variant the training seconds and, per tuning day, the binary and three-class
accuracy outside 5 deg of the sun and the seconds per image. Writes nothing.
"""

from __future__ import annotations

import argparse
import json
import time

VARIANTS = {
    "shipped (200 frames of 320 px, 40 rounds at 0.2)": {},
    "100 rounds at 0.1": {"rounds": 100, "params": {"learning_rate": 0.1}},
    "frames of 192-384 px mixed": {"sizes_px": (192, 256, 320, 384)},
    "400 frames": {"n_frames": 400},
}


def main(argv=None) -> int:
    from skycast.detect.learned import LearnedModel
    from skycast.detect.training_hdr import train_hdr_twin_model
    from skycast.tasks.detect_report import method_table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--archive", required=True)
    ap.add_argument("--site", default="twin-ucsd")
    ap.add_argument("--instrument", default="usi1")
    ap.add_argument("--days", default="2024-05-05,2024-05-06")
    ap.add_argument("--max-images", type=int, default=12)
    a = ap.parse_args(argv)
    out: dict = {"archive": a.archive, "instrument": a.instrument, "variants": {}}
    for name, kw in VARIANTS.items():
        t0 = time.perf_counter()
        booster, meta = train_hdr_twin_model(**kw)
        model = LearnedModel(booster, meta, name)
        res: dict = {"train_seconds": round(time.perf_counter() - t0, 1)}
        for day in a.days.split(","):
            tab = method_table(a.archive, a.site, a.instrument, max_images=a.max_images,
                               day=day, methods=["learned_hdr"],
                               method_kw={"learned_hdr": {"model": model}})
            r = tab.iloc[0]
            res[day] = {"binary_accuracy": round(float(r["binary_accuracy"]), 4),
                        "accuracy": round(float(r["accuracy"]), 4),
                        "s_per_image": round(float(r["s_per_image"]), 3)}
        out["variants"][name] = res
        print(name, res, flush=True)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
