"""Migrate an archive of layout version 1 (plain Zarr v3) to layout 2 (icechunk): ``skycast migrate``.

Layout 1 kept image slots and sensor rows sorted on ``time`` in a plain Zarr group. The
migration writes a new layout-2 archive in one transaction, then (for an in-place migration of a
local archive) switches folders: ``ARCHIVE`` becomes ``ARCHIVE.v1`` (kept unless told otherwise)
and the new archive takes its name. What is copied:

- image cubes and previews: every slot keeps its index and time (so products aligned with the
  cube stay aligned); chunks of finished slots are copied byte for byte (same codec), unfinished
  slots (ledger 0) are left unwritten (fill value 65535);
- sensor tables: merged into the layout-2 table (rows in time order);
- products and calibrations: copied by xarray, attributes made netCDF-safe; products with the
  time axis of an image cube (the twin's per-image truth) move to its ``slot`` dimension;
- quarantine records, site and instrument configs: as JSON text.

The source is only read. A failure or a kill before the switch leaves it as it was (the next
run starts again); a kill between the two renames is finished by the next run.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import dask
import numpy as np
import xarray as xr
import zarr
from zarr.core.buffer import default_buffer_prototype
from zarr.core.sync import sync

from skycast import __version__
from skycast.errors import BadInputError, SkycastError
from skycast.storage.cf import cf_attrs, json_text
from skycast.storage.repository import v1_layout_at

__all__ = ["migrate_v1"]

TMP_SUFFIX = ".v2-migrating"
BACKUP_SUFFIX = ".v1"


def _open_v1(url: str, storage_options: dict | None) -> zarr.Group:
    from zarr.storage import FsspecStore, LocalStore

    if "://" in url and not url.startswith("file://"):
        store = FsspecStore.from_url(url, read_only=True, storage_options=storage_options or {})
    else:
        store = LocalStore(url.removeprefix("file://"), read_only=True)
    try:
        g = zarr.open_group(store, mode="r", zarr_format=3, use_consolidated=False)
    except (FileNotFoundError, zarr.errors.GroupNotFoundError):
        raise SkycastError(f"{url}: no archive here") from None
    lv = g.attrs.get("layout_version")
    if lv is None or int(lv) != 1:
        raise SkycastError(f"{url}: not an archive of layout version 1 (layout_version "
                           f"{lv!r})")
    return g


def _copy_raw(src: zarr.Array, dst: zarr.Array, index: int, src_store, dst_store) -> bool:
    """Copy the chunk of slot ``index`` byte for byte; False if the source has none."""
    nd = len(src.shape)
    key_tail = "c/" + "/".join([str(index)] + ["0"] * (nd - 1))
    buf = sync(src_store.get(f"{src.path}/{key_tail}", prototype=default_buffer_prototype()))
    if buf is None:
        return False
    sync(dst_store.set(f"{dst.path}/{key_tail}", buf))
    return True


def _same_codecs(a: zarr.Array, b: zarr.Array) -> bool:
    da, db = a.metadata.to_dict(), b.metadata.to_dict()
    return da.get("codecs") == db.get("codecs") and da.get("chunk_grid") == db.get("chunk_grid")


def _migrate_images(v1: zarr.Group, arc, site: str, inst: str, report: dict) -> np.ndarray:
    from skycast.storage.image_cube import ImageCubeMixin

    g1 = v1[f"{site}/images/{inst}"]
    p1 = v1[f"{site}/previews/{inst}"]
    n = g1["image"].shape[0]
    h, w, b = g1["image"].shape[1:]
    ph, pw = p1["preview"].shape[1:3]
    attrs = cf_attrs({k: v for k, v in dict(g1.attrs).items()})
    root = arc._wroot
    arc._create_cube(root, site, inst, attrs, (h, w, b), (ph, pw))
    g2 = root[ImageCubeMixin._img_path(site, inst)]
    p2 = root[ImageCubeMixin._prev_path(site, inst)]
    for a in (g2["image"], g2["scale_factor"], g2["provenance"], g2["time"], g2["ledger"],
              p2["preview"], p2["time"]):
        a.resize((n, *a.shape[1:]))
    t = np.asarray(g1["time"][:], dtype="int64")
    led = np.asarray(g1["ledger"][:], dtype="int64")[:n]
    g2["time"][:] = t
    p2["time"][:] = t
    done = np.flatnonzero(led > 0)
    if done.size:
        g2["scale_factor"].oindex[done] = np.asarray(g1["scale_factor"][:])[done]
        g2["provenance"].oindex[done] = np.asarray(g1["provenance"][:], dtype=object)[done]
        g2["ledger"].oindex[done] = led[done]
    raw_img, raw_prev = _same_codecs(g1["image"], g2["image"]), _same_codecs(p1["preview"],
                                                                            p2["preview"])
    for i in done:
        if not (raw_img and _copy_raw(g1["image"], g2["image"], int(i), v1.store, root.store)):
            g2["image"][i] = g1["image"][i]
        if not (raw_prev and _copy_raw(p1["preview"], p2["preview"], int(i), v1.store,
                                       root.store)):
            p2["preview"][i] = p1["preview"][i]
    report["images"] += int(done.size)
    report["unfinished_slots"] += int(n - done.size)
    return t


def _xr_copy(v1: zarr.Group, path: str, arc, dest_path: str, slot_times: list[np.ndarray]
             ) -> None:
    ds = xr.open_zarr(v1.store, group=path, zarr_format=3, consolidated=False)
    if "time" in ds.dims and ds["time"].dtype.kind == "M":
        tns = ds["time"].values.astype("datetime64[ns]").astype("int64")
        if any(t.size == tns.size and np.array_equal(t, tns) for t in slot_times):
            ds = ds.swap_dims(time="slot").drop_indexes("time", errors="ignore")
    for v in ds.variables:
        ds[v].attrs = cf_attrs(dict(ds[v].attrs), conventions=False)
        enc = {k: ds[v].encoding[k] for k in ("chunks", "dtype", "units", "calendar")
               if k in ds[v].encoding}
        if "preferred_chunks" in ds[v].encoding and "chunks" not in enc:
            enc["chunks"] = tuple(ds[v].encoding["preferred_chunks"].values())
        ds[v].encoding = enc
    ds.attrs = cf_attrs(dict(ds.attrs))
    with dask.config.set(scheduler="threads"):  # the writable session must not be pickled
        ds.to_zarr(arc._wroot.store, group=dest_path, mode="w", zarr_format=3,
                   consolidated=False)


def _groups(g: zarr.Group, prefix: str = "") -> list[str]:
    """Paths of groups under ``g`` that hold arrays or no subgroups (datasets)."""
    out = []
    for k, sub in g.groups():
        name = f"{prefix}{k}"
        if any(True for _ in sub.arrays()) or not any(True for _ in sub.groups()):
            out.append(name)
        else:
            out += _groups(sub, f"{name}/")
    return out


def _write_v2(v1: zarr.Group, dest: str, storage_options: dict | None) -> dict:
    from skycast.storage.archive import Archive

    report = {"sites": 0, "images": 0, "unfinished_slots": 0, "sensor_tables": 0,
              "sensor_values": 0, "products": 0, "calibrations": 0, "quarantine_records": 0}
    arc = Archive(dest, "w", storage_options=storage_options)
    with arc.transaction("migrate from layout version 1"):
        root = arc._wroot
        root.attrs.update(cf_attrs({k: v for k, v in dict(v1.attrs).items()
                                    if k not in ("conventions", "layout_version")}))
        root.attrs.update({"migrated_from_layout": 1, "skycast_version": __version__})
        for site, sg in v1.groups():
            report["sites"] += 1
            s2 = root.require_group(site)
            s2.attrs.update(cf_attrs(dict(sg.attrs)))
            slot_times = []
            if "images" in sg:
                for inst, _ in sg["images"].groups():
                    slot_times.append(_migrate_images(v1, arc, site, inst, report))
            if "sensors" in sg:
                for net, _ in sg["sensors"].groups():
                    ds = xr.open_zarr(v1.store, group=f"{site}/sensors/{net}", zarr_format=3,
                                      consolidated=False).load()
                    prov = ds.attrs.pop("provenance", None)
                    arc.write_sensors(site, net, ds)
                    if prov is not None:
                        arc._wroot[f"{site}/sensors/{net}"].attrs["provenance"] = prov
                    report["sensor_tables"] += 1
                    report["sensor_values"] += int(sum(np.isfinite(ds[v].values).sum()
                                                       for v in ds.data_vars))
            for kind, key in (("products", "products"), ("calibrations", "calibrations")):
                if kind in sg:
                    for name in _groups(sg[kind]):
                        _xr_copy(v1, f"{site}/{kind}/{name}", arc, f"{site}/{kind}/{name}",
                                 slot_times)
                        report[key] += 1
                        src_attrs = dict(sg[f"{kind}/{name}"].attrs)
                        for k in ("ledger_dim", "ledger_chunk_size"):
                            if k in src_attrs:
                                arc._wroot[f"{site}/{kind}/{name}"].attrs[k] = src_attrs[k]
            if "quarantine" in sg:
                recs = list(sg["quarantine"].attrs.get("records", []) or [])
                q = root.require_group(f"{site}/quarantine")
                q.attrs.update(cf_attrs({"title": f"inputs of {site} that were not ingested",
                                         "records": json_text(recs)}))
                report["quarantine_records"] += len(recs)
    return report


def _verify(v1: zarr.Group, dest: str, storage_options: dict | None) -> dict:
    """Compare every copied value of the new archive with the source."""
    from skycast.storage.archive import Archive

    arc = Archive(dest, "r", storage_options=storage_options)
    checked = differ = 0
    for site, sg in v1.groups():
        for inst, _ in (sg["images"].groups() if "images" in sg else []):
            g1 = sg[f"images/{inst}"]
            done = np.flatnonzero(np.asarray(g1["ledger"][:]) > 0)
            g2 = arc._group(f"{site}/images/{inst}")
            for i in done:
                checked += 1
                try:
                    a1 = g1["image"][i]
                except (RuntimeError, ValueError, OSError) as exc:  # a damaged source chunk
                    raise BadInputError(f"{v1.store}/{g1['image'].path}/c/{int(i)}/0/0/0",
                                        f"layout-1 image chunk of slot {int(i)} cannot be "
                                        f"read ({type(exc).__name__}: {exc}); nothing was "
                                        "changed") from None
                differ += int(not np.array_equal(a1, g2["image"][i]))
        for net, _ in (sg["sensors"].groups() if "sensors" in sg else []):
            a = xr.open_zarr(v1.store, group=f"{site}/sensors/{net}", zarr_format=3,
                             consolidated=False).load()
            b = arc.sensors(site, net).load()
            for v in a.data_vars:
                x = a[v].values
                y = b[v].sel(time=a.time, station=a.station).values
                checked += x.size
                differ += int((~((x == y) | (np.isnan(x) & np.isnan(y)))).sum())
    return {"values_checked": checked, "values_differing": differ}


def _check_dest(dest: str, storage_options: dict | None) -> None:
    """Refuse a destination that holds data, except an unfinished migration (replaced)."""
    from skycast.storage.archive import Archive

    if v1_layout_at(dest):
        raise SkycastError(f"{dest}: holds an archive of layout version 1")
    if "://" not in dest and not Path(dest).exists():
        return
    try:
        a = Archive(dest, "r", storage_options=storage_options)
    except SkycastError as exc:
        if "no skycast archive" in str(exc):
            return
        raise SkycastError(f"{dest}: already exists and is not an unfinished migration") from None
    if a.root.attrs.get("migrated_from_layout") is not None or a.sites():
        raise SkycastError(f"{dest}: already holds an archive; migrate into a new path")


def migrate_v1(src: str, dest: str | None = None, *, storage_options: dict | None = None,
               keep_backup: bool = True) -> dict[str, Any]:
    """Migrate a layout-1 archive to layout 2; returns what was copied and checked.

    Parameters
    ----------
    src : str
        The layout-1 archive (local path or fsspec URL).
    dest : str, optional
        Where to write the layout-2 archive. Default (local ``src`` only): in place, keeping
        the old archive as ``<src>.v1`` unless ``keep_backup`` is false.

    Raises
    ------
    SkycastError
        ``src`` is not a layout-1 archive, ``dest`` exists, or a copied value differs.
    """
    if not v1_layout_at(src) and "://" not in src:
        from skycast.storage.archive import Archive

        try:
            lv = Archive(src, "r", storage_options=storage_options).root.attrs.get(
                "layout_version")
        except SkycastError:
            lv = None
        if lv is not None:
            raise SkycastError(f"{src}: not an archive of layout version 1 (it has layout "
                               f"version {lv}; nothing to migrate)")
    in_place = dest is None
    if in_place:
        if "://" in src and not src.startswith("file://"):
            raise SkycastError(f"{src}: give a destination (--out) for archives on object "
                               "stores; an in-place switch needs a local folder")
        p = Path(src.removeprefix("file://"))
        tmp, backup = Path(str(p) + TMP_SUFFIX), Path(str(p) + BACKUP_SUFFIX)
        if not p.exists() and backup.exists() and tmp.exists():  # killed between the renames
            tmp.rename(p)
            return {"resumed_switch": True, "archive": str(p), "backup": str(backup)}
        if backup.exists():
            raise SkycastError(f"{backup}: a backup from an earlier migration is in the way")
        if tmp.exists():
            shutil.rmtree(tmp)  # a migration that did not finish
        dest = str(tmp)
    else:
        _check_dest(dest, storage_options)
    v1 = _open_v1(src, storage_options)
    report = _write_v2(v1, dest, storage_options)
    report.update(_verify(v1, dest, storage_options))
    if report["values_differing"]:
        raise SkycastError(f"{dest}: {report['values_differing']} migrated values differ from "
                           f"{src}; the source is unchanged")
    if in_place:
        p.rename(backup)
        tmp.rename(p)
        report["archive"] = str(p)
        if keep_backup:
            report["backup"] = str(backup)
        else:
            shutil.rmtree(backup)
    else:
        report["archive"] = dest
    return report
