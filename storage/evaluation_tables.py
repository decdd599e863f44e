"""Forecast evaluation tables: CSV ``time_utc, horizon_s, forecast, observed, reference``.

The exchange format of ``skycast evaluate-table`` for forecasts made by anything: one row per
valid time and horizon, ``reference`` the baseline's forecast (persistence) for the same time
and horizon. :func:`read_evaluation_table` reads it and applies the contract's rules:

- the five columns must be present (any order; other columns are ignored and reported);
- ``time_utc`` is UTC: values with an offset (``...Z``, ``+00:00``) are converted, values
  without one are taken as UTC (the column name says so);
- ``horizon_s`` is a whole, non-negative number of seconds;
- a row with a missing value (empty, ``nan``, ``NA``, ``null``) in any of the five columns is
  dropped and counted (per column and per horizon);
- a value that is present but not a number or not a time is an error naming the line;
- two rows with the same time and horizon are an error naming both lines.

Line numbers count the header as line 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from skycast.errors import BadInputError
from skycast.times import to_ns, to_utc

__all__ = ["COLUMNS", "EvaluationTable", "read_evaluation_table", "write_evaluation_table"]

COLUMNS = ("time_utc", "horizon_s", "forecast", "observed", "reference")
_MISSING = {"", "nan", "na", "n/a", "null", "none"}


@dataclass
class EvaluationTable:
    """The usable rows of an evaluation table and what was dropped.

    Attributes
    ----------
    time_ns : ndarray of int64, shape (n,)
        Valid times, UTC nanoseconds.
    horizon_s : ndarray of int64, shape (n,)
    forecast, observed, reference : ndarray of float64, shape (n,)
    n_rows : int
        Data rows in the file.
    n_dropped : int
        Rows dropped for a missing value.
    dropped_by_column : dict
        Rows with a missing value in each column (a row may count in several).
    dropped_by_horizon : dict
        Dropped rows per horizon [s] (rows whose horizon is known).
    horizons_s : list of int
        Every horizon named in the table, including those left without usable rows.
    ignored_columns : list of str
    """

    time_ns: np.ndarray
    horizon_s: np.ndarray
    forecast: np.ndarray
    observed: np.ndarray
    reference: np.ndarray
    n_rows: int
    n_dropped: int
    dropped_by_column: dict = field(default_factory=dict)
    dropped_by_horizon: dict = field(default_factory=dict)
    horizons_s: list = field(default_factory=list)
    ignored_columns: list = field(default_factory=list)


def _missing(s: pd.Series) -> np.ndarray:
    return s.isna().to_numpy() | s.astype(str).str.strip().str.lower().isin(_MISSING).to_numpy()


def read_evaluation_table(path: str | Path) -> EvaluationTable:
    """Read and check an evaluation table (rules in the module docstring).

    Raises
    ------
    BadInputError
        Naming the file and, where it applies, the line(s) and column: unreadable file,
        missing columns, no rows, values that are not numbers or times, fractional or negative
        horizons, duplicate (time, horizon) rows.
    """
    import fsspec

    src = str(path)
    try:
        with fsspec.open(src, "rt") as fh:
            header = fh.readline()
            fh.seek(0)
            df = pd.read_csv(fh, dtype=str, keep_default_na=False, skipinitialspace=True)
    except FileNotFoundError:
        raise BadInputError(src, "evaluation table not found") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise BadInputError(src, f"not a readable CSV file: {str(exc).splitlines()[0]}"
                            ) from None
    names = [c.strip().strip('"') for c in header.rstrip("\r\n").split(",")]
    dup = sorted({c for c in names if c and names.count(c) > 1})
    if dup:
        raise BadInputError(src, f"duplicate column(s) {dup} in the header: each of "
                                 f"{','.join(COLUMNS)} must appear once")
    df.columns = [str(c).strip() for c in df.columns]
    missing_cols = [c for c in COLUMNS if c not in df.columns]
    if missing_cols:
        raise BadInputError(src, f"missing column(s) {missing_cols}; expected "
                                 f"{','.join(COLUMNS)}")
    if len(df) == 0:
        raise BadInputError(src, "no data rows")
    line = np.arange(len(df)) + 2
    miss = {c: _missing(df[c]) for c in COLUMNS}
    values: dict[str, np.ndarray] = {}
    for c in COLUMNS[1:]:
        v = pd.to_numeric(df[c].where(~miss[c], None), errors="coerce").to_numpy(float)
        bad = np.isnan(v) & ~miss[c]
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise BadInputError(src, f"line {line[i]}, column {c}: not a number "
                                     f"({df[c].iloc[i]!r})")
        inf = ~np.isfinite(v) & ~miss[c]
        if inf.any():
            i = int(np.flatnonzero(inf)[0])
            raise BadInputError(src, f"line {line[i]}, column {c}: not a finite number "
                                     f"({df[c].iloc[i]!r})")
        values[c] = v
    h = values["horizon_s"]
    hk = ~miss["horizon_s"]
    frac = hk & (np.abs(h - np.rint(h)) > 1e-9)
    if frac.any():
        i = int(np.flatnonzero(frac)[0])
        raise BadInputError(src, f"line {line[i]}, column horizon_s: {df['horizon_s'].iloc[i]!r}"
                                 " is not a whole number of seconds")
    if (hk & (h < 0)).any():
        i = int(np.flatnonzero(hk & (h < 0))[0])
        raise BadInputError(src, f"line {line[i]}, column horizon_s: negative horizon "
                                 f"{df['horizon_s'].iloc[i]!r}")
    tk = ~miss["time_utc"]
    t_ns = np.zeros(len(df), dtype="int64")
    if tk.any():
        strs = df["time_utc"].to_numpy()[tk].astype(str)
        uniq, inv = np.unique(np.char.strip(strs), return_inverse=True)  # parse each once
        try:
            idx = to_utc(list(uniq), source=f"{src}: column time_utc", timezone="UTC")[inv]
        except BadInputError:
            for i in np.flatnonzero(tk):  # name the first line that does not parse
                try:
                    to_utc([df["time_utc"].iloc[i]], source="time_utc", timezone="UTC")
                except BadInputError as exc:
                    raise BadInputError(src, f"line {line[i]}, column time_utc: "
                                             f"{exc.reason}") from None
            raise
        t_ns[tk] = to_ns(idx, source=src)
    keyed = np.flatnonzero(tk & hk)
    if keyed.size:
        key = pd.DataFrame({"t": t_ns[keyed], "h": np.rint(h[keyed]).astype("int64")})
        dup = key.duplicated(keep=False).to_numpy()
        if dup.any():
            first_dup = key.duplicated(keep="first").to_numpy()
            j = int(np.flatnonzero(first_dup)[0])
            same = np.flatnonzero((key["t"].to_numpy() == key["t"].iloc[j])
                                  & (key["h"].to_numpy() == key["h"].iloc[j]))
            a, b = keyed[same[0]], keyed[j]
            when = pd.Timestamp(int(t_ns[a]), tz="UTC").isoformat().replace("+00:00", "Z")
            raise BadInputError(src, f"lines {line[a]} and {line[b]} have the same time_utc "
                                     f"{when} and horizon_s {int(round(h[a]))}")
    any_missing = np.zeros(len(df), bool)
    for c in COLUMNS:
        any_missing |= miss[c]
    keep = ~any_missing
    hz_known = np.rint(h[hk]).astype("int64")
    horizons = sorted(set(hz_known.tolist()))
    drop_h = np.rint(h[any_missing & hk]).astype("int64")
    by_h = {int(x): int(c) for x, c in zip(*np.unique(drop_h, return_counts=True),
                                           strict=True)}
    return EvaluationTable(
        time_ns=t_ns[keep], horizon_s=np.rint(h[keep]).astype("int64"),
        forecast=values["forecast"][keep], observed=values["observed"][keep],
        reference=values["reference"][keep], n_rows=int(len(df)),
        n_dropped=int(any_missing.sum()),
        dropped_by_column={c: int(miss[c].sum()) for c in COLUMNS},
        dropped_by_horizon=by_h, horizons_s=horizons,
        ignored_columns=[c for c in df.columns if c not in COLUMNS])


def write_evaluation_table(path: str | Path, df: pd.DataFrame, *, decimals: int = 2) -> int:
    """Write a forecast table that :func:`read_evaluation_table` reads as it is.

    ``df`` holds at least :data:`COLUMNS` (they are written first, then the others); missing
    values are written as empty cells, floats with ``decimals`` decimals. The file is written
    to a temporary name and renamed into place, so a failure leaves any earlier file whole.
    Returns the number of rows.
    """
    import os

    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"forecast table lacks the column(s) {missing}")
    cols = list(COLUMNS) + [c for c in df.columns if c not in COLUMNS]
    p = Path(path)
    if p.parent != Path(""):
        p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    try:
        df[cols].to_csv(tmp, index=False, na_rep="", float_format=f"%.{decimals}f")
        os.replace(tmp, p)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise BadInputError(str(p), f"cannot write the table ({exc.strerror or exc})") from None
    return len(df)
