"""``skycast evaluate-table``: verification metrics of any forecast from a CSV table.

Contract (docs/VERIFY.md): ``skycast evaluate-table TABLE.csv --json`` reads the columns
``time_utc, horizon_s, forecast, observed, reference`` (rules in
:mod:`skycast.storage.evaluation_tables`) and prints one JSON object::

    {"horizons": [{"horizon_s", "n", "mbe", "mae", "rmse", "nmbe", "nmae", "nrmse",
                   "pearson", "spearman", "skill", "reference_mbe", "reference_mae",
                   "reference_rmse", "reference_nmbe", "reference_nmae", "reference_nrmse",
                   "n_dropped"}, ...],
     "n_rows", "n_used", "n_dropped", "dropped_by_column", "skipped_horizons",
     "ignored_columns", "table"}

Errors are W m-2 (the table's unit), normalised errors and correlations plain fractions (never
percent); ``nmbe, nmae, nrmse`` are divided by the mean of ``observed`` over that horizon's
rows; ``skill = 1 - rmse / reference_rmse``. Undefined values are ``null``. A horizon whose rows
all had a missing value is listed with ``n: 0`` and nulls and named in ``skipped_horizons``.
Data errors exit 1 with one line on stderr, usage errors 2; with ``--json`` stdout holds only
the JSON object.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from skycast.errors import BadInputError, SkycastError
from skycast.jsonable import clean_json as _clean  # noqa: E402

KEYS = ("horizon_s", "n", "mbe", "mae", "rmse", "nmbe", "nmae", "nrmse", "pearson", "spearman",
        "skill", "reference_mbe", "reference_mae", "reference_rmse", "reference_nmbe",
        "reference_nmae", "reference_nrmse")


def evaluate_table(path: str | Path) -> dict[str, Any]:
    """The contract's JSON mapping for one table (NaN kept as NaN; :func:`_clean` for JSON).

    Raises
    ------
    BadInputError
        Unreadable or invalid table (see :mod:`skycast.storage.evaluation_tables`), or a table
        without a single usable row.
    """
    from skycast.storage.evaluation_tables import read_evaluation_table
    from skycast.verify.accumulate import records, verify_arrays

    tab = read_evaluation_table(path)
    if tab.forecast.size == 0:
        raise BadInputError(str(path), f"no usable rows: all {tab.n_rows} rows have a missing "
                                       f"value (per column: {tab.dropped_by_column})")
    res = verify_arrays(horizon_s=tab.horizon_s, forecast=tab.forecast, observed=tab.observed,
                        reference=tab.reference, metrics=("errors", "pearson", "spearman"),
                        n_chunks=max(1, tab.forecast.size // 2_000_000))
    by_h = {r["horizon_s"]: r for r in records(res)}
    rows, skipped = [], []
    for h in tab.horizons_s:
        r = by_h.get(h)
        row = {k: (r[k] if r is not None else (h if k == "horizon_s" else
                                                0 if k == "n" else float("nan")))
               for k in KEYS}
        row["n_dropped"] = tab.dropped_by_horizon.get(h, 0)
        if row["n"] == 0:
            skipped.append({"horizon_s": h, "reason": f"all {row['n_dropped']} rows have a "
                                                      "missing value"})
        rows.append(row)
    return {"horizons": rows, "n_rows": tab.n_rows, "n_used": int(tab.forecast.size),
            "n_dropped": tab.n_dropped, "dropped_by_column": tab.dropped_by_column,
            "skipped_horizons": skipped, "ignored_columns": tab.ignored_columns,
            "table": str(path)}


def evaluate_table_cmd(
    table: Annotated[Path, typer.Argument(help="CSV with columns time_utc,horizon_s,forecast,"
                                               "observed,reference")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object")] = False,
) -> None:
    """Error metrics, correlations and skill per horizon of a forecast table."""
    if table.is_dir():
        typer.echo(f"error: {table}: is a folder; give the table's CSV file", err=True)
        raise typer.Exit(2)
    if not table.is_file():
        typer.echo(f"error: {table}: evaluation table not found", err=True)
        raise typer.Exit(2)
    try:
        out = evaluate_table(table)
    except SkycastError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None
    from skycast.flows.cli_common import exit_partial, gap

    gaps = [gap("evaluate-table", s["reason"], horizon_s=s["horizon_s"])
            for s in out["skipped_horizons"]]
    if gaps:
        out["partial"] = gaps
    if as_json:
        sys.stdout.write(json.dumps(_clean(out)) + "\n")
        exit_partial(gaps)
        return
    from rich import box
    from rich.console import Console
    from rich.table import Table

    # short headers and physical-unit precision so the table fits 80 columns (wider values
    # wrap inside their cell, never cut); the legend below names every column
    cols = (("horizon_s", "h (s)", "d"), ("n", "n", "d"), ("mbe", "MBE", ".1f"),
            ("mae", "MAE", ".1f"), ("rmse", "RMSE", ".1f"), ("nrmse", "nRMSE", ".3f"),
            ("pearson", "r", ".3f"), ("spearman", "rho", ".3f"),
            ("reference_rmse", "ref RMSE", ".1f"), ("skill", "skill", ".3f"))
    tab = Table(title=f"{table}: {out['n_used']} rows used, {out['n_dropped']} dropped",
                box=box.SIMPLE_HEAD, pad_edge=False, title_justify="left")
    for _, head, _ in cols:
        tab.add_column(head, justify="right", overflow="fold")
    for r in out["horizons"]:
        tab.add_row(*[("-" if isinstance(r[k], float) and not math.isfinite(r[k]) else
                       format(r[k], fmt) if fmt != "d" else str(int(r[k])))
                      for k, _, fmt in cols])
    con = Console(width=min(Console().width, 100))
    con.print(tab)
    con.print("MBE, MAE, RMSE and ref RMSE (the reference's) in the table's unit (W m-2); nRMSE "
              "divided by the mean observation; r Pearson, rho Spearman correlation; skill = 1 - "
              "RMSE / ref RMSE", highlight=False)
    for s in out["skipped_horizons"]:
        typer.echo(f"skipped horizon {s['horizon_s']} s: {s['reason']}", err=True)
    exit_partial(gaps)


def register(app: typer.Typer) -> None:
    """Add the evaluation commands to the ``skycast`` application."""
    app.command("evaluate-table")(evaluate_table_cmd)
