"""Archives on a named branch of the repository (``archive.zarr#branch=<name>``,
``docs/ARCHIVE.md``, "Branches"): writes, transactions, runs with forks, versions and the
rollback of a failed command act on that branch alone; ``main`` keeps its snapshot and every
stored key."""

from __future__ import annotations

import pickle

import numpy as np
import pandas as pd
import pytest

from skycast.config import InstrumentConfig, SiteConfig
from skycast.errors import SkycastError
from skycast.storage import rollback
from skycast.storage.archive import Archive
from skycast.storage.integrity import stored_digests
from skycast.storage.repository import BRANCH, location, split_branch, with_branch
from skycast.storage.versions import list_versions, publish_version

SITE = SiteConfig(id="testsite", latitude=32.88, longitude=-117.23, altitude_m=100,
                  camera_timezone="America/Los_Angeles")
INST = InstrumentConfig(id="cam1", site="testsite", image_size=(10, 8))
T = pd.date_range("2024-06-01 18:00", periods=4, freq="30s", tz="UTC")


def _img(v):
    return np.full((8, 10, 3), v, np.uint16)


def _source(url: str) -> Archive:
    """An archive with two images on main."""
    a = Archive(url, "w")
    a.ensure_site(SITE)
    with a.transaction("two images"):
        a.ensure_image_cube(SITE.id, INST, T[:2], height=8, width=10)
        for k, t in enumerate(T[:2]):
            a.write_image(SITE.id, "cam1", t, _img(k + 1))
    return a


def _main_state(url: str) -> tuple[str, dict]:
    a = Archive(location(url), "r")
    return a.snapshot_id, stored_digests(a)


def test_urls_name_branches_and_the_default_is_main(tmp_path):
    p = str(tmp_path / "a.zarr")
    assert split_branch(p) == (p, BRANCH)
    assert split_branch(f"{p}#branch=bench-1") == (p, "bench-1")
    assert with_branch(p, "main") == p and with_branch(f"{p}#branch=x", None) == p
    assert split_branch("s3://bucket/pre#branch=t.2") == ("s3://bucket/pre", "t.2")
    a = Archive(p, "a")
    assert a.branch == "main" and a.url == p and a.location == p
    assert Archive(f"{p}#branch=main", "r").url == p  # main named explicitly: the plain URL
    assert a.branches() == ["main"]
    with pytest.raises(SkycastError, match="branch name 'a/b'"):
        Archive(f"{p}#branch=a/b", "r")
    with pytest.raises(SkycastError, match="no branch 'nope'"):
        Archive(f"{p}#branch=nope", "r")
    with pytest.raises(SkycastError, match="no branch 'nope'"):
        Archive(p, "a", branch="nope")
    with pytest.raises(SkycastError, match="mode 'w' replaces the whole repository"):
        Archive(p, "w", branch="x")
    bu = a.create_branch("x")
    with pytest.raises(SkycastError, match="names branch 'x', the branch argument 'y'"):
        Archive(bu, "r", branch="y")
    with pytest.raises(SkycastError, match="exists already"):
        a.create_branch("x")
    with pytest.raises(SkycastError, match="is the one this archive uses"):
        a.create_branch("main")
    with pytest.raises(SkycastError, match="kept for versions"):
        a.create_branch("current")
    with pytest.raises(SkycastError, match="cannot be deleted"):
        a.delete_branch("main")
    with pytest.raises(SkycastError, match="archive opened read-only"):
        Archive(p, "r").create_branch("z")


def test_writes_on_a_branch_leave_main_unchanged(url):
    a = _source(url)
    before = _main_state(url)
    bu = a.create_branch("work")
    assert bu == f"{location(url)}#branch=work"
    b = Archive(bu, "a")
    assert b.branch == "work" and b.snapshot_id == before[0]  # made at main's tip
    assert stored_digests(b) == before[1]  # it shares everything stored so far
    # one-write transactions, a grouped transaction, a product, and an overwrite of an image
    b.update_attrs("", {"on_branch": 1})
    with b.transaction("more images"):
        b.ensure_image_cube(SITE.id, INST, T[2:], height=8, width=10)
        for t in T[2:]:
            b.write_image(SITE.id, "cam1", t, _img(7))
        b.write_image(SITE.id, "cam1", T[0], _img(9))
    assert b.images(SITE.id, "cam1").sizes["time"] == 4
    assert _main_state(url) == before
    m = Archive(url, "r")
    assert "on_branch" not in m.root.attrs and m.images(SITE.id, "cam1").sizes["time"] == 2
    np.testing.assert_array_equal(m.images(SITE.id, "cam1").image.values[:, 0, 0, 0], [1, 2])
    np.testing.assert_array_equal(Archive(bu, "r").images(SITE.id, "cam1").image.values[
        :, 0, 0, 0], [9, 2, 7, 7])
    assert [h["message"] for h in b.history(3)] == ["more images", "attributes of /",
                                                     "two images"]
    # and main goes on as before, without the branch's commits
    Archive(url, "a").update_attrs("", {"on_main": 1})
    assert "on_main" not in Archive(bu, "r").root.attrs
    assert "on_branch" not in Archive(url, "r").root.attrs


def test_a_failed_transaction_on_a_branch_leaves_it_and_main_as_they_were(url):
    a = _source(url)
    b = Archive(a.create_branch("work"), "a")
    b.update_attrs("", {"x": 1})
    main0, br0 = _main_state(url), (b.snapshot_id, stored_digests(b))
    with pytest.raises(KeyboardInterrupt), b.transaction("interrupted"):
        b.ensure_image_cube(SITE.id, INST, T[2:], height=8, width=10)
        b.write_image(SITE.id, "cam1", T[2], _img(5))
        raise KeyboardInterrupt("killed")
    assert (b.snapshot_id, stored_digests(b)) == br0 and _main_state(url) == main0


def test_a_run_with_forks_commits_once_on_its_branch(url):
    a = _source(url)
    before = _main_state(url)
    bu = a.create_branch("work")
    run = Archive(bu, "a").begin("parallel")
    run.archive.ensure_image_cube(SITE.id, INST, T[2:], height=8, width=10)
    forks = [run.fork() for _ in T[2:]]
    copy = (lambda f: f) if url.startswith("memory://") else (
        lambda f: pickle.loads(pickle.dumps(f)))  # as a Dask worker gets and returns it
    for k, (t, f) in enumerate(zip(T[2:], forks, strict=True)):
        w = Archive(bu, "a", fork=copy(f))
        assert w.branch == "work" and w.url == bu
        w.write_image(SITE.id, "cam1", t, _img(10 + k))
        forks[k] = copy(w.fork)
    run.merge(forks)
    run.commit()
    ds = Archive(bu, "r").images(SITE.id, "cam1")
    np.testing.assert_array_equal(ds.image.values[:, 0, 0, 0], [1, 2, 10, 11])
    assert Archive(bu, "r").history(1)[0]["message"] == "parallel"
    assert _main_state(url) == before


def test_versions_of_a_branch_are_its_own_and_go_with_it(url):
    a = _source(url)
    publish_version(a)
    main_versions = list_versions(a)
    b = Archive(a.create_branch("work"), "a")
    b.update_attrs("", {"x": 1})
    v = publish_version(b)
    assert v["version"].startswith("work.version-") and v["snapshot_id"] == b.snapshot_id
    assert list_versions(Archive(url, "r")) == main_versions  # main's current did not move
    assert [r["version"] for r in list_versions(b)] == [v["version"]]
    assert {"work", "work.current"} <= set(a.branches())
    a.delete_branch("work")
    assert a.branches() == ["current", "main"]
    assert not [t for t in a.repo.list_tags() if t.startswith("work.")]
    url2 = a.create_branch("work")  # a rerun starts from main's tip again
    assert Archive(url2, "r").snapshot_id == Archive(url, "r").snapshot_id


def test_rollback_of_a_failed_command_on_a_branch(tmp_path):
    url = str(tmp_path / "a.zarr")
    a = _source(url)
    kept = a.create_branch("kept")
    Archive(kept, "a").update_attrs("", {"k": 1})
    gone = a.create_branch("gone")
    tips = {b: a.repo.lookup_branch(b) for b in a.branches()}
    before = _main_state(url)
    rollback.begin()
    try:
        Archive(kept, "a").update_attrs("", {"k": 2})  # committed on an existing branch
        Archive(url, "a").delete_branch("gone")  # a branch the command deleted
        new = Archive(url, "a").create_branch("new")  # and one it made, then wrote
        Archive(new, "a").update_attrs("", {"n": 1})
        publish_version(Archive(new, "a"))
        assert rollback.rollback() == []
    finally:
        rollback.end()
    a = Archive(url, "r")
    assert {b: a.repo.lookup_branch(b) for b in a.branches()} == tips
    assert Archive(kept, "r").root.attrs["k"] == 1 and Archive(gone, "r").branch == "gone"
    assert not [t for t in a.repo.list_tags() if t.startswith("new.")]
    assert _main_state(url) == before


def test_rollback_never_undoes_another_writers_commit_on_a_branch(tmp_path):
    import os

    url = str(tmp_path / "a.zarr")
    bu = _source(url).create_branch("work")
    rollback.begin()
    try:
        Archive(bu, "a").update_attrs("", {"ours": 1})
        mine = os.environ[rollback.RUN_ENV]
        os.environ[rollback.RUN_ENV] = "someone-else"
        Archive(bu, "a").update_attrs("", {"theirs": 1})
        os.environ[rollback.RUN_ENV] = mine
        tip = Archive(bu, "r").snapshot_id
        problems = rollback.rollback()
    finally:
        rollback.end()
    assert len(problems) == 1 and "branch work holds commits of another writer" in problems[0]
    assert Archive(bu, "r").snapshot_id == tip
