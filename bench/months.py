"""Months of a twin instrument comparison on a real Dask cluster (docs/NIGHTLY.md, "Months on a
cluster"; issue 24 item 2).

Starts a ``dask scheduler`` and two ``dask worker`` processes (distributed's own command-line
processes, on loopback, one thread each, ``--memory-limit`` each) and one Prefect server for
the client and the workers, then runs, as a user would on their own cluster:

1. ``skycast reprocess --engine prefect --dask-address ADDR`` over ``--days`` solar days of
   ``configs/nightly/twin-months.yaml`` (the reduced scene ``configs/twin/compare-usi-tsi-months.yaml``:
   a 64 x 64 HDR fisheye and a 64 x 48 TSI, one image every 120 s, 40 min a day, forecasts
   over the coarse plant domain ``twin-plant-coarse`` issued every 240 s);
2. ``skycast compare`` of ``configs/experiments/usi-vs-tsi-twin-months.yaml`` over all days
   (``run_forecast: false``): each day's paired samples are accumulated into per-hour block
   sums (``skycast.verify.compare.compare_accumulate``) and the skill / correlation intervals
   computed once from the merged sums.

Wall time (in total and per site-day, with each site-day's stage seconds from its checkpoints)
and the peak resident memory of the client's and of each worker's process tree (psutil,
sampled every 0.5 s) are measured. Checks (each on ``--check-days`` days, against an
uninterrupted run of those days):

- ``--kill-worker``: SIGKILL the worker process that is running a site-day once that day has
  checkpointed its ingest (its nanny starts a new one; the site-day is rerun on a worker, takes
  over the dead process's lock and resumes from the checkpoints);
- ``--kill-client``: SIGKILL ``skycast reprocess`` at the same moment, wait until the
  scheduler has nothing left running (distributed does not stop a task that is already
  running when its client goes), then run the same command again;
- ``--s3``: the same run with the archive at ``s3://skycast/months/archive.zarr`` on a local
  moto server, credentials and endpoint from the environment (``AWS_ACCESS_KEY_ID``,
  ``AWS_SECRET_ACCESS_KEY``, ``AWS_REGION``, ``AWS_ENDPOINT_URL``, ``AWS_ALLOW_HTTP``) of the
  client and the workers.

Each check compares every product array and attribute of the site
(``skycast.storage.nightly_state.content_digest``, bit for bit) and the merged comparison's
``intervals.csv`` with the uninterrupted run's. Prints one JSON object; fails nothing (a
failed step is reported in the JSON).

    nice -n 15 python bench/months.py --days 60 --work out/months
    nice -n 15 python bench/months.py --days 4 --check-days 2 --kill-worker --kill-client --s3 \\
        --work /tmp/months
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pandas as pd
import yaml

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]
NIGHTLY = REPO / "configs" / "nightly" / "twin-months.yaml"
EXPERIMENT = REPO / "configs" / "experiments" / "usi-vs-tsi-twin-months.yaml"
SCENE = REPO / "configs" / "twin" / "compare-usi-tsi-months.yaml"
SITE = "twin-plant"
FIRST_DAY = "2014-11-03"
S3_ENV = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
          "AWS_REGION": "us-east-1", "AWS_ALLOW_HTTP": "true"}


def day_list(days: int, first: str = FIRST_DAY) -> list[str]:
    return [d.strftime("%Y-%m-%d") for d in pd.date_range(first, periods=days, freq="D")]


def scene_settings() -> dict:
    """Cadence, window and image sizes of the months scene (stated in the output)."""
    sc = yaml.safe_load(SCENE.read_text())
    return {"scene": sc["id"], "cadence_s": sc["cadence_s"],
            "window_utc": f"{sc['start_hour_utc']:g} h + {sc['hours'] * 60:.0f} min",
            "image_size": {c["id"]: c["image_size"] for c in sc["cameras"]},
            "issue_every_s": yaml.safe_load(NIGHTLY.read_text())["sites"][0]["options"][
                "forecast"]["issue_every_s"]}


# ------------------------------------------------------------------ processes and sampling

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


# ------------------------------------------------------------------ configs and commands

def write_experiment(work: Path, archive: str, days: list[str], name: str) -> Path:
    """The months experiment with this run's archive and days."""
    exp = yaml.safe_load(EXPERIMENT.read_text())
    exp.update({"archive": archive, "start": days[0], "end": days[-1]})
    p = work / f"experiment-{name}.yaml"
    p.write_text(yaml.safe_dump(exp, sort_keys=False))
    return p


def reprocess_cmd(archive: str, days: list[str], address: str) -> list[str]:
    return [str(BIN / "skycast"), "-q", "reprocess", "--archive", archive, "--config",
            str(NIGHTLY), "--start", days[0], "--end", days[-1], "--engine", "prefect",
            "--dask-address", address, "--json"]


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


def day_seconds(archive: str, days: list[str], env: dict) -> dict:
    """Per site-day: the sum of its stage seconds from the checkpoints (median, min, max)."""
    from skycast.storage import nightly_state as state
    from skycast.storage.archive import Archive

    with _environ(env):
        arc = Archive(archive, "r")
        per = []
        for d in days:
            cp = state.checkpoints(arc, SITE, d)
            per.append(sum(float(v.get("seconds") or 0.0) for v in cp.values()))
    s = pd.Series(per)
    return {"median": round(float(s.median()), 1), "min": round(float(s.min()), 1),
            "max": round(float(s.max()), 1), "sum": round(float(s.sum()), 1)}


@contextlib.contextmanager
def _environ(env: dict):
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def digest(archive: str, env: dict) -> dict[str, str]:
    from skycast.storage import nightly_state as state
    from skycast.storage.archive import Archive

    with _environ(env):
        return state.content_digest(Archive(archive, "r"), SITE)


def _watch_for_checkpoint(archive: str, day: str, env: dict, stage: str,
                          event: threading.Event, stop: threading.Event) -> None:
    """Set ``event`` once ``day`` has checkpointed ``stage`` in ``archive``."""
    from skycast.storage import nightly_state as state
    from skycast.storage.archive import Archive

    with _environ(env):
        while not stop.is_set():
            with contextlib.suppress(Exception):  # the archive may not exist yet
                arc = Archive(archive, "r")
                if arc._has(state.state_path(SITE, day)) and \
                        state.checkpoints(arc, SITE, day).get(stage):
                    event.set()
                    return
            stop.wait(0.5)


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


def compare(archive: str, days: list[str], work: Path, env: dict, name: str,
            sampler: MemorySampler | None = None) -> dict:
    """``skycast compare`` of the months experiment over ``days``; its summary, the intervals."""
    exp = write_experiment(work, archive, days, name)
    out_dir = work / f"compare-{name}"
    shutil.rmtree(out_dir, ignore_errors=True)
    r = run_cmd([str(BIN / "skycast"), "-q", "compare", str(exp), "--out", str(out_dir),
                 "--json"], env, sampler, name=f"compare-{name}", log=work / f"{name}.log")
    res = {"rc": r["rc"], "seconds": r["seconds"]}
    iv = out_dir / "intervals.csv"
    if iv.exists():
        res["intervals_csv"] = str(iv)
        res["table"] = interval_table(pd.read_csv(iv))
    elif r["out"]:
        res["out"] = r["out"]
    return res


def interval_table(iv: pd.DataFrame) -> dict:
    """Skill and Pearson correlation per horizon: estimate [lo, hi] and n, per forecast."""
    out: dict = {}
    for (metric, fc), g in iv.groupby(["metric", "forecast"], sort=False):
        out.setdefault(metric, {})[fc] = {
            str(int(r.horizon_s)): [None if pd.isna(r.estimate) else round(float(r.estimate), 3),
                                    None if pd.isna(r.lo) else round(float(r.lo), 3),
                                    None if pd.isna(r.hi) else round(float(r.hi), 3), int(r.n)]
            for r in g.itertuples() if r.horizon_s > 0}
    return out


def same_intervals(a: dict, b: dict) -> bool | None:
    if "intervals_csv" not in a or "intervals_csv" not in b:
        return None
    return pd.read_csv(a["intervals_csv"]).equals(pd.read_csv(b["intervals_csv"]))


def equal_products(a: dict[str, str], b: dict[str, str]) -> dict:
    diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return {"paths": len(a), "equal": len(a) - len([k for k in diff if k in a]),
            "different": diff[:20], "n_different": len(diff)}


# ------------------------------------------------------------------ the runs

def months_run(cluster: Cluster, env: dict, archive: str, days: list[str], work: Path,
               name: str, kill: str | None = None) -> dict:
    """``skycast reprocess`` over ``days`` on ``cluster`` (optionally a worker or the client
    SIGKILLed once the middle day has checkpointed its ingest), then ``skycast compare``."""
    sampler = MemorySampler()
    for k, p in enumerate(cluster.worker_nannies):  # `dask worker`: nanny and worker process
        sampler.watch(f"worker{k + 1}", p.pid)
    sampler.start()
    kill_day = days[len(days) // 2]
    fire, stop = threading.Event(), threading.Event()
    res: dict = {"archive": archive, "days": len(days), "first": days[0], "last": days[-1]}
    watcher = None
    if kill:
        res["kill"] = {"what": kill, "day": kill_day, "after": "its ingest checkpoint"}
        watcher = threading.Thread(target=_watch_for_checkpoint,
                                   args=(archive, kill_day, env, "ingest", fire, stop),
                                   daemon=True)
        watcher.start()
    killer_out: dict = {}
    if kill == "worker":
        def killer():
            while not fire.wait(0.5):
                if stop.is_set():
                    return
            killer_out.update(kill_busy_worker(cluster))
        kt = threading.Thread(target=killer, daemon=True)
        kt.start()
    t0 = time.perf_counter()
    cmd = reprocess_cmd(archive, days, cluster.address)
    log = work / f"{name}.log"
    r = run_cmd(cmd, env, sampler, log=log, kill=fire if kill == "client" else None)
    res["reprocess"] = {"rc": r["rc"], "seconds": r["seconds"], "killed": r["killed"]}
    if kill == "client":
        res["kill"]["client_killed_after_s"] = r["seconds"]
        res["kill"]["waited_for_idle_s"] = cluster.idle()
        r = run_cmd(cmd, env, sampler, log=log)
        res["rerun"] = {"rc": r["rc"], "seconds": r["seconds"]}
    stop.set()
    if kill == "worker":
        kt.join(timeout=600)
        res["kill"].update(killer_out or {"fired": False})
    res["reprocess_wall_s"] = round(time.perf_counter() - t0, 1)
    out = r["out"] or {}
    if isinstance(out, dict) and "site_days" in out:
        sd = out["site_days"]
        res["stages"] = sorted({f"{k} {v}" for d in sd for k, v in d["stages"].items()})
        res["site_days_completed"] = len(sd)
        res["lock_takeovers"] = [d["lock_takeover"] for d in sd if d.get("lock_takeover")]
        res["failed"] = out.get("failed")
        res["version"] = (out.get("version") or {}).get("version")
    else:
        res["out"] = out
    res["memory_peak_MB"] = sampler.stop()
    with contextlib.suppress(Exception):
        res["site_day_stage_seconds"] = day_seconds(archive, days, env)
    res["wall_s_per_site_day"] = round(res["reprocess_wall_s"] / len(days), 1)
    res["compare"] = compare(archive, days, work, env, name)
    return res


def run(days: int = 60, work: str | Path = "out/months", *, check_days: int | None = None,
        kill_worker: bool = False, kill_client: bool = False, s3: bool = False,
        memory_limit: str = "2GB", months: bool = True) -> dict:
    """The months run and the checks asked for (module docstring); returns the JSON object."""
    work = Path(work)
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    from skycast.flows.runtime import configure_prefect

    configure_prefect(work / ".prefect")
    main_days = day_list(days)
    check = day_list(check_days or days)
    t_all = time.perf_counter()
    out: dict = {"days": days, **scene_settings(), "memory_limit_per_worker": memory_limit,
                 "workers": 2, "threads_per_worker": 1}
    with contextlib.ExitStack() as stack:
        s3_env = stack.enter_context(moto_s3()) if s3 else {}
        api = stack.enter_context(prefect_server())
        env = {**os.environ, **s3_env, "PREFECT_API_URL": api,
               "PREFECT_HOME": str(work / ".prefect")}
        t0 = time.perf_counter()
        cluster = stack.enter_context(Cluster(work, env, memory_limit=memory_limit))
        out["cluster_start_s"] = round(time.perf_counter() - t0, 1)
        out["scheduler"] = cluster.address
        runs: dict = {}
        if months:
            runs["months"] = months_run(cluster, env, str(work / "months.zarr"), main_days,
                                        work, "months")
        checks = [k for k, on in (("worker", kill_worker), ("client", kill_client),
                                  ("s3", s3)) if on]
        if checks:
            if months and len(check) == len(main_days):
                ref_name = "months"
            else:
                ref_name = "reference"
                runs[ref_name] = months_run(cluster, env, str(work / "reference.zarr"),
                                            check, work, ref_name)
            ref = runs[ref_name]
            ref_digest = digest(ref["archive"], env)
            for k in checks:
                arc = "s3://skycast/months/archive.zarr" if k == "s3" else \
                    str(work / f"kill-{k}.zarr")
                name = "s3" if k == "s3" else f"kill_{k}"
                r = months_run(cluster, env, arc, check, work, name,
                               kill=None if k == "s3" else k)
                with contextlib.suppress(Exception):
                    r["products_vs_uninterrupted"] = equal_products(digest(arc, env),
                                                                    ref_digest)
                r["intervals_equal_uninterrupted"] = same_intervals(r["compare"],
                                                                    ref["compare"])
                r["reference"] = ref_name
                runs[name] = r
        out["runs"] = runs
    out["total_wall_s"] = round(time.perf_counter() - t_all, 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=int, default=60, help="solar days of the months run")
    ap.add_argument("--check-days", type=int, default=None,
                    help="days of each kill / S3 run (default: --days; other than --days, an "
                    "uninterrupted run of these days is the reference)")
    ap.add_argument("--kill-worker", action="store_true")
    ap.add_argument("--kill-client", action="store_true")
    ap.add_argument("--s3", action="store_true", help="the same run on a local moto S3")
    ap.add_argument("--no-months", action="store_true",
                    help="only the checks (their reference run of --check-days days)")
    ap.add_argument("--memory-limit", default="2GB", help="per dask worker")
    ap.add_argument("--work", default="out/months")
    ap.add_argument("--threads", type=int, default=None,
                    help="the nightly config's threads (instruments of a site-day at once: "
                    "with parallel: processes, tasks of the cluster); default: the config's")
    a = ap.parse_args()
    if a.threads is not None:  # the shipped config with its threads set, its paths unchanged
        global NIGHTLY
        cfg = yaml.safe_load(NIGHTLY.read_text())
        cfg["threads"] = a.threads
        NIGHTLY = Path(tempfile.mkdtemp(prefix="months-config-")) / NIGHTLY.name
        NIGHTLY.write_text(yaml.safe_dump(cfg, sort_keys=False))
    try:
        res = run(a.days, a.work, check_days=a.check_days, kill_worker=a.kill_worker,
                  kill_client=a.kill_client, s3=a.s3, memory_limit=a.memory_limit,
                  months=not a.no_months)
    except Exception as exc:  # noqa: BLE001 - a bench reports, it does not fail
        res = {"error": f"{type(exc).__name__}: {exc}"}
    print(json.dumps(res, indent=1, default=str))


if __name__ == "__main__":
    main()
