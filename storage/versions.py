"""Product versions of an archive: icechunk tags of complete runs and a ``current`` branch.

Every commit of a nightly run is on the ``main`` branch, which writers follow: while a run
reprocesses, ``main`` can show a site-day whose detection is new and whose motion is not yet.
When a run has finished every site-day it was asked for, :func:`publish_version` tags the
snapshot (``version-<code version>-<UTC stamp>``) and moves the ``current`` branch to it, in
that order; readers that open ``current`` (:func:`open_current`) therefore only ever see a
complete version, and the previous one until the new one is complete. :func:`gc` deletes old
version tags (never the one ``current`` points at), expires the snapshots older than a cut-off
and removes the chunks no kept snapshot references (icechunk ``expire_snapshots`` and
``garbage_collect``), so reprocessing a camera-month does not double the archive.

An archive opened on another branch (``archive.zarr#branch=bench-1``) has versions of its own:
tags ``<branch>.version-...`` and a ``<branch>.current`` branch, so a run on it never moves the
``current`` that readers of ``main`` see.
"""

from __future__ import annotations

import datetime as dt
import re
from typing import Any

import pandas as pd

from skycast import __version__
from skycast.errors import SkycastError

__all__ = ["CURRENT", "publish_version", "list_versions", "open_current", "gc"]

CURRENT = "current"
_PREFIX = "version-"


def _repo(arc):
    if arc.repo is None:
        raise SkycastError(f"{arc.url}: versions need the archive itself, not a fork")
    return arc.repo


def _branch(arc) -> str:
    from skycast.storage.repository import BRANCH

    return getattr(arc, "branch", BRANCH)


def _names(arc) -> tuple[str, str]:
    """The version tag prefix and the ``current`` branch of ``arc``'s branch."""
    from skycast.storage.repository import BRANCH

    b = _branch(arc)
    return (_PREFIX, CURRENT) if b == BRANCH else (f"{b}.{_PREFIX}", f"{b}.{CURRENT}")


def publish_version(arc, *, label: str | None = None) -> dict[str, str]:
    """Tag the newest snapshot of the archive's branch as a version and point ``current`` (of
    that branch, module docstring) at it.

    Returns ``{"version", "snapshot_id"}``.
    """
    repo = _repo(arc)
    prefix, current = _names(arc)
    snap = repo.lookup_branch(_branch(arc))
    stamp = pd.Timestamp.now("UTC").strftime("%Y%m%dT%H%M%S%fZ")
    name = prefix + re.sub(r"[^A-Za-z0-9._-]", "_", label or __version__) + "-" + stamp
    repo.create_tag(name, snap)
    if current in repo.list_branches():
        repo.reset_branch(current, snap)
    else:
        repo.create_branch(current, snap)
    return {"version": name, "snapshot_id": snap}


def list_versions(arc) -> list[dict[str, Any]]:
    """Version tags, oldest first: ``version``, ``snapshot_id``, ``written`` (UTC),
    ``current`` (whether ``current`` points at it)."""
    repo = _repo(arc)
    prefix, current = _names(arc)
    cur = repo.lookup_branch(current) if current in repo.list_branches() else None
    out = []
    for tag in repo.list_tags():
        if not tag.startswith(prefix):
            continue
        snap = repo.lookup_tag(tag)
        info = next(iter(repo.ancestry(snapshot_id=snap)))
        out.append({"version": tag, "snapshot_id": snap,
                    "written": pd.Timestamp(info.written_at).isoformat(),
                    "current": snap == cur})
    return sorted(out, key=lambda r: r["version"])


def open_current(arc):
    """A read-only Zarr store of the ``current`` version (``xr.open_zarr(store, group=...)``)."""
    repo = _repo(arc)
    current = _names(arc)[1]
    if current not in repo.list_branches():
        raise SkycastError(f"{arc.url}: no complete version yet (no '{current}' branch)")
    return repo.readonly_session(branch=current).store


def gc(arc, *, keep: int = 2, older_than_days: float = 7.0, dry_run: bool = False
       ) -> dict[str, Any]:
    """Remove old versions and what only they kept.

    Parameters
    ----------
    keep : the newest version tags kept (the one ``current`` points at is always kept)
    older_than_days : snapshots and unreferenced objects older than this [days] go
    dry_run : only say what would go

    Returns
    -------
    dict
        ``removed_versions``, ``kept_versions``, ``expired_snapshots``, ``deleted_chunks``,
        ``deleted_bytes`` (0 in a dry run for the last three, which icechunk does not
        predict for expiry).
    """
    if keep < 1:
        raise SkycastError("--keep: keep at least one version")
    repo = _repo(arc)
    vers = list_versions(arc)
    old = [v for v in vers[:-keep] if not v["current"]] if len(vers) > keep else []
    kept = [v["version"] for v in vers if v not in old]
    cut = dt.datetime.now(dt.UTC) - dt.timedelta(days=float(older_than_days))
    out: dict[str, Any] = {"removed_versions": [v["version"] for v in old],
                           "kept_versions": kept, "expired_snapshots": 0,
                           "deleted_chunks": 0, "deleted_bytes": 0, "dry_run": dry_run}
    if dry_run:
        summ = repo.garbage_collect(cut, dry_run=True)
        out.update(deleted_chunks=int(summ.chunks_deleted), deleted_bytes=int(summ.bytes_deleted))
        return out
    for v in old:
        repo.delete_tag(v["version"])
    out["expired_snapshots"] = len(repo.expire_snapshots(cut))
    summ = repo.garbage_collect(cut)
    out.update(deleted_chunks=int(summ.chunks_deleted), deleted_bytes=int(summ.bytes_deleted))
    return out
