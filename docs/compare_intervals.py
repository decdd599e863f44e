"""Print the FORECAST.md tables of a comparison's intervals (``skycast compare`` output).

Reads ``intervals.csv`` (and ``summary.json`` for the settings) of one or more comparison
output folders and prints, per folder, a Markdown table: skill against persistence and Pearson
correlation per horizon with their block-bootstrap intervals, for each instrument, persistence
(correlation) and the difference ``A - B``. With ``--copy-to`` the folder's intervals, paired
curves, table 6.3 and interval figure are copied to ``docs/figures/`` under ``PREFIX_*``.

    python docs/compare_intervals.py out/compare-usi-tsi [--copy-to docs/figures/forecast_compare_blind]
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import pandas as pd

HORIZONS_S = (0, 30, 60, 120, 180, 300, 450, 600, 750, 900)


def table(folder: Path, horizons_s=HORIZONS_S) -> str:
    iv = pd.read_csv(folder / "intervals.csv")
    summ = json.loads((folder / "summary.json").read_text())
    st = summ["intervals"]
    hs = [h for h in horizons_s if h in set(iv["horizon_s"])]
    lines = [f"{summ['experiment']}: {int(100 * st['confidence'])} % intervals, "
             f"{st['n_blocks']} blocks of {st['block_s'] / 3600:g} h, {st['n_resamples']} "
             f"resamples, seed {st['seed']}; truth_assisted: {summ.get('truth_assisted')}",
             "", "| metric | forecast | " + " | ".join(f"{h / 60:g} min" for h in hs) + " |",
             "|---|---|" + "---|" * len(hs)]
    for metric in ("skill", "pearson"):
        for name in iv["forecast"].unique():
            d = iv[(iv.metric == metric) & (iv.forecast == name)].set_index("horizon_s")
            if d.empty:
                continue
            cells = []
            for h in hs:
                if h not in d.index or pd.isna(d.loc[h, "estimate"]):
                    cells.append("-")
                else:
                    r = d.loc[h]
                    cells.append(f"{r['estimate']:.3f} [{r['lo']:.3f}, {r['hi']:.3f}]")
            lines.append(f"| {metric} | {name} | " + " | ".join(cells) + " |")
    n = iv[(iv.metric == "pearson")].groupby("horizon_s")["n"].first()
    lines.append("| n (paired samples) | | " + " | ".join(
        f"{int(n.get(h, 0)):,}" for h in hs) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--copy-to", default=None, help="prefix under docs/figures/")
    a = ap.parse_args()
    for f in a.folders:
        folder = Path(f)
        print(table(folder))
        t63 = pd.read_csv(folder / "table_6_3_fractions.csv")
        print()
        print("table 6.3 (nMAE, fractions):")
        print(t63.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
        print()
        if a.copy_to and len(a.folders) == 1:
            for name in ("intervals.csv", "curves_paired.csv", "table_6_3_fractions.csv",
                         "intervals.png"):
                shutil.copyfile(folder / name, f"{a.copy_to}_{name}")


if __name__ == "__main__":
    main()
