"""The finished-chunk ledger (storage/ledger.py): its batched read against Zarr's own read."""

from __future__ import annotations

import numpy as np
import zarr

from skycast.storage.archive import Archive
from skycast.storage.ledger import ChunkLedger, _batch_reader


def _zarr_values(led: ChunkLedger) -> np.ndarray:
    return np.asarray(led.array[:], np.int64)


def test_batched_ledger_read_equals_zarrs_read(tmp_path):
    """Marks, chunks never written (the fill value), cleared marks, a grown ledger, marks not
    yet committed (read inside the transaction) and committed: the batched read gives Zarr's
    values element for element, and the span look-ups agree with them."""
    arc = Archive(str(tmp_path / "a.zarr"), "a")
    with arc.transaction("ledger"):
        g = arc.root.require_group("site/x")
        led = ChunkLedger.create(g, 300, tracks="x")
        led.mark_range(range(10, 120), when_ns=123)
        led.mark(250, when_ns=7)
        inside = ChunkLedger(arc.root["site/x"])
        np.testing.assert_array_equal(inside._values(0, 300), _zarr_values(inside))
    led = ChunkLedger(arc.root["site/x"])
    assert _batch_reader(led.array) is not None  # the archive's store reads in one batch
    np.testing.assert_array_equal(led._values(0, 300), _zarr_values(led))
    with arc.transaction("more"):
        w = ChunkLedger(arc.root["site/x"])
        w.clear(50)
        w.resize(400)
        w.mark(399, when_ns=5)
    led = ChunkLedger(arc.root["site/x"])
    ref = _zarr_values(led)
    assert ref.shape == (400,) and ref[50] == 0 and ref[399] == 5 and ref[300:399].sum() == 0
    np.testing.assert_array_equal(led._values(0, 400), ref)
    np.testing.assert_array_equal(led.done_mask(), ref > 0)
    idx = np.array([-1, 9, 10, 50, 119, 120, 250, 399, 400])
    np.testing.assert_array_equal(led.done_at(idx), [False, False, True, False, True, False,
                                                     True, True, False])
    assert led.count() == int((ref > 0).sum())
    # a span of written chunks comes from the one batch; one with chunks never written is
    # read by Zarr where the store cannot say which are missing
    batch = _batch_reader(led.array)
    np.testing.assert_array_equal(batch(51, 120), ref[51:120])
    whole = batch(0, 400)
    assert whole is None or np.array_equal(whole, ref)


def test_an_array_not_laid_out_as_a_ledger_is_read_through_zarr(tmp_path):
    """Chunks of two elements, or another codec: no batched reader, the values through Zarr."""
    root = zarr.open_group(str(tmp_path / "plain.zarr"), mode="w", zarr_format=3)
    two = root.create_array("two", shape=(40,), chunks=(2,), dtype="int64", fill_value=0)
    two[3:9] = 4
    assert _batch_reader(two) is None
    np.testing.assert_array_equal(ChunkLedger(root, "two").done_mask(), np.asarray(two[:]) > 0)
    gz = root.create_array("gz", shape=(40,), chunks=(1,), dtype="int64", fill_value=0,
                           compressors=zarr.codecs.GzipCodec())
    gz[5] = 1
    assert _batch_reader(gz) is None
    assert ChunkLedger(root, "gz").done_mask().sum() == 1
    plain = root.create_array("plain", shape=(40,), chunks=(1,), dtype="int64", fill_value=0)
    plain[1] = 9
    plain[30] = 9
    assert _batch_reader(plain) is None  # a local Zarr store: not batched
    np.testing.assert_array_equal(ChunkLedger(root, "plain").done_mask(),
                                  np.asarray(plain[:]) > 0)
