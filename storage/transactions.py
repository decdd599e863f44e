"""How an archive's writes become visible: commits, runs over parallel workers, their forks.

Every write of an :class:`~skycast.storage.archive.Archive` happens in an icechunk session and
becomes visible in one commit (all arrays at once) or not at all (``docs/ARCHIVE.md``,
"Transactions"). This module holds what makes that hold across writers:

- :func:`locked_commit` commits a session, rebasing over commits made meanwhile that touch other
  chunks, under :func:`_local_commit_lock` (an ``flock`` per local repository: icechunk's local
  storage has no atomic conditional write; object stores have conditional writes); a conflict is
  one :class:`~skycast.errors.SkycastError` line ("nothing was stored, run again").
- :class:`ArchiveRun` (made by :meth:`Archive.begin <skycast.storage.archive.Archive.begin>`)
  is one transaction over many writes and workers; :class:`ArchiveFork` is a worker's picklable
  share of it.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

import icechunk

from skycast.errors import SkycastError
from skycast.storage.repository import _local_path, _scheme

if TYPE_CHECKING:
    from skycast.storage.archive import Archive

__all__ = ["ArchiveFork", "ArchiveRun", "locked_commit"]

class ArchiveFork:
    """A picklable share of an open :class:`ArchiveRun` for one parallel worker.

    A worker opens ``Archive(url, "a", fork=fork)``, writes, and hands the fork back (a task's
    return value); the run merges every fork and commits once. A fork holds no data itself, only
    the icechunk session's record of the chunks it wrote.
    """

    def __init__(self, url: str, storage_options: dict, session: icechunk.ForkSession):
        self.url = url
        self.storage_options = storage_options
        self.session = session

    def __repr__(self) -> str:
        return f"ArchiveFork({self.url!r})"


class ArchiveRun:
    """One transaction over many writes and workers: nothing is visible until :meth:`commit`.

    Made by :meth:`Archive.begin <skycast.storage.archive.Archive.begin>`. ``run.archive`` is
    an :class:`~skycast.storage.archive.Archive` that writes into the run (the plan: new slots, templates, quarantine records); :meth:`fork` hands workers their
    share; :meth:`merge` takes their shares back; :meth:`commit` makes everything visible at
    once; dropping the run (or :meth:`abort`) leaves the archive as it was.
    """

    def __init__(self, archive: Archive, message: str):
        archive._writable()
        self.url = archive.url
        self.storage_options = archive.storage_options
        self.message = message
        self._repo = archive.repo
        self._base = self._repo.writable_session(archive.branch)
        # icechunk sessions of in-memory repositories cannot be copied (a copy would point at a
        # new, empty store): there, one process writes and every fork is the run itself
        self._in_memory = self.url.startswith("memory://")
        self._head = self._base if self._in_memory else self._base.fork()
        self._archive_type = type(archive)  # its _commit_session commits (tests patch it)
        self.archive = self._archive_type._bound(archive, self._head)
        self.snapshot_id: str | None = None

    def fork(self) -> ArchiveFork:
        """A copy of the run's current state for one worker (pickled to Dask workers)."""
        if self._in_memory:
            return ArchiveFork(self.url, self.storage_options, self._head)
        return ArchiveFork(self.url, self.storage_options, pickle.loads(pickle.dumps(self._head)))

    def merge(self, forks: list[ArchiveFork | None]) -> None:
        """Take the workers' writes into the run (forks of failed workers are left out)."""
        sessions = [f.session for f in forks if f is not None and f.session is not self._head]
        if sessions:
            self._head.merge(*sessions)

    def commit(self, message: str | None = None) -> str | None:
        """Commit everything written into the run; returns the snapshot id (None if nothing)."""
        if not self._in_memory:
            self._base.merge(self._head)
        if not self._base.has_uncommitted_changes:
            return None
        self.snapshot_id = locked_commit(self._base, message or self.message, self.url,
                                         self._archive_type._commit_session)
        return self.snapshot_id

    def abort(self) -> None:
        """Drop the run: nothing it wrote becomes visible."""
        self._head = None
        self._base = None


@contextmanager
def _local_commit_lock(url: str) -> Iterator[None]:
    """Serialise commits of processes on one host into a local archive (an ``flock``; one for
    the repository, whichever branch a commit goes to).

    icechunk's local storage has no atomic conditional write, so two commits at the same moment
    could both move the branch; holding this lock while committing makes the rebase-then-write
    of each commit atomic against the others (object stores have conditional writes).
    """
    if _scheme(url) != "file":
        yield
        return
    import fcntl

    path = _local_path(url)
    if not path.is_dir():
        yield
        return
    with open(path / ".skycast-commit.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def locked_commit(session: icechunk.Session, message: str, url: str,
                  commit: Callable[[icechunk.Session, str], str]) -> str:
    """Commit a session with ``commit`` (:meth:`Archive._commit_session
    <skycast.storage.archive.Archive._commit_session>`: rebasing over commits made meanwhile
    that touch other chunks) under the local commit lock of the archive at ``url``."""
    try:
        with _local_commit_lock(url):
            return commit(session, message)
    except (icechunk.ConflictError, icechunk.RebaseFailedError) as exc:
        raise SkycastError(f"{url}: the archive was changed by another writer in a conflicting "
                           f"way while this one ran ({str(exc).splitlines()[0]}); nothing was "
                           "stored, run again") from None

