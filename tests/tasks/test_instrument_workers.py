"""The nightly run's instrument worker processes (``skycast.tasks.instrument_workers``): a
killed site-day process leaves no worker behind that could go on writing into the archive.
Proved by killing one (SIGKILL) while its workers run, not by argument."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

SCRIPT = textwrap.dedent("""
    import json, logging, os, sys, time
    from skycast.tasks.instrument_workers import InstrumentPool

    def work(inst):
        with open(os.path.join(sys.argv[1], inst), "w") as fh:
            fh.write(str(os.getpid()))
        time.sleep(120)
        return {}

    pool = InstrumentPool(2, logging.getLogger("t"))
    pool.map(["a", "b"], work)
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_workers_die_with_a_killed_site_day_process(tmp_path):
    p = subprocess.Popen([sys.executable, "-c", SCRIPT, str(tmp_path)])
    try:
        t0 = time.monotonic()
        while not ((tmp_path / "a").exists() and (tmp_path / "b").exists()):
            assert time.monotonic() - t0 < 120, "the workers did not start"
            assert p.poll() is None, "the site-day process ended early"
            time.sleep(0.2)
        time.sleep(0.2)
        pids = [int((tmp_path / n).read_text()) for n in ("a", "b")]
        assert all(_alive(pid) for pid in pids)
        assert p.pid not in pids  # the work runs in other processes
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
        t0 = time.monotonic()
        while any(_alive(pid) for pid in pids) and time.monotonic() - t0 < 20:
            time.sleep(0.2)
        assert not any(_alive(pid) for pid in pids), json.dumps(pids)
    finally:
        if p.poll() is None:
            p.kill()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (dead, not yet reaped by init) counts as gone
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("n_items", [0, 1, 2, 5, 7, 240])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_contiguous_parts_join_to_the_items(n_items, n):
    from skycast.tasks.nightly_context import contiguous_parts

    items = list(range(n_items))
    parts = contiguous_parts(items, n)
    assert len(parts) == max(1, min(n, n_items))
    assert [x for p in parts for x in p] == items
    sizes = [len(p) for p in parts]
    assert max(sizes) - min(sizes) <= 1


def _then_in_order(url: str, parallel: str) -> None:
    """Preparations and their parts by key, in order; a failing part or preparation raised as
    itself (preparations first)."""
    from skycast.tasks.nightly_context import per_instrument_then
    from tests.flows.nightly_helpers import stage_context

    ctx = stage_context(url, parallel)

    def prepare(inst: str) -> dict:
        if inst == "bad":
            raise ValueError("preparation of bad failed")
        time.sleep(0.3 if inst == "slow" else 0.0)
        return {"n": {"slow": 1, "fast": 3, "none": 0, "badpart": 2}[inst]}

    def split(inst: str, p: dict) -> dict:
        return {f"{inst}#{k}": (inst, k) for k in range(p["n"])}

    def run_part(key: str, payload: tuple) -> str:
        if payload == ("badpart", 1):
            raise RuntimeError(f"part {key} failed")
        return f"{payload[0]}:{payload[1]}"

    try:
        prepared, parts = per_instrument_then(ctx, ["slow", "fast", "none"], prepare, split,
                                              run_part)
        assert prepared == {"slow": {"n": 1}, "fast": {"n": 3}, "none": {"n": 0}}
        assert list(parts.items()) == [("slow#0", "slow:0"), ("fast#0", "fast:0"),
                                       ("fast#1", "fast:1"), ("fast#2", "fast:2")]
        with pytest.raises(RuntimeError, match="part badpart#1 failed"):
            per_instrument_then(ctx, ["fast", "badpart"], prepare, split, run_part)
        with pytest.raises(ValueError, match="preparation of bad failed"):
            per_instrument_then(ctx, ["badpart", "bad"], prepare, split, run_part)
    finally:
        ctx.close()


@pytest.mark.parametrize("parallel", ["threads", "processes"])
def test_parts_follow_their_own_preparation(tmp_path, parallel):
    _then_in_order(str(tmp_path / "a.zarr"), parallel)


def test_parts_on_a_dask_worker_go_to_the_cluster(tmp_path):
    from distributed import Client

    with Client(processes=False, n_workers=1, threads_per_worker=2,
                dashboard_address=None) as client:
        client.submit(_then_in_order, str(tmp_path / "d.zarr"), "processes",
                      pure=False).result()
