"""Archive measurements of the nightly benchmark (``bench/nightly.py``): the decode-and-write
bound of the stored images, the folder's and the snapshots' sizes, and the icechunk branch the
measured run writes to (made fresh at the source's tip, dropped with the chunks only it held)."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path


def _decode_write(url: str, site: str) -> dict:
    import zarr

    from skycast.storage.archive import IMAGE_COMPRESSORS, Archive

    arc = Archive(url, "r")
    out = {}
    tmp = Path(tempfile.mkdtemp(prefix="skycast-bench-dw-"))
    try:
        for inst in arc.instruments(site):
            src = arc.root[f"{site}/images/{inst}/image"]
            dst = zarr.create_array(str(tmp / f"{inst}.zarr"), shape=src.shape,
                                    chunks=src.chunks, dtype=src.dtype, fill_value=65535,
                                    compressors=IMAGE_COMPRESSORS, zarr_format=3)
            t0, c0 = time.perf_counter(), time.process_time()
            for i in range(src.shape[0]):
                dst[i] = src[i]
            sec = time.perf_counter() - t0
            out[inst] = {"images": int(src.shape[0]), "seconds": round(sec, 2),
                         "ms_per_image": round(sec / max(1, src.shape[0]) * 1e3, 1),
                         "cpu_s": round(time.process_time() - c0, 2)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _du_mb(path: str | Path) -> float:
    total = 0
    for root, _, files in os.walk(path):
        for f in files:
            try:
                total += os.lstat(os.path.join(root, f)).st_blocks * 512
            except OSError:
                pass
    return round(total / 2**20, 1)


def _stored_mb(url: str, site: str) -> dict:
    """Stored MB of the site's groups as the archive's snapshot lists them (icechunk's
    manifest sizes: chunks, metadata and inline values; nothing is read), with each image
    and preview cube per instrument."""
    from zarr.core.sync import sync

    from skycast.storage.archive import Archive

    arc = Archive(url, "r")
    store = arc.store

    def mb(path: str) -> float:
        return round(sync(store.getsize_prefix(path)) / 2**20, 2)

    out: dict = {}
    for name, g in arc.root[site].groups():
        out[name] = mb(f"{site}/{name}")
        if name in ("images", "previews"):
            out[f"{name}_per_instrument"] = {i: mb(f"{site}/{name}/{i}") for i, _ in g.groups()}
    return out


def _fresh_branch(src: str, name: str) -> tuple[str, dict]:
    """A new branch ``name`` at the tip of the source's ``main`` (an old one of that name, its
    versions and the chunks only it referenced are deleted first); returns its URL and
    ``{source_snapshot, old_branch_deleted_MB}``."""
    import datetime as dt

    from skycast.storage.archive import Archive

    arc = Archive(src, "a")
    freed = 0.0
    if name in arc.branches():
        arc.delete_branch(name)
        # only objects no branch or tag references go (the source's own are all referenced);
        # nothing else may write this repository meanwhile (the bench's work dir is its own)
        summ = arc.repo.garbage_collect(dt.datetime.now(dt.UTC))
        freed = round(int(summ.bytes_deleted) / 2**20, 1)
    url = arc.create_branch(name)
    return url, {"source_snapshot": arc.repo.lookup_branch("main"),
                 "old_branch_deleted_MB": freed}


def _drop_branch(src: str, name: str) -> None:
    import datetime as dt

    from skycast.storage.archive import Archive

    arc = Archive(src, "a")
    if name in arc.branches():
        arc.delete_branch(name)
        arc.repo.garbage_collect(dt.datetime.now(dt.UTC))
