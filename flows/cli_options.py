"""The options every ``skycast`` verb shares and the checks of option values (usage errors).

- :data:`EngineOption` (``--engine local|prefect``) and :data:`JsonOption` (``--json``), the
  options most verbs take.
- The checks: each returns the value (or its parsed form) or raises :func:`usage_error`, a
  ``typer.BadParameter`` naming the option, which the root command
  (:class:`~skycast.flows.cli_common.SkycastGroup`) prints as one line and exit code **2**
  (README, "Exit codes"): safe ids, dates, day ranges, time zones, archive URLs whose fsspec
  protocol is installed, config ids or paths, comma-separated numbers, windows in order and
  forecast horizons in range.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Annotated

import typer

__all__ = [
    "Engine",
    "EngineOption",
    "JsonOption",
    "usage_error",
    "check_safe_id",
    "check_date",
    "check_timezone",
    "check_archive_url",
    "config_path",
    "config_callback",
    "parse_floats",
    "check_window",
    "check_day_range",
    "check_horizons",
    "HORIZON_MAX_S",
]


class Engine(StrEnum):
    """Where a verb runs: ``local`` (this process) or ``prefect`` (a Prefect flow, parallel
    work on Dask)."""

    local = "local"
    prefect = "prefect"


EngineOption = Annotated[Engine, typer.Option(
    "--engine", case_sensitive=False,
    help="local: this process; prefect: a Prefect flow with its parallel work on Dask")]
JsonOption = Annotated[bool, typer.Option(
    "--json", help="Print only one JSON object on stdout (NaN and infinities as null)")]


# -- option checks (usage errors, exit 2) --------------------------------------------------------


def usage_error(option: str, message: str) -> typer.BadParameter:
    """A usage error naming ``option`` (raise it: exit 2, one line)."""
    return typer.BadParameter(message, param_hint=f"'{option}'")


def check_safe_id(value: str | None, option: str) -> str | None:
    """``value`` if it is a safe id (:func:`skycast.config.check_id`), else a usage error."""
    from skycast.config import check_id

    if value is None:
        return None
    try:
        return check_id(value, "value")
    except ValueError as exc:
        raise usage_error(option, str(exc)) from None


def check_date(value: str | None, option: str) -> str | None:
    """A calendar date ``YYYY-MM-DD`` (returned unchanged), else a usage error."""
    import datetime as dt

    if value is None:
        return None
    try:
        dt.date.fromisoformat(value.strip())
    except ValueError:
        raise usage_error(option, f"{value!r} is not a date YYYY-MM-DD (e.g. 2015-10-29)"
                          ) from None
    return value.strip()


def check_timezone(value: str | None, option: str) -> str | None:
    """An IANA zone name or ``UTC+08:00`` (returned unchanged), else a usage error."""
    from skycast.times import resolve_timezone

    if value is None:
        return None
    try:
        resolve_timezone(value)
    except ValueError as exc:
        raise usage_error(option, f"{exc} (use an IANA name such as Europe/Berlin, or "
                          "UTC+08:00)") from None
    return value


def check_archive_url(value: str | None, option: str = "--archive") -> str | None:
    """An archive path or URL whose fsspec protocol is installed, else a usage error naming
    the extra to install (``s3://`` -> ``pip install 'skycast[s3]'``)."""
    from skycast.errors import ConfigError
    from skycast.storage.protocols import check_protocol

    if value is None:
        return None
    try:
        check_protocol(value)
    except ConfigError as exc:
        raise usage_error(option, str(exc)) from None
    return value


def config_path(value: str | None, folder: str, option: str) -> str | None:
    """The file a config option names: an existing path, else the id of a shipped config in
    ``skycast.configs/<folder>`` (:func:`skycast.storage.configs.resolve_config`); else a usage
    error (exit 2) listing the shipped ids."""
    from skycast.errors import ConfigError
    from skycast.storage.configs import resolve_config

    if value is None:
        return None
    try:
        return resolve_config(str(value), folder)
    except ConfigError as exc:
        raise usage_error(option, str(exc)) from None


def config_callback(folder: str, option: str):
    """A typer ``callback=`` resolving a config option with :func:`config_path` (a path is
    returned as a :class:`~pathlib.Path`, a URL as it is)."""
    from pathlib import Path

    def _cb(value):
        out = config_path(value, folder, option)
        if out is None or "://" in out:
            return out
        return Path(out)

    return _cb


def parse_floats(value: str, option: str, *, minimum: float | None = None) -> list[float]:
    """Comma-separated numbers (``0.75,5.2,10``), else a usage error naming the bad item."""
    out = []
    for item in value.split(","):
        if not item.strip():
            continue
        try:
            v = float(item)
        except ValueError:
            raise usage_error(option, f"{item.strip()!r} in {value!r} is not a number (give "
                              "comma-separated numbers such as 0.75,5.2,10)") from None
        if not math.isfinite(v) or (minimum is not None and v < minimum):
            raise usage_error(option, f"{item.strip()!r} must be a finite number"
                              + (f" >= {minimum:g}" if minimum is not None else ""))
        out.append(v)
    if not out:
        raise usage_error(option, "give at least one number")
    return out


def check_window(start: str | None, end: str | None, start_opt: str = "--start",
                 end_opt: str = "--end") -> None:
    """A usage error when ``end`` is before ``start`` (dates or ISO times)."""
    import pandas as pd

    if start is None or end is None:
        return
    try:
        t0, t1 = pd.Timestamp(start), pd.Timestamp(end)
    except ValueError:
        return  # each value's own check names it
    if t1 < t0:
        raise usage_error(end_opt, f"reversed window: {end_opt} {end} is before {start_opt} "
                          f"{start}; give {start_opt} <= {end_opt}")


def check_day_range(value: str | None, option: str) -> tuple[str, str] | None:
    """``START..END`` (or one day ``D``) of dates, in order; else a usage error."""
    if not value:
        return None
    a, sep, b = value.strip().partition("..")
    b = b if sep else a
    check_date(a, option)
    check_date(b, option)
    if b.strip() < a.strip():
        raise usage_error(option, f"reversed range {value!r}: {b.strip()} is before "
                          f"{a.strip()}; give START..END with START <= END")
    return a.strip(), b.strip()


HORIZON_MAX_S = 6 * 3600.0
"""The longest forecast horizon any verb accepts [s] (the seed's forecasts reach 15 min; a
horizon is a shadow's advection time, meaningless beyond hours)."""


def check_horizons(values_s: list[float], option: str = "--horizons", *,
                   unit_s: float = 1.0) -> list[float]:
    """Horizons [s] in 0 <= h <= :data:`HORIZON_MAX_S`, else a usage error naming the value
    in the option's unit (``unit_s`` seconds: 60 for an option in minutes)."""
    unit = {1.0: "s", 60.0: "min"}.get(unit_s, f"x {unit_s:g} s")
    for v in values_s:
        if not (0.0 <= v <= HORIZON_MAX_S):
            raise usage_error(option, f"horizon {v / unit_s:g} {unit} is outside the valid "
                              f"range 0 to {HORIZON_MAX_S / unit_s:g} {unit}")
    return values_s

