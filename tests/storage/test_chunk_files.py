"""Chunk files of a local archive: flushed and released from the page cache after an image write.

Residency is read with mincore(2) on a mapping of the file (the mapping itself reads nothing).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

import numpy as np
import pandas as pd
import pytest

from skycast.config import InstrumentConfig, SiteConfig
from skycast.storage.archive import Archive
from skycast.storage.chunk_files import ChunkFileReleaser, releaser_for

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="page-cache release is Linux only")

SITE = SiteConfig(id="s", latitude=32.88, longitude=-117.23, altitude_m=120)
INST = InstrumentConfig(id="cam", site="s", kind="usi", image_size=(96, 64), bit_depth=12,
                        bayer_pattern="RGGB", exposure_times_s=(0.001, 0.004, 0.016))


def _resident_pages(path) -> int:
    """Pages of ``path`` in the page cache."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    libc.mmap.restype = ctypes.c_void_p
    libc.mmap.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int, ctypes.c_int,
                          ctypes.c_int, ctypes.c_long]
    libc.mincore.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    libc.munmap.argtypes = [ctypes.c_void_p, ctypes.c_size_t]
    size = os.path.getsize(path)
    page = os.sysconf("SC_PAGE_SIZE")
    fd = os.open(path, os.O_RDONLY)
    try:
        addr = libc.mmap(None, size, 1, 1, fd, 0)  # PROT_READ, MAP_SHARED
        assert addr not in (None, ctypes.c_void_p(-1).value)
        vec = (ctypes.c_ubyte * ((size + page - 1) // page))()
        try:
            assert libc.mincore(addr, size, vec) == 0, os.strerror(ctypes.get_errno())
        finally:
            libc.munmap(addr, size)
        return sum(v & 1 for v in vec)
    finally:
        os.close(fd)


def _big_chunk_files(url) -> list:
    return [p for p in (url / "chunks").iterdir() if p.stat().st_size > 20_000]


def test_image_writes_release_their_chunk_files(tmp_path):
    url = tmp_path / "a.zarr"
    arc = Archive(str(url), "w")
    arc.ensure_site(SITE)
    times = pd.date_range("2024-05-01T12:00:00Z", periods=3, freq="30s")
    run = arc.begin("ingest")
    run.archive.ensure_image_cube("s", INST, times, height=96, width=64)
    worker = Archive(str(url), "a", fork=run.fork())
    rng = np.random.default_rng(1)
    images = [rng.integers(0, 60000, (96, 64, 3), dtype=np.uint16) for _ in times]
    released0 = releaser_for(url).released
    for t, img in zip(times, images, strict=True):
        worker.write_image("s", "cam", t, img, scale_factor=0.5)
    run.merge([worker.fork])
    run.commit()
    files = _big_chunk_files(url)
    assert len(files) == 3  # one (incompressible) image chunk per write
    assert releaser_for(url).released - released0 >= 3
    assert [_resident_pages(p) for p in files] == [0, 0, 0]
    back = Archive(str(url), "r")
    for t, img in zip(times, images, strict=True):
        np.testing.assert_array_equal(back.radiance("s", "cam", t), img.astype(np.float32) * 0.5)


def test_releaser_skips_staging_and_vanished_files_and_waits_for_the_folder(tmp_path):
    rel = ChunkFileReleaser(tmp_path)
    assert rel.release() == 0  # not a repository (no refs/): nothing watched, nothing fails
    assert not (tmp_path / "chunks").exists()
    (tmp_path / "refs").mkdir()
    rel.start()  # makes chunks/ and watches it
    assert (tmp_path / "chunks").is_dir()
    data = os.urandom(300_000)
    (tmp_path / "chunks" / "A").write_bytes(data)
    (tmp_path / "chunks" / "B#3").write_bytes(data)  # icechunk's staging name
    (tmp_path / "chunks" / "C").write_bytes(data)
    (tmp_path / "chunks" / "C").unlink()  # removed before the release
    assert _resident_pages(tmp_path / "chunks" / "A") > 0
    assert rel.release() == 1
    assert _resident_pages(tmp_path / "chunks" / "A") == 0
    assert _resident_pages(tmp_path / "chunks" / "B#3") > 0
    assert rel.release() == 0  # each file once
    assert (tmp_path / "chunks" / "A").read_bytes() == data  # nothing changed
    rel.close()


def test_no_releaser_for_archives_that_are_not_local(tmp_path):
    assert Archive("memory://chunk-files", "w")._chunk_releaser() is None
    assert Archive(str(tmp_path / "b.zarr"), "w")._chunk_releaser() is releaser_for(
        tmp_path / "b.zarr")


def test_a_replaced_archive_is_watched_again(tmp_path):
    url = tmp_path / "c.zarr"
    rng = np.random.default_rng(2)
    for _ in range(2):  # the second Archive(..., "w") deletes the folder the watch was on
        arc = Archive(str(url), "w")
        arc.ensure_site(SITE)
        t = pd.Timestamp("2024-05-01T12:00:00Z")
        with arc.transaction("one image"):
            arc.ensure_image_cube("s", INST, [t], height=96, width=64)
            arc.write_image("s", "cam", t, rng.integers(0, 60000, (96, 64, 3), dtype=np.uint16))
        assert [_resident_pages(p) for p in _big_chunk_files(url)] == [0]
