"""The nightly flow on a real Dask cluster (a ``dask scheduler`` and two ``dask worker``
processes on loopback, started here), its Prefect artifact, and a SIGKILL of the run."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from skycast.storage import nightly_state as state
from skycast.storage.archive import Archive
from tests.flows.nightly_helpers import DAY, SITE, TINY, write_config

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent


def _two_site_config(tmp_path) -> str:
    cfg_path = write_config(tmp_path, stages=["ingest", "detect", "motion", "report"])
    other = {**TINY, "id": "tiny-b", "site": {**TINY["site"], "id": "tiny-b"}}
    (tmp_path / "b.yaml").write_text(yaml.safe_dump(other))
    cfg = yaml.safe_load(open(cfg_path))
    cfg["sites"].append({"id": "tiny-b", "sources": [{"kind": "twin",
                                                      "scene": str(tmp_path / "b.yaml")}]})
    Path(cfg_path).write_text(yaml.safe_dump(cfg))
    return cfg_path


@pytest.fixture
def prefect_api(monkeypatch):
    """One Prefect server for this process and the Dask workers (as `prefect server start`)."""
    from prefect.server.api.server import SubprocessASGIServer
    from prefect.settings import PREFECT_API_URL, temporary_settings

    server = SubprocessASGIServer()
    server.start(timeout=180)
    monkeypatch.setenv("PREFECT_API_URL", server.api_url)
    with temporary_settings({PREFECT_API_URL: server.api_url}):
        yield server.api_url
    server.stop()


@pytest.fixture
def dask_cluster(tmp_path, prefect_api):
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PREFECT_API_URL": prefect_api}
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--scheduler-file",
                               str(sched_file)], env=env, stderr=subprocess.DEVNULL)]
    t0 = time.time()
    while not sched_file.exists() and time.time() - t0 < 60:
        time.sleep(0.2)
    address = json.loads(sched_file.read_text())["address"]
    for _ in range(2):
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nthreads", "1",
                                       "--no-dashboard", "--memory-limit", "2GB"], env=env,
                                      stderr=subprocess.DEVNULL))
    from distributed import Client

    with Client(address, timeout=60) as c:
        c.wait_for_workers(2, timeout=120)
    yield address
    for p in procs[::-1]:
        p.terminate()
    for p in procs:
        p.wait(timeout=30)


def test_nightly_flow_on_an_existing_cluster_publishes_its_report(tmp_path, dask_cluster,
                                                                  prefect_api):
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

    from skycast.flows.nightly import ARTIFACT_KEY, run_nightly, run_nightly_local

    cfg = _two_site_config(tmp_path)
    url = str(tmp_path / "a.zarr")
    out = run_nightly(url, cfg, DAY, DAY, dask_address=dask_cluster)
    assert {(d["site"], d["stages"]["motion"]) for d in out["site_days"]} == {
        (SITE, "done"), ("tiny-b", "done")}
    with get_client(sync_client=True) as client:
        arts = client.read_artifacts(artifact_filter=ArtifactFilter(
            key=ArtifactFilterKey(any_=[ARTIFACT_KEY])))
    assert arts and "skycast nightly: tiny-b, solar day 2024-05-01" in arts[0].data
    # the same products as a run in one process
    ref = str(tmp_path / "ref.zarr")
    run_nightly_local(ref, cfg, DAY, DAY, sites=[SITE])
    assert state.content_digest(Archive(url, "r"), SITE) == \
        state.content_digest(Archive(ref, "r"), SITE)


def _reprocess(url: str, cfg: str) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / "skycast"), "-q", "reprocess", "--archive", url,
                             "--config", cfg, "--start", DAY, "--end", DAY],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


@pytest.mark.parametrize("kill_after_s", [float(x) for x in
                                          os.environ.get("SKYCAST_KILL_SWEEP", "6,12").split(",")])
def test_sigkill_of_the_run_then_rerun_equals_an_uninterrupted_run(tmp_path, kill_after_s):
    cfg = write_config(tmp_path, stages=["ingest", "detect", "motion", "report"])
    ref = str(tmp_path / "ref.zarr")
    p = _reprocess(ref, cfg)
    assert p.wait(timeout=600) == 0, p.stderr.read().decode()
    url = str(tmp_path / "cut.zarr")
    p = _reprocess(url, cfg)
    time.sleep(kill_after_s)
    p.send_signal(signal.SIGKILL)
    p.wait()
    p = _reprocess(url, cfg)  # the dead run's lock is taken over (same host, no process)
    err = p.communicate(timeout=600)[1].decode()
    assert p.returncode == 0, err
    assert state.content_digest(Archive(url, "r"), SITE) == \
        state.content_digest(Archive(ref, "r"), SITE)


def _check_current_is_complete(url: str) -> None:
    """The archive opens; if ``current`` exists, every stage of the day is finished in it."""
    import zarr

    from skycast.storage.versions import list_versions, open_current

    arc = Archive(url, "r")
    if SITE in arc.sites():
        state.content_digest(arc, SITE)  # every array and attribute reads
    if any(v["current"] for v in list_versions(arc)):
        g = zarr.open_group(open_current(arc), mode="r")[state.state_path(SITE, DAY)]
        assert set(json.loads(g.attrs["checkpoints"])) == {"ingest", "detect", "motion",
                                                           "report"}


@pytest.mark.timeout(int(os.environ.get("SKYCAST_KILL_SWEEP_TIMEOUT_S", "7200")))
def test_kill_sweep_every_resume_completes_and_products_equal(tmp_path):
    """SIGKILL ``skycast reprocess`` at random moments, ``SKYCAST_KILL_SWEEP_N`` times (50 by
    default), resuming after each kill on the same archive (a fresh archive every 5 kills);
    after every kill the archive opens and ``current`` never shows a version until a run
    completed; every final rerun completes with products equal to an uninterrupted run's."""
    import random

    from skycast.storage.versions import list_versions

    n_kills = int(os.environ.get("SKYCAST_KILL_SWEEP_N", "50"))
    cfg = write_config(tmp_path, stages=["ingest", "detect", "motion", "report"])
    ref = str(tmp_path / "ref.zarr")
    t0 = time.time()
    p = _reprocess(ref, cfg)
    assert p.wait(timeout=600) == 0, p.stderr.read().decode()
    t_run = time.time() - t0
    ref_digest = state.content_digest(Archive(ref, "r"), SITE)
    rng = random.Random(13)
    kills = reruns = mismatches = 0
    while kills < n_kills:
        url = str(tmp_path / f"cut{kills}.zarr")
        for _ in range(min(5, n_kills - kills)):
            p = _reprocess(url, cfg)
            time.sleep(rng.uniform(0.5, t_run))
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
                kills += 1
            p.wait()
            if os.path.isdir(url) and (Path(url) / "refs").exists():
                _check_current_is_complete(url)
        p = _reprocess(url, cfg)
        err = p.communicate(timeout=600)[1].decode()
        assert p.returncode == 0, err
        reruns += 1
        mismatches += state.content_digest(Archive(url, "r"), SITE) != ref_digest
        print(f"kills {kills}, final reruns {reruns}, mismatches {mismatches}", flush=True)
        assert any(v["current"] for v in list_versions(Archive(url, "r")))
        shutil.rmtree(url)
    print(json.dumps({"kills": kills, "final_reruns_completed": reruns,
                      "mismatches": mismatches}))
    assert mismatches == 0


def test_sigkill_of_a_dask_worker_the_flow_completes(tmp_path, dask_cluster, prefect_api):
    """A worker SIGKILLed mid-run: Dask reruns its site-day on the other worker, which takes
    over the dead process's lock and resumes from the checkpoints."""
    import threading

    from distributed import Client

    from skycast.flows.nightly import run_nightly, run_nightly_local

    cfg = _two_site_config(tmp_path)
    url = str(tmp_path / "a.zarr")
    with Client(dask_cluster) as c:
        pids = list(c.run(os.getpid).values())

    def kill_one():
        # as soon as one site-day has committed its ingest checkpoint, SIGKILL both workers
        # (each runs one site-day); their nannies start new ones
        t0 = time.time()
        while time.time() - t0 < 300:
            try:
                arc = Archive(url, "r")
                if any(state.checkpoints(arc, s, DAY).get("ingest") for s in arc.sites()
                       if arc._has(state.state_path(s, DAY))):
                    break
            except Exception:  # noqa: BLE001 - the archive may not exist yet
                pass
            time.sleep(0.3)
        for pid in pids:
            os.kill(pid, signal.SIGKILL)

    th = threading.Thread(target=kill_one)
    th.start()
    out = run_nightly(url, cfg, DAY, DAY, dask_address=dask_cluster)
    th.join()
    assert {d["stages"]["report"] for d in out["site_days"]} <= {"done", "resumed"}
    with Client(dask_cluster) as c:
        assert not set(pids) & set(c.run(os.getpid).values())  # the killed workers are gone
    # the rerun site-days found the dead workers' locks and took them over
    assert any("no longer exists" in (d["lock_takeover"] or "") for d in out["site_days"])
    ref = str(tmp_path / "ref.zarr")
    run_nightly_local(ref, cfg, DAY, DAY)
    for site in (SITE, "tiny-b"):
        assert state.content_digest(Archive(url, "r"), site) == \
            state.content_digest(Archive(ref, "r"), site)


def test_nightly_run_on_an_object_store(tmp_path, monkeypatch):
    """The archive on S3 (a local moto server): every stage opens it by URL, credentials and
    endpoint from the environment as on a cluster; the products equal a local archive's."""
    import socket

    moto_server = pytest.importorskip("moto.server")
    boto3 = pytest.importorskip("boto3")
    from skycast.flows.nightly import run_nightly_local
    from skycast.storage.versions import list_versions

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=port)
    server.start()
    try:
        ep = f"http://127.0.0.1:{port}"
        boto3.client("s3", endpoint_url=ep, aws_access_key_id="testing",
                     aws_secret_access_key="testing", region_name="us-east-1").create_bucket(
            Bucket="skycast")
        for k, v in {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
                     "AWS_REGION": "us-east-1", "AWS_ENDPOINT_URL": ep,
                     "AWS_ALLOW_HTTP": "true"}.items():
            monkeypatch.setenv(k, v)
        cfg = write_config(tmp_path, stages=["ingest", "detect", "report"])
        url = "s3://skycast/nightly/a.zarr"
        out = run_nightly_local(url, cfg, DAY, DAY)
        assert out["site_days"][0]["stages"] == {"ingest": "done", "detect": "done",
                                                 "report": "done"}
        again = run_nightly_local(url, cfg, DAY, DAY)
        assert set(again["site_days"][0]["stages"].values()) == {"resumed"}
        assert [v["current"] for v in list_versions(Archive(url, "r"))] == [False, True]
        ref = str(tmp_path / "ref.zarr")
        run_nightly_local(ref, cfg, DAY, DAY)
        assert state.content_digest(Archive(url, "r"), SITE) == \
            state.content_digest(Archive(ref, "r"), SITE)
    finally:
        server.stop()
