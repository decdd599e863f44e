"""A failed command's commits are undone (``skycast.storage.rollback``), never another writer's;
damaged repositories are reported naming the file (``skycast.storage.damage``)."""

from __future__ import annotations

import os

import pytest

from skycast.errors import BadInputError
from skycast.storage import rollback
from skycast.storage.archive import Archive
from skycast.storage.integrity import stored_digests
from skycast.storage.versions import list_versions, publish_version


@pytest.fixture
def command():
    rollback.begin()
    yield
    rollback.end()


def _stored(url: str) -> tuple:
    a = Archive(url, "r")
    return a.repo.lookup_branch("main"), sorted(a.repo.list_tags()), stored_digests(a)


def test_a_failed_command_leaves_the_archive_as_it_was(tmp_path, command):
    url = str(tmp_path / "a.zarr")
    rollback.end()
    Archive(url, "a").update_attrs("", {"before": 1})  # stored by an earlier command
    before = _stored(url)
    rollback.begin()
    a = Archive(url, "a")
    a.update_attrs("", {"step": 1})
    a.update_attrs("", {"step": 2})
    publish_version(a)
    assert _stored(url) != before
    assert rollback.rollback() == []
    assert _stored(url) == before and list_versions(Archive(url, "r")) == []


def test_an_archive_the_command_created_is_removed(tmp_path, command):
    url = str(tmp_path / "new.zarr")
    Archive(url, "a").update_attrs("", {"x": 1})
    assert os.path.isdir(url)
    assert rollback.rollback() == []
    assert not os.path.exists(url)


def test_another_writers_commit_is_never_undone(tmp_path, command):
    url = str(tmp_path / "a.zarr")
    rollback.end()
    Archive(url, "a")
    rollback.begin()
    Archive(url, "a").update_attrs("", {"ours": 1})
    mine = os.environ[rollback.RUN_ENV]
    os.environ[rollback.RUN_ENV] = "someone-else"
    Archive(url, "a").update_attrs("", {"theirs": 1})
    os.environ[rollback.RUN_ENV] = mine
    tip = Archive(url, "r").repo.lookup_branch("main")
    problems = rollback.rollback()
    assert len(problems) == 1 and "another writer" in problems[0]
    assert Archive(url, "r").repo.lookup_branch("main") == tip


def test_checkpointed_commands_keep_their_commits(tmp_path, command):
    url = str(tmp_path / "a.zarr")
    rollback.keep_checkpoints()
    Archive(url, "a").update_attrs("", {"stage": "done"})
    assert rollback.rollback() == []
    assert Archive(url, "r").root.attrs["stage"] == "done"


def test_a_repository_whose_latest_snapshot_is_gone_is_damaged_not_new(tmp_path):
    url = str(tmp_path / "a.zarr")
    Archive(url, "a").update_attrs("", {"x": 1})
    tip = Archive(url, "r").repo.lookup_branch("main")
    (tmp_path / "a.zarr" / "snapshots" / tip).unlink()
    for mode in ("r", "a"):
        with pytest.raises(BadInputError, match="damaged archive: cannot read its latest "
                           "snapshot") as err:
            Archive(url, mode)
        assert err.value.source.endswith(f"snapshots/{tip}")
    assert not (tmp_path / "a.zarr" / "snapshots" / tip).exists()  # nothing initialised over
