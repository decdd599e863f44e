"""Readable cell text for report tables: numbers, times, units, nested values.

One rule for every table of every report, so a number reads the same in the demo's calibration
table and in a later stage's verification table.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from skycast.times import to_naive_utc_timestamp

__all__ = ["MISSING", "format_value", "header", "is_numeric", "is_time"]

MISSING = "–"
"""Text of a missing value (None, NaN, NaT): an en dash, never 0 or an empty cell."""


def is_numeric(value: Any) -> bool:
    """True for ints and floats (numpy's included), False for bools and everything else."""
    if isinstance(value, bool | np.bool_):
        return False
    return isinstance(value, int | float | np.integer | np.floating)


def is_time(value: Any) -> bool:
    """True for points in time (``Timestamp``, ``datetime64``, ``datetime``)."""
    return isinstance(value, np.datetime64 | _dt.datetime | pd.Timestamp)


def _format_float(x: float, digits: int) -> str:
    if not math.isfinite(x):
        return MISSING if math.isnan(x) else ("∞" if x > 0 else "−∞")
    if x == 0:
        return "0"
    mag = math.floor(math.log10(abs(x)))
    if mag >= 6 or mag < -3:
        return f"{x:.{digits - 1}e}"
    decimals = max(0, digits - 1 - mag)
    text = f"{x:.{decimals}f}"
    if "." in text:  # 12.50 -> 12.5, 3.000 -> 3
        text = text.rstrip("0").rstrip(".")
    return text


def _format_time(t: pd.Timestamp) -> str:
    if t.tzinfo is not None:
        t = to_naive_utc_timestamp(t, source="report time")
    text = t.strftime("%Y-%m-%d %H:%M:%S")
    if t.microsecond or t.nanosecond:
        text += f".{t.microsecond // 1000:03d}"
    return text + "Z"


def format_value(value: Any, fmt: str | None = None, *, digits: int = 4) -> str:
    """Text of one table cell.

    Parameters
    ----------
    value
        A number, bool, string, time (``pandas.Timestamp``, ``numpy.datetime64``,
        ``datetime``), time span, sequence or mapping (formatted item by item, ``key: value``).
    fmt
        A ``format`` spec for numbers (``".2f"``, ``",d"``); default: ``digits`` significant
        digits in fixed notation between 1e-3 and 1e6, scientific notation outside.
    digits
        Significant digits of floats when ``fmt`` is not given.

    Returns
    -------
    str
        Missing values (None, NaN, NaT) are :data:`MISSING`; times are UTC ISO 8601 with a
        ``Z`` (naive times are taken as UTC, the archive's convention); bools are ``yes`` /
        ``no``.
    """
    if value is None:
        return MISSING
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, np.datetime64 | _dt.datetime | pd.Timestamp):
        t = pd.Timestamp(value)
        return MISSING if pd.isna(t) else _format_time(t)
    if isinstance(value, np.timedelta64 | _dt.timedelta | pd.Timedelta):
        td = pd.Timedelta(value)
        return MISSING if pd.isna(td) else f"{_format_float(td.total_seconds(), digits)} s"
    if is_numeric(value):
        if isinstance(value, float | np.floating) and math.isnan(float(value)):
            return MISSING
        if fmt:
            return format(value, fmt)
        if isinstance(value, int | np.integer):
            return str(int(value))
        return _format_float(float(value), digits)
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping):
        return ", ".join(f"{k}: {format_value(v, fmt, digits=digits)}" for k, v in value.items())
    if isinstance(value, list | tuple | set | frozenset | np.ndarray | pd.Index | pd.Series):
        return ", ".join(format_value(v, fmt, digits=digits) for v in value)
    if pd.api.types.is_scalar(value) and pd.isna(value):
        return MISSING
    return str(value)


def header(name: str, unit: str | None) -> str:
    """Column header with its unit in brackets (``"fit RMSE [px]"``); no brackets when unitless."""
    return f"{name} [{unit}]" if unit else name
