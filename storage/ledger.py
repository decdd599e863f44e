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
        return np.asarray(self.array[:]) > 0

    def done_at(self, chunks) -> np.ndarray:
        """Whether each of ``chunks`` (indices, shape (n,)) was finished: reads only the span
        they cover (one stored element per chunk, so a block's look-up does not read the
        whole day's ledger). Indices outside the ledger are not finished."""
        idx = np.asarray(chunks, dtype=np.int64).ravel()
        out = np.zeros(idx.size, bool)
        inside = (idx >= 0) & (idx < len(self))
        if inside.any():
            lo, hi = int(idx[inside].min()), int(idx[inside].max()) + 1
            out[inside] = np.asarray(self.array[lo:hi])[idx[inside] - lo] > 0
        return out

    def count(self) -> int:
        """Number of finished chunks."""
        return int(self.done_mask().sum())
