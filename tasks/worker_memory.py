"""Memory reuse in image workers: keep freed image buffers inside the process (glibc malloc).

An image worker allocates and frees some 150 MB of large arrays per image: the dark- and
flat-corrected composite, the (H, W, 3) float32 radiance (37 MB for 1748 x 1748), the uint16
codes, the compressed chunk and its copies on the way to the store. With glibc's defaults each
block above the mmap threshold is unmapped when freed, the top of the heap is trimmed, and each
thread's arena is given back when it empties, so every image faults in fresh pages, which the
kernel zeroes first. On the project's 2-core virtual machine that fault-and-zero cost was the
largest single item of an ingest worker (half of its CPU samples, ``perf``: ``clear_page_erms``
under ``do_huge_pmd_anonymous_page``) and 3,000-4,000 minor page faults per image.

:data:`MALLOC_ENV` (for processes started later, e.g. through Dask's
``distributed.nanny.pre-spawn-environ``) and :func:`reuse_freed_memory` (for the running
process) set three glibc malloc parameters: one arena for all threads, no mmap below 64 MiB and
no trimming below 256 MiB of free heap. Freed image buffers then stay in the process and the
next image reuses them: 60-230 minor faults per image instead of 3,000-4,000 (``bench/ingest.py``
figures in BENCHMARKS.md). The price is a resident size that stays at the worker's peak (plus up
to 256 MiB of free heap) instead of shrinking between images. On other C libraries (macOS, musl)
both do nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["MALLOC_ENV", "MMAP_THRESHOLD_BYTES", "TRIM_THRESHOLD_BYTES", "reuse_freed_memory"]

MMAP_THRESHOLD_BYTES = 64 << 20
"""Blocks up to this size come from the heap (and are reused), larger ones are mmap'ed."""
TRIM_THRESHOLD_BYTES = 256 << 20
"""Free memory at the top of the heap up to this size is kept for reuse."""

MALLOC_ENV = {
    "MALLOC_ARENA_MAX": "1",
    "MALLOC_MMAP_THRESHOLD_": str(MMAP_THRESHOLD_BYTES),
    "MALLOC_TRIM_THRESHOLD_": str(TRIM_THRESHOLD_BYTES),
}
"""The same settings as environment variables, read by glibc when a process starts."""

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_ARENA_MAX = -1, -3, -8  # <malloc.h>
_applied: bool | None = None


def reuse_freed_memory() -> bool:
    """Apply the settings of :data:`MALLOC_ENV` to this process (once; later calls are free).

    Call it early in a worker process, before it starts threads: a thread that has already
    allocated keeps its own arena. Returns whether glibc accepted all three settings.
    """
    global _applied
    if _applied is not None:
        return _applied
    _applied = False
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok = [mallopt(_M_ARENA_MAX, 1), mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
          mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)]
    _applied = all(r == 1 for r in ok)
    return _applied
