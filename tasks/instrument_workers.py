"""Worker processes for the instruments of a nightly stage (:func:`skycast.tasks.nightly_context.
per_instrument`, config ``parallel: processes``).

A stage's work per instrument is Python-heavy (NumPy between OpenCV and numba calls), so threads
share one interpreter lock and use about 1.4 of 2 cores; a process per instrument uses them all.
The pool is this site-day's (one per :class:`~skycast.tasks.nightly_context.StageContext`,
started at its first use and stopped when the site-day ends), so each worker pays its imports
once. Inside a Dask worker (a daemon process, which may not start processes of its own) the
instruments go to the cluster instead (``distributed.worker_client``), which also lets a site-day
use the other workers of a cluster.

Each worker process:

- runs the stage's function for one instrument, the function and its context sent with
  ``cloudpickle`` (the stage functions are closures over the context);
- keeps OpenCV and numba to one thread (:func:`~skycast.tasks.threads.single_threaded`) and
  computes lazy array reads on its own threads, as the site-day does;
- dies with the process that started it (Linux ``PR_SET_PDEATHSIG``), so that a killed nightly
  run leaves no worker writing into the archive behind it;
- sends the log records it made back to the site-day's logger, and the CPU seconds and the
  memory peak of its calls (:func:`worker_usage`: what a profiler of the site-day's process
  alone would miss);
- calls the function named by the environment variable :data:`WORKER_HOOK_ENV`
  (``module:function``) once when it starts, where one is set (a profiler's probes).

Results and the first exception come back in the instruments' order, as on threads.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

__all__ = ["InstrumentPool", "CHILD_LOGGER", "WORKER_HOOK_ENV", "in_dask_worker",
           "worker_usage"]

CHILD_LOGGER = "skycast.nightly.instrument"
"""The logger a stage context uses inside a worker; its records go back to the site-day's."""

WORKER_HOOK_ENV = "SKYCAST_INSTRUMENT_WORKER_HOOK"
"""Environment variable naming a ``module:function`` each worker process calls when it starts."""

_USAGE = {"calls": 0, "user_s": 0.0, "sys_s": 0.0, "peak_MB": {}}
_USAGE_LOCK = __import__("threading").Lock()


def worker_usage() -> dict:
    """What the worker processes of this process's pools used so far: ``calls``, ``user_s``
    and ``sys_s`` (CPU seconds of their calls) and ``peak_MB`` (each worker's memory peak, by
    process id)."""
    with _USAGE_LOCK:
        return {**_USAGE, "peak_MB": dict(_USAGE["peak_MB"])}


def in_dask_worker() -> bool:
    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return False
    return True


class _Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[tuple[int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append((record.levelno, record.getMessage()))


def _die_with_parent() -> None:
    import signal
    import sys

    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGKILL))  # 1: SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - no glibc
            pass


def _init_worker() -> None:
    import importlib
    import os

    from skycast.tasks.threads import single_threaded

    _die_with_parent()
    single_threaded()
    hook = os.environ.get(WORKER_HOOK_ENV)
    if hook:
        mod, _, name = hook.partition(":")
        getattr(importlib.import_module(mod), name)()


def _call(blob: bytes, inst: str, payload: Any = None, with_payload: bool = False
          ) -> tuple[Any, list[tuple[int, str]], dict]:
    """Run a pickled stage function for one instrument (``fn(inst)``, or ``fn(inst, payload)``)
    in this worker; its result, its log records and its usage (CPU seconds, this process's
    memory peak)."""
    import os
    import resource

    import cloudpickle
    import dask

    r0 = resource.getrusage(resource.RUSAGE_SELF)

    fn = cloudpickle.loads(blob)
    log = logging.getLogger(CHILD_LOGGER)
    h = _Collect()
    log.addHandler(h)
    log.setLevel(logging.DEBUG)
    log.propagate = False
    try:
        with dask.config.set(scheduler="threads"):
            res = fn(inst, payload) if with_payload else fn(inst)
    finally:
        log.removeHandler(h)
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return res, h.records, {"pid": os.getpid(), "user_s": r1.ru_utime - r0.ru_utime,
                            "sys_s": r1.ru_stime - r0.ru_stime,
                            "peak_MB": round(r1.ru_maxrss / 1024)}


def _warm(modules: tuple[str, ...]) -> None:
    import importlib
    import time

    for m in modules:
        importlib.import_module(m)
    time.sleep(0.2)  # held briefly, so that the other start-up tasks go to the other workers


def _call_in_dask(blob: bytes, inst: str, payload: Any = None, with_payload: bool = False
                  ) -> tuple[Any, list[tuple[int, str]], dict]:
    from skycast.tasks.threads import single_threaded_in_dask_worker

    single_threaded_in_dask_worker()
    return _call(blob, inst, payload, with_payload)


class InstrumentPool:
    """Up to ``n`` worker processes running a stage's function per instrument.

    Parameters
    ----------
    n : int
        Most processes at once (the nightly config's ``threads``).
    log : logging.Logger or logging.LoggerAdapter
        Where the workers' log records are re-emitted.
    """

    def __init__(self, n: int, log: logging.Logger | logging.LoggerAdapter):
        self.n = n
        self.log = log
        self._ex: Any = None

    def map(self, instruments: list[str], fn: Callable[..., Any],
            payloads: dict[str, Any] | None = None) -> dict:
        """``{instrument: fn(instrument)}`` (``fn(instrument, payloads[instrument])`` where
        ``payloads`` is given: each task is sent only its own), each in a worker process (or a
        Dask task inside a Dask worker); the first exception, in the instruments' order, is
        raised once all have finished."""
        import cloudpickle

        blob = cloudpickle.dumps(fn)
        if in_dask_worker():
            from distributed import worker_client

            with worker_client() as client:
                futs = [client.submit(_call_in_dask, blob, inst, *_payload(payloads, inst),
                                      pure=False,
                                      key=f"nightly-instrument-{inst}-{id(blob)}")
                        for inst in instruments]
                done = [_result(f) for f in futs]
        else:
            ex = self._executor()
            futs = [ex.submit(_call, blob, inst, *_payload(payloads, inst))
                    for inst in instruments]
            done = [_result(f) for f in futs]
        results: dict = {}
        first: BaseException | None = None
        for inst, (ok, value) in zip(instruments, done, strict=True):
            if not ok:
                first = first or value
                continue
            results[inst] = self._take(value)
        if first is not None:
            raise first
        return results

    def map_then(self, instruments: list[str], prepare: Callable[[str], Any],
                 split: Callable[[str, Any], dict[str, Any]],
                 run_part: Callable[[str, Any], Any]) -> tuple[dict, dict]:
        """``prepare(instrument)`` for each instrument in the workers; as each one's result
        arrives, ``split(instrument, result)`` (here) names its parts ``{key: payload}`` and
        ``run_part(key, payload)`` runs each in the workers, beside the other instruments'
        preparations and parts (no worker waits for the slowest preparation). Returns
        ``({instrument: prepared}, {key: part result})`` in the order of the instruments and
        their parts; the first exception (preparations first) is raised once all have
        finished."""
        import cloudpickle

        blobs = (cloudpickle.dumps(prepare), cloudpickle.dumps(run_part))
        if in_dask_worker():
            from distributed import as_completed, worker_client

            with worker_client() as client:
                return self._then(instruments, split, blobs, lambda blob, key, *pl: client.submit(
                    _call_in_dask, blob, key, *pl, pure=False,
                    key=f"nightly-instrument-{key}-{id(blob)}"), as_completed)
        ex = self._executor()

        def completed(futs):
            from concurrent.futures import as_completed

            return as_completed(futs)

        return self._then(instruments, split, blobs,
                          lambda blob, key, *pl: ex.submit(_call, blob, key, *pl), completed)

    def _then(self, instruments, split, blobs, submit, completed) -> tuple[dict, dict]:
        pending = {submit(blobs[0], inst): inst for inst in instruments}
        prepared: dict = {}
        parts: dict[str, dict] = {}
        part_out: dict = {}
        errors: dict = {}
        order: dict[str, list[str]] = {}
        while pending:
            fut = next(iter(completed(list(pending))))
            what = pending.pop(fut)
            ok, value = _result(fut)
            if not ok:
                errors[what] = value
                continue
            if isinstance(what, tuple):  # a part
                part_out[what[1]] = self._take(value)
                continue
            prepared[what] = self._take(value)
            parts[what] = split(what, prepared[what])
            order[what] = list(parts[what])
            for key, payload in parts[what].items():
                pending[submit(blobs[1], key, payload, True)] = (what, key)
        first = next((errors[i] for i in instruments if i in errors), None) or next(
            (errors[(i, k)] for i in instruments for k in order.get(i, ())
             if (i, k) in errors), None)
        if first is not None:
            raise first
        return ({i: prepared[i] for i in instruments},
                {k: part_out[k] for i in instruments for k in order[i]})

    def _take(self, value: tuple[Any, list[tuple[int, str]], dict]) -> Any:
        """A worker call's result; its log records re-emitted, its usage counted."""
        res, records, usage = value
        for level, msg in records:
            self.log.log(level, "%s", msg)
        with _USAGE_LOCK:
            _USAGE["calls"] += 1
            _USAGE["user_s"] += usage["user_s"]
            _USAGE["sys_s"] += usage["sys_s"]
            _USAGE["peak_MB"][usage["pid"]] = max(usage["peak_MB"],
                                                  _USAGE["peak_MB"].get(usage["pid"], 0))
        return res

    def start(self, modules: tuple[str, ...] = ()) -> None:
        """Start the worker processes now, each importing ``modules`` in the background (so that
        their start overlaps work of the site-day's own process: the ingest stage); nothing
        inside a Dask worker, whose cluster is already running."""
        if in_dask_worker() or self._ex is not None:
            return
        ex = self._executor()
        for _ in range(self.n):  # as many tasks as workers: the pool starts all of them
            ex.submit(_warm, modules)

    def _executor(self) -> Any:
        if self._ex is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            self._ex = ProcessPoolExecutor(max_workers=self.n, mp_context=mp.get_context("spawn"),
                                           initializer=_init_worker)
        return self._ex

    def close(self) -> None:
        """Stop the worker processes (the next :meth:`map` starts new ones)."""
        if self._ex is not None:
            self._ex.shutdown(wait=True, cancel_futures=True)
            self._ex = None


def _payload(payloads: dict[str, Any] | None, inst: str) -> tuple[Any, bool]:
    return (None, False) if payloads is None else (payloads[inst], True)


def _result(fut: Any) -> tuple[bool, Any]:
    try:
        return True, fut.result()
    except BaseException as exc:  # noqa: BLE001 - raised by map in the instruments' order
        return False, exc
