"""The nightly run on a branch of an archive (``archive.zarr#branch=<name>``, as
``bench/nightly.py`` measures it): every stage reads and commits on the branch, its site-day lock
and checkpoints live there, and the source branch ``main`` keeps its snapshot and every stored
array bit for bit."""

from __future__ import annotations

import pytest

from skycast.flows.nightly import run_nightly_local
from skycast.nightly_config import NightlyConfig
from skycast.storage import nightly_state as state
from skycast.storage.archive import Archive
from skycast.storage.configs import load_config
from skycast.storage.integrity import stored_digests
from skycast.storage.versions import list_versions
from skycast.tasks import nightly as tn
from tests.flows.nightly_helpers import DAY, SITE, write_config


def test_a_nightly_run_on_a_branch_leaves_the_source_branch_unchanged(tmp_path):
    cfg = write_config(tmp_path, stages=["ingest", "calibrate", "detect", "motion", "report"])
    src = str(tmp_path / "src.zarr")
    run_nightly_local(src, cfg, DAY, DAY, stages=["ingest"])  # the images, on main
    before = Archive(src, "r")
    snap, digests, versions = before.snapshot_id, stored_digests(before), list_versions(before)
    assert any(k.startswith(f"{SITE}/images/u1/image/c/") for k in digests)

    work = Archive(src, "a").create_branch("bench")
    out = run_nightly_local(work, cfg, DAY, DAY)
    st = out["site_days"][0]["stages"]
    assert st["ingest"] == "resumed"  # its checkpoint came with the branch
    assert st["detect"] == st["motion"] == st["report"] == "done"
    assert out["version"]["version"].startswith("bench.version-")

    after = Archive(src, "r")
    assert after.snapshot_id == snap and stored_digests(after) == digests
    assert list_versions(after) == versions and not after._has(f"{SITE}/products/motion/u1")
    b = Archive(work, "r")
    assert b._has(f"{SITE}/products/cloud_class/u1") and b._has(f"{SITE}/products/motion/u1")
    cps = state.read_state(b, SITE, DAY)
    assert set(cps["checkpoints"]) >= {"ingest", "detect", "motion", "report"}
    assert cps["lock"] is None  # taken and released on the branch
    assert set(state.checkpoints(after, SITE, DAY)) == {"ingest"}


def test_the_site_day_lock_on_a_branch_is_the_branchs(tmp_path):
    cfg = write_config(tmp_path, stages=["report"])
    src = str(tmp_path / "a.zarr")
    Archive(src, "a")
    work = Archive(src, "a").create_branch("bench")
    cj = load_config(cfg, NightlyConfig).model_dump_json()
    other = {**state.new_owner(), "owner": "otherhost:1:abcd", "host": "otherhost"}
    state.acquire_lock(Archive(work, "a"), SITE, DAY, other)
    with pytest.raises(state.SiteDayLockedError, match="owner otherhost:1:abcd"):
        tn.run_site_day(work, cj, SITE, DAY)
    # main holds no lock of that site-day: a run there goes ahead
    assert state.read_state(Archive(src, "r"), SITE, DAY)["lock"] is None
    assert tn.run_site_day(src, cj, SITE, DAY)["stages"]["report"]["status"] == "done"
    assert state.read_state(Archive(work, "r"), SITE, DAY)["lock"]["owner"] == "otherhost:1:abcd"


def test_the_bench_reruns_on_a_fresh_branch_and_times_overlapping_calls(tmp_path):
    import threading
    import time

    import numpy as np

    from bench.nightly import _fresh_branch, _stored_mb
    from bench.nightly_cpu import _Timed

    src = str(tmp_path / "src.zarr")
    a = Archive(src, "a")
    a.ensure_site(SITE)
    a.update_attrs(SITE, {"x": 0})
    snap = Archive(src, "r").snapshot_id
    work, info = _fresh_branch(src, "bench-x")
    assert info == {"source_snapshot": snap, "old_branch_deleted_MB": 0.0}
    with Archive(work, "a").transaction("a product") as w:  # chunks only the branch holds
        w._wroot.require_group(f"{SITE}/products").create_array(
            "p", data=np.random.default_rng(0).random((256, 256)), chunks=(256, 256))
    assert _stored_mb(work, SITE)["products"] > 0.4 and "products" not in _stored_mb(src, SITE)
    work2, info2 = _fresh_branch(src, "bench-x")  # the rerun: the old branch and its chunks go
    assert work2 == work and info2["old_branch_deleted_MB"] > 0.4
    assert not Archive(work2, "r")._has(f"{SITE}/products")
    assert Archive(src, "r").snapshot_id == snap

    t = _Timed(lambda s: time.sleep(s))
    th = [threading.Thread(target=t, args=(0.5,)) for _ in range(2)]
    for x in th:
        x.start()
    for x in th:
        x.join()
    s = t.summary()
    assert s["calls"] == 2 and 0.5 <= s["wall_s"] < 0.9  # overlapping: counted once
    assert s["thread_cpu_s"] < 0.1  # sleeping costs no CPU
