"""Chunk files written into a local archive: flushed to disk and released from the page cache.

A local archive stores each chunk as a file under ``<archive>/chunks/`` (icechunk's local
storage). An image ingest writes about 12 MB of such files per image, which the kernel keeps in
its page cache, dirty, until its write-back runs and then clean for as long as memory is free.
Each new file therefore takes fresh pages from the kernel. On the project's 2-core virtual
machine, where free guest memory is handed back to the host, those pages cost 66-106 ms of system
time per 12 MB file (``bench/ingest.py``, BENCHMARKS.md), more than the rest of the image's
processing and compression together; a file that is flushed (``fdatasync``) and dropped from the
page cache (``posix_fadvise(POSIX_FADV_DONTNEED)``) right after it is written costs about 4 ms,
because the next file reuses the pages just released.

:class:`ChunkFileReleaser` watches ``chunks/`` with Linux ``inotify`` (no directory listing, so
the cost does not grow with the archive) and, on :meth:`~ChunkFileReleaser.release`, flushes and
releases every chunk file that appeared since the last call. Flushing also makes the chunks of a
run durable on disk before its commit refers to them (icechunk's local storage does not sync
files itself). Nothing is read or changed: a file that disappeared meanwhile is skipped, and
any error of the release is ignored (a write never fails because of it). Elsewhere than on Linux,
and for archives that are not local folders, it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import struct
import sys
import threading
from pathlib import Path

__all__ = ["ChunkFileReleaser", "releaser_for"]

_IN_CLOSE_WRITE = 0x00000008
_IN_MOVED_TO = 0x00000080
_IN_Q_OVERFLOW = 0x00004000
_IN_NONBLOCK = 0o4000
_IN_CLOEXEC = 0o2000000
_EVENT = struct.Struct("iIII")  # wd, mask, cookie, len (struct inotify_event)


def _libc():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.inotify_init1.argtypes = [ctypes.c_int]
        libc.inotify_add_watch.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_uint32]
        return libc
    except (OSError, AttributeError):
        return None


class ChunkFileReleaser:
    """Flush and release from the page cache the chunk files that appear in a local archive.

    Parameters
    ----------
    archive_path : path-like
        The archive's folder (holding ``chunks/``).
    """

    def __init__(self, archive_path: str | os.PathLike):
        self.chunks = Path(archive_path) / "chunks"
        self._lock = threading.Lock()
        self._fd: int | None = None
        self._ino = -1
        self._released = 0
        self._enabled = sys.platform.startswith("linux") and hasattr(os, "posix_fadvise")
        self._libc = _libc() if self._enabled else None
        self._enabled = self._libc is not None

    @property
    def released(self) -> int:
        """Number of chunk files flushed and released so far."""
        return self._released

    def _watch(self) -> bool:
        if self._fd is not None:
            try:  # the same folder? (an archive replaced with mode "w" has a new chunks/)
                same = os.stat(self.chunks).st_ino == self._ino
            except OSError:
                same = False
            if same:
                return True
            self.close()
        if not self._enabled:
            return False
        if not self.chunks.is_dir():
            if not (self.chunks.parent / "refs").is_dir():
                return False  # not (yet) a repository: try again later
            # icechunk makes chunks/ with its first chunk file; made here, the watch sees that one
            self.chunks.mkdir(exist_ok=True)
        fd = self._libc.inotify_init1(_IN_NONBLOCK | _IN_CLOEXEC)
        if fd < 0:
            self._enabled = False
            return False
        if self._libc.inotify_add_watch(fd, os.fsencode(self.chunks),
                                        _IN_CLOSE_WRITE | _IN_MOVED_TO) < 0:
            os.close(fd)
            self._enabled = False
            return False
        self._fd = fd
        self._ino = os.stat(self.chunks).st_ino
        return True

    def _names(self) -> set[str]:
        names: set[str] = set()
        while True:
            try:
                buf = os.read(self._fd, 65536)
            except BlockingIOError:
                return names
            pos = 0
            while pos + _EVENT.size <= len(buf):
                _wd, mask, _cookie, n = _EVENT.unpack_from(buf, pos)
                name = buf[pos + _EVENT.size:pos + _EVENT.size + n].rstrip(b"\0")
                pos += _EVENT.size + n
                if mask & _IN_Q_OVERFLOW or not name:
                    continue  # missed events: those files stay cached, nothing else happens
                names.add(os.fsdecode(name))

    def start(self) -> None:
        """Start watching now (before the writes whose files :meth:`release` should find)."""
        with self._lock:
            try:
                self._watch()
            except OSError:
                self._enabled = False

    def release(self) -> int:
        """Flush and release the chunk files written since the last call; returns how many."""
        with self._lock:
            return self._release()

    def _release(self) -> int:
        try:
            if not self._watch():
                return 0
            done = 0
            for name in sorted(self._names()):
                if "#" in name:  # a staging file, renamed to its final name when complete
                    continue
                try:
                    fd = os.open(self.chunks / name, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
                except OSError:
                    continue  # removed meanwhile (garbage collection, a replaced archive)
                try:
                    os.fdatasync(fd)
                    os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
                    done += 1
                except OSError:
                    pass
                finally:
                    os.close(fd)
            self._released += done
            return done
        except OSError:
            return 0

    def close(self) -> None:
        """Stop watching."""
        if self._fd is not None:
            try:
                os.close(self._fd)
            finally:
                self._fd = None

    def __del__(self):  # pragma: no cover - interpreter shutdown order varies
        try:
            self.close()
        except Exception:
            pass


_RELEASERS: dict[Path, ChunkFileReleaser] = {}
_RELEASERS_LOCK = threading.Lock()


def releaser_for(archive_path: str | os.PathLike) -> ChunkFileReleaser:
    """The process's releaser of one local archive folder (one ``inotify`` watch per archive
    and process, shared by every :class:`~skycast.storage.archive.Archive` object on it)."""
    key = Path(archive_path).resolve()
    with _RELEASERS_LOCK:
        rel = _RELEASERS.get(key)
        if rel is None:
            rel = _RELEASERS[key] = ChunkFileReleaser(key)
        return rel
