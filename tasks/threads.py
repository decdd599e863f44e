"""Thread limits of the compiled libraries inside parallel workers.

A Dask worker or a pool process is one per core, so OpenCV's and numba's own thread pools
would oversubscribe the cores; forking a process whose OpenCV pool runs can also deadlock.
"""

from __future__ import annotations

__all__ = ["single_threaded", "single_threaded_in_dask_worker"]


def single_threaded() -> None:
    """Keep OpenCV (and numba, when installed) to one thread in this process."""
    import cv2

    cv2.setNumThreads(1)
    try:
        import numba

        numba.set_num_threads(1)
    except (ImportError, ValueError):  # pragma: no cover - numba absent or threads fixed
        pass


def single_threaded_in_dask_worker() -> None:
    """:func:`single_threaded` when this code runs inside a Dask worker; nothing otherwise
    (a local run keeps the libraries' threads)."""
    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return
    single_threaded()
