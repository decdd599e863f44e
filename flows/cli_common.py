"""What every ``skycast`` verb shares: error handling, verbosity, JSON output, option checks.

- :class:`SkycastGroup` is the root command's class. Its ``main`` is the one place where errors
  become exit codes: a usage error (an unknown option, a value that is not one of the choices,
  a malformed date, an unsafe id) prints one line and exits 2; a data error
  (:class:`~skycast.errors.SkycastError`: bad input, a bad configuration, an unusable archive,
  an unreadable file) prints one line naming the file and exits 1. Neither prints a traceback
  (``-v`` adds the traceback of data errors, for a bug report). Anything else is a bug and
  keeps its traceback.
- Exit codes, one convention for every verb (README, "Exit codes"): **0** the run produced
  everything it was asked for; **2** usage: a bad option value, a reversed window, a path that
  does not exist or is of the wrong kind (:class:`~skycast.errors.UsagePathError`); **1** data:
  bad file contents, configurations, an unusable or damaged archive, a valid window in which
  the archive holds no data for the verb (:func:`skycast.flows.checks.empty_window`); **3**
  partial: the run
  finished but could not produce all it was asked for (a stage, camera or day skipped); its
  result lists each gap under ``partial`` (:func:`exit_partial`). A command that exits 1 or 2
  (or fails with a bug) leaves every archive it wrote as it was before
  (:mod:`skycast.storage.rollback`).
- ``-v`` / ``-q`` (root options, before the verb) set the log level: default warnings, ``-v``
  info, ``-vv`` debug, ``-q`` errors only and no progress bars.
- ``--json`` (per verb): stdout holds exactly one JSON object (NaN and infinities as null);
  progress bars, logs and errors go to stderr.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import sys
import traceback
from contextlib import contextmanager
from enum import StrEnum
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from skycast.errors import SkycastError
from skycast.jsonable import clean_json  # re-exported: the one rule of every JSON answer

try:  # typer >= 0.16 vendors click
    from typer._click import exceptions as _click_exc
except ImportError:  # pragma: no cover - older typer on the real click
    from click import exceptions as _click_exc

__all__ = [
    "SkycastGroup",
    "Engine",
    "EngineOption",
    "JsonOption",
    "set_verbosity",
    "verbosity",
    "quiet",
    "json_text",
    "emit_json",
    "clean_json",
    "progress",
    "flow_failures",
    "stdout_console",
    "stderr_console",
    "check_safe_id",
    "check_date",
    "check_timezone",
    "check_archive_url",
    "parse_floats",
    "usage_error",
    "config_path",
    "config_callback",
    "check_window",
    "check_day_range",
    "check_horizons",
    "HORIZON_MAX_S",
    "gap",
    "exit_partial",
    "EXIT_PARTIAL",
]

EXIT_DATA_ERROR = 1
EXIT_USAGE_ERROR = 2
EXIT_PARTIAL = 3

_STATE = {"verbosity": 0}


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


# -- verbosity -----------------------------------------------------------------------------------


class _StderrHandler(logging.StreamHandler):
    """A log handler writing to whatever ``sys.stderr`` is when a record is emitted, so that a
    command run in-process after another (tests, embedding) never logs to a closed stream."""

    @property
    def stream(self):  # noqa: D102 - logging.StreamHandler's attribute
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:  # set by StreamHandler.__init__; the property wins
        pass


def set_verbosity(level: int) -> None:
    """-1 quiet (errors only, no progress bars), 0 warnings, 1 info, 2 debug; logs on stderr."""
    _STATE["verbosity"] = level
    py_level = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}.get(
        level, logging.DEBUG if level > 1 else logging.ERROR)
    root = logging.getLogger()
    if not root.handlers:  # as logging.basicConfig, but on the stderr of each record's time
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        root.addHandler(handler)
    logging.getLogger().setLevel(py_level)
    logging.getLogger("skycast").setLevel(py_level)
    name = logging.getLevelName(py_level)
    if level != 0:  # an explicit -v/-q wins over the defaults of flows.runtime
        os.environ["PREFECT_LOGGING_LEVEL"] = name
    # Prefect logs a failed run's traceback at ERROR; the command prints the one-line error
    # itself, so the run loggers only speak with -v.
    run_level = name if level >= 1 else "CRITICAL"
    for key in ("PREFECT_LOGGING_LOGGERS_PREFECT_FLOW_RUNS_LEVEL",
                "PREFECT_LOGGING_LOGGERS_PREFECT_TASK_RUNS_LEVEL"):
        if level != 0 or key not in os.environ:
            os.environ[key] = run_level


def verbosity() -> int:
    """The level :func:`set_verbosity` set (0 when the root callback did not run)."""
    return int(_STATE["verbosity"])


def quiet() -> bool:
    return verbosity() < 0


# -- output --------------------------------------------------------------------------------------


def json_text(obj: Any) -> str:
    """One line of strict JSON (``allow_nan=False``: NaN and infinities became null)."""
    return json.dumps(clean_json(obj), allow_nan=False)


def emit_json(obj: Any) -> None:
    """Write ``obj`` as the only line of stdout."""
    sys.stdout.write(json_text(obj) + "\n")
    sys.stdout.flush()


def stdout_console():
    """A rich console on stdout for human-readable results: the terminal's width, else
    ``$COLUMNS``, else 80 columns (tables wrap their cells to fit)."""
    import os

    from rich.console import Console

    probe = Console()
    return Console(width=None if probe.is_terminal or os.environ.get("COLUMNS") else 80)


def stderr_console():
    """A rich console on stderr for progress, notes and warnings."""
    from rich.console import Console

    return Console(stderr=True, soft_wrap=True)


def progress():
    """A rich progress bar on stderr, disabled by ``-q``."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                    console=stderr_console(), transient=False, disable=quiet())


@contextmanager
def stage_progress():
    """A :func:`progress` bar with one row per named stage; yields ``on_progress(stage, done,
    total)``, the callback of the folder verbs' long work."""
    with progress() as bar:
        jobs: dict[str, int] = {}

        def on_progress(stage: str, done: int, total: int) -> None:
            if stage not in jobs:
                jobs[stage] = bar.add_task(stage, total=total)
            bar.update(jobs[stage], completed=done, total=total)

        yield on_progress


@contextmanager
def flow_failures(what: str, hint: str):
    """Turn a failure of the orchestrator (Prefect's server not starting, a Dask worker killed)
    into a one-line :class:`~skycast.errors.SkycastError`; skycast's own errors pass through."""
    try:
        yield
    except (SkycastError, _click_exc.ClickException, typer.Exit, typer.Abort,
            KeyboardInterrupt):
        raise
    except Exception as exc:  # noqa: BLE001 - distributed.KilledWorker, prefect RuntimeError, ...
        if verbosity() >= 1:
            traceback.print_exc(file=sys.stderr)
        raise SkycastError(f"{what} failed ({type(exc).__name__}: {_one_line(exc)}); {hint}"
                           ) from None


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


# -- partial runs (exit 3) -----------------------------------------------------------------------


def gap(stage: str, reason: str, **where: Any) -> dict[str, Any]:
    """One thing a run could not produce: the stage, where (site, day, instrument, ...), why."""
    return {"stage": stage, **{k: v for k, v in where.items() if v is not None},
            "reason": reason}


def exit_partial(gaps: list[dict]) -> None:
    """After the result is printed: name the gaps on stderr and exit 3 when there are any."""
    if not gaps:
        return
    first = gaps[0]
    where = " ".join(str(v) for k, v in first.items() if k not in ("stage", "reason"))
    sys.stderr.write(f"partial: {len(gaps)} part(s) of the run not produced; first: "
                     f"{first['stage']} {where}: {_one_line(first['reason'])}\n")
    sys.stderr.flush()
    raise typer.Exit(EXIT_PARTIAL)


# -- the root command class ----------------------------------------------------------------------


def _one_line(text: str) -> str:
    text = re.sub(r"\s*\n\s*", " ", str(text)).strip()
    return text.replace("Value error, ", "")


def _echo_error(message: str) -> None:
    sys.stderr.write(f"error: {_one_line(message)}\n")
    sys.stderr.flush()


def _flags_as_flags() -> None:
    """Help shows flags (``--json``, ``--overwrite``, ``-v``) without a ``<bool>`` / ``<int>``
    value type: they take no value."""
    from typer.core import TyperOption

    if getattr(TyperOption, "_skycast_flags", False):
        return
    orig = TyperOption.display_type_rich

    def display_type_rich(self, ctx):
        if getattr(self, "is_flag", False) or getattr(self, "count", False):
            return None
        return orig(self, ctx)

    TyperOption.display_type_rich = display_type_rich
    TyperOption._skycast_flags = True


_flags_as_flags()

_BOOL_WORDS = ("true", "false", "yes", "no", "on", "off", "1", "0")


def _flag_value_hint(args) -> str:
    """For ``--json true``: the flag named, and how to give it (flags take no value)."""
    args = list(sys.argv[1:] if args is None else args)
    for prev, tok in zip(args, args[1:], strict=False):
        if tok.lower() in _BOOL_WORDS and prev.startswith("--"):
            return (f"; {prev} is a flag and takes no value: give '{prev}' alone to switch it "
                    "on, leave it out for off")
    return ""


class SkycastGroup(TyperGroup):
    """The ``skycast`` root command: turns user errors into one line and an exit code."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):  # noqa: D102 - see the class docstring
        from skycast.errors import UsagePathError
        from skycast.storage import rollback

        rollback.begin()
        code = EXIT_DATA_ERROR
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, **extra)
            code = rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
        except UsagePathError as exc:
            if verbosity() >= 1:
                traceback.print_exc(file=sys.stderr)
            _echo_error(str(exc))
            code = EXIT_USAGE_ERROR
        except _click_exc.UsageError as exc:
            if type(exc).__name__ == "NoArgsIsHelpError":  # `skycast` alone: the help text
                exc.show()
                code = EXIT_USAGE_ERROR
                if standalone_mode:
                    sys.exit(code)
                return code
            where = exc.ctx.command_path if exc.ctx is not None else "skycast"
            hint = _flag_value_hint(args) if "extra argument" in exc.format_message() else ""
            _echo_error(f"{where}: {exc.format_message()}{hint} (see '{where} --help')")
            code = EXIT_USAGE_ERROR
        except _click_exc.ClickException as exc:
            _echo_error(exc.format_message())
            code = exc.exit_code
        except typer.Abort:
            _echo_error("aborted")
            code = EXIT_DATA_ERROR
        except SkycastError as exc:
            if verbosity() >= 1:
                traceback.print_exc(file=sys.stderr)
            _echo_error(str(exc))
            code = EXIT_DATA_ERROR
        except OSError as exc:  # a file the command could not read or write
            if verbosity() >= 1:
                traceback.print_exc(file=sys.stderr)
            name = exc.filename if exc.filename is not None else ""
            _echo_error(f"{name}: {exc.strerror or exc}" if name else str(exc))
            code = EXIT_DATA_ERROR
        except Exception as exc:
            ic = sys.modules.get("icechunk")
            if ic is None or not isinstance(exc, ic.IcechunkError):
                raise  # a bug: its traceback
            from skycast.storage.damage import describe_storage_error

            if verbosity() >= 1:
                traceback.print_exc(file=sys.stderr)
            _echo_error(describe_storage_error(exc))
            code = EXIT_DATA_ERROR
        finally:
            if code not in (0, EXIT_PARTIAL):  # a failed command (or a bug) undoes its commits
                for line in rollback.rollback():
                    sys.stderr.write(f"warning: {line}\n")
            rollback.end()
        if standalone_mode:
            sys.exit(code)
        return code
