"""Benchmark: the archive's write mechanism (icechunk transactions) against plain Zarr writes.

Measured, printed as JSON, failing nothing (``docs/ARCHIVE.md``, "Why icechunk"):

1. ``image_write``: one noisy synthetic 1748 x 1748 x 3 uint16 HDR image per chunk (a smooth
   ramp plus 30-count Gaussian noise, Blosc LZ4 bit shuffle as the archive stores it), written
   ``--images`` times into (a) a plain Zarr v3 array on a local folder (layout 1; a crash leaves
   whatever was written), (b) the same plus write-new-then-switch of the array metadata
   (``zarr.json`` written beside and renamed over, the only atomic step a local file system
   offers; object stores have no rename), (c) an icechunk session on a local folder with one
   commit for all images, (d) the same with one commit per image;
2. ``commit_growth``: commit time as the cube grows to ``--slots`` slots (small 64 x 64 images,
   so that thousands fit in minutes): one slot appended, its image written and committed, timed
   at checkpoints; and the same number of images committed in batches of ``--batch``;
3. ``sensor_merge``: merging one hour of 1 Hz data into a stored day of ``--stations``
   stations: (a) layout 1 (read the table, ``combine_first``, rewrite the group), (b) write the
   merged table new and switch folders (rename), (c) the icechunk merge of
   ``Archive.write_sensors`` (rows appended, one commit);
4. ``read``: reading the images back, plain Zarr against an icechunk read-only session.

``--quick`` runs small sizes (CI smoke run). Timings are wall-clock on whatever machine runs it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SIZE = 1748


def _image(seed: int, size: int = SIZE) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ramp = np.linspace(2000, 40000, size, dtype=np.float32)
    img = ramp[None, :, None] + ramp[::-1][:, None, None] * 0.3 + rng.normal(0, 30, (size, size, 3))
    return np.clip(img, 0, 65534).astype(np.uint16)


def _ms(t0: float) -> float:
    return round((time.perf_counter() - t0) * 1e3, 2)


def _plain_array(path: str, n: int, size: int):
    import zarr

    from skycast.storage.image_cube import IMAGE_COMPRESSORS

    return zarr.create_array(path, shape=(n, size, size, 3), chunks=(1, size, size, 3),
                             dtype="uint16", fill_value=65535, compressors=IMAGE_COMPRESSORS,
                             dimension_names=("slot", "y", "x", "band"), overwrite=True)


def _ice_repo(path: str):
    import icechunk

    icechunk.set_logs_filter("icechunk=error")
    return icechunk.Repository.create(icechunk.local_filesystem_storage(path))


def _ice_array(session, n: int, size: int):
    import zarr

    from skycast.storage.image_cube import IMAGE_COMPRESSORS

    g = zarr.open_group(session.store, mode="a", zarr_format=3)
    return g.create_array("image", shape=(n, size, size, 3), chunks=(1, size, size, 3),
                          dtype="uint16", fill_value=65535, compressors=IMAGE_COMPRESSORS,
                          dimension_names=("slot", "y", "x", "band"))


def bench_image_write(tmp: Path, n: int, size: int) -> dict:
    import zarr

    imgs = [_image(s, size) for s in range(min(n, 4))]
    out = {}
    # (a) plain Zarr, layout 1
    arr = _plain_array(str(tmp / "plain.zarr"), n, size)
    t = []
    for i in range(n):
        t0 = time.perf_counter()
        arr[i] = imgs[i % len(imgs)]
        t.append(_ms(t0))
    out["plain_zarr_ms_per_image"] = round(float(np.median(t)), 2)
    # (b) plain Zarr + write-new-then-switch of the metadata: the chunk is written first (its
    # key is outside the stored shape, so readers do not see it), then a new zarr.json with the
    # longer shape replaces the old one by an atomic rename
    p = tmp / "switch.zarr"
    arr = _plain_array(str(p), n, size)  # a writer handle that can address every slot
    meta = json.loads((p / "zarr.json").read_text())
    t = []
    for i in range(n):
        t0 = time.perf_counter()
        arr[i] = imgs[i % len(imgs)]
        meta["shape"][0] = i + 1
        (p / "zarr.json.new").write_text(json.dumps(meta))
        os.replace(p / "zarr.json.new", p / "zarr.json")
        t.append(_ms(t0))
    out["plain_zarr_switch_ms_per_image"] = round(float(np.median(t)), 2)
    # (c) icechunk, one commit per run
    repo = _ice_repo(str(tmp / "ice1"))
    s = repo.writable_session("main")
    arr = _ice_array(s, n, size)
    t = []
    t_all = time.perf_counter()
    for i in range(n):
        t0 = time.perf_counter()
        arr[i] = imgs[i % len(imgs)]
        t.append(_ms(t0))
    t0 = time.perf_counter()
    s.commit("all images")
    out["icechunk_ms_per_image"] = round(float(np.median(t)), 2)
    out["icechunk_one_commit_ms"] = _ms(t0)
    out["icechunk_run_ms_per_image"] = round(_ms(t_all) / n, 2)
    # (d) icechunk, one commit per image
    repo = _ice_repo(str(tmp / "ice2"))
    s = repo.writable_session("main")
    _ice_array(s, n, size)
    s.commit("template")
    t, tc = [], []
    for i in range(n):
        t0 = time.perf_counter()
        s = repo.writable_session("main")
        zarr.open_group(s.store, mode="r+")["image"][i] = imgs[i % len(imgs)]
        t1 = time.perf_counter()
        s.commit(f"image {i}")
        tc.append(_ms(t1))
        t.append(_ms(t0))
    out["icechunk_commit_per_image_ms_per_image"] = round(float(np.median(t)), 2)
    out["icechunk_commit_per_image_commit_ms"] = round(float(np.median(tc)), 2)
    out["images"] = n
    out["raw_mb_per_image"] = round(size * size * 3 * 2 / 1e6, 1)
    return out


def bench_commit_growth(tmp: Path, n_slots: int, batch: int) -> dict:
    import zarr

    repo = _ice_repo(str(tmp / "grow"))
    s = repo.writable_session("main")
    arr = _ice_array(s, 0, 64)
    led = zarr.open_group(s.store).create_array("ledger", shape=(0,), chunks=(1,), dtype="int64")
    del arr, led
    s.commit("template")
    img = _image(0, 64)
    checkpoints = sorted({10, 100, 300, 1000, 2000, 3000, 5000, n_slots} & set(range(n_slots + 1)))
    per_image = {}
    t_block = []
    for i in range(n_slots):
        t0 = time.perf_counter()
        s = repo.writable_session("main")
        g = zarr.open_group(s.store, mode="r+")
        g["image"].resize((i + 1, 64, 64, 3))
        g["ledger"].resize((i + 1,))
        g["image"][i] = img
        g["ledger"][i] = 1
        s.commit(f"slot {i}")
        t_block.append(_ms(t0))
        if i + 1 in checkpoints:
            per_image[str(i + 1)] = round(float(np.median(t_block[-10:])), 2)
    repo = _ice_repo(str(tmp / "grow_batch"))
    s = repo.writable_session("main")
    _ice_array(s, 0, 64)
    zarr.open_group(s.store).create_array("ledger", shape=(0,), chunks=(1,), dtype="int64")
    s.commit("template")
    t_all = time.perf_counter()
    commits = []
    for i0 in range(0, n_slots, batch):
        i1 = min(n_slots, i0 + batch)
        s = repo.writable_session("main")
        g = zarr.open_group(s.store, mode="r+")
        g["image"].resize((i1, 64, 64, 3))
        g["ledger"].resize((i1,))
        for i in range(i0, i1):
            g["image"][i] = img
            g["ledger"][i] = 1
        t0 = time.perf_counter()
        s.commit(f"slots {i0}..{i1}")
        commits.append(_ms(t0))
    return {
        "slots": n_slots,
        "per_image_commit_ms_at_slots": per_image,
        "batch": batch,
        "batched_ms_per_image": round(_ms(t_all) / n_slots, 3),
        "batched_commit_ms_first_last": [commits[0], commits[-1]],
    }


def _sensor_day(n_st: int, start: str, seconds: int):
    import pandas as pd
    import xarray as xr

    t = pd.date_range(start, periods=seconds, freq="1s")
    rng = np.random.default_rng(1)
    ds = xr.Dataset({"ghi": (("time", "station"), rng.uniform(0, 1000, (seconds, n_st)),
                             {"units": "W m-2"})},
                    coords={"time": t.values,
                            "station": np.asarray([f"s{i:03d}" for i in range(n_st)], object)})
    ds.attrs["source_files"] = [f"day-{start}"]
    return ds


def bench_sensor_merge(tmp: Path, n_st: int, day_s: int) -> dict:
    import xarray as xr

    from skycast.storage.archive import Archive

    day = _sensor_day(n_st, "2024-06-01", day_s)
    hour = _sensor_day(n_st, "2024-06-02", 3600)
    out = {"stations": n_st, "stored_rows": day_s, "merged_rows": 3600}
    # (a) layout 1: read, combine, rewrite the group
    p = str(tmp / "v1.zarr")
    day.to_zarr(p, group="s/sensors/n", mode="w", zarr_format=3, consolidated=False)
    t0 = time.perf_counter()
    old = xr.open_zarr(p, group="s/sensors/n", consolidated=False).load()
    merged = hour.combine_first(old)
    merged.to_zarr(p, group="s/sensors/n", mode="w", zarr_format=3, consolidated=False)
    out["plain_zarr_rewrite_ms"] = _ms(t0)
    # (b) write new, then switch folders
    base = tmp / "switch_sensors.zarr"
    day.to_zarr(str(base), group="s/sensors/n", mode="w", zarr_format=3, consolidated=False)
    t0 = time.perf_counter()
    old = xr.open_zarr(str(base), group="s/sensors/n", consolidated=False).load()
    merged = hour.combine_first(old)
    merged.to_zarr(str(base), group="s/sensors/n.new", mode="w", zarr_format=3,
                   consolidated=False)
    os.replace(base / "s" / "sensors" / "n", base / "s" / "sensors" / "n.old")
    os.replace(base / "s" / "sensors" / "n.new", base / "s" / "sensors" / "n")
    shutil.rmtree(base / "s" / "sensors" / "n.old")
    out["plain_zarr_write_new_switch_ms"] = _ms(t0)
    # (c) icechunk merge of Archive.write_sensors
    a = Archive(str(tmp / "ice.zarr"), "w")
    a.write_sensors("s", "n", day)
    t0 = time.perf_counter()
    a.write_sensors("s", "n", hour)
    out["icechunk_archive_merge_ms"] = _ms(t0)
    t0 = time.perf_counter()
    a.write_sensors("s", "n", hour)  # the same file again: nothing changes
    out["icechunk_archive_rerun_ms"] = _ms(t0)
    return out


def bench_read(tmp: Path) -> dict:
    import icechunk
    import zarr

    out = {}
    arr = zarr.open_array(str(tmp / "plain.zarr"), mode="r")
    n = arr.shape[0]
    t0 = time.perf_counter()
    for i in range(n):
        np.asarray(arr[i])
    out["plain_zarr_ms_per_image"] = round(_ms(t0) / n, 2)
    repo = icechunk.Repository.open(icechunk.local_filesystem_storage(str(tmp / "ice1")))
    arr = zarr.open_group(repo.readonly_session("main").store, mode="r")["image"]
    t0 = time.perf_counter()
    for i in range(n):
        np.asarray(arr[i])
    out["icechunk_ms_per_image"] = round(_ms(t0) / n, 2)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (CI smoke run)")
    ap.add_argument("--images", type=int, default=None)
    ap.add_argument("--slots", type=int, default=None)
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--stations", type=int, default=None)
    args = ap.parse_args(argv)
    n = args.images or (3 if args.quick else 16)
    slots = args.slots or (30 if args.quick else 3000)
    n_st = args.stations or (4 if args.quick else 20)
    day_s = 3600 if args.quick else 86400
    size = 256 if args.quick else SIZE
    out = {"benchmark": "archive_txn",
           "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "node": platform.node(),
                       "load_average_before": [round(v, 2) for v in os.getloadavg()]},
           "image_size": f"{size}x{size}x3 uint16"}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        out["image_write"] = bench_image_write(tmp, n, size)
        out["read"] = bench_read(tmp)
        out["commit_growth"] = bench_commit_growth(tmp, slots, args.batch)
        out["sensor_merge"] = bench_sensor_merge(tmp, n_st, day_s)
    out["load_average_after"] = [round(v, 2) for v in os.getloadavg()]
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
