"""A measured GHI series as CSV ``time_utc,ghi`` [W m-2] (``skycast forecast-folder``).

Rules:

- the two columns must be present (any order; other columns are ignored and reported);
- ``time_utc`` is UTC: values with an offset are converted, values without one are UTC (the
  column's name says so); any cadence;
- a row with a missing ``ghi`` (empty, ``nan``, ``NA``, ``null``) is dropped and counted; a
  row with a missing time is an error (its place in the series is unknown);
- a value that is present but not a number, an infinite value, GHI below -20 W m-2 or above
  2,000 W m-2 (beyond the BSRN physically possible limit at any sun elevation), a time that does
  not parse, a time earlier than the row before it (a clock going backwards) and two rows
  with the same time are errors naming the line (the header is line 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from skycast.errors import BadInputError
from skycast.times import to_ns, to_utc

__all__ = ["MeasurementSeries", "read_ghi_csv"]

_MISSING = {"", "nan", "na", "n/a", "null", "none"}
GHI_MIN, GHI_MAX = -20.0, 2000.0


@dataclass
class MeasurementSeries:
    """Usable rows of a measurement file: ``time_ns`` (n,) int64 UTC, ``ghi`` (n,) [W m-2]."""

    time_ns: np.ndarray
    ghi: np.ndarray
    source: str
    n_rows: int
    n_missing: int
    ignored_columns: list = field(default_factory=list)

    @property
    def cadence_s(self) -> float:
        return float(np.median(np.diff(self.time_ns)) / 1e9) if self.time_ns.size > 1 \
            else float("nan")


def read_ghi_csv(path: str | Path) -> MeasurementSeries:
    """Read and check a ``time_utc,ghi`` CSV (rules in the module docstring).

    Raises
    ------
    BadInputError
        Naming the file and the line: unreadable, missing columns, no usable rows, bad values,
        duplicate or backward times.
    """
    src = str(path)
    p = Path(src)
    if p.is_dir():
        raise BadInputError(src, "is a folder, not a CSV file")
    try:
        df = pd.read_csv(p, dtype=str, keep_default_na=False, skipinitialspace=True)
    except FileNotFoundError:
        raise BadInputError(src, "measurement file not found") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise BadInputError(src, f"not a readable CSV file: {str(exc).splitlines()[0]}"
                            ) from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in ("time_utc", "ghi") if c not in df.columns]
    if missing:
        raise BadInputError(src, f"missing column(s) {missing}; expected time_utc,ghi")
    if len(df) == 0:
        raise BadInputError(src, "no data rows")
    line = np.arange(len(df)) + 2
    ts = df["time_utc"].astype(str).str.strip()
    if (ts.str.lower().isin(_MISSING)).any():
        i = int(np.flatnonzero(ts.str.lower().isin(_MISSING).to_numpy())[0])
        raise BadInputError(src, f"line {line[i]}: missing time_utc")
    g = df["ghi"].astype(str).str.strip()
    miss = g.str.lower().isin(_MISSING).to_numpy()
    v = pd.to_numeric(g.where(~miss, None), errors="coerce").to_numpy(float)
    bad = np.isnan(v) & ~miss
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise BadInputError(src, f"line {line[i]}, column ghi: not a number ({g.iloc[i]!r})")
    out = ~miss & (~np.isfinite(v) | (v < GHI_MIN) | (v > GHI_MAX))
    if out.any():
        i = int(np.flatnonzero(out)[0])
        raise BadInputError(src, f"line {line[i]}, column ghi: {g.iloc[i]!r} W m-2 is not a "
                                 f"possible GHI (finite, {GHI_MIN:g} to {GHI_MAX:g})")
    uniq, inv = np.unique(ts.to_numpy().astype(str), return_inverse=True)
    try:
        idx = to_utc(list(uniq), source=f"{src}: column time_utc", timezone="UTC")[inv]
    except BadInputError:
        for i in range(len(df)):
            try:
                to_utc([ts.iloc[i]], source="time_utc", timezone="UTC")
            except BadInputError as exc:
                raise BadInputError(src, f"line {line[i]}, column time_utc: {exc.reason}"
                                    ) from None
        raise
    t = to_ns(idx, source=src)
    d = np.diff(t)
    if (d == 0).any():
        i = int(np.flatnonzero(d == 0)[0])
        raise BadInputError(src, f"lines {line[i]} and {line[i + 1]} have the same time_utc "
                                 f"{ts.iloc[i]}")
    if (d < 0).any():
        i = int(np.flatnonzero(d < 0)[0])
        raise BadInputError(src, f"line {line[i + 1]}: time {ts.iloc[i + 1]} is earlier than "
                                 f"the line before ({ts.iloc[i]}): times must increase")
    keep = ~miss
    if not keep.any():
        raise BadInputError(src, "no row with a GHI value")
    return MeasurementSeries(t[keep], v[keep], src, int(len(df)), int(miss.sum()),
                             [c for c in df.columns if c not in ("time_utc", "ghi")])
