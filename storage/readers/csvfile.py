"""Wide CSV sensor tables: one time column, then one column per station.

Timestamps are ISO 8601 (``2020-06-01T12:00:00+02:00``, ``2020-06-01 12:00``). Times with an
offset are converted to UTC; times without one are read in the ``timezone`` option (``--timezone``)
or the network config's ``timezone``, and refused when neither names a zone (one rule for times,
:mod:`skycast.times`). The first line must name the columns: a first line holding a timestamp
is refused ("no header row") instead of taking data for station names.

Row problems (an unparseable timestamp, a non-numeric value) raise, or with ``skip_bad`` drop
the row (timestamp) or set the value to NaN, with a quarantine note each.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from skycast.config import SensorNetworkConfig
from skycast.errors import BadInputError
from skycast.storage.readers.common import build_dataset, var_attrs
from skycast.times import to_datetime64

__all__ = ["read_csv_file"]

_TIMELIKE = re.compile(r"^\s*\d{4}-?\d{2}-?\d{2}([ T_]\d{1,2}(:?\d{2})*)?")


def _header(path: Path, src: str) -> list[str]:
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            first = next(csv.reader(fh), None)
    except UnicodeDecodeError as exc:
        raise BadInputError(src, f"not a UTF-8 text file ({exc.reason} at byte {exc.start})"
                            ) from None
    except (OSError, csv.Error) as exc:
        raise BadInputError(src, f"not a readable CSV file: {exc}") from None
    if not first or not any(c.strip() for c in first):
        raise BadInputError(src, "empty file: expected a header line (time, then one column "
                            "per station) and data rows")
    names = [c.strip() for c in first]
    if _TIMELIKE.match(names[0]) or all(_is_number(c) for c in names):
        raise BadInputError(src, f"no header row: the first line ({','.join(names)[:80]!r}) "
                            "holds data; it must name the columns (time, then one station id "
                            "per column)")
    dup = sorted({c for c in names if names.count(c) > 1})
    if dup:
        raise BadInputError(src, f"duplicate column name(s) {dup} in the header")
    if any(not c for c in names):
        raise BadInputError(src, f"empty column name in the header (column "
                            f"{names.index('') + 1})")
    return names


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _numeric(df: pd.DataFrame, col: str, src: str, *, skip_bad: bool,
             notes: list[dict]) -> np.ndarray:
    """Column ``col`` as float; empty cells and ``NaN`` are NaN, other text is bad input."""
    s = df[col].astype(str).str.strip()
    empty = (s == "") | s.str.lower().isin(["nan", "na", "null"])
    num = pd.to_numeric(s.where(~empty), errors="coerce")
    bad = num.isna() & ~empty
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        msg = (f"non-numeric value {s.iloc[i]!r} in column {col!r}, line "
               f"{int(df.index[i]) + 2} ({int(bad.sum())} values)")
        if not skip_bad:
            raise BadInputError(src, msg)
        notes.append({"source": src, "station": col, "n_values": int(bad.sum()),
                      "reason": msg + "; set to NaN"})
    return num.to_numpy(dtype=float)


def read_csv_file(
    path: Path,
    *,
    time_column: str | None = None,
    timezone: str | None = None,
    variable: str = "ghi",
    units: str | None = None,
    network: SensorNetworkConfig | None = None,
    skip_bad: bool = False,
) -> tuple[xr.Dataset, dict]:
    """Read a wide CSV.

    Parameters
    ----------
    path : Path
    time_column : str, optional
        Name of the time column (default: the first column).
    timezone : str, optional
        Zone of timestamps without an offset (IANA name or ``UTC+08:00``); default the network
        config's ``timezone``. Without either such timestamps are refused.
    variable, units : str
        Without ``network``: every non-time column is a station of ``variable`` (units from
        :data:`~skycast.storage.readers.common.VARIABLES` unless ``units`` is given).
    network : SensorNetworkConfig, optional
        The stations' ``source_column`` (default: the station id) pick the columns and each
        station's ``variable``/``units`` name the variable.
    skip_bad : bool
        Drop rows with unparseable timestamps and mask non-numeric values (quarantine notes)
        instead of raising.

    Returns
    -------
    (xarray.Dataset, dict)
        Dataset (``attrs["quarantine"]`` holds the row notes) and metadata; NaN is bad input
        (CSV has no missing-value code), except in tables of several variables.
    """
    src = str(path)
    names = _header(path, src)
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise BadInputError(src, f"not a readable CSV file: {str(exc).strip()[:160]}") from None
    df.columns = names[: df.shape[1]] + [str(c) for c in df.columns[len(names):]]
    if df.shape[1] < 2:
        raise BadInputError(src, "a sensor CSV needs a time column and at least one station column")
    tcol = time_column or df.columns[0]
    if tcol not in df.columns:
        raise BadInputError(src, f"no time column {tcol!r}; columns: {list(df.columns)}")
    if len(df) == 0:
        raise BadInputError(src, "no records (a header line and no data rows)")
    notes: list[dict] = []
    text = df[tcol].astype(str).str.strip()
    parsed = pd.to_datetime(text, errors="coerce", format="ISO8601", utc=True)
    # pandas also reads words ("today", "now"): an ISO time starts with its year
    bad = (parsed.isna() | ~text.str.match(r"^[0-9]{4}")).to_numpy()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        msg = (f"unparseable timestamp {text.iloc[i]!r} in column {tcol!r}, line {i + 2} "
               f"({int(bad.sum())} rows; ISO 8601 expected, e.g. 2020-06-01T12:00:00+02:00)")
        if not skip_bad or bad.all():
            raise BadInputError(src, msg)
        notes.append({"source": src, "n_values": int(bad.sum()),
                      "reason": f"{msg}; dropped {int(bad.sum())} rows"})
        df, text = df[~bad], text[~bad]
    tz = timezone if timezone is not None else (network.timezone if network else None)
    try:
        times = to_datetime64(text.tolist(), source=src, timezone=tz)
    except BadInputError as exc:
        if tz is None and "naive" in exc.reason:
            raise BadInputError(src, f"timestamps in column {tcol!r} have no UTC offset "
                                f"({text.iloc[0]!r}): name their time zone with --timezone "
                                "(e.g. --timezone UTC) or the network config's timezone"
                                ) from None
        raise
    data: dict[str, np.ndarray] = {}
    attrs: dict[str, dict] = {}
    meta = {"missing_convention": False, "n_source_missing": 0, "time_column": tcol,
            "source_timezone": tz or "offset in the file"}
    if network is not None:
        stations = [s.id for s in network.stations]
        variables = sorted({s.variable for s in network.stations})
        for v in variables:
            arr = np.full((len(df), len(stations)), np.nan)
            for j, s in enumerate(network.stations):
                if s.variable != v:
                    continue
                col = s.source_column or s.id
                if col not in df.columns:
                    raise BadInputError(src, f"column {col!r} of station {s.id} not in the file")
                arr[:, j] = _numeric(df, col, src, skip_bad=skip_bad, notes=notes)
                attrs[v] = var_attrs(v, units=s.units)
            data[v] = arr
        lat = [s.latitude if s.latitude is not None else np.nan for s in network.stations]
        lon = [s.longitude if s.longitude is not None else np.nan for s in network.stations]
        alt = [s.altitude_m if s.altitude_m is not None else np.nan for s in network.stations]
        ds = build_dataset(times, stations, data, source=src, attrs=attrs, latitude=lat,
                           longitude=lon, altitude=alt)
        # a station measures one variable: the NaN of the others are not missing data
        meta["missing_convention"] = len(variables) > 1
    else:
        cols = [c for c in df.columns if c != tcol]
        arr = np.empty((len(df), len(cols)))
        for j, c in enumerate(cols):
            arr[:, j] = _numeric(df, c, src, skip_bad=skip_bad, notes=notes)
        data[variable] = arr
        attrs[variable] = var_attrs(variable, units=units)
        ds = build_dataset(times, cols, data, source=src, attrs=attrs)
    ds.attrs["quarantine"] = notes
    return ds, meta
