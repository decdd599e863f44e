"""Ledger of finished chunks: which chunks of an archive array hold their data.

A ledger is one int64 Zarr array beside the array it tracks, with one element per chunk along the
tracked array's first dimension (image slots, product time chunks) and a chunk size of 1, so that
parallel writers (Dask workers writing into forks of one run) never write the same ledger chunk.
An element holds the UTC time the chunk was finished, in nanoseconds since 1970-01-01; 0 means
"not written".

A writer marks the ledger in the same transaction as the data (``docs/ARCHIVE.md``), so a
committed mark always comes with its data. Readers (``Archive.images(..., complete_only=True)``)
use it to leave out slots that were planned but never written (archives migrated from layout 1,
slots planned outside a run), and reruns use it to skip finished work.
"""

from __future__ import annotations

import time as _time

import numpy as np
import zarr

__all__ = ["ChunkLedger"]


class ChunkLedger:
    """Finished-chunk records of one archive array.

    Parameters
    ----------
    group : zarr.Group
        The group that holds the ledger array.
    name : str
        Name of the ledger array inside ``group`` (default ``ledger``).
    """

    ATTRS = {
        "long_name": "time this chunk was completely written (0: not written)",
        "units": "ns",
        "comment": "UTC nanoseconds since 1970-01-01 (kept as an integer, not a CF time)",
        "skycast_role": "ledger",
    }

    def __init__(self, group: zarr.Group, name: str = "ledger"):
        self.group = group
        self.name = name
        self.array = group[name]

    @classmethod
    def create(cls, group: zarr.Group, n: int, *, name: str = "ledger", dim: str = "time",
               tracks: str = "") -> ChunkLedger:
        """Create (or open, if present) a ledger of ``n`` chunks in ``group``."""
        if name in group:
            led = cls(group, name)
            if led.array.shape[0] < n:
                led.resize(n)
            return led
        arr = group.create_array(name, shape=(n,), chunks=(1,), dtype="int64", fill_value=0,
                                 dimension_names=[dim])
        arr.attrs.update({**cls.ATTRS, "tracks": tracks})
        return cls(group, name)

    def __len__(self) -> int:
        return int(self.array.shape[0])

    def resize(self, n: int) -> None:
        """Grow the ledger to ``n`` chunks (new entries are 'not written')."""
        self.array.resize((n,))

    def mark(self, i: int, when_ns: int | None = None) -> None:
        """Record chunk ``i`` as finished (now, or at ``when_ns``)."""
        self.array[int(i)] = np.int64(when_ns if when_ns is not None else _time.time_ns())

    def mark_range(self, chunks: range, when_ns: int | None = None) -> None:
        """Record the consecutive chunks ``chunks`` as finished (now, or at ``when_ns``) in
        one write (one per chunk with :meth:`mark`)."""
        if len(chunks) == 0:
            return
        if chunks.step != 1:
            for i in chunks:
                self.mark(i, when_ns)
            return
        t = np.int64(when_ns if when_ns is not None else _time.time_ns())
        self.array[chunks.start:chunks.stop] = np.full(len(chunks), t, np.int64)

    def clear(self, i: int) -> None:
        """Record chunk ``i`` as not written (before overwriting it)."""
        self.array[int(i)] = np.int64(0)

    def done(self, i: int) -> bool:
        """Whether chunk ``i`` was finished."""
        return bool(self.array[int(i)] > 0)

    def done_mask(self) -> np.ndarray:
        """Boolean array, one element per chunk: finished or not."""
        return self._values(0, len(self)) > 0

    def _values(self, lo: int, hi: int) -> np.ndarray:
        """The ledger's elements ``lo:hi`` (int64): ``self.array[lo:hi]``, the chunks fetched
        from the store in one batch where the array is the ledger's own layout (one int64
        element per chunk, bytes and optionally zstd codecs). Zarr reads one chunk at a time,
        about 0.3 ms each: 0.4 s for a 12-hour day's 1,411 slots, read by every stage."""
        fast = _batch_reader(self.array) if hi - lo >= 16 else None
        got = fast(lo, hi) if fast is not None else None
        return np.asarray(self.array[lo:hi], np.int64) if got is None else got

    def done_at(self, chunks) -> np.ndarray:
        """Whether each of ``chunks`` (indices, shape (n,)) was finished: reads only the span
        they cover (one stored element per chunk, so a block's look-up does not read the
        whole day's ledger). Indices outside the ledger are not finished."""
        idx = np.asarray(chunks, dtype=np.int64).ravel()
        out = np.zeros(idx.size, bool)
        inside = (idx >= 0) & (idx < len(self))
        if inside.any():
            lo, hi = int(idx[inside].min()), int(idx[inside].max()) + 1
            out[inside] = self._values(lo, hi)[idx[inside] - lo] > 0
        return out

    def count(self) -> int:
        """Number of finished chunks."""
        return int(self.done_mask().sum())


def _batch_reader(array: zarr.Array):
    """``read(lo, hi) -> int64 array`` of a ledger array's elements fetched in one
    ``get_partial_values`` call of its store and decoded here (None when a chunk in the span
    was never written and the store cannot say so: Zarr reads those), or None where the
    array is not
    laid out as a ledger (one little-endian int64 element per chunk, codecs ``bytes`` and
    optionally ``zstd``, no sharding) or its store is not an icechunk store (the archive's):
    the caller then reads through Zarr.
    A chunk never written is the fill value, as Zarr reads it."""
    from zarr.codecs import BytesCodec, ZstdCodec
    from zarr.core.buffer import default_buffer_prototype
    from zarr.core.sync import sync

    meta = array.metadata
    codecs = tuple(getattr(meta, "codecs", ()))
    if (getattr(meta, "zarr_format", None) != 3 or array.ndim != 1 or array.chunks != (1,)
            or array.dtype != np.dtype("int64") or not codecs
            or not isinstance(codecs[0], BytesCodec)
            or (codecs[0].endian is not None and codecs[0].endian.value != "little")
            or not all(isinstance(c, ZstdCodec) for c in codecs[1:]) or len(codecs) > 2):
        return None
    store, prefix = array.store_path.store, array.store_path.path
    if not type(store).__module__.startswith("icechunk"):  # its batch reads give None for a
        return None  # missing chunk (a local Zarr store's raise)
    zstd = None
    if len(codecs) == 2:
        from numcodecs import Zstd

        zstd = Zstd()
    fill = np.int64(meta.fill_value if meta.fill_value is not None else 0)

    def read(lo: int, hi: int) -> np.ndarray | None:
        keys = [(f"{prefix}/{meta.encode_chunk_key((i,))}" if prefix
                 else meta.encode_chunk_key((i,)), None) for i in range(lo, hi)]
        try:
            bufs = sync(store.get_partial_values(default_buffer_prototype(), keys))
        except TypeError:  # icechunk 1.1's batch read fails on a chunk never written (None)
            return None
        out = np.full(hi - lo, fill, np.int64)
        for k, b in enumerate(bufs):
            if b is not None:
                raw = b.to_bytes()
                out[k] = np.frombuffer(zstd.decode(raw) if zstd is not None else raw, "<i8")[0]
        return out

    return read
