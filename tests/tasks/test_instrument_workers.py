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
