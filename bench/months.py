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

The processes (cluster, Prefect server, moto S3, commands, memory sampling) are in
``bench/months_cluster.py``, what is read back from a run (digests, stage seconds, the
intervals table) in ``bench/months_products.py``; ``--threads N`` runs a copy of the nightly
config with its ``threads`` set (``run(..., nightly=PATH)``).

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
import sys
import tempfile
import threading
import time
from pathlib import Path

import pandas as pd
import yaml

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from bench.months_cluster import (  # noqa: E402, F401 - re-exported: the bench's processes
    BIN,
    S3_ENV,
    Cluster,
    MemorySampler,
    free_port,
    kill_busy_worker,
    moto_s3,
    prefect_server,
    run_cmd,
)
from bench.months_products import (  # noqa: E402, F401 - re-exported: the run's read-back
    SITE,
    _environ,
    _watch_for_checkpoint,
    day_seconds,
    digest,
    equal_products,
    interval_table,
    same_intervals,
)

NIGHTLY = REPO / "configs" / "nightly" / "twin-months.yaml"
EXPERIMENT = REPO / "configs" / "experiments" / "usi-vs-tsi-twin-months.yaml"
SCENE = REPO / "configs" / "twin" / "compare-usi-tsi-months.yaml"
FIRST_DAY = "2014-11-03"


def day_list(days: int, first: str = FIRST_DAY) -> list[str]:
    return [d.strftime("%Y-%m-%d") for d in pd.date_range(first, periods=days, freq="D")]


def scene_settings(nightly: Path = NIGHTLY) -> dict:
    """Cadence, window and image sizes of the months scene and the forecasts' issue interval
    of the nightly config ``nightly`` (stated in the output)."""
    sc = yaml.safe_load(SCENE.read_text())
    return {"scene": sc["id"], "cadence_s": sc["cadence_s"],
            "window_utc": f"{sc['start_hour_utc']:g} h + {sc['hours'] * 60:.0f} min",
            "image_size": {c["id"]: c["image_size"] for c in sc["cameras"]},
            "issue_every_s": yaml.safe_load(nightly.read_text())["sites"][0]["options"][
                "forecast"]["issue_every_s"]}


# ------------------------------------------------------------------ configs and commands

def write_experiment(work: Path, archive: str, days: list[str], name: str) -> Path:
    """The months experiment with this run's archive and days."""
    exp = yaml.safe_load(EXPERIMENT.read_text())
    exp.update({"archive": archive, "start": days[0], "end": days[-1]})
    p = work / f"experiment-{name}.yaml"
    p.write_text(yaml.safe_dump(exp, sort_keys=False))
    return p


def reprocess_cmd(archive: str, days: list[str], address: str,
                  nightly: Path = NIGHTLY) -> list[str]:
    return [str(BIN / "skycast"), "-q", "reprocess", "--archive", archive, "--config",
            str(nightly), "--start", days[0], "--end", days[-1], "--engine", "prefect",
            "--dask-address", address, "--json"]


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


# ------------------------------------------------------------------ the runs

def months_run(cluster: Cluster, env: dict, archive: str, days: list[str], work: Path,
               name: str, kill: str | None = None, nightly: Path = NIGHTLY) -> dict:
    """``skycast reprocess`` of the nightly config ``nightly`` over ``days`` on ``cluster``
    (optionally a worker or the client SIGKILLed once the middle day has checkpointed its
    ingest), then ``skycast compare``."""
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
    cmd = reprocess_cmd(archive, days, cluster.address, nightly)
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
        memory_limit: str = "2GB", months: bool = True, nightly: str | Path = NIGHTLY) -> dict:
    """The months run and the checks asked for (module docstring), each a ``skycast
    reprocess`` of the nightly config ``nightly``; returns the JSON object."""
    nightly = Path(nightly)
    work = Path(work)
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    from skycast.flows.runtime import configure_prefect

    configure_prefect(work / ".prefect")
    main_days = day_list(days)
    check = day_list(check_days or days)
    t_all = time.perf_counter()
    out: dict = {"days": days, **scene_settings(nightly), "memory_limit_per_worker": memory_limit,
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
                                        work, "months", nightly=nightly)
        checks = [k for k, on in (("worker", kill_worker), ("client", kill_client),
                                  ("s3", s3)) if on]
        if checks:
            if months and len(check) == len(main_days):
                ref_name = "months"
            else:
                ref_name = "reference"
                runs[ref_name] = months_run(cluster, env, str(work / "reference.zarr"),
                                            check, work, ref_name, nightly=nightly)
            ref = runs[ref_name]
            ref_digest = digest(ref["archive"], env)
            for k in checks:
                arc = "s3://skycast/months/archive.zarr" if k == "s3" else \
                    str(work / f"kill-{k}.zarr")
                name = "s3" if k == "s3" else f"kill_{k}"
                r = months_run(cluster, env, arc, check, work, name,
                               kill=None if k == "s3" else k, nightly=nightly)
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


def with_threads(nightly: Path, threads: int) -> Path:
    """A copy of the nightly config ``nightly`` with its ``threads`` set (its paths unchanged,
    the copy in a new temporary folder); returns the copy's path."""
    cfg = yaml.safe_load(nightly.read_text())
    cfg["threads"] = threads
    out = Path(tempfile.mkdtemp(prefix="months-config-")) / nightly.name
    out.write_text(yaml.safe_dump(cfg, sort_keys=False))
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
    nightly = NIGHTLY if a.threads is None else with_threads(NIGHTLY, a.threads)
    try:
        res = run(a.days, a.work, check_days=a.check_days, kill_worker=a.kill_worker,
                  kill_client=a.kill_client, s3=a.s3, memory_limit=a.memory_limit,
                  months=not a.no_months, nightly=nightly)
    except Exception as exc:  # noqa: BLE001 - a bench reports, it does not fail
        res = {"error": f"{type(exc).__name__}: {exc}"}
    print(json.dumps(res, indent=1, default=str))


if __name__ == "__main__":
    main()
