"""CPU probes of the nightly bench's measured run (``bench/nightly.py``): wall and CPU seconds of
the stage functions and of the fixed per-day costs (clear-sky library builds, the calibrate
stage's sun detection, the drift decision), numba's compilations during the run, and the run's
numba kernels compiled in fresh processes with an empty and then a filled cache. The probes wrap
the stage code's own functions and call them exactly as before; nothing here changes a result.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path


def _cpu_now() -> tuple[float, float]:
    """(user, system) CPU seconds of this process so far, all threads, and of the calls its
    instrument worker processes returned (``parallel: processes``)."""
    from skycast.tasks.instrument_workers import worker_usage

    ru = resource.getrusage(resource.RUSAGE_SELF)
    w = worker_usage()
    return ru.ru_utime + w["user_s"], ru.ru_stime + w["sys_s"]


PROBE_DIR_ENV = "SKYCAST_BENCH_PROBE_DIR"


def worker_probes() -> None:
    """The fixed-cost probes in an instrument worker process (its start hook,
    :data:`skycast.tasks.instrument_workers.WORKER_HOOK_ENV`); their summaries are written to
    ``$SKYCAST_BENCH_PROBE_DIR/fixed-<pid>.json`` when the worker exits."""
    import pickle
    from multiprocessing.util import Finalize

    _, fixed, _ = _install_probes(stages=False)
    compiles = _CompileTimer()
    compiles.install()
    out = Path(os.environ[PROBE_DIR_ENV]) / f"fixed-{os.getpid()}.json"

    def write() -> None:
        out.with_suffix(".numba").write_bytes(pickle.dumps(_numba_kernels()))
        out.write_text(json.dumps({
            **{k: v.summary() for k, v in fixed.items()},
            "numba_compilations": {"calls": compiles.n, "wall_s": round(compiles.wall_s, 2),
                                   "cpu_s": round(compiles.cpu_s, 2)}}))

    Finalize(None, write, exitpriority=100)


def merged_worker_kernels(kernels: list, probe_dir: Path) -> list:
    """The site-day process's numba kernels (:func:`_numba_kernels`) and those its worker
    processes used, each (module, name) once (the first seen; signatures counted there)."""
    import pickle

    seen = {(k[0], k[1]) for k in kernels}
    out = list(kernels)
    for f in sorted(probe_dir.glob("fixed-*.numba")):
        for k in pickle.loads(f.read_bytes()):
            if (k[0], k[1]) not in seen:
                seen.add((k[0], k[1]))
                out.append(k)
    return out


def merged_worker_probes(fixed: dict[str, dict], probe_dir: Path) -> dict[str, dict]:
    """The site-day process's fixed-cost summaries plus those its worker processes wrote
    (seconds summed over processes: ``wall_s`` is then process-seconds, not elapsed time)."""
    out = {k: dict(v) for k, v in fixed.items()}
    for f in sorted(probe_dir.glob("fixed-*.json")):  # numba_compilations: the workers' own
        for k, v in json.loads(f.read_text()).items():
            acc = out.setdefault(k, {key: 0 for key in v})
            for key, val in v.items():
                acc[key] = round(acc.get(key, 0) + val, 2)
    return out


class _Timed:
    """Wall and CPU seconds of the calls of one function (a probe of the measured run: the
    function is the stage code's own, called exactly as before).

    ``wall_s`` and ``cpu_s`` cover the time during which at least one call ran (calls on two
    threads at once count once); ``cpu_s`` is the whole process's CPU then (every thread: the
    stage's Dask reads and numba's pool too, and whatever else ran beside it, an upper bound
    where calls overlap other work); ``thread_cpu_s`` is the calling threads' own CPU (a lower
    bound where the function hands work to other threads).
    """

    def __init__(self, fn):
        import threading

        self.fn = fn
        self.ref: tuple[str, str] | None = None  # (module, attribute) it replaces
        self.calls, self.wall_s, self.cpu_s, self.user_s, self.sys_s = 0, 0.0, 0.0, 0.0, 0.0
        self.thread_cpu_s = 0.0
        self._lock = threading.Lock()
        self._active = 0
        self._t0 = self._u0 = self._s0 = 0.0

    def __call__(self, *args, **kw):
        with self._lock:
            if self._active == 0:
                self._t0 = time.perf_counter()
                self._u0, self._s0 = _cpu_now()
            self._active += 1
        c0 = time.thread_time()
        try:
            return self.fn(*args, **kw)
        finally:
            dc = time.thread_time() - c0
            with self._lock:
                self.calls += 1
                self.thread_cpu_s += dc
                self._active -= 1
                if self._active == 0:
                    u1, s1 = _cpu_now()
                    self.wall_s += time.perf_counter() - self._t0
                    self.user_s += u1 - self._u0
                    self.sys_s += s1 - self._s0
                    self.cpu_s += (u1 - self._u0) + (s1 - self._s0)

    def __reduce__(self):
        # sent to an instrument worker inside a stage's closure: the worker's own function of
        # that name (its own probe where its start hook installed one)
        if self.ref is None:
            raise TypeError(f"probe of {self.fn!r} has no module reference")
        return _resolve, self.ref

    def summary(self) -> dict:
        return {"calls": self.calls, "wall_s": round(self.wall_s, 2),
                "cpu_s": round(self.cpu_s, 2), "user_s": round(self.user_s, 2),
                "sys_s": round(self.sys_s, 2), "thread_cpu_s": round(self.thread_cpu_s, 2)}


def _resolve(mod: str, attr: str):
    import importlib

    return getattr(importlib.import_module(mod), attr)


class _CompileTimer:
    """Wall and thread CPU seconds of numba's compilations in this process (its
    ``numba:compile`` events, the outermost of nested ones; loads from the cache are not
    compilations), registered the moment numba is first imported, so the run imports numba
    where it did before."""

    def __init__(self):
        import threading

        self.n, self.wall_s, self.cpu_s = 0, 0.0, 0.0
        self._local = threading.local()
        self.installed = False

    def on_start(self, event):
        d = getattr(self._local, "depth", 0)
        if d == 0:
            self._local.t0, self._local.c0 = time.perf_counter(), time.thread_time()
        self._local.depth = d + 1

    def on_end(self, event):
        self._local.depth -= 1
        if self._local.depth == 0:
            self.n += 1
            self.wall_s += time.perf_counter() - self._local.t0
            self.cpu_s += time.thread_time() - self._local.c0

    def register(self, _module=None) -> None:
        from numba.core import event as ev

        class _L(ev.Listener):
            def on_start(_, event):  # noqa: N805
                self.on_start(event)

            def on_end(_, event):  # noqa: N805
                self.on_end(event)

        ev.register("numba:compile", _L())
        self.installed = True

    def install(self) -> None:
        if "numba" in sys.modules:
            self.register()
            return
        sys.meta_path.insert(0, _AfterImport("numba", self.register))


class _AfterImport:
    """A meta path finder calling ``callback(module)`` right after ``name`` is first imported
    (and then leaving ``sys.meta_path``)."""

    def __init__(self, name: str, callback):
        self.name, self.callback = name, callback

    def find_spec(self, fullname, path=None, target=None):
        import importlib.util

        if fullname != self.name:
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module
        callback = self.callback

        def exec_module(module):
            run(module)
            callback(module)

        spec.loader.exec_module = exec_module
        return spec


# the fixed per-day costs timed inside the run: (module, function) as the stages look them up
# at each call (function-level imports), so the probe sees every call
_FIXED_PROBES = {
    "clear_sky_library_build": ("skycast.tasks.detect", "build_csl"),
    # the calibrate stage's sun detection: the drift check's input (and a refit's)
    "calibrate_sun_detection": ("skycast.tasks.calibrate", "detect_sun_window_fn"),
    "drift_check_decision": ("skycast.camera.refresh", "recalibration_due"),
}


def _install_probes(stages: bool = True) -> tuple[dict, dict, list[str]]:
    import importlib

    probes = {}
    if stages:
        from skycast.tasks.nightly_stages import STAGE_FUNCS

        for name, fn in list(STAGE_FUNCS.items()):
            probes[name] = STAGE_FUNCS[name] = _Timed(fn)
    fixed, missing = {}, []
    for key, (mod, attr) in _FIXED_PROBES.items():
        try:
            m = importlib.import_module(mod)
            fn = getattr(m, attr)
        except (ImportError, AttributeError):
            missing.append(f"{mod}.{attr}")
            continue
        fixed[key] = _Timed(fn)
        fixed[key].ref = (mod, attr)
        setattr(m, attr, fixed[key])
    return probes, fixed, missing


def _numba_kernels() -> list[tuple[str, str, bytes, int, int]]:
    """The numba kernels of skycast modules this process used: (module, name, pickled
    signatures, loads from the cache, compilations)."""
    if "numba" not in sys.modules:
        return []
    import pickle

    from numba.core.dispatcher import Dispatcher

    out = []
    for name, mod in list(sys.modules.items()):
        if not name.startswith("skycast") or mod is None:
            continue
        for attr, obj in list(vars(mod).items()):
            if not isinstance(obj, Dispatcher) or not obj.signatures or \
                    getattr(obj.py_func, "__module__", None) != name:
                continue
            out.append((name, attr, pickle.dumps(list(obj.signatures)),
                        int(sum(obj._cache_hits.values())),
                        int(sum(obj._cache_misses.values()))))
    return out


def _numba_probe(kernels_path: str, out_path: str) -> None:
    """Compile the run's numba kernels for the signatures it used (a fresh process: with an
    empty cache this is the first night's compilation, with a filled one the cache load)."""
    import importlib
    import pickle

    t_imp = time.perf_counter()
    import numba  # noqa: F401

    import_s = time.perf_counter() - t_imp
    kernels = pickle.loads(Path(kernels_path).read_bytes())
    wall = cpu = 0.0
    n = 0
    for mod, attr, sigs, *_ in kernels:
        disp = getattr(importlib.import_module(mod), attr)
        for sig in pickle.loads(sigs):
            t0, c0 = time.perf_counter(), time.process_time()
            disp.compile(sig)
            wall += time.perf_counter() - t0
            cpu += time.process_time() - c0
            n += 1
    Path(out_path).write_text(json.dumps({"signatures": n, "wall_s": round(wall, 2),
                                          "cpu_s": round(cpu, 2),
                                          "numba_import_s": round(import_s, 2)}))


def _numba_cold_and_cached(kernels_path: str, tmp: Path) -> dict:
    """The run's kernels compiled in a fresh process with an empty cache, then loaded in
    another from the cache the first one filled."""
    import multiprocessing as mp

    cache = Path(tempfile.mkdtemp(prefix="numba-cache-", dir=tmp))
    old = os.environ.get("NUMBA_CACHE_DIR")
    os.environ["NUMBA_CACHE_DIR"] = str(cache)
    out = {}
    try:
        for what in ("cold_cache", "filled_cache"):
            res = tmp / f"numba-{what}.json"
            p = mp.get_context("spawn").Process(target=_numba_probe,
                                                args=(kernels_path, str(res)))
            p.start()
            p.join()
            out[what] = json.loads(res.read_text()) if p.exitcode == 0 else {
                "error": f"probe exited {p.exitcode}"}
    finally:
        if old is None:
            os.environ.pop("NUMBA_CACHE_DIR", None)
        else:
            os.environ["NUMBA_CACHE_DIR"] = old
        shutil.rmtree(cache, ignore_errors=True)
    return out
