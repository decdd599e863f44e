"""One command, one outcome: a failed ``skycast`` command leaves every archive it wrote as it was.

Each write of the archive is already a transaction (``docs/ARCHIVE.md``), but a command makes
several of them: ``detect`` commits the product template and then one commit per block of
images, ``compare`` commits forecasts before it verifies them, ``reprocess`` tags a version at
the end. :func:`begin` (called by the command line before a verb runs) gives the command a run
id that every commit of this process and of its Dask workers carries in its metadata
(``skycast_run``; workers inherit it through ``SKYCAST_RUN_ID``); every archive the command opens
for writing records its branches, tags and whether it existed at all, the first time it is
opened (:func:`note_open`). When the command fails, :func:`rollback` returns each branch to the
snapshot it pointed at before the command (a branch it deleted is made again there, one it made
is deleted), deletes the tags the command made and removes a local
archive the command itself created; it does so only where every commit since then carries this
command's run id (another writer's commits are never undone: then the archive is left as it is
and the message says so). The chunk files of the undone commits stay on disk, referenced by no
snapshot, until ``skycast gc`` removes them; they are not part of the archive's content.

A SIGKILL cannot run this code: what a killed command committed stays, and each verb's rerun
resumes from it (its commits are checkpoints: ``detect`` blocks, nightly stages) or redoes it.

Verbs whose commits are documented checkpoints of a long run (``reprocess``, ``nightly run``)
call :func:`keep_checkpoints`: a failure there keeps the finished site-days' stages so that the
rerun resumes, as ``docs/NIGHTLY.md`` describes.
"""

from __future__ import annotations

import os
import shutil
import uuid
from dataclasses import dataclass, field
from typing import Any

__all__ = ["RUN_ENV", "begin", "end", "run_id", "note_open", "rollback", "keep_checkpoints"]

RUN_ENV = "SKYCAST_RUN_ID"
"""Environment variable carrying the run id to this process's children (Dask workers)."""


@dataclass
class _Opened:
    url: str
    storage_options: dict
    existed: bool  # a local folder (or a repository elsewhere) was there before the command
    branches: dict[str, str] = field(default_factory=dict)
    tags: set[str] = field(default_factory=set)


_STATE: dict[str, Any] = {"active": False, "keep": False, "opened": {}}


def begin() -> str:
    """Start a command: a new run id (also in ``$SKYCAST_RUN_ID``), nothing recorded yet."""
    rid = uuid.uuid4().hex
    os.environ[RUN_ENV] = rid
    _STATE.update(active=True, keep=False, opened={})
    return rid


def end() -> None:
    """Forget the command's records (its commits stay)."""
    os.environ.pop(RUN_ENV, None)
    _STATE.update(active=False, keep=False, opened={})


def run_id() -> str | None:
    """The run id commits carry (None outside a command)."""
    return os.environ.get(RUN_ENV) or None


def keep_checkpoints() -> None:
    """This command's commits are checkpoints a rerun resumes from: never undo them."""
    _STATE["keep"] = True


def _local(url: str) -> str | None:
    from skycast.storage.repository import _local_path, _scheme

    return str(_local_path(url)) if _scheme(url) == "file" else None


def _key(url: str) -> str:
    """Records are per repository: a URL naming one of its branches shares the record."""
    from skycast.storage.repository import location

    return location(url)


def note_open(url: str, storage_options: dict | None) -> None:
    """Before an archive is opened for writing: whether it exists (once per repository and
    command, whichever branch the URL names: the record holds every branch)."""
    url = _key(url)
    if not _STATE["active"] or url in _STATE["opened"]:
        return
    p = _local(url)
    existed = os.path.exists(p) if p is not None else True
    _STATE["opened"][url] = _Opened(url, dict(storage_options or {}), existed)


def note_repository(url: str, repo: Any) -> None:
    """After the repository opened: its branches and tags as they were before any write."""
    rec = _STATE["opened"].get(_key(url)) if _STATE["active"] else None
    if rec is None or rec.branches or rec.tags:
        return
    try:
        rec.branches = {b: repo.lookup_branch(b) for b in repo.list_branches()}
        rec.tags = set(repo.list_tags())
    except Exception:  # noqa: BLE001 - an unreadable repository: nothing to return to
        rec.branches, rec.tags = {}, set()


def _ours(repo: Any, branch: str, start: str, rid: str) -> bool:
    """Whether every commit on ``branch`` after ``start`` carries run id ``rid``."""
    for snap in repo.ancestry(branch=branch):
        if snap.id == start:
            return True
        if (snap.metadata or {}).get("skycast_run") != rid:
            return False
    return False  # ``start`` is no ancestor (the branch was reset by someone else)


def rollback() -> list[str]:
    """Undo this command's commits in every archive it opened for writing (module docstring).

    Returns one line per archive that could not be returned to its state (empty: all were).
    """
    from skycast.storage.repository import delete_repository, open_repository

    rid = run_id()
    if not _STATE["active"] or _STATE["keep"] or rid is None:
        return []
    problems = []
    for rec in list(_STATE["opened"].values()):
        try:
            p = _local(rec.url)
            if not rec.existed:
                if p is not None and os.path.isdir(p):
                    shutil.rmtree(p)
                elif p is None:
                    delete_repository(rec.url, rec.storage_options)
                continue
            if p is not None and not os.path.isdir(p):
                continue
            repo = open_repository(rec.url, "r", rec.storage_options)
            for tag in set(repo.list_tags()) - rec.tags:
                if _made_by(repo, repo.lookup_tag(tag), rec.branches, rid):
                    repo.delete_tag(tag)
            now = repo.list_branches()
            for branch in sorted(set(rec.branches) - now):  # deleted by the command
                repo.create_branch(branch, rec.branches[branch])
            for branch in now:
                tip = repo.lookup_branch(branch)
                start = rec.branches.get(branch)
                if start == tip:
                    continue
                if start is None:  # a branch the command made
                    if _made_by(repo, tip, rec.branches, rid):
                        repo.delete_branch(branch)
                    continue
                if _ours(repo, branch, start, rid) or _moved_within(repo, branch, start, rec,
                                                                    rid):
                    repo.reset_branch(branch, start)
                else:
                    problems.append(f"{rec.url}: branch {branch} holds commits of another "
                                    "writer made while this command ran; left as it is")
        except Exception as exc:  # noqa: BLE001 - report, never hide the command's own error
            problems.append(f"{rec.url}: could not undo this command's commits ({exc})")
    return problems


def _made_by(repo: Any, tip: str, branches: dict[str, str], rid: str) -> bool:
    meta = next(iter(repo.ancestry(snapshot_id=tip))).metadata or {}
    return meta.get("skycast_run") == rid or tip in branches.values()


def _moved_within(repo: Any, branch: str, start: str, rec: _Opened, rid: str) -> bool:
    """A branch (``current``) moved by this command to a snapshot of this command's commits."""
    from skycast.storage.repository import BRANCH

    if branch == BRANCH:
        return False
    tip = repo.lookup_branch(branch)
    meta = next(iter(repo.ancestry(snapshot_id=tip))).metadata or {}
    return meta.get("skycast_run") == rid
