"""Prefect retries only after transient I/O errors (``skycast.tasks.retries``)."""

from __future__ import annotations

import pytest
from prefect.states import Failed

from skycast.errors import BadInputError, ConfigError, SkycastError
from skycast.tasks.ingest import ingest_capture_task, ingest_sensor_file_task
from skycast.tasks.retries import is_transient, transient_io_error
from skycast.tasks.twin import render_block_task


@pytest.mark.parametrize("exc, retry", [
    (ConnectionResetError("peer reset"), True),
    (TimeoutError("read timed out"), True),
    (OSError(5, "I/O error"), True),
    (BadInputError("x.png", "truncated or corrupt"), False),
    (ConfigError("site.yaml: unknown key"), False),
    (SkycastError("changed by another writer"), False),
    (FileNotFoundError("missing.png"), False),
    (PermissionError("read-only file system"), False),
    (ValueError("a bug"), False),
    (KeyError("no slot"), False),
])
def test_only_transient_io_errors_are_retried(exc, retry):
    assert is_transient(exc) is retry
    assert transient_io_error(None, None, Failed(data=exc)) is retry


def test_io_tasks_use_the_condition():
    for t in (ingest_capture_task, ingest_sensor_file_task, render_block_task):
        assert t.retry_condition_fn is transient_io_error and t.retries >= 1
