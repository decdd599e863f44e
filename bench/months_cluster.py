"""The processes of the months bench (``bench/months.py``): a ``dask scheduler`` and ``dask
worker`` processes on loopback, one Prefect server, a local moto S3, commands run (and
SIGKILLed) with their JSON output, a busy worker process SIGKILLed, and the peak resident
memory of process trees (psutil).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

BIN = Path(sys.executable).parent
S3_ENV = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
          "AWS_REGION": "us-east-1", "AWS_ALLOW_HTTP": "true"}


class MemorySampler:
    """Peak resident memory [MB] of named process trees, sampled every ``every_s`` seconds."""

    def __init__(self, every_s: float = 0.5):
        self.groups: dict[str, int] = {}
        self.peak: dict[str, float] = {}
        self.every_s = every_s
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._loop, daemon=True)

    def watch(self, name: str, pid: int) -> None:
        self.groups[name] = pid

    def start(self) -> MemorySampler:
        self._th.start()
        return self

    def stop(self) -> dict[str, float]:
        self._stop.set()
        self._th.join()
        return {k: round(v, 1) for k, v in self.peak.items()}

    def _loop(self) -> None:
        import psutil

        while not self._stop.is_set():
            for name, pid in list(self.groups.items()):
                try:
                    p = psutil.Process(pid)
                    procs = [p, *p.children(recursive=True)]
                except psutil.Error:
                    continue
                rss = 0
                for q in procs:
                    with contextlib.suppress(psutil.Error):
                        rss += q.memory_info().rss
                self.peak[name] = max(self.peak.get(name, 0.0), rss / 1e6)
            self._stop.wait(self.every_s)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def moto_s3(bucket: str = "skycast"):
    """A local S3 (moto) with ``bucket``; yields the environment a client and workers need."""
    import boto3
    from moto.server import ThreadedMotoServer

    port = free_port()
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=port)
    server.start()
    env = {**S3_ENV, "AWS_ENDPOINT_URL": f"http://127.0.0.1:{port}"}
    try:
        boto3.client("s3", endpoint_url=env["AWS_ENDPOINT_URL"],
                     aws_access_key_id="testing", aws_secret_access_key="testing",
                     region_name="us-east-1").create_bucket(Bucket=bucket)
        yield env
    finally:
        server.stop()


@contextlib.contextmanager
def prefect_server():
    """One Prefect server for the client and the workers (as ``prefect server start``)."""
    from skycast.flows.runtime import configure_prefect

    configure_prefect()
    from prefect.server.api.server import SubprocessASGIServer

    server = SubprocessASGIServer(port=free_port())
    server.start(timeout=300)
    try:
        yield server.api_url
    finally:
        server.stop()


class Cluster:
    """``dask scheduler`` and ``n_workers`` ``dask worker`` processes on loopback."""

    def __init__(self, work: Path, env: dict, n_workers: int = 2, memory_limit: str = "2GB"):
        self.work, self.env = work, env
        self.n_workers, self.memory_limit = n_workers, memory_limit
        self.procs: list[subprocess.Popen] = []
        self.address = ""

    def __enter__(self) -> Cluster:
        sched_file = self.work / "scheduler.json"
        sched_file.unlink(missing_ok=True)
        log = open(self.work / "cluster.log", "ab")
        self.procs.append(subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sched_file)], env=self.env,
            stdout=log, stderr=log))
        t0 = time.time()
        while not sched_file.exists() and time.time() - t0 < 120:
            time.sleep(0.2)
        time.sleep(0.5)
        self.address = json.loads(sched_file.read_text())["address"]
        for _ in range(self.n_workers):
            self.procs.append(subprocess.Popen(
                [str(BIN / "dask"), "worker", self.address, "--nthreads", "1", "--nworkers", "1",
                 "--no-dashboard", "--memory-limit", self.memory_limit,
                 "--local-directory", str(self.work / "dask-worker-space")],
                env=self.env, stdout=log, stderr=log))
        with self.client() as c:
            c.wait_for_workers(self.n_workers, timeout=300)
        return self

    def client(self):
        from distributed import Client

        return Client(self.address, timeout=120)

    @property
    def worker_nannies(self) -> list[subprocess.Popen]:
        return self.procs[1:]

    def idle(self, timeout_s: float = 1800.0) -> float:
        """Wait until no worker runs a task; returns the seconds waited. The workers are
        asked, not the scheduler: a task whose client has gone is forgotten by the scheduler
        but runs to its end on its worker."""
        t0 = time.time()
        with self.client() as c:
            while time.time() - t0 < timeout_s:
                try:
                    if not any(c.run(lambda dask_worker: len(dask_worker.state.executing)
                                     ).values()):
                        break
                except Exception:  # noqa: BLE001 - a worker being restarted
                    pass
                time.sleep(1.0)
        return round(time.time() - t0, 1)

    def __exit__(self, *exc) -> None:
        for p in self.procs[::-1]:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()


def run_cmd(cmd: list[str], env: dict, sampler: MemorySampler | None = None,
            name: str = "client", log: Path | None = None,
            kill: threading.Event | None = None) -> dict:
    """Run ``cmd``; its JSON stdout, exit code and wall seconds. ``kill`` set: SIGKILL it."""
    t0 = time.perf_counter()
    errf = open(log, "ab") if log else subprocess.DEVNULL
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=errf)
    if sampler is not None:
        sampler.watch(name, p.pid)
    out_chunks: list[bytes] = []
    reader = threading.Thread(target=lambda: out_chunks.append(p.stdout.read()), daemon=True)
    reader.start()
    killed = False
    while p.poll() is None:
        if kill is not None and kill.is_set():
            p.send_signal(signal.SIGKILL)
            killed = True
            break
        time.sleep(0.2)
    p.wait()
    reader.join(timeout=30)
    text = b"".join(out_chunks).decode(errors="replace")
    try:
        out = json.loads(text) if text.strip() else None
    except json.JSONDecodeError:
        out = {"stdout_tail": text[-2000:]}
    return {"rc": p.returncode, "killed": killed, "seconds": round(time.perf_counter() - t0, 1),
            "out": out}


def kill_busy_worker(cluster: Cluster) -> dict:
    """SIGKILL the worker process (not its nanny) that is running a task; wait for its nanny
    to start a new one."""
    with cluster.client() as c:
        busy: list = []
        for _ in range(600):
            busy = [w for w, ts in c.processing().items() if ts]
            if busy:
                break
            time.sleep(0.1)
        pids = c.run(os.getpid)
        addr = busy[0] if busy else next(iter(pids))
        pid = pids[addr]
        os.kill(pid, signal.SIGKILL)
        t0 = time.time()
        now: dict = {}
        while time.time() - t0 < 300:
            time.sleep(0.5)
            try:  # a broadcast to the dead worker fails until the scheduler has removed it
                now = c.run(os.getpid)
            except Exception:  # noqa: BLE001
                continue
            if len(now) >= cluster.n_workers and pid not in now.values():
                break
        return {"killed_pid": pid, "was_busy": bool(busy), "workers_after": len(now),
                "restart_s": round(time.time() - t0, 1)}

