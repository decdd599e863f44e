"""The demo report's table and text helpers: results flattened, values formatted, long tables.

A stage's results become rows of short cells (:func:`_scalars`); a stage's report content
becomes a section, its tables longer than :data:`LONG_TABLE_ROWS` rows drawn as a figure and
attached as CSV (:func:`_content_section`). The section functions of
:mod:`skycast.tasks.demo_sections` call these.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from skycast.report import Report, ReportFigure, Table
from skycast.report.content import slugify
from skycast.report.figures import column_unit, long_table_figure
from skycast.times import to_datetime64

__all__ = ["LONG_TABLE_ROWS"]

_RESULT_SKIP = ("seconds", "skipped", "fitted", "truth", "seconds_by_step")


def _scalars(value, prefix: str = "", depth: int = 0) -> list[tuple[str, object]]:
    """(name, value) of a result's scalars, nested dicts flattened two levels deep with
    ``parent / child`` names (a nested ``skipped`` reason kept); lists are counted, deeper
    nests summarised."""
    out: list[tuple[str, object]] = []
    items = value.items() if isinstance(value, dict) else [("result", value)]
    for k, v in items:
        if k in _RESULT_SKIP and not (depth and k == "skipped"):
            continue
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            if depth >= 2:
                out.append((name, f"{len(v)} entries"))
            else:
                out.extend(_scalars(v, prefix=f"{name} / ", depth=depth + 1))
        elif isinstance(v, list | tuple):
            if len(v) <= 3 and all(isinstance(x, int | float | str) for x in v):
                out.append((name, ", ".join(f"{x:.4g}" if isinstance(x, float) else str(x)
                                            for x in v)))
            else:
                out.append((name, f"{len(v)} values"))
        else:
            out.append((name, v))
    return out


def _plain_name(name: str) -> str:
    return name.replace("_", " ")


def _rows_text(rows: list[dict]) -> str:
    parts = []
    for r in rows:
        if r["kind"] not in ("images", "sensors") or not r.get("count"):
            continue
        what = "images" if r["kind"] == "images" else "times"
        parts.append(f"{r['site']}/{r['name']} ({r['count']} {what})")
    return ", ".join(parts)


def _fmt(v, spec: str) -> str:
    return "–" if v is None or not np.isfinite(v) else format(v, spec)


def _time_or_text(value):
    try:
        return pd.Timestamp(value)
    except (TypeError, ValueError):
        return value


LONG_TABLE_ROWS = 40
"""Tables longer than this are shown as a figure, the table itself linked as a CSV file."""


def _naive_utc(idx: pd.DatetimeIndex) -> np.ndarray:
    """datetime64 UTC values of an index, aware or naive (naive: UTC already)."""
    return to_datetime64(idx, source="times", timezone="UTC")


def _long_table(rep: Report, df: pd.DataFrame, name: str, title: str) -> ReportFigure | None:
    """A figure of a long per-time table's numeric columns, the table attached as CSV."""
    t = None
    if isinstance(df.index, pd.DatetimeIndex):
        t = _naive_utc(df.index)
    elif "time" in df.columns:
        t = _naive_utc(pd.DatetimeIndex(df["time"]))
    csv = rep.attach(f"{slugify(title)[:32]}_{slugify(name)[:40]}.csv",
                     df.to_csv(index=isinstance(df.index, pd.DatetimeIndex)).encode("utf-8"))
    if t is None:
        return None
    num = {c: df[c].to_numpy(dtype=float) for c in df.columns
           if c != "time" and pd.api.types.is_numeric_dtype(df[c])}
    if not num:
        return None
    fig = long_table_figure(t, num, title=f"{title}: {name}")
    shown = list(num)[:6]
    units = ", ".join(f"{c} [{column_unit(c)}]" if column_unit(c) else c for c in shown)
    return ReportFigure(fig, name=csv.replace(".csv", ".png"), caption=(
        f"{name}: {len(df)} rows from {pd.Timestamp(t.min()):%H:%M} to "
        f"{pd.Timestamp(t.max()):%H:%M} UTC, one panel per column ({units}); every row and "
        f"column is in {csv}, linked in the text above."))


def _content_section(rep: Report, content: dict) -> None:
    """One stage's report content (``tables``/``figures`` as name -> DataFrame / Figure / PNG
    bytes, or lists) as a section. Tables of more than :data:`LONG_TABLE_ROWS` rows become a
    figure of their columns over time and a CSV file linked from the text."""
    title = str(content["title"])
    tables = content.get("tables") or {}
    figures = content.get("figures") or {}
    if not isinstance(tables, dict):
        tables = {f"table {k + 1}": t for k, t in enumerate(
            tables if isinstance(tables, list) else [tables])}
    if isinstance(figures, dict):
        figures = [f if isinstance(f, ReportFigure) else ReportFigure(
            f, caption=str(name), name=f"{slugify(title)[:32]}_{slugify(str(name))[:40]}.png")
            for name, f in figures.items() if f is not None]
    else:
        figures = list(figures)
    shown, long_figs, links = [], [], []
    for name, df in tables.items():
        if df is None:
            continue
        if isinstance(df, pd.DataFrame) and len(df) > LONG_TABLE_ROWS:
            fig = _long_table(rep, df, str(name), title)
            links.append(f"[{list(rep.files)[-1]}]({list(rep.files)[-1]}) ({len(df)} rows)")
            if fig is not None:
                long_figs.append(fig)
            continue
        shown.append(df if isinstance(df, Table) else Table(df, caption=str(name)))
    text = content.get("text", "")
    if links:
        text += "\n\nPer-time tables, as figures below and in full as CSV files beside " \
                "this page: " + ", ".join(links) + "."
    rep.add_section(title, text=text, tables=shown, figures=[*figures, *long_figs],
                    notes=content.get("notes"))

