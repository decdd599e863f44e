"""The skycast archive: one icechunk repository of Zarr v3 groups for many sites.

Layout version 2 (``docs/ARCHIVE.md``)::

    /                                   attrs: layout_version, skycast_version, Conventions
    /<site>                             attrs: site (config as JSON), site_config_hash
    /<site>/images/<instrument>         image (slot, y, x, band) uint16; time (slot); band;
                                        scale_factor, provenance, ledger (slot)
    /<site>/previews/<instrument>       preview (slot, y, x, band) uint8; time (slot); band
    /<site>/sensors/<network>           (obs, station) variables; time (obs); station
    /<site>/products/<name>             xarray datasets written by later stages
    /<site>/calibrations/<instrument>   xarray datasets (camera models per validity period)
    /<site>/quarantine                  attrs: records (JSON list of {source, reason, kind, ...})

Every write is a transaction: it happens in an icechunk session and becomes visible in one commit
(all arrays at once) or not at all, so an exception, a full disk or a SIGKILL in the middle leaves
what is stored exactly as it was. Image slots and sensor rows are kept in arrival order (late
data is appended, never moved); the read methods return them sorted by time.

An archive object reads and commits on one branch of the repository: ``main``, or the one its
URL names (``archive.zarr#branch=bench-1``) or its ``branch`` argument names. Everything above
(transactions, runs, forks, the nightly locks and checkpoints, rollback) works the same on any
branch; :meth:`Archive.create_branch` makes a branch at another's tip, sharing its chunks.

This module holds the core (opening, sessions, transactions, groups, sites). Beside it:
:mod:`~skycast.storage.transactions` (commits under the local lock; :class:`ArchiveRun` and
:class:`ArchiveFork` for parallel writers, re-exported here), :mod:`~skycast.storage.branches`
and one module per kind of group: :mod:`~skycast.storage.image_cube`,
:mod:`~skycast.storage.sensor_tables`, :mod:`~skycast.storage.products`,
:mod:`~skycast.storage.quarantine`, :mod:`~skycast.storage.summary`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import icechunk
import pandas as pd
import xarray as xr
import zarr
from pydantic import BaseModel

from skycast import __version__
from skycast.config import SiteConfig, config_hash
from skycast.errors import SkycastError
from skycast.storage import rollback
from skycast.storage.branches import BranchesMixin
from skycast.storage.cf import cf_attrs, from_json_text, json_text
from skycast.storage.chunk_files import ChunkFileReleaser, releaser_for
from skycast.storage.damage import check_readable, fault_alarm, note_url
from skycast.storage.image_cube import IMAGE_COMPRESSORS, TIME_CHUNK, ImageCubeMixin
from skycast.storage.products import ProductsMixin
from skycast.storage.quarantine import QuarantineMixin
from skycast.storage.repository import (
    BRANCH,
    BRANCH_MARK,
    _local_path,
    _scheme,
    check_branch_name,
    location,
    open_repository,
    split_branch,
    with_branch,
)
from skycast.storage.sensor_tables import SensorTablesMixin
from skycast.storage.summary import SummaryMixin
from skycast.storage.transactions import ArchiveFork, ArchiveRun, locked_commit

__all__ = ["Archive", "ArchiveFork", "ArchiveRun", "LAYOUT_VERSION", "IMAGE_COMPRESSORS",
           "TIME_CHUNK", "open_archive"]

LAYOUT_VERSION = 2
"""2: icechunk repository, image slots and sensor rows in arrival order (1: plain Zarr v3)."""


def _json(obj: Any) -> Any:
    if isinstance(obj, BaseModel):
        return obj.model_dump(mode="json")
    return obj


class Archive(ImageCubeMixin, SensorTablesMixin, ProductsMixin, QuarantineMixin, SummaryMixin,
              BranchesMixin):
    """A multi-site skycast archive (an icechunk repository of Zarr v3 groups).

    Parameters
    ----------
    url : str
        Local path, ``memory://name`` (this process only), ``s3://bucket/prefix`` or
        ``gs://bucket/prefix``; a ``#branch=<name>`` suffix names the branch (default
        ``main``).
    mode : {"a", "r", "w"}
        ``a`` read/write, creating the archive if absent; ``r`` read only, at the snapshot that
        was newest when it was opened; ``w`` create, deleting an existing archive.
    storage_options : dict, optional
        Object-store options (``endpoint_url``, ``key``, ``secret``, ``region``, ``anon``).
    fork : ArchiveFork, optional
        Write into a run's fork instead of committing (a parallel worker of an
        :class:`ArchiveRun`).
    branch : str, optional
        The branch read and committed to (default: the one the URL names, else ``main``); it
        must exist (:meth:`create_branch`). :attr:`url` then names it, so that whatever the
        URL is handed to (stages, workers) opens the same branch.

    Notes
    -----
    Each write method is one transaction of its own unless it runs inside
    ``with archive.transaction(message):`` (one commit for all), in a run's ``run.archive`` or
    in a fork. On local paths commits from several processes at the same moment are not safe
    (icechunk's local storage has no atomic conditional write): parallel writers use forks, and
    one process commits.
    """

    def __init__(self, url: str, mode: str = "a", *, storage_options: dict | None = None,
                 fork: ArchiveFork | None = None, branch: str | None = None):
        if mode not in ("a", "r", "w"):
            raise ValueError(f"mode must be 'a', 'r' or 'w', not {mode!r}")
        loc, named = split_branch(str(url))
        if branch is not None and BRANCH_MARK in str(url) and check_branch_name(
                branch, loc) != named:
            raise SkycastError(f"{url}: the URL names branch {named!r}, the branch argument "
                               f"{branch!r}")
        self.branch = check_branch_name(branch, loc) if branch is not None else named
        if mode == "w" and self.branch != BRANCH:
            raise SkycastError(f"{url}: mode 'w' replaces the whole repository (every branch); "
                               f"open branch {self.branch!r} with mode 'a' or 'r'")
        self.url = with_branch(loc, self.branch)
        self.mode = mode
        self.storage_options = dict(storage_options or {})
        self._wsession: Any = None  # session writes go to (transaction, run head or fork)
        self._wroot: zarr.Group | None = None
        self._rsession: icechunk.Session | None = None
        self._rroot: zarr.Group | None = None
        self._cache: dict = {}
        if fork is not None:
            if mode == "r":
                raise ValueError("a fork is for writing: open it with mode 'a'")
            self.repo = None
            self._bind(fork.session)
            return
        note_url(loc)
        if mode != "r":
            rollback.note_open(self.url, self.storage_options)
        self.repo = open_repository(self.url, mode, self.storage_options)
        if mode != "r":
            rollback.note_repository(self.url, self.repo)
        if self.branch != BRANCH and self.branch not in self.repo.list_branches():
            raise SkycastError(f"{self.url}: no branch {self.branch!r} in the archive at {loc} "
                               "(make it with Archive.create_branch)")
        try:
            has_layout = "layout_version" in self._read_root().attrs
        except zarr.errors.GroupNotFoundError:  # a new repository, or a damaged one
            check_readable(self.url, self.repo, self.branch)
            if mode == "r":
                raise SkycastError(f"{self.url}: no skycast archive here (empty repository)"
                                   ) from None
            has_layout = False
        if mode != "r" and not has_layout:
            with self.transaction("create skycast archive"):
                self._wroot.attrs.update(cf_attrs({
                    "layout_version": LAYOUT_VERSION,
                    "skycast_version": __version__,
                    "title": "skycast sky-imager and ground-sensor archive",
                    "created": pd.Timestamp.now("UTC").isoformat(),
                }))
        lv = self.root.attrs.get("layout_version")
        if lv is not None and int(lv) > LAYOUT_VERSION:
            raise SkycastError(f"{self.url}: archive layout version {lv} is newer than this "
                               f"skycast ({LAYOUT_VERSION})")

    def __repr__(self) -> str:
        return f"Archive({self.url!r}, mode={self.mode!r})"

    @property
    def location(self) -> str:
        """The repository's URL (:attr:`url` without its branch)."""
        return location(self.url)

    @classmethod
    def _bound(cls, other: Archive, session: Any) -> Archive:
        """An archive object sharing ``other``'s repository whose writes go to ``session``."""
        new = cls.__new__(cls)
        new.url, new.mode, new.storage_options = other.url, "a", other.storage_options
        new.branch = other.branch
        new.repo = other.repo
        new._rsession = new._rroot = None
        new._cache = {}
        new._bind(session)
        return new

    def _chunk_releaser(self) -> ChunkFileReleaser | None:
        """Releaser of the chunk files this process writes here (local archives only)."""
        if _scheme(self.url) != "file":
            return None
        return releaser_for(_local_path(self.url))

    # -- sessions --------------------------------------------------------------------------

    @staticmethod
    def _wrap_store(store: Any) -> Any:
        """The store writes go through (tests wrap it to inject failures)."""
        return store

    @staticmethod
    def _commit_session(session: icechunk.Session, message: str) -> str:
        """Commit with rebase over non-conflicting commits made meanwhile (tests patch this)."""
        meta = {"skycast_version": __version__}
        if rollback.run_id():
            meta["skycast_run"] = rollback.run_id()
        fault_alarm()
        return session.commit(message, metadata=meta,
                              rebase_with=icechunk.ConflictDetector(), rebase_tries=20)

    def _bind(self, session: Any) -> None:
        self._wsession = session
        self._wroot = zarr.open_group(self._wrap_store(session.store), mode="a",
                                      zarr_format=3)
        self._cache = {}

    def _read_root(self) -> zarr.Group:
        if self._wroot is not None:  # inside a transaction: read what it wrote
            return self._wroot
        if self.mode != "r" or self._rsession is None:
            tip = self.repo.lookup_branch(self.branch)
            if self._rsession is None or self._rsession.snapshot_id != tip:
                session = self.repo.readonly_session(branch=self.branch)
                self._rroot = zarr.open_group(session.store, mode="r", zarr_format=3)
                self._rsession = session
                self._cache = {}
        return self._rroot

    @property
    def root(self) -> zarr.Group:
        """The root group as this archive object sees it now (read-your-writes in a transaction)."""
        return self._read_root()

    @property
    def store(self) -> Any:
        """The Zarr store of :attr:`root` (for ``xr.open_zarr(archive.store, group=...)``)."""
        return self._read_root().store

    @property
    def snapshot_id(self) -> str | None:
        """The committed snapshot this object reads (None inside a transaction)."""
        if self._wroot is not None:
            return None
        self._read_root()
        return self._rsession.snapshot_id

    def _writable(self) -> None:
        if self.mode == "r":
            raise SkycastError(f"{self.url}: archive opened read-only")

    @contextmanager
    def transaction(self, message: str) -> Iterator[Archive]:
        """Group writes into one commit: all become visible together, or none does.

        Nested calls join the outer transaction. Inside a run or a fork, writes join it (the run
        commits). An exception leaves the archive as it was and is re-raised.
        """
        self._writable()
        if self._wsession is not None:
            yield self
            return
        session = self.repo.writable_session(self.branch)
        self._bind(session)
        try:
            yield self
            if session.has_uncommitted_changes:
                locked_commit(session, message, self.url, self._commit_session)
        finally:
            self._wsession = self._wroot = None
            self._cache = {}

    def begin(self, message: str) -> ArchiveRun:
        """Open an :class:`ArchiveRun`: a transaction spanning parallel workers."""
        if self.repo is None:
            raise SkycastError(f"{self.url}: a fork cannot begin a run of its own")
        return ArchiveRun(self, message)

    @property
    def fork(self) -> ArchiveFork | None:
        """The fork this object writes into (hand it back to the run), None otherwise."""
        if self.repo is None and self._wsession is not None:
            return ArchiveFork(self.url, self.storage_options, self._wsession)
        return None

    # -- groups ----------------------------------------------------------------------------

    def _group(self, path: str) -> zarr.Group:
        try:
            g = self._read_root()[path]
        except KeyError:
            raise KeyError(f"{self.url}: no group /{path}") from None
        if not isinstance(g, zarr.Group):
            raise KeyError(f"{self.url}: /{path} is not a group")
        return g

    def _has(self, path: str) -> bool:
        try:
            self._read_root()[path]
        except KeyError:
            return False
        return True

    def _open_xr(self, path: str, **kw: Any) -> xr.Dataset:
        if not self._has(path):
            raise KeyError(f"{self.url}: no group /{path}")
        if self._wroot is not None:
            # a writable session cannot travel in a dask graph (a Dask worker's computations
            # would pickle it): read it lazily without dask
            kw.setdefault("chunks", None)
        return xr.open_zarr(self._read_root().store, group=path, zarr_format=3,
                            consolidated=False, **kw)

    @contextmanager
    def _write(self, message: str) -> Iterator[zarr.Group]:
        """The writable root group, inside the current transaction or a new one."""
        with self.transaction(message):
            yield self._wroot

    def _members(self, site: str, kind: str) -> list[str]:
        path = f"{site}/{kind}"
        if not self._has(path):
            return []
        return sorted(k for k, _ in self._group(path).groups())

    # -- sites -----------------------------------------------------------------------------

    def sites(self) -> list[str]:
        """Ids of the sites in the archive."""
        return sorted(k for k, _ in self._read_root().groups())

    def ensure_site(self, site_cfg: SiteConfig | str) -> None:
        """Create the ``/<site>`` group, storing the site config (JSON) in its attributes.

        A plain id creates a site without a config (for sensor-only networks); a config given
        later is added.
        """
        self._writable()
        sid = site_cfg if isinstance(site_cfg, str) else site_cfg.id
        have = self._group(sid).attrs if self._has(sid) else None
        if isinstance(site_cfg, SiteConfig):
            new = {"site": json_text(_json(site_cfg)), "site_config_hash": config_hash(site_cfg)}
            if have is not None and have.get("site_config_hash") == new["site_config_hash"]:
                return
        elif have is not None:
            return
        else:
            new = {"site": json_text({"id": sid}), "site_config_hash": ""}
        with self._write(f"site {sid}") as root:
            g = root.require_group(sid)
            g.attrs.update(cf_attrs({"title": f"skycast site {sid}", **new}))

    def _ensure_site_id(self, site: str) -> None:
        if site not in self.sites():
            self.ensure_site(site)

    def ensure_groups(self, paths: list[str]) -> list[str]:
        """Create the groups among ``paths`` that do not exist yet, in one transaction (so
        that parallel writers of products below them do not both create them and conflict);
        returns the paths created (:meth:`remove_empty_groups` takes them back)."""
        missing = [p for p in paths if not self._has(p)]
        if missing:
            with self._write(f"groups {', '.join('/' + p for p in missing)}") as root:
                for p in missing:
                    root.require_group(p)
        return missing

    def remove_empty_groups(self, paths: list[str]) -> list[str]:
        """Delete the groups among ``paths`` that hold nothing (no members, no attributes),
        deepest first, in one transaction; returns the paths removed."""
        gone = []
        with self._write("remove empty groups") as root:
            for p in sorted(paths, key=lambda q: -q.count("/")):
                if p in root:
                    g = root[p]
                    if not list(g.keys()) and not dict(g.attrs):
                        parent, _, name = p.rpartition("/")
                        del (root[parent] if parent else root)[name]
                        gone.append(p)
        return gone

    def update_attrs(self, path: str, attrs: dict[str, Any]) -> None:
        """Set attributes of a group (``""``: the root); dicts are stored as JSON text."""
        with self._write(f"attributes of /{path}") as root:
            g = root.require_group(path) if path else root
            g.attrs.update(cf_attrs(attrs, conventions=False))

    def site_config(self, site: str) -> SiteConfig | None:
        """The stored site config, None if the site was created from an id only."""
        d = dict(from_json_text(self._group(site).attrs.get("site"), {}) or {})
        return SiteConfig.model_validate(d) if "latitude" in d else None


def open_archive(url: str, mode: str = "r", **kw: Any) -> Archive:
    """Shorthand for :class:`Archive`."""
    return Archive(url, mode, **kw)
