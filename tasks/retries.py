"""When a Prefect task is retried: only after a transient I/O error, never after bad input.

``retry_condition_fn=transient_io_error`` on the I/O tasks (ingest, twin) retries a dropped
connection, a timeout or an object-store hiccup; a :class:`skycast.errors.SkycastError` (bad
input, a bad config, a conflicting concurrent write), a missing file or any programming error
fails at once, since running it again gives the same answer.
"""

from __future__ import annotations

from typing import Any

from skycast.errors import SkycastError

__all__ = ["is_transient", "transient_io_error"]

_PERMANENT_OS = (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError,
                 FileExistsError)


def is_transient(exc: BaseException | None) -> bool:
    """Whether ``exc`` is an I/O error that may pass when tried again."""
    if exc is None or isinstance(exc, (SkycastError, *_PERMANENT_OS)):
        return False
    if isinstance(exc, TimeoutError | ConnectionError):
        return True
    try:
        import icechunk

        if isinstance(exc, icechunk.IcechunkError) and "conflict" not in str(exc).lower():
            return True
    except ImportError:  # pragma: no cover - icechunk is a dependency
        pass
    return isinstance(exc, OSError)


def _exception(state: Any) -> BaseException | None:
    data = getattr(state, "data", None)
    if isinstance(data, BaseException):
        return data
    try:
        res = state.result(raise_on_failure=False)
    except Exception as exc:  # noqa: BLE001 - the result itself may be the error
        return exc
    return res if isinstance(res, BaseException) else None


def transient_io_error(task: Any, task_run: Any, state: Any) -> bool:
    """Prefect ``retry_condition_fn``: retry only transient I/O errors (:func:`is_transient`)."""
    return is_transient(_exception(state))
