"""Where an archive lives: an icechunk repository on a local path, in memory or on an object store.

An archive URL is a local path (``archive.zarr``, ``file:///data/archive.zarr``), ``memory://name``
(one process, for tests), ``s3://bucket/prefix`` or ``gs://bucket/prefix``. :func:`open_repository`
turns it into an :class:`icechunk.Repository`; everything above this module sees only the
repository, its sessions and their Zarr stores (``docs/ARCHIVE.md``, "Transactions").

Object-store options come as fsspec-style ``storage_options`` so that URLs and options written for
the archive's earlier (plain Zarr) layout keep working: ``endpoint_url`` (or
``client_kwargs={"endpoint_url": ...}``), ``key``/``secret``/``token``, ``region``, ``anon``.
Without keys the credentials come from the environment (``AWS_ACCESS_KEY_ID``, ...).

A URL may name a branch of the repository other than ``main`` with a ``#branch=<name>`` suffix
(``archive.zarr#branch=bench-1``, ``s3://bucket/a#branch=test``): everything that opens the
archive by URL then reads and commits on that branch (:func:`split_branch`); without it, on
``main``. A branch is made from another one's tip with :meth:`Archive.create_branch
<skycast.storage.archive.Archive.create_branch>`: it shares every stored chunk with it, and
commits on one never change the other.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path
from typing import Any

import icechunk

from skycast.errors import SkycastError, UsagePathError

__all__ = ["BRANCH", "BRANCH_MARK", "open_repository", "v1_layout_at", "delete_repository",
           "split_branch", "with_branch", "location", "check_branch_name"]

BRANCH = "main"
"""The branch skycast writes commit to and readers follow, unless the URL names another."""

BRANCH_MARK = "#branch="
"""What separates an archive URL from the branch it names (``archive.zarr#branch=bench-1``)."""

_BRANCH_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def check_branch_name(name: str, url: str = "") -> str:
    """``name`` if it can name a branch (letters, digits, ``.``, ``_``, ``-``), else an error."""
    if not isinstance(name, str) or not _BRANCH_NAME.fullmatch(name):
        where = f"{url}: " if url else ""
        raise SkycastError(f"{where}branch name {name!r}: use letters, digits, '.', '_' and "
                           "'-' (starting with a letter or digit)")
    return name


def split_branch(url: str) -> tuple[str, str]:
    """``(location, branch)`` of an archive URL: the repository's own URL and the branch named
    by a ``#branch=<name>`` suffix (:data:`BRANCH` without one)."""
    url = str(url)
    loc, mark, name = url.rpartition(BRANCH_MARK)
    if not mark:
        return url, BRANCH
    return loc, check_branch_name(name, url)


def location(url: str) -> str:
    """The repository's URL without a branch suffix."""
    return split_branch(url)[0]


def with_branch(url: str, branch: str | None) -> str:
    """The URL naming ``branch`` of the repository at ``url`` (plain for :data:`BRANCH`)."""
    loc = location(url)
    if branch is None or branch == BRANCH:
        return loc
    return f"{loc}{BRANCH_MARK}{check_branch_name(branch, loc)}"

_MEMORY: dict[str, icechunk.Storage] = {}
"""In-memory repositories of this process by URL, so that ``Archive("memory://x")`` opened twice
sees one repository (as ``fsspec``'s memory file system did for the plain Zarr layout)."""

icechunk.set_logs_filter("icechunk=error")  # its local-storage warning is said in docs/ARCHIVE.md


def _scheme(url: str) -> str:
    return url.split("://", 1)[0].lower() if "://" in url else "file"


def _local_path(url: str) -> Path:
    return Path(location(url).removeprefix("file://")).expanduser()


def _bucket_prefix(url: str) -> tuple[str, str]:
    rest = location(url).split("://", 1)[1]
    bucket, _, prefix = rest.partition("/")
    if not bucket:
        raise SkycastError(f"{url}: no bucket in the archive URL")
    return bucket, prefix.strip("/")


def _storage(url: str, options: dict[str, Any]) -> icechunk.Storage:
    url = location(url)
    scheme = _scheme(url)
    if scheme == "file":
        return icechunk.local_filesystem_storage(str(_local_path(url).resolve()))
    if scheme == "memory":
        if url not in _MEMORY:
            _MEMORY[url] = icechunk.in_memory_storage()
        return _MEMORY[url]
    if scheme in ("s3", "s3a"):
        bucket, prefix = _bucket_prefix(url)
        endpoint = options.get("endpoint_url") or (options.get("client_kwargs") or {}).get(
            "endpoint_url")
        key = options.get("key") or options.get("access_key_id")
        secret = options.get("secret") or options.get("secret_access_key")
        anon = bool(options.get("anon", False))
        return icechunk.s3_storage(
            bucket=bucket, prefix=prefix or None,
            region=options.get("region") or (options.get("client_kwargs") or {}).get(
                "region_name"),
            endpoint_url=endpoint, allow_http=bool(endpoint and endpoint.startswith("http://")),
            access_key_id=key, secret_access_key=secret,
            session_token=options.get("token") or options.get("session_token"),
            anonymous=anon or None, from_env=None if (key or anon) else True,
            force_path_style=bool(endpoint))
    if scheme in ("gs", "gcs"):
        bucket, prefix = _bucket_prefix(url)
        return icechunk.gcs_storage(bucket=bucket, prefix=prefix or None,
                                    from_env=None if options.get("token") else True,
                                    bearer_token=options.get("token"))
    raise SkycastError(f"{url}: archive URLs are local paths, memory://, s3:// or gs:// "
                       f"(not {scheme}://)")


def v1_layout_at(url: str, storage_options: dict[str, Any] | None = None) -> bool:
    """Whether ``url`` holds an archive of layout version 1 (a plain Zarr v3 group)."""
    import json

    url = location(url)
    scheme = _scheme(url)
    try:
        if scheme == "file":
            p = _local_path(url) / "zarr.json"
            if not p.is_file():
                return False
            text = p.read_text()
        elif scheme == "memory":
            return False
        else:  # an object store: layout 1 wrote a zarr.json at the prefix
            import fsspec

            fs, path = fsspec.core.url_to_fs(url, **_fsspec_options(storage_options))
            if not fs.exists(f"{path.rstrip('/')}/zarr.json"):
                return False
            text = fs.cat_file(f"{path.rstrip('/')}/zarr.json").decode()
        return "layout_version" in json.loads(text).get("attributes", {})
    except (OSError, ValueError, ImportError):
        return False


def _fsspec_options(storage_options: dict[str, Any] | None) -> dict[str, Any]:
    opts = {k: v for k, v in (storage_options or {}).items()
            if k in ("key", "secret", "token", "anon", "endpoint_url", "client_kwargs")}
    if (storage_options or {}).get("region"):
        opts["client_kwargs"] = {**opts.get("client_kwargs", {}),
                                 "region_name": storage_options["region"]}
    return opts


def _check_root_metadata(url: str, p: Path) -> None:
    """A folder with a ``zarr.json`` that is not a layout-1 group: name the broken file."""
    import json

    from skycast.errors import BadInputError

    meta = p / "zarr.json"
    if not meta.is_file():
        return
    try:
        node = json.loads(meta.read_text()).get("node_type")
    except (OSError, ValueError, UnicodeDecodeError, AttributeError) as exc:
        raise BadInputError(str(meta), f"unreadable archive metadata ({type(exc).__name__})"
                            ) from None
    if node != "group":
        raise BadInputError(str(meta), f"unreadable archive metadata (the root is a Zarr "
                            f"{node}, not a group)")


def delete_repository(url: str, storage_options: dict[str, Any] | None = None) -> None:
    """Remove whatever is stored at ``url`` (``Archive(url, "w")``): the whole repository,
    every branch."""
    url = location(url)
    scheme = _scheme(url)
    if scheme == "file":
        p = _local_path(url)
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            raise UsagePathError(f"{url}: is a file, not an archive (an archive is a folder)")
    elif scheme == "memory":
        _MEMORY.pop(url, None)
    else:
        import fsspec

        try:
            fs, path = fsspec.core.url_to_fs(url, **_fsspec_options(storage_options))
        except ImportError as exc:
            raise SkycastError(f"{url}: replacing an archive here needs {exc.name} "
                               "(pip install 'skycast[s3]')") from None
        if fs.exists(path):
            fs.rm(path, recursive=True)


def open_repository(url: str, mode: str, storage_options: dict[str, Any] | None = None
                    ) -> icechunk.Repository:
    """The icechunk repository of an archive URL (a ``#branch=`` suffix is left aside: the
    repository holds every branch).

    Parameters
    ----------
    url : str
        Local path, ``memory://``, ``s3://`` or ``gs://`` URL.
    mode : {"r", "a", "w"}
        ``r`` opens an existing repository, ``a`` opens or creates one, ``w`` deletes what is
        at ``url`` first.

    Raises
    ------
    SkycastError
        No archive at ``url`` (mode ``r``), an archive of layout version 1 (plain Zarr: migrate
        it with ``skycast migrate``), a path that is a file or a folder holding something else.
    """
    url = location(url)
    opts = dict(storage_options or {})
    if mode == "w":
        delete_repository(url, opts)
    elif v1_layout_at(url, opts):
        raise SkycastError(f"{url}: archive of layout version 1 (plain Zarr); migrate it once "
                           f"with `skycast migrate {url}`")
    if _scheme(url) == "file":
        p = _local_path(url)
        if p.exists() and not p.is_dir():
            raise UsagePathError(f"{url}: is a file, not an archive (an archive is a folder)")
        if mode == "r" and not p.exists():
            raise UsagePathError(f"{url}: no skycast archive here (no such folder)")
        _check_root_metadata(url, p)
        if mode != "r" and p.is_dir() and any(p.iterdir()) and not (p / "refs").exists():
            raise SkycastError(f"{url}: folder is not empty and holds no skycast archive")
    storage = _storage(url, opts)
    try:
        if icechunk.Repository.exists(storage):
            return icechunk.Repository.open(storage)
        if mode == "r":
            raise SkycastError(f"{url}: no skycast archive here")
        if _scheme(url) == "file":
            os.makedirs(_local_path(url), exist_ok=True)
        return icechunk.Repository.create(storage)
    except icechunk.IcechunkError as exc:
        raise SkycastError(f"{url}: cannot open the archive ({str(exc).splitlines()[0]})"
                           ) from None
