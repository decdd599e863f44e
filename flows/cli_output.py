"""How every ``skycast`` verb speaks: log verbosity, JSON on stdout, consoles and progress bars.

- ``-v`` / ``-q`` (root options, before the verb) set the log level (:func:`set_verbosity`):
  default warnings, ``-v`` info, ``-vv`` debug, ``-q`` errors only and no progress bars.
- ``--json`` (per verb): stdout holds exactly one JSON object (:func:`emit_json`; NaN and
  infinities as null, :func:`~skycast.jsonable.clean_json`); progress bars, logs and errors
  go to stderr (:func:`stderr_console`, :func:`progress`).
- Human-readable results go to :func:`stdout_console`.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from contextlib import contextmanager
from typing import Any

from skycast.jsonable import clean_json  # re-exported: the one rule of every JSON answer

__all__ = [
    "set_verbosity",
    "verbosity",
    "quiet",
    "json_text",
    "emit_json",
    "clean_json",
    "stdout_console",
    "stderr_console",
    "progress",
    "stage_progress",
]

_STATE = {"verbosity": 0}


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

