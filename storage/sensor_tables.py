"""Sensor tables of an archive: ``/<site>/sensors/<network>``, one CF ``timeSeries`` per station.

Stored layout (``docs/ARCHIVE.md``): rows in arrival order on dimension ``obs`` with their UTC
``time(obs)``, stations on ``station`` (``cf_role = timeseries_id``), variables
``(obs, station)``. A merge (:meth:`SensorTablesMixin.write_sensors`) appends the rows of new
times (earlier or later than the stored ones: late data needs no reordering), adds new stations
and variables, and overwrites stored values only where the new file has a value for that time and
station ("newer wins"), so chunks of rows it does not touch stay as they were. Everything happens
in one transaction. :meth:`SensorTablesMixin.sensors` returns the table on ``time``, sorted.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr

from skycast import __version__
from skycast.errors import BadInputError
from skycast.storage.cf import NAT, TIME_ATTRS, cf_attrs, from_json_text, json_text
from skycast.storage.image_cube import _times_ns

ROW_ELEMENTS = 2 ** 22
"""Target elements per chunk of a ``(obs, station)`` variable (32 MB of float64)."""
MAX_ROWS = 86400
"""At most one day of 1 Hz rows per chunk."""


def _kind(values: np.ndarray) -> str:
    k = np.asarray(values).dtype.kind
    if k in "fc":
        return "float"
    if k in "iub":
        return "int"
    return "str"


def _create(g, name: str, dims: list[str], chunks: tuple, kind: str, attrs: dict):
    dtype, fill = {"float": ("float64", np.nan), "int": ("int64", 0), "str": (str, "")}[kind]
    shape = tuple(0 for _ in dims)
    a = g.create_array(name, shape=shape, chunks=chunks, dtype=dtype, fill_value=fill,
                       dimension_names=dims)
    a.attrs.update(attrs)
    return a


def _as(values: Any, kind: str) -> np.ndarray:
    v = np.asarray(values)
    if kind == "str":
        return np.asarray([str(x) for x in v.ravel()], dtype=object).reshape(v.shape)
    return v.astype("float64" if kind == "float" else "int64")


class SensorTablesMixin:
    """Sensor-table methods of :class:`skycast.storage.archive.Archive`."""

    def networks(self, site: str) -> list[str]:
        """Sensor networks of a site."""
        return self._members(site, "sensors")

    def write_sensors(self, site: str, network: str, ds: xr.Dataset, *,
                      provenance: dict | None = None) -> xr.Dataset:
        """Merge a ``(time, station)`` dataset into ``/<site>/sensors/<network>``.

        Times and stations are the union; where both the table and ``ds`` have a value, the
        new one wins; writing the same file twice gives the same table (idempotent). Rows of new
        times are appended whatever their time (late data), stored rows are rewritten only where
        a value changes. Quarantine notes in ``ds.attrs["quarantine"]`` go to the site's
        quarantine records in the same transaction.

        Returns
        -------
        xarray.Dataset
            The merged table as stored, on ``time`` (sorted), loaded.
        """
        self._writable()
        if "time" not in ds.dims or "station" not in ds.dims:
            raise BadInputError(f"{network}", f"sensor dataset dims {dict(ds.sizes)} lack "
                                "(time, station)")
        path = f"{site}/sensors/{network}"
        t = _times_ns(ds["time"].values, f"{network}: time")
        if (np.diff(np.sort(t)) == 0).any():
            raise BadInputError(path, "sensor times are not unique")
        order = np.argsort(t, kind="stable")
        ds = ds.isel(time=order)
        t = t[order]
        notes = list(ds.attrs.get("quarantine", []) or [])
        with self._write(f"sensors {path} <- {len(t)} times") as root:
            self._ensure_site_id(site)
            if path not in root:
                self._create_table(root, path, ds)
            self._merge_rows(root[path], ds, t, path)
            self._merge_table_attrs(root[path], ds, network, provenance)
            for n in notes:
                self.quarantine(site, n.get("source", network), n.get("reason", ""),
                                kind="sensors")
        return self.sensors(site, network).load()

    def _create_table(self, root, path: str, ds: xr.Dataset) -> None:
        g = root.require_group(path)
        n_st = max(1, ds.sizes["station"])
        rows = max(1, min(MAX_ROWS, ROW_ELEMENTS // n_st))
        g.attrs.update(cf_attrs({"featureType": "timeSeries", "obs_chunk": rows,
                                 "station_chunk": n_st}))
        g.create_array("time", shape=(0,), chunks=(rows,), dtype="int64", fill_value=NAT,
                       dimension_names=["obs"]).attrs.update(TIME_ATTRS)
        _create(g, "station", ["station"], (n_st,), "str", {
            "long_name": "station id", "cf_role": "timeseries_id"})

    def _merge_rows(self, g, ds: xr.Dataset, t: np.ndarray, path: str) -> None:
        rows = int(g.attrs["obs_chunk"])
        n_st_chunk = int(g.attrs["station_chunk"])
        stored_t = np.asarray(g["time"][:], dtype="int64")
        stored_st = [str(s) for s in g["station"][:]]
        st_pos = {s: i for i, s in enumerate(stored_st)}
        inc_st = [str(s) for s in ds["station"].values]
        new_st = [s for s in inc_st if s not in st_pos]
        n_st = len(stored_st) + len(new_st)
        station_arrays = [k for k, a in g.arrays()
                          if tuple(a.metadata.dimension_names or ()) == ("station",)]
        # new stations: the station dimension grows; stored chunks of old columns stay
        if new_st:
            for k in station_arrays:
                g[k].resize((n_st,))
            for _, a in g.arrays():
                if tuple(a.metadata.dimension_names or ()) == ("obs", "station"):
                    a.resize((a.shape[0], n_st))
            g["station"][len(stored_st):] = np.asarray(new_st, dtype=object)
            for i, s in enumerate(new_st):
                st_pos[s] = len(stored_st) + i
        cols = np.asarray([st_pos[s] for s in inc_st], dtype="int64")
        # station coordinates (latitude, ...): new stations get theirs, stored ones keep theirs
        for name, c in ds.coords.items():
            if c.dims != ("station",) or name == "station" or c.size == 0:
                continue  # (an empty coordinate has no dtype of its own: wait for values)
            kind = _kind(c.values)
            if name not in g:
                a = _create(g, name, ["station"], (n_st_chunk,), kind,
                            cf_attrs(dict(c.attrs), conventions=False))
                a.resize((n_st,))
                a[:] = _as(np.full(n_st, np.nan if kind == "float" else
                                   (0 if kind == "int" else "")), kind)
            a = g[name]
            vals = _as(c.values, kind)
            old = np.asarray(a[:])
            fill = old.copy()
            for j, col in enumerate(cols):
                missing = (kind == "float" and np.isnan(old[col])) or (kind == "str" and
                                                                      old[col] == "")
                if stored_st and col < len(stored_st) and not missing:
                    continue
                fill[col] = vals[j]
            if not np.array_equal(fill, old, equal_nan=kind == "float"):
                a[:] = fill
        # rows: stored times keep their row, new ones are appended in time order
        t_pos = {int(v): i for i, v in enumerate(stored_t)}
        idx = np.asarray([t_pos.get(int(v), -1) for v in t], dtype="int64")
        new = idx < 0
        n0, k = stored_t.size, int(new.sum())
        obs_arrays = [name for name, a in g.arrays()
                      if (a.metadata.dimension_names or ("",))[0] == "obs"]
        if k:
            for name in obs_arrays:
                a = g[name]
                a.resize((n0 + k, *a.shape[1:]))
            g["time"][n0:] = t[new]
        for name, c in ds.coords.items():  # per-time coordinates (pv-plant ``window``)
            if c.dims != ("time",) or name == "time" or c.size == 0:
                continue
            kind = _kind(c.values)
            if name not in g:
                a = _create(g, name, ["obs"], (rows,), kind,
                            cf_attrs(dict(c.attrs), conventions=False))
                a.resize((n0 + k,))
            vals = _as(c.values, kind)
            if k:
                g[name][n0:] = vals[new]
            if (~new).any():
                g[name].oindex[idx[~new]] = vals[~new]
        for name, v in ds.data_vars.items():
            if v.dims != ("time", "station"):
                raise BadInputError(path, f"variable {name!r} has dims {v.dims}, expected "
                                    "(time, station)")
            if name not in g:
                a = _create(g, name, ["obs", "station"], (rows, n_st_chunk), "float", {})
                a.resize((n0 + k, n_st))
            a = g[name]
            vals = np.asarray(v.values, dtype="float64")
            if k:
                block = np.full((k, n_st), np.nan)
                block[:, cols] = vals[new]
                a[n0:, :] = block
            if (~new).any():
                r = idx[~new]
                old = np.asarray(a.oindex[r, cols])
                inc = vals[~new]
                comb = np.where(np.isnan(inc), old, inc)
                changed = ~((comb == old) | (np.isnan(comb) & np.isnan(old)))
                rows_changed = changed.any(axis=1)
                if rows_changed.any():
                    a.oindex[r[rows_changed], cols] = comb[rows_changed]
            new_attrs = {**dict(a.attrs), **cf_attrs(dict(v.attrs), conventions=False)}
            if new_attrs != dict(a.attrs):
                a.attrs.update(new_attrs)
        coords = " ".join(["time"] + sorted(
            n for n, a in g.arrays() if n not in ("time", "station")
            and tuple(a.metadata.dimension_names or ()) in (("station",), ("obs",))))
        for _, a in g.arrays():
            if tuple(a.metadata.dimension_names or ()) == ("obs", "station") and \
                    a.attrs.get("coordinates") != coords:
                a.attrs["coordinates"] = coords

    def _merge_table_attrs(self, g, ds: xr.Dataset, network: str,
                           provenance: dict | None) -> None:
        old = dict(g.attrs)
        sources = from_json_text(old.get("source_files"), []) if isinstance(
            old.get("source_files"), str) else list(old.get("source_files") or [])
        sources = sorted(set(map(str, sources)) | set(map(str, ds.attrs.get("source_files",
                                                                             []))))
        attrs = {k: v for k, v in ds.attrs.items() if k not in ("quarantine", "source_files")}
        new = {**old, **cf_attrs({
            **attrs,
            "featureType": "timeSeries",
            "network": network,
            "source_files": sources or "[]",
            "skycast_version": __version__,
            **({"provenance": json_text(provenance)} if provenance else {}),
        })}
        if new != old:
            g.attrs.update(new)

    def sensors(self, site: str, network: str) -> xr.Dataset:
        """The stored table of a sensor network on ``(time, station)``, sorted by time (lazy)."""
        ds = self._open_xr(f"{site}/sensors/{network}")
        ds = ds.swap_dims(obs="time").sortby("time")
        ds["time"].attrs["timezone"] = "UTC"
        src = ds.attrs.get("source_files")
        if isinstance(src, str):
            ds.attrs["source_files"] = from_json_text(src, [])
        return ds

