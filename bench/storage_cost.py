"""Benchmark: bytes, write and read speed of stored 1748x1748 HDR images by codec and chunk layout.

For each lossless codec (Blosc LZ4 / Zstd with bit or byte shuffle, plain Zstd, none) and chunk
layout (one image per chunk, quarter tiles, one band per chunk) it writes ``--images`` noisy
synthetic 1748 x 1748 x 3 uint16 HDR images (the smooth ramp plus 30-count Gaussian noise of
``bench/archive_txn.py``; noise is what limits lossless compression of real HDR codes) into a
Zarr v3 array on a local folder and reads them back, and prints JSON: bytes per image, MB per
camera-month at 30 s cadence (30 days x 12 daylight hours = 43,200 images; also 24 h =
86,400), median write and read ms per image. The icechunk transaction on top adds about what
``bench/archive_txn.py`` measured (docs/ARCHIVE.md). Fails nothing.

``--quick``: 256 x 256 images, two of each, two codecs (CI smoke run).
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def _image(seed: int, size: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ramp = np.linspace(2000, 40000, size, dtype=np.float32)
    img = ramp[None, :, None] + ramp[::-1][:, None, None] * 0.3 + rng.normal(0, 30,
                                                                            (size, size, 3))
    return np.clip(img, 0, 65534).astype(np.uint16)


def _codecs(quick: bool) -> dict:
    from zarr.codecs import BloscCodec, ZstdCodec

    all_ = {
        "blosc-lz4-bitshuffle (stored)": [BloscCodec(cname="lz4", clevel=5,
                                                     shuffle="bitshuffle")],
        "blosc-zstd3-bitshuffle": [BloscCodec(cname="zstd", clevel=3, shuffle="bitshuffle")],
        "blosc-lz4-shuffle": [BloscCodec(cname="lz4", clevel=5, shuffle="shuffle")],
        "blosc-zstd3-shuffle": [BloscCodec(cname="zstd", clevel=3, shuffle="shuffle")],
        "zstd0": [ZstdCodec(level=0)],
        "none": [],
    }
    if quick:
        return {k: all_[k] for k in ("blosc-lz4-bitshuffle (stored)", "none")}
    return all_


def _layouts(size: int, quick: bool) -> dict:
    half = (size + 1) // 2
    out = {"image per chunk (stored)": (1, size, size, 3),
           "quarter tiles": (1, half, half, 3),
           "band per chunk": (1, size, size, 1)}
    return {k: out[k] for k in list(out)[:1]} if quick else out


def _du(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and
               p.name != "zarr.json")


def measure(size: int, n: int, codecs: dict, layouts: dict) -> list[dict]:
    import zarr

    imgs = [_image(i, size) for i in range(n)]
    rows = []
    for cname, comp in codecs.items():
        for lname, chunks in layouts.items():
            tmp = Path(tempfile.mkdtemp(prefix="skycast-storage-cost-"))
            try:
                arr = zarr.create_array(str(tmp / "a.zarr"), shape=(n, size, size, 3),
                                        chunks=chunks, dtype="uint16", fill_value=65535,
                                        compressors=comp, zarr_format=3)
                w = []
                for i, im in enumerate(imgs):
                    t0 = time.perf_counter()
                    arr[i] = im
                    w.append((time.perf_counter() - t0) * 1e3)
                r = []
                for i in range(n):
                    t0 = time.perf_counter()
                    back = arr[i]
                    r.append((time.perf_counter() - t0) * 1e3)
                    assert np.array_equal(back, imgs[i])  # lossless
                nbytes = _du(tmp / "a.zarr") / n
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
            rows.append({"codec": cname, "layout": lname, "chunks": list(chunks),
                         "bytes_per_image": int(nbytes),
                         "ratio": round(size * size * 3 * 2 / nbytes, 3),
                         "camera_month_12h_GB": round(nbytes * 43200 / 1e9, 1),
                         "camera_month_24h_GB": round(nbytes * 86400 / 1e9, 1),
                         "write_ms_median": round(statistics.median(w), 1),
                         "read_ms_median": round(statistics.median(r), 1)})
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=6)
    ap.add_argument("--size", type=int, default=1748)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    size, n = (256, 2) if a.quick else (a.size, a.images)
    t0 = time.perf_counter()
    rows = measure(size, n, _codecs(a.quick), _layouts(size, a.quick))
    print(json.dumps({"bench": "storage_cost", "size_px": size, "images": n,
                      "image": "synthetic ramp + 30-count Gaussian noise, 3 x uint16",
                      "machine": platform.node(), "seconds": round(time.perf_counter() - t0, 1),
                      "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
