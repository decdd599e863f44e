"""Damaged archives are reported as damaged, never taken for new ones; a test hook for kills.

Zarr reports any failure to read an archive's root metadata as "no group here", also when the
icechunk snapshot it would come from is missing or corrupt. :func:`check_readable` tells the two
apart: a repository with its first commit only (``Repository initialized``) is new; one with
later commits whose root cannot be read is damaged, and the error names the snapshot file. Every
:class:`~skycast.storage.archive.Archive` (so ``skycast info`` and every writer) calls it before
it would create the root group.

:func:`fault_alarm` is the kill-in-commit hook of the crash tests (``tests/flows/
test_verb_faults.py``): with ``SKYCAST_FAULT_COMMIT_ALARM=N:SECONDS`` set, the process's N-th
commit arms a real-time timer whose SIGALRM (default action: terminate) ends the process that
many seconds later, inside icechunk's commit or just after it. Unset, it does nothing.
"""

from __future__ import annotations

import os
from typing import Any

from skycast.errors import BadInputError

__all__ = ["check_readable", "fault_alarm", "describe_storage_error", "note_url"]

_COMMITS = {"n": 0}
_LAST = {"url": None}


def note_url(url: str) -> None:
    """The archive this process opened last (named by :func:`describe_storage_error`)."""
    _LAST["url"] = url


def describe_storage_error(exc: Exception) -> str:
    """One line for an error icechunk raised while reading stored data: the file that cannot be
    read (``<archive>/chunks/<id>``), the Zarr key it holds and icechunk's last cause."""
    import re

    text = str(exc)
    chunk = re.search(r'key="(chunks/[^"]+|manifests/[^"]+|snapshots/[^"]+)"', text) or \
        re.search(r"chunk_id=(\w+)", text)
    key = re.search(r'with key="([^"]+)"', text)
    causes = [ln.strip(" |`->") for ln in text.splitlines() if "->" in ln]
    cause = causes[-1] if causes else _first_line(exc)
    where = ""
    if chunk:
        f = chunk.group(1) if "/" in chunk.group(1) else f"chunks/{chunk.group(1)}"
        where = f"{(_LAST['url'] or 'archive').rstrip('/')}/{f}: "
    what = f" (array chunk {key.group(1)})" if key else ""
    return (f"{where}damaged archive: a stored file cannot be read{what}: {cause}; nothing "
            "was written")


def _snapshot_file(url: str, snap: str) -> str:
    from skycast.storage.repository import _local_path, _scheme, location

    if _scheme(url) == "file":
        return str(_local_path(url) / "snapshots" / snap)
    return f"{location(url).rstrip('/')}/snapshots/{snap}"


def check_readable(url: str, repo: Any, branch: str | None = None) -> None:
    """Raise :class:`~skycast.errors.BadInputError` naming the file when ``repo`` has commits
    on ``branch`` (default ``main``) but its root group cannot be read; return when it is a
    new, empty repository."""
    import icechunk

    from skycast.storage.repository import BRANCH, location

    branch = branch or BRANCH
    try:
        tip = repo.lookup_branch(branch)
    except icechunk.IcechunkError as exc:
        raise BadInputError(f"{location(url)}/refs/branch.{branch}", "damaged archive: cannot "
                            f"read the branch reference ({str(exc).splitlines()[0]})") from None
    try:
        n = sum(1 for _ in repo.ancestry(branch=branch))
    except icechunk.IcechunkError as exc:
        raise BadInputError(_snapshot_file(url, tip), "damaged archive: cannot read its latest "
                            f"snapshot ({_first_line(exc)}); nothing was written") from None
    if n > 1:
        raise BadInputError(_snapshot_file(url, tip), f"damaged archive: {n - 1} commit(s) but "
                            "the root group of the latest snapshot cannot be read; nothing "
                            "was written")


def _first_line(exc: Exception) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[0].removeprefix("x ") if lines else type(exc).__name__


def fault_alarm() -> None:
    """Arm the kill-in-commit timer of the crash tests (module docstring); else nothing."""
    spec = os.environ.get("SKYCAST_FAULT_COMMIT_ALARM")
    if not spec:
        return
    _COMMITS["n"] += 1
    k, _, delay = spec.partition(":")
    if _COMMITS["n"] != int(k):
        return
    import signal

    try:
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
    except ValueError:  # not the main thread: the disposition is the default anyway
        pass
    signal.setitimer(signal.ITIMER_REAL, max(float(delay), 1e-6))
