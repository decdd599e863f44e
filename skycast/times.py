"""One rule for times: every timestamp is timezone-aware UTC (CONVENTIONS.md, "Time").

:func:`to_utc` is the only place where times are turned into UTC. Naive times are refused unless
the caller names the time zone they were read in (a camera clock's ``camera_timezone``, a sensor
file's documented zone); local times that do not exist or are ambiguous in that zone (a
daylight-saving change) are bad input. Everything else in skycast converts through it:

- :func:`to_utc` -> tz-aware UTC ``DatetimeIndex`` (what science functions take),
- :func:`to_ns` / :func:`from_ns` -> int64 nanoseconds since 1970 UTC and back (storage),
- :func:`to_datetime64` -> naive ``datetime64[ns]`` *that means UTC* (xarray coordinates, whose
  ``attrs["timezone"] = "UTC"`` says so),
- :func:`to_naive_utc` / :func:`to_naive_utc_timestamp` -> the same as a naive pandas index or
  timestamp (the archive's windows and time lookups).

No other module calls pandas ``tz_localize`` / ``tz_convert`` (tests/test_one_utc_helper.py).
"""

from __future__ import annotations

import datetime as _dt
from typing import Any

import numpy as np
import pandas as pd

from skycast.errors import BadInputError

__all__ = ["to_utc", "to_utc_timestamp", "to_naive_utc", "to_naive_utc_timestamp", "to_ns",
           "from_ns", "to_datetime64", "resolve_timezone", "iso_z", "first_unordered"]


def resolve_timezone(name: str) -> _dt.tzinfo:
    """A ``tzinfo`` for an IANA name (``Asia/Singapore``) or a fixed offset (``UTC+08:00``).

    Raises
    ------
    ValueError
        If the name is neither (the caller names the field or file).
    """
    import re
    from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"unknown time zone {name!r}")
    if name.upper() in ("UTC", "Z", "GMT"):
        return _dt.UTC
    m = re.fullmatch(r"UTC([+-])(\d{1,2})(?::?(\d{2}))?", name.strip())
    if m:
        hours, minutes = int(m.group(2)), int(m.group(3) or 0)
        if hours > 14 or minutes >= 60:
            raise ValueError(f"unknown time zone {name!r} (offsets run from UTC-14 to UTC+14)")
        sign = 1 if m.group(1) == "+" else -1
        return _dt.timezone(sign * _dt.timedelta(hours=hours, minutes=minutes), name)
    try:
        return ZoneInfo(name)
    except (ZoneInfoNotFoundError, ValueError, OSError):
        raise ValueError(f"unknown time zone {name!r}") from None


def to_utc(times: Any, *, source: str = "times", timezone: str | None = None) -> pd.DatetimeIndex:
    """A tz-aware UTC ``DatetimeIndex`` from datetimes, strings, datetime64 or a pandas index.

    Parameters
    ----------
    times : scalar or array_like
        Tz-aware values are converted to UTC. Strings with an offset (``...Z``, ``+08:00``) are
        tz-aware.
    source : str
        The file, field or option the times came from, named in errors.
    timezone : str, optional
        The zone naive times are in (IANA name or ``UTC+08:00``). Without it naive times are
        refused. Pass ``"UTC"`` only where the source documents UTC (ARM netCDF, stored archive
        coordinates).

    Raises
    ------
    BadInputError
        Naive times without ``timezone``; unparseable values; local times that do not exist or
        are ambiguous in ``timezone``; an unknown zone name.
    """
    try:
        if isinstance(times, pd.DatetimeIndex):
            idx = times
        else:
            arr = times if np.ndim(times) else [times]
            idx = _parse_strings(arr, source) if _is_strings(arr) else pd.DatetimeIndex(
                pd.to_datetime(arr))
    except BadInputError:
        raise
    except (ValueError, TypeError, OverflowError) as exc:
        raise BadInputError(source, f"unparseable time {_first_bad(times) or _short(exc)}"
                            ) from None
    if idx.tz is not None:
        return idx.tz_convert("UTC").as_unit("ns")
    if len(idx) == 0:  # no times: nothing to be naive about
        return pd.DatetimeIndex([], tz="UTC").as_unit("ns")
    if timezone is None:
        raise BadInputError(source, "times must be timezone-aware UTC (got naive times and no "
                                    "time zone)")
    try:
        tz = resolve_timezone(timezone)
    except ValueError as exc:
        raise BadInputError(source, str(exc)) from None
    if tz is _dt.UTC:
        return idx.tz_localize("UTC").as_unit("ns")
    try:
        return idx.tz_localize(tz, ambiguous="raise", nonexistent="raise").tz_convert(
            "UTC").as_unit("ns")
    except (pd.errors.OutOfBoundsDatetime, ValueError):
        pass
    for t in idx:  # name the first local time that fails, and why
        try:
            pd.DatetimeIndex([t]).tz_localize(tz, ambiguous="raise", nonexistent="raise")
        except Exception as exc:
            kind = "does not exist" if "nonexistent" in str(exc).lower() else "is ambiguous"
            raise BadInputError(source, f"local time {t} {kind} in time zone {timezone} "
                                        "(daylight-saving change)") from None
    raise BadInputError(source, f"times cannot be placed in time zone {timezone}")


def to_utc_timestamp(time: Any, *, source: str = "time", timezone: str | None = None
                     ) -> pd.Timestamp:
    """One tz-aware UTC ``Timestamp`` (same rule as :func:`to_utc`)."""
    return to_utc(time, source=source, timezone=timezone)[0]


def to_naive_utc(times: Any, *, source: str = "times", timezone: str | None = None
                 ) -> pd.DatetimeIndex:
    """A naive ``DatetimeIndex`` *that means UTC* (the archive's coordinates and windows); same
    rule as :func:`to_utc`."""
    return to_utc(times, source=source, timezone=timezone).tz_localize(None)


def to_naive_utc_timestamp(time: Any, *, source: str = "time", timezone: str | None = None
                           ) -> pd.Timestamp:
    """One naive ``Timestamp`` that means UTC (same rule as :func:`to_utc`)."""
    return to_naive_utc(time, source=source, timezone=timezone)[0]


def iso_z(time: Any, *, source: str = "time", timezone: str | None = None) -> str:
    """ISO 8601 UTC text to the second with a ``Z`` (``2014-05-12T17:30:00Z``); same rule as
    :func:`to_utc` (int64 is nanoseconds since 1970, UTC)."""
    if isinstance(time, int | np.integer):
        return pd.Timestamp(int(time), tz="UTC").strftime("%Y-%m-%dT%H:%M:%SZ")
    return to_utc_timestamp(time, source=source, timezone=timezone).strftime(
        "%Y-%m-%dT%H:%M:%SZ")


def to_ns(times: Any, *, source: str = "times", timezone: str | None = None) -> np.ndarray:
    """UTC nanoseconds since 1970 (int64, shape (n,)); same rule as :func:`to_utc`."""
    idx = to_utc(times, source=source, timezone=timezone)
    return idx.tz_localize(None).as_unit("ns").asi8.astype("int64")


def from_ns(ns: Any) -> np.ndarray:
    """Naive ``datetime64[ns]`` meaning UTC, from int64 nanoseconds since 1970."""
    return np.asarray(ns, dtype="int64").astype("datetime64[ns]")


def to_datetime64(times: Any, *, source: str = "times", timezone: str | None = None
                  ) -> np.ndarray:
    """Naive ``datetime64[ns]`` meaning UTC (for xarray coordinates with timezone "UTC")."""
    return from_ns(to_ns(times, source=source, timezone=timezone))


_OFFSET = None


def _parse_strings(arr: Any, source: str) -> pd.DatetimeIndex:
    """ISO-like strings: all with an offset (``Z``, ``+08:00``) or all without."""
    import re

    global _OFFSET
    if _OFFSET is None:
        _OFFSET = re.compile(r"\d{2}:\d{2}(:\d{2}(\.\d+)?)?\s*(Z|UTC|[+-]\d{2}(:?\d{2})?)$",
                             re.IGNORECASE)
    flat = [str(v).strip() for v in np.asarray(arr, dtype=object).ravel()]
    has = [bool(_OFFSET.search(v)) for v in flat]
    if all(has):
        return pd.DatetimeIndex(pd.to_datetime(flat, utc=True, format="ISO8601"))
    if any(has):
        i = has.index(False)
        raise BadInputError(source, f"times mix values with and without a UTC offset "
                                    f"({flat[has.index(True)]!r} and {flat[i]!r})")
    return pd.DatetimeIndex(pd.to_datetime(flat, format="mixed"))


def _is_strings(arr: Any) -> bool:
    a = np.asarray(arr, dtype=object)
    return a.size > 0 and all(isinstance(v, str) for v in a.ravel())


def _first_bad(times: Any) -> str | None:
    arr = np.asarray(times, dtype=object).ravel() if np.ndim(times) else [times]
    for v in arr:
        try:
            pd.Timestamp(v)
        except (ValueError, TypeError, OverflowError):
            return repr(v)
    return None


def _short(exc: BaseException) -> str:
    return str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__


def first_unordered(values: Any) -> tuple[int, str] | None:
    """Where a series that must increase strictly (times, horizons) first does not:
    ``(i, "duplicate" | "decreasing")`` with ``values[i]`` not above ``values[i - 1]``; None
    when it increases throughout. datetime64 and timedelta64 compare as int64 nanoseconds."""
    v = np.asarray(values)
    if v.dtype.kind == "M":
        v = v.astype("datetime64[ns]").astype("int64")
    elif v.dtype.kind == "m":
        v = v.astype("timedelta64[ns]").astype("int64")
    bad = np.flatnonzero(np.diff(v) <= 0)
    if not bad.size:
        return None
    i = int(bad[0]) + 1
    return i, "duplicate" if v[i] == v[i - 1] else "decreasing"
