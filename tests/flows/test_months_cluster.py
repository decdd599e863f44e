"""Months of the twin instrument comparison on a real Dask cluster (issue 24 item 2), through
``bench/months.py``'s functions: a ``dask scheduler`` and two ``dask worker`` processes on
loopback, ``skycast reprocess --engine prefect --dask-address`` over the days, then ``skycast
compare`` (per-day block sums merged, seed chapter 7, eq. 7.2 correlation and skill against
persistence). Reduced for the slow suite (stated in docs/NIGHTLY.md, "Months on a cluster"):
``MONTHS_DAYS`` days of the months scene, and ``CHECK_DAYS`` days for each of the SIGKILL of a
worker, the SIGKILL of the client and the run on a local moto S3, each compared with an
uninterrupted run of those days (every product array and attribute bit for bit, and the merged
intervals). Measured once (2026-12-24, 2 cores at load average 35-50 from other jobs): 2,230 s
wall, over the 30-minute aim; on a quieter machine it is several times shorter.
``SKYCAST_MONTHS_DAYS`` / ``SKYCAST_MONTHS_CHECK_DAYS`` make it longer."""

from __future__ import annotations

import json
import os

import pytest

from bench.months import run

pytestmark = pytest.mark.slow

MONTHS_DAYS = int(os.environ.get("SKYCAST_MONTHS_DAYS", "3"))
CHECK_DAYS = int(os.environ.get("SKYCAST_MONTHS_CHECK_DAYS", "1"))


def _complete(r: dict, days: int) -> None:
    assert r.get("reprocess", {}).get("rc") == 0 or r.get("rerun", {}).get("rc") == 0, r
    assert r["site_days_completed"] == days, r
    assert r["failed"] == [], r
    assert r["version"], r  # every site-day finished: the run published a version
    assert set(r["stages"]) <= {f"{s} {v}" for s in ("ingest", "detect", "motion", "forecast",
                                                     "report") for v in ("done", "resumed")}
    assert r["compare"]["rc"] == 0, r["compare"]


@pytest.mark.timeout(3600)
def test_months_on_a_cluster_kills_and_object_store(tmp_path):
    res = run(MONTHS_DAYS, tmp_path / "months", check_days=CHECK_DAYS, kill_worker=True,
              kill_client=True, s3=True)
    print(json.dumps(res, default=str), flush=True)
    runs = res["runs"]
    months = runs["months"]
    _complete(months, MONTHS_DAYS)
    assert months["memory_peak_MB"]["client"] > 50
    assert {"worker1", "worker2"} <= set(months["memory_peak_MB"])
    # the merged comparison: both cameras beat persistence's correlation at 10 min is not
    # asserted (a measurement); the table has every compared forecast and finite samples
    table = months["compare"]["table"]
    assert set(table["skill"]) >= {"USI", "TSI", "USI - TSI"}
    assert table["pearson"]["USI"]["600"][3] > 0
    for name in ("kill_worker", "kill_client", "s3"):
        r = runs[name]
        _complete(r, CHECK_DAYS)
        assert r["products_vs_uninterrupted"]["n_different"] == 0, (name, r)
        assert r["products_vs_uninterrupted"]["paths"] > 20
        assert r["intervals_equal_uninterrupted"] is True, name
    kw = runs["kill_worker"]["kill"]
    assert kw["was_busy"] and kw["workers_after"] == 2, kw  # a running worker died, and came back
    assert runs["kill_worker"]["lock_takeovers"], runs["kill_worker"]  # the rerun took the lock
    kc = runs["kill_client"]
    assert kc["reprocess"]["killed"] and kc["rerun"]["rc"] == 0, kc
    assert runs["s3"]["archive"].startswith("s3://")
