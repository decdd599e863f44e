"""How a ``skycast`` command ends: the root command's error handling and the exit codes.

- :class:`SkycastGroup` is the root command's class. Its ``main`` is the one place where errors
  become exit codes: a usage error (an unknown option, a value that is not one of the choices,
  a malformed date, an unsafe id: :mod:`skycast.flows.cli_options`) prints one line and exits
  2; a data error (:class:`~skycast.errors.SkycastError`: bad input, a bad configuration, an
  unusable archive, an unreadable file) prints one line naming the file and exits 1. Neither
  prints a traceback (``-v`` adds the traceback of data errors, for a bug report). Anything
  else is a bug and keeps its traceback.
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
- :func:`flow_failures` turns a failure of the orchestrator into such a one-line data error.

What else every verb shares lives beside it and is re-exported here, so that
``from skycast.flows.cli_common import ...`` keeps working for every name it ever held:
verbosity (``-v`` / ``-q``), ``--json`` output, consoles and progress bars in
:mod:`skycast.flows.cli_output`; the shared options and the checks of option values in
:mod:`skycast.flows.cli_options`.
"""

from __future__ import annotations

import re
import sys
import traceback
from contextlib import contextmanager
from typing import Any

import typer
from typer.core import TyperGroup

from skycast.errors import SkycastError

# re-exported: the names verbs and users import from here (see the module docstring)
from skycast.flows.cli_options import (
    HORIZON_MAX_S,
    Engine,
    EngineOption,
    JsonOption,
    check_archive_url,
    check_date,
    check_day_range,
    check_horizons,
    check_safe_id,
    check_timezone,
    check_window,
    config_callback,
    config_path,
    parse_floats,
    usage_error,
)
from skycast.flows.cli_output import (
    clean_json,
    emit_json,
    json_text,
    progress,
    quiet,
    set_verbosity,
    stage_progress,
    stderr_console,
    stdout_console,
    verbosity,
)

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
    "stage_progress",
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


# -- orchestrator failures (exit 1) --------------------------------------------------------------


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
