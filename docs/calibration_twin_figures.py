"""Print the synthetic-twin calibration figures of docs/CALIBRATION.md.

    python docs/calibration_twin_figures.py [--freq 15min]

Renders the days of ``tests/skycast/camera/test_twin_calibration.py`` (its ``_day`` and
``_calibrate``: a USI-like 200 x 200 px camera with residual radial distortion, 12-bit Bayer
brackets merged by ``skycast.imaging.pipeline.process_raw_bracket``, the sun detected with
``kind="hdr"``, 2024-05-01) once clear and once under broken cumulus (optical depth 14), and
prints per day: frames, suns accepted, the detection error against the rendered truth (mean and
maximum over the accepted suns), accepted suns behind cloud (sun-ray optical depth >= 0.1) and
their largest error, clear suns rejected, and the calibration's RMSE against the true camera.
Prints one JSON object. A few minutes on two cores.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "skycast" / "camera"))

from test_twin_calibration import CUMULUS, _calibrate, _day  # noqa: E402


def figures(layers, freq: str) -> dict:
    sc, truth, df = _day(layers, freq)
    ok = df.ok.to_numpy()
    clear = (df.tau < 0.1).to_numpy()
    _, true_rmse = _calibrate(sc, truth, df)
    return {"frames": int(len(df)), "accepted": int(ok.sum()),
            "error_mean_px": round(float(df.err[ok].mean()), 3),
            "error_max_px": round(float(df.err[ok].max()), 3),
            "accepted_behind_cloud": int((ok & ~clear).sum()),
            "error_max_behind_cloud_px": (round(float(df.err[ok & ~clear].max()), 2)
                                          if (ok & ~clear).any() else None),
            "clear_suns": int(clear.sum()), "clear_rejected": int((clear & ~ok).sum()),
            "calibration_true_rmse_px": round(float(true_rmse), 3)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--freq", default="15min", help="image cadence of both days (pandas)")
    args = ap.parse_args(argv)
    out = {"cadence": args.freq, "clear": figures([], args.freq),
           "cumulus": figures([CUMULUS], args.freq)}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
