"""Products and calibrations of an archive: ``/<site>/products/<name>``, ``/<site>/calibrations/...``.

A product is written whole (:meth:`ProductsMixin.write_product` without ``region``: the group is
replaced in one transaction, so a reader sees the old product or the new one, never a mix), or
by chunk-aligned regions into a template (``write_product_template`` then ``write_product(...,
region=...)``): each region write and its ledger marks are one transaction. Products aligned with
an image cube (the twin's per-image truth) keep the cube's ``slot`` index
(:meth:`ProductsMixin.ensure_slot_product`, :meth:`ProductsMixin.write_product_slot`).

Product versions for reprocessing: every commit is a snapshot, so a finished product version is
one commit, and a version can be named by an icechunk tag on that snapshot
(``docs/ARCHIVE.md``, "Transactions").
"""

from __future__ import annotations

from typing import Any

import dask
import numpy as np
import xarray as xr

from skycast import __version__
from skycast.storage.cf import NAT, TIME_ATTRS, cf_attrs, json_text
from skycast.storage.ledger import ChunkLedger


def _cf_dataset(ds: xr.Dataset, provenance: dict | None) -> xr.Dataset:
    ds = ds.copy()
    if provenance:
        ds.attrs["provenance"] = json_text(provenance)
    ds.attrs.setdefault("skycast_version", __version__)
    ds.attrs = cf_attrs(ds.attrs)
    for v in ds.variables:
        ds[v].attrs = cf_attrs(dict(ds[v].attrs), conventions=False)
    return ds


def concat_rows(old: xr.Dataset, new: xr.Dataset, dim: str, *, join: str = "override",
                data_vars: str = "minimal") -> xr.Dataset:
    """Stored rows ``old`` and a run's rows ``new`` of a product as one dataset on ``dim``, in
    ``dim`` order (stable: on equal keys ``old`` first), with ``new``'s attributes and the dtypes
    of its non-dimension variables: the merge of a run into what is stored (the rows of ``old``
    are the ones the run does not replace). ``join`` (``"override"``: the other dimensions are
    the same; ``"outer"``: their union) and ``data_vars`` are those of :func:`xarray.concat`."""
    out = xr.concat([old, new], dim=dim, data_vars=data_vars, coords="minimal",
                    compat="override", join=join, combine_attrs="override")
    out = out.isel({dim: np.argsort(out[dim].values, kind="stable")})
    out.attrs = dict(new.attrs)
    for v in new.variables:
        out[v].attrs = dict(new[v].attrs)
        if v not in new.dims and new[v].dtype != out[v].dtype:
            out[v] = out[v].astype(new[v].dtype)
    return out


class ProductsMixin:
    """Product and calibration methods of :class:`skycast.storage.archive.Archive`."""

    def products(self, site: str) -> list[str]:
        """Products of a site (names may contain ``/``, e.g. ``truth_sun_px/cam``)."""
        base = f"{site}/products"
        if not self._has(base):
            return []
        out = []

        def walk(g, prefix):
            for k, sub in g.groups():
                name = f"{prefix}{k}"
                if any(True for _ in sub.arrays()) or "ledger_dim" in sub.attrs or \
                        not any(True for _ in sub.groups()):
                    out.append(name)
                else:
                    walk(sub, f"{name}/")

        walk(self._group(base), "")
        return sorted(out)

    def _write_ds(self, path: str, ds: xr.Dataset, region: dict | str | None,
                  provenance: dict | None, message: str) -> None:
        self._writable()
        ds = _cf_dataset(ds, provenance)
        with self._write(message) as root, dask.config.set(scheduler="threads"):
            # dask-backed data is computed here, in threads: the session must not be pickled
            if region is None:
                ds.to_zarr(root.store, group=path, mode="w", zarr_format=3, consolidated=False)
                return
            if path not in root:
                raise KeyError(f"{self.url}: region write to /{path} needs a template first "
                               "(write_product_template)")
            ds = ds.drop_vars([v for v in ds.variables
                               if not any(d in (region if isinstance(region, dict) else ds.dims)
                                          for d in ds[v].dims)])
            ds.attrs = {}
            ds.to_zarr(root.store, group=path, mode="r+", region=region, zarr_format=3,
                       consolidated=False)

    def write_product_template(self, site: str, name: str, template: xr.Dataset, *,
                               ledger_dim: str = "time") -> None:
        """Create the product's arrays (metadata only, no chunk data) for later region writes.

        ``template`` must be chunked (dask) the way region writes will be aligned. When it has
        ``ledger_dim``, a ledger with one entry per chunk along that dimension is created
        (``product_ledger``); a region write marks the entries it covers in its transaction.
        """
        self._writable()
        path = f"{site}/products/{name}"
        chunks = template.chunks.get(ledger_dim) if template.chunks else None
        if chunks and len(set(chunks[:-1])) > 1:
            raise ValueError(f"product {name}: chunks along {ledger_dim} must be uniform")
        template = _cf_dataset(template, None)
        with self._write(f"product template {path}") as root:
            self._ensure_site_id(site)
            template.to_zarr(root.store, group=path, mode="w", compute=False, zarr_format=3,
                             consolidated=False)
            if chunks:
                g = root[path]
                ChunkLedger.create(g, len(chunks), name="ledger", dim=f"{ledger_dim}_chunk",
                                   tracks=ledger_dim)
                g.attrs.update({"ledger_dim": ledger_dim, "ledger_chunk_size": int(chunks[0])})

    @staticmethod
    def _region_chunks(g, region: dict | str | None, n: int) -> range:
        dim = g.attrs.get("ledger_dim")
        if not isinstance(region, dict) or dim not in region or "ledger" not in g:
            return range(0)
        sl = region[dim]
        cs = int(g.attrs["ledger_chunk_size"])
        start = sl.start or 0
        stop = sl.stop if sl.stop is not None else n
        if start % cs or (stop % cs and stop != n):
            raise ValueError(f"region {dim}={sl} is not aligned with chunks of {cs}")
        return range(start // cs, -(-stop // cs))

    def write_product(self, site: str, name: str, ds: xr.Dataset, *,
                      region: dict | str | None = None, provenance: dict | None = None) -> None:
        """Write a product dataset to ``/<site>/products/<name>`` in one transaction.

        ``region=None`` (re)writes the whole product; a region (``{"time": slice(a, b)}`` with
        chunk-aligned bounds) writes into an existing template (``write_product_template``), so
        a rerun overwrites exactly those chunks, and marks their ledger entries in the same
        commit. Parallel region writers each commit their own regions (or write into forks of a
        run, :meth:`Archive.begin`).
        """
        self._writable()
        path = f"{site}/products/{name}"
        with self._write(f"product {path}" + ("" if region is None else f" region {region}")):
            self._ensure_site_id(site)
            marks = range(0)
            if region is not None and self._has(path):
                g = self._group(path)
                dim = g.attrs.get("ledger_dim")
                n = int(g[dim].shape[0]) if dim and dim in g else 0
                marks = self._region_chunks(g, region, n)
            self._write_ds(path, ds, region, provenance, f"product {path}")
            if marks:
                ChunkLedger(self._wroot[path]).mark_range(marks)

    def product_ledger(self, site: str, name: str) -> ChunkLedger:
        """The finished-chunk ledger of a product made from a template."""
        return ChunkLedger(self._group(f"{site}/products/{name}"))

    def product(self, site: str, name: str) -> xr.Dataset:
        """A stored product (lazy; the ledger, if any, is left out)."""
        ds = self._open_xr(f"{site}/products/{name}")
        return ds.drop_vars(["ledger"], errors="ignore")

    # -- products aligned with an image cube -----------------------------------------------

    def ensure_slot_product(self, site: str, name: str, instrument: str,
                            variables: dict[str, tuple[tuple[int, ...], str, Any, dict]],
                            *, dims: tuple[str, ...] = ("y", "x"), attrs: dict | None = None
                            ) -> None:
        """Create or extend a product with one row per slot of an image cube.

        ``variables`` maps names to ``(shape, dtype, fill_value, attrs)`` of one row (shape
        ``()`` for a value per image; otherwise ``dims`` names the row's dimensions). Rows are
        chunked one per slot and ``time(slot)`` copies the cube's times, so slot ``i`` of the
        product is slot ``i`` of the cube. Rows are valid where the cube's ledger is set.
        """
        path = f"{site}/products/{name}"
        t = self._slot_times(site, instrument)
        with self._write(f"product {path} aligned with {instrument}") as root:
            if path not in root:
                g = root.require_group(path)
                g.attrs.update(cf_attrs({**(attrs or {}), "aligned_with":
                                         self._img_path(site, instrument)}))
                for v, (shape, dtype, fill, vattrs) in variables.items():
                    g.create_array(v, shape=(0, *shape), chunks=(1, *shape), dtype=dtype,
                                   fill_value=fill,
                                   dimension_names=["slot", *dims[:len(shape)]]).attrs.update(
                        cf_attrs({**vattrs, "coordinates": "time"}, conventions=False))
                g.create_array("time", shape=(0,), chunks=(4096,), dtype="int64",
                               fill_value=NAT, dimension_names=["slot"]).attrs.update(TIME_ATTRS)
            g = root[path]
            have = np.asarray(g["time"][:], dtype="int64")
            if have.size == t.size and np.array_equal(have, t):
                return
            if have.size > t.size or not np.array_equal(have, t[: have.size]):
                raise ValueError(f"{self.url}: /{path} has slots the image cube "
                                 f"{instrument} does not have")
            for v in (*variables, "time"):
                g[v].resize((t.size, *g[v].shape[1:]))
            g["time"][have.size:] = t[have.size:]

    def write_product_slot(self, site: str, name: str, slot: int, **values: Any) -> None:
        """Write one row (slot) of a product made by :meth:`ensure_slot_product`."""
        path = f"{site}/products/{name}"
        with self._write(f"product {path} slot {slot}") as root:
            g = root[path]
            for v, val in values.items():
                g[v][int(slot)] = val

    # -- calibrations ----------------------------------------------------------------------

    def write_calibration(self, site: str, instrument: str, ds: xr.Dataset, *,
                          provenance: dict | None = None) -> None:
        """Write a calibration dataset to ``/<site>/calibrations/<instrument>`` (replaced whole,
        in one transaction)."""
        path = f"{site}/calibrations/{instrument}"
        with self._write(f"calibration {path}"):
            self._ensure_site_id(site)
            self._write_ds(path, ds, None, provenance, f"calibration {path}")

    def calibration(self, site: str, instrument: str) -> xr.Dataset:
        """The stored calibrations of an instrument (``skycast.storage.calibrations``)."""
        return self._open_xr(f"{site}/calibrations/{instrument}")
