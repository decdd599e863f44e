"""Figures of docs/STEREO.md: the real WAHRSIS pair, a twin two-layer pair, error against b/h.

    python docs/make_stereo_figures.py [--data ../shared/data] [--bench docs/figures/stereo_bench.json]

Writes ``docs/figures/stereo_wahrsis.png`` (rectified pair, DP height map, height histogram
against the published sparse result and the GPM height), ``docs/figures/stereo_twin_two_layers.png``
(the two-layer twin case against its truth), ``docs/figures/stereo_error_vs_bh.png`` (from the
JSON of ``python bench/stereo.py --json-out ...``: median and P80 absolute relative errors of DP,
SGBM and GPM against the base-to-height ratio) and ``docs/figures/stereo_figures.json`` (the
numbers behind them).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
FIG = ROOT / "docs" / "figures"


def wahrsis(data: Path, out: dict) -> None:
    from skycast.tasks.height_report import PUBLISHED_WAHRSIS, demo_heights, pair_figure

    res = demo_heights(None, str(data), wahrsis_reduce=None)  # the pair file's resolution
    out["wahrsis"] = res.summary["wahrsis"]
    if "methods" not in res.summary["wahrsis"]:
        return
    rec, dp, _ = res.wahrsis["dp"]
    g = res.wahrsis["gpm"][0]
    fig = pair_figure(dp, "WAHRSIS 3/4, 2015-10-29 04:58:01 UTC, published poses",
                       published=PUBLISHED_WAHRSIS, gpm_m=g["height_p50_m"])
    fig.savefig(FIG / "stereo_wahrsis.png", dpi=90)


def twin_two_layers(out: dict) -> None:
    from skycast.height.interface import get_method
    from skycast.height.twin_pairs import layer, render_pair, stereo_scene
    from skycast.tasks.height_report import pair_figure

    low = layer(1200.0, "cumulus", lid="low", seed=5) | {"cover_fraction": 0.3}
    high = layer(4500.0, "altocumulus", lid="high", seed=9)
    f1, f2 = render_pair(stereo_scene(800.0, [low, high], size_px=300))
    res = get_method("dp")(f1.radiance, f2.radiance, f1.camera, f2.camera,
                           cloud1=f1.cloud_class, cloud2=f2.cloud_class, keep_rgb=True)
    out["twin_two_layers"] = {"layers_m": [lay.height_m for lay in res.layers],
                              "fractions": [lay.fraction for lay in res.layers],
                              "truth_m": [1200.0, 4500.0], "n_points": int(res.heights_m.size)}
    fig = pair_figure(res, "twin, cumulus at 1.2 km under altocumulus at 4.5 km, 800 m "
                       "baseline", truth_m=[1200.0, 4500.0])
    fig.savefig(FIG / "stereo_twin_two_layers.png", dpi=90)


def error_vs_bh(bench: Path, out: dict) -> None:
    from matplotlib.figure import Figure

    d = json.loads(bench.read_text())
    rows = d["accuracy"]["rows"]
    fig = Figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2, sharey=True)
    colors = {"dp": "tab:green", "sgbm": "tab:orange", "gpm": "tab:blue"}
    for ax, key, label in ((axes[0], "median_abs_rel", "median"),
                           (axes[1], "p80_abs_rel", "80th percentile")):
        for m, c in colors.items():
            sel = [r for r in rows if r["method"] == m and r.get(key) is not None]
            x = np.array([r["b_over_h"] for r in sel])
            y = np.array([r[key] for r in sel])
            ax.scatter(x, 100 * np.maximum(y, 1e-4), s=14, color=c, label=m, alpha=0.8)
        ax.axvline(0.1, color="0.5", ls=":")
        ax.axhline(3.0 if key == "median_abs_rel" else 10.0, color="red", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("baseline / height")
        ax.set_title(f"{label} absolute height error", fontsize=10)
    axes[0].set_ylabel("error [%]")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"twin pairs: baselines 0.1-2 km, heights 0.5-8 km, four textures "
                 f"({d['accuracy']['fisheye_px']} px fisheye images)", fontsize=10)
    fig.tight_layout()
    fig.savefig(FIG / "stereo_error_vs_bh.png", dpi=90)
    out["bench_summary"] = d["accuracy"]["summary"]
    out["two_layers_bench"] = d["accuracy"]["two_layers"]
    if "speed" in d:
        out["speed"] = d["speed"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--bench", type=Path, default=FIG / "stereo_bench.json")
    args = ap.parse_args()
    FIG.mkdir(parents=True, exist_ok=True)
    out: dict = {}
    if args.data.is_dir():
        wahrsis(args.data, out)
    twin_two_layers(out)
    if args.bench.is_file():
        error_vs_bh(args.bench, out)
    from skycast.tasks.height import clean_json

    (FIG / "stereo_figures.json").write_text(json.dumps(clean_json(out), indent=1) + "\n")
    print(json.dumps(clean_json(out), indent=1))


if __name__ == "__main__":
    main()
