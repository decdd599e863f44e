"""FROZEN COPY of the layout-1 archive writer (storage/archive.py before layout 2), kept only so
that tests can build archives of layout version 1 exactly as that code wrote them and migrate
them. Not part of the package; do not change it.

The skycast archive: one Zarr v3 group for many sites (layout 1).

::

    /                                   attrs: layout_version, skycast_version, conventions
    /<site>                             attrs: site (config), site_config_hash
    /<site>/images/<instrument>         image (time, y, x, band) uint16, chunks (1, H, W, bands)
                                        time (time) int64 ns UTC; scale_factor (time) float64
                                        provenance (time) str (JSON); ledger (time) int64
    /<site>/previews/<instrument>       preview (time, y, x, band) uint8; time
    /<site>/sensors/<network>           xarray dataset, (time, station) float variables
    /<site>/products/<name>             xarray datasets written by later stages
    /<site>/calibrations/<instrument>   xarray datasets (camera models per validity period)
    /<site>/quarantine                  attrs: records (list of {source, reason, kind, recorded})

Image writes are chunk-aligned (one image = one chunk): a rerun overwrites exactly the chunks it
writes, and the ledger records each finished chunk after its data (``skycast.storage.ledger``). Metadata
is consolidated after every change of metadata (new arrays, resized time axes, new attributes).
The archive opens local paths and any fsspec URL (``memory://``, ``s3://``, ...).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr
import zarr
from pydantic import BaseModel
from zarr.codecs import BloscCodec
from zarr.storage import FsspecStore, LocalStore

from skycast import __version__
from skycast.config import InstrumentConfig, SiteConfig, config_hash
from skycast.errors import BadInputError, SkycastError
from skycast.storage.ledger import ChunkLedger

__all__ = ["Archive", "LAYOUT_VERSION", "to_ns", "from_ns"]

LAYOUT_VERSION = 1
TIME_ATTRS = {
    "units": "nanoseconds since 1970-01-01",
    "calendar": "proleptic_gregorian",
    "standard_name": "time",
    "long_name": "time (UTC)",
    "timezone": "UTC",
}
_NAT = np.iinfo("int64").min
IMAGE_COMPRESSORS = (BloscCodec(cname="lz4", clevel=5, shuffle="bitshuffle"),)
"""Codec of image and preview chunks: Blosc LZ4 with bit shuffle (a core Zarr v3 codec). On a
noisy 1748x1748x3 uint16 HDR image it wrote in about 52 ms to 11.5 MB, against 84 ms and
16.0 MB for zarr's default Zstd level 0 (2-core machine, see docs/ARCHIVE.md)."""
TIME_CHUNK = 4096
"""Chunk length of image-cube time coordinates: written by one process (the template), so they
need not be chunked by image like the per-image arrays that parallel writers touch."""



def to_ns(times: Any) -> np.ndarray:
    """UTC nanoseconds since 1970 (int64) from datetimes, strings or datetime64.

    Timezone-aware inputs are converted to UTC; naive inputs are taken as UTC.
    """
    from skycast.times import to_ns as utc_ns

    return utc_ns(times, timezone="UTC", source="times")  # the old rule: naive means UTC


def from_ns(ns: Any) -> np.ndarray:
    """datetime64[ns] (UTC, naive) from int64 nanoseconds."""
    return np.asarray(ns, dtype="int64").astype("datetime64[ns]")


def _json(obj: Any) -> Any:
    if isinstance(obj, BaseModel):
        return obj.model_dump(mode="json")
    return obj


def _gaps(t: np.ndarray) -> int:
    """Number of gaps: intervals longer than 1.5 times the median interval."""
    if t.size < 3:
        return 0
    dt = np.diff(t.astype("int64"))
    med = np.median(dt)
    return int((dt > 1.5 * med).sum()) if med > 0 else 0


class Archive:
    """A multi-site skycast archive on a Zarr v3 store.

    Parameters
    ----------
    url : str
        Local path or fsspec URL of the store root (``archive.zarr``, ``memory://a.zarr``).
    mode : {"a", "r", "w"}
        ``a`` read/write, creating the archive if absent; ``r`` read only (uses consolidated
        metadata); ``w`` create, deleting an existing archive.
    storage_options : dict, optional
        Passed to fsspec for URLs.
    """

    def __init__(self, url: str, mode: str = "a", *, storage_options: dict | None = None):
        if mode not in ("a", "r", "w"):
            raise ValueError(f"mode must be 'a', 'r' or 'w', not {mode!r}")
        self.url = str(url)
        self.mode = mode
        self.storage_options = storage_options or {}
        read_only = mode == "r"
        if "://" in self.url and not self.url.startswith("file://"):
            self.store = FsspecStore.from_url(self.url, read_only=read_only,
                                              storage_options=self.storage_options)
        else:
            path = self.url.removeprefix("file://")
            self.store = LocalStore(path, read_only=read_only)
        try:
            if mode == "r":
                self.root = zarr.open_group(self.store, mode="r", use_consolidated=None)
            else:
                self.root = zarr.open_group(self.store, mode=mode, zarr_format=3,
                                            use_consolidated=False)
        except (FileNotFoundError, zarr.errors.GroupNotFoundError) as exc:
            raise SkycastError(f"{self.url}: no skycast archive here ({exc})") from None
        if mode != "r" and "layout_version" not in self.root.attrs:
            self.root.attrs.update({
                "layout_version": LAYOUT_VERSION,
                "skycast_version": __version__,
                "conventions": "CF-1.10",
                "title": "skycast sky-imager and ground-sensor archive",
                "created": pd.Timestamp.now("UTC").isoformat(),
            })
            self.consolidate()
        lv = self.root.attrs.get("layout_version")
        if lv is not None and int(lv) > LAYOUT_VERSION:
            raise SkycastError(f"{self.url}: archive layout version {lv} is newer than this "
                               f"skycast ({LAYOUT_VERSION})")

    def __repr__(self) -> str:
        return f"Archive({self.url!r}, mode={self.mode!r})"

    # -- helpers ---------------------------------------------------------------------------

    def _writable(self) -> None:
        if self.mode == "r":
            raise SkycastError(f"{self.url}: archive opened read-only")

    def consolidate(self) -> None:
        """Rewrite the consolidated metadata of the whole archive."""
        if self.mode == "r":
            return
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Consolidated metadata is currently not")
            zarr.consolidate_metadata(self.store)

    def _group(self, path: str) -> zarr.Group:
        try:
            g = self.root[path]
        except KeyError:
            raise KeyError(f"{self.url}: no group /{path}") from None
        if not isinstance(g, zarr.Group):
            raise KeyError(f"{self.url}: /{path} is not a group")
        return g

    def _has(self, path: str) -> bool:
        try:
            self.root[path]
        except KeyError:
            return False
        return True

    def _open_xr(self, path: str) -> xr.Dataset:
        if not self._has(path):
            raise KeyError(f"{self.url}: no group /{path}")
        return xr.open_zarr(self.store, group=path, zarr_format=3,
                            consolidated=None if self.mode == "r" else False)

    def sites(self) -> list[str]:
        """Ids of the sites in the archive."""
        return sorted(k for k, v in self.root.groups())

    def _members(self, site: str, kind: str) -> list[str]:
        path = f"{site}/{kind}"
        if not self._has(path):
            return []
        return sorted(k for k, _ in self._group(path).groups())

    # -- sites -----------------------------------------------------------------------------

    def ensure_site(self, site_cfg: SiteConfig | str) -> zarr.Group:
        """Create the ``/<site>`` group, storing the site config in its attributes.

        A plain id creates a site without a config (for sensor-only networks); a config given
        later is added.
        """
        self._writable()
        sid = site_cfg if isinstance(site_cfg, str) else site_cfg.id
        g = self.root.require_group(sid)
        if isinstance(site_cfg, SiteConfig):
            new = {"site": _json(site_cfg), "site_config_hash": config_hash(site_cfg)}
            if g.attrs.get("site_config_hash") != new["site_config_hash"]:
                g.attrs.update(new)
        elif "site" not in g.attrs:
            g.attrs.update({"site": {"id": sid}, "site_config_hash": None})
        self.consolidate()
        return g

    def site_config(self, site: str) -> SiteConfig | None:
        """The stored site config, None if the site was created from an id only."""
        d = dict(self._group(site).attrs.get("site") or {})
        return SiteConfig.model_validate(d) if "latitude" in d else None

    # -- images ----------------------------------------------------------------------------

    def instrument_config(self, site: str, instrument: str) -> InstrumentConfig | None:
        """The instrument config stored with an image cube at ingestion, None if absent."""
        path = self._img_path(site, instrument)
        if not self._has(path):
            return None
        d = self._group(path).attrs.get("instrument")
        return InstrumentConfig.model_validate(d) if d else None

    def _img_path(self, site: str, instrument: str) -> str:
        return f"{site}/images/{instrument}"

    def _prev_path(self, site: str, instrument: str) -> str:
        return f"{site}/previews/{instrument}"

    def image_times(self, site: str, instrument: str) -> np.ndarray:
        """All time slots of an image cube (datetime64[ns] UTC), written or not."""
        path = self._img_path(site, instrument)
        if not self._has(path):
            return np.array([], dtype="datetime64[ns]")
        return from_ns(self._group(path)["time"][:])

    def ensure_image_cube(
        self,
        site: str,
        instrument_cfg: InstrumentConfig,
        times: Iterable[Any],
        *,
        height: int,
        width: int,
        bands: int = 3,
        preview_size: tuple[int, int] | None = None,
        late: str = "raise",
    ) -> np.ndarray:
        """Create or extend the image cube template so that it has a slot for every time.

        The time axis is kept strictly increasing and only ever appended to: times already
        present keep their slot (a rerun overwrites the same chunk); new times after the last
        slot are appended in order. A new time *before* the last slot that is not already
        present (a late, out-of-order image) is not inserted, because that would move every
        later chunk: ``late="raise"`` raises :class:`BadInputError`, ``late="skip"`` returns -1
        for it so the caller can quarantine it.

        Parameters
        ----------
        site, instrument_cfg
            The site id (``ensure_site`` first) and instrument.
        times : iterable of datetimes
            UTC times (aware or naive UTC).
        height, width, bands : int
            Shape of one stored image [px]. Must match an existing cube.
        preview_size : (height, width), optional
            Shape of the uint8 previews; default: the longest side scaled to 512 px.
        late : {"raise", "skip"}

        Returns
        -------
        numpy.ndarray of int
            The slot index of each input time (-1 for skipped late times).
        """
        self._writable()
        if late not in ("raise", "skip"):
            raise ValueError("late must be 'raise' or 'skip'")
        if site not in self.sites():
            raise KeyError(f"{self.url}: no site {site!r}; call ensure_site first")
        inst = instrument_cfg.id
        req = to_ns(list(times)) if not isinstance(times, np.ndarray) else to_ns(times)
        if preview_size is None:
            s = 512 / max(height, width)
            preview_size = (max(1, round(height * s)), max(1, round(width * s)))
        path = self._img_path(site, inst)
        attrs = {
            "instrument": _json(instrument_cfg),
            "instrument_config_hash": config_hash(instrument_cfg),
            "exposure_times_s": list(instrument_cfg.exposure_times_s),
            "skycast_version": __version__,
        }
        if not self._has(path):
            g = self.root.require_group(path)
            g.attrs.update(attrs)
            g.create_array("image", shape=(0, height, width, bands), chunks=(1, height, width, bands),
                           dtype="uint16", fill_value=0, compressors=IMAGE_COMPRESSORS,
                           dimension_names=["time", "y", "x", "band"]).attrs.update({
                "long_name": "sky image (HDR radiance = image * scale_factor, relative units)",
                "units": "1",
                "skycast_encoding": "radiance_uint16",
                "band_names": ["R", "G", "B"][:bands] if bands == 3 else list(range(bands)),
            })
            g.create_array("time", shape=(0,), chunks=(TIME_CHUNK,), dtype="int64",
                           fill_value=_NAT,
                           dimension_names=["time"]).attrs.update(TIME_ATTRS)
            g.create_array("scale_factor", shape=(0,), chunks=(1,), dtype="float64",
                           fill_value=np.nan, dimension_names=["time"]).attrs.update({
                "long_name": "radiance per image count: radiance = image * scale_factor",
                "units": "1",
            })
            g.create_array("provenance", shape=(0,), chunks=(1,), dtype=str, fill_value="",
                           dimension_names=["time"]).attrs.update({
                "long_name": "JSON provenance of the image (source files, code version, "
                             "config hash)"})
            ChunkLedger.create(g, 0, tracks="image")
            pg = self.root.require_group(self._prev_path(site, inst))
            pg.attrs.update({"instrument_config_hash": attrs["instrument_config_hash"]})
            ph, pw = preview_size
            pg.create_array("preview", shape=(0, ph, pw, bands), chunks=(1, ph, pw, bands),
                            dtype="uint8", fill_value=0, compressors=IMAGE_COMPRESSORS,
                            dimension_names=["time", "y", "x", "band"]).attrs.update({
                "long_name": "tone-mapped 8-bit preview of the sky image", "units": "1"})
            pg.create_array("time", shape=(0,), chunks=(TIME_CHUNK,), dtype="int64",
                            fill_value=_NAT,
                            dimension_names=["time"]).attrs.update(TIME_ATTRS)
        g = self._group(path)
        shp = g["image"].shape
        if shp[1:] != (height, width, bands):
            raise BadInputError(f"{self.url}/{path}", f"image shape {(height, width, bands)} "
                                f"does not match the cube's {shp[1:]}")
        if g.attrs.get("instrument_config_hash") != attrs["instrument_config_hash"]:
            g.attrs.update(attrs)
        existing = np.asarray(g["time"][:], dtype="int64")
        last = existing[-1] if existing.size else _NAT
        pos = {int(t): i for i, t in enumerate(existing)}
        out = np.full(req.size, -1, dtype="int64")
        new = sorted({int(t) for t in req if int(t) not in pos and t > last})
        late_t = sorted({int(t) for t in req if int(t) not in pos and t <= last})
        if late_t and late == "raise":
            raise BadInputError(
                f"{self.url}/{path}",
                f"{len(late_t)} late image time(s), first {pd.Timestamp(late_t[0]).isoformat()}Z,"
                f" precede the cube's last time {pd.Timestamp(int(last)).isoformat()}Z; the time "
                "axis is append-only (ingest late images in time order into a new cube)")
        if new:
            n0, n1 = existing.size, existing.size + len(new)
            for name in ("image", "scale_factor", "provenance", "time"):
                a = g[name]
                a.resize((n1, *a.shape[1:]))
            ChunkLedger(g).resize(n1)
            g["time"][n0:n1] = np.asarray(new, dtype="int64")
            pg = self._group(self._prev_path(site, inst))
            for name in ("preview", "time"):
                a = pg[name]
                a.resize((n1, *a.shape[1:]))
            pg["time"][n0:n1] = np.asarray(new, dtype="int64")
            for i, t in enumerate(new):
                pos[t] = n0 + i
            self.consolidate()
        for k, t in enumerate(req):
            out[k] = pos.get(int(t), -1)
        return out

    def _slot(self, site: str, instrument: str, time: Any) -> int:
        path = self._img_path(site, instrument)
        t = to_ns(time)[0]
        cache = self.__dict__.setdefault("_time_cache", {})
        for attempt in (0, 1):  # the time axis only grows: re-read once on a miss
            if attempt or path not in cache:
                cache[path] = np.asarray(self._group(path)["time"][:], dtype="int64")
            times = cache[path]
            i = int(np.searchsorted(times, t))
            if i < times.size and times[i] == t:
                return i
        raise KeyError(f"{self.url}: no slot for {pd.Timestamp(int(t)).isoformat()}Z in "
                       f"/{path} (call ensure_image_cube first)")

    def write_image(
        self,
        site: str,
        instrument: str,
        time: Any,
        image_uint16: np.ndarray,
        *,
        scale_factor: float = 1.0,
        preview: np.ndarray | None = None,
        provenance: dict | None = None,
    ) -> int:
        """Write one image into its chunk (idempotent), then mark the ledger.

        Order: ledger cleared, image, preview, scale factor, provenance, ledger marked. A run
        killed in between leaves the slot unmarked and it is ignored by readers.

        Parameters
        ----------
        image_uint16 : (H, W, bands) uint16
        scale_factor : float
            Radiance per count (``radiance = image * scale_factor``) [relative units].
        preview : (h, w, bands) uint8, optional
            Must have the cube's preview shape.
        provenance : dict, optional
            JSON-serialisable (``source_files``, ``config_hash``, ...); the code version and
            write time are added.

        Returns
        -------
        int
            The slot index.
        """
        self._writable()
        path = self._img_path(site, instrument)
        g = self._group(path)
        arr = g["image"]
        img = np.asarray(image_uint16)
        if img.dtype != np.uint16:
            raise BadInputError(f"{self.url}/{path}", f"image dtype {img.dtype}, expected uint16")
        if img.shape != arr.shape[1:]:
            raise BadInputError(f"{self.url}/{path}",
                                f"image shape {img.shape}, expected {arr.shape[1:]}")
        i = self._slot(site, instrument, time)
        ledger = ChunkLedger(g)
        if ledger.done(i):
            ledger.clear(i)
        arr[i] = img
        if preview is not None:
            pg = self._group(self._prev_path(site, instrument))
            pv = np.asarray(preview)
            if pv.dtype != np.uint8 or pv.shape != pg["preview"].shape[1:]:
                raise BadInputError(f"{self.url}/{path}", f"preview {pv.dtype} {pv.shape}, "
                                    f"expected uint8 {pg['preview'].shape[1:]}")
            pg["preview"][i] = pv
        g["scale_factor"][i] = float(scale_factor)
        prov = {**(provenance or {}), "code_version": __version__,
                "written": pd.Timestamp.now("UTC").isoformat()}
        g["provenance"][i] = json.dumps(prov, sort_keys=True, default=str)
        ledger.mark(i)
        return i

    def has_image(self, site: str, instrument: str, time: Any) -> bool:
        """Whether the image at ``time`` was written completely (ledger)."""
        path = self._img_path(site, instrument)
        if not self._has(path):
            return False
        try:
            i = self._slot(site, instrument, time)
        except KeyError:
            return False
        return ChunkLedger(self._group(path)).done(i)

    def image_ledger(self, site: str, instrument: str) -> ChunkLedger:
        """The ledger of an image cube."""
        return ChunkLedger(self._group(self._img_path(site, instrument)))

    def images(self, site: str, instrument: str, *, complete_only: bool = True) -> xr.Dataset:
        """The image cube as a lazy (dask) dataset.

        ``complete_only`` keeps only slots the ledger marks as finished (an interrupted run's
        half-written slot is left out).
        """
        ds = self._open_xr(self._img_path(site, instrument))
        ds["time"].attrs["timezone"] = "UTC"
        if complete_only:
            done = self.image_ledger(site, instrument).done_mask()
            ds = ds.isel(time=np.flatnonzero(done[: ds.sizes["time"]]))
        return ds

    def radiance(self, site: str, instrument: str, time: Any) -> np.ndarray:
        """One finished image decoded to float32 ``(H, W, bands)``: ``image * scale_factor``.

        Code 65535 (``skycast.imaging.encode.FILL_VALUE``, a missing pixel) decodes to NaN.

        Raises
        ------
        KeyError
            If there is no finished image at ``time``.
        """
        path = self._img_path(site, instrument)
        i = self._slot(site, instrument, time)
        g = self._group(path)
        if not ChunkLedger(g).done(i):
            raise KeyError(f"{self.url}: image at {pd.Timestamp(to_ns(time)[0]).isoformat()}Z "
                           f"in /{path} is not (completely) written")
        codes = np.asarray(g["image"][i])
        out = codes.astype(np.float32) * np.float32(g["scale_factor"][i])
        out[codes == 65535] = np.nan
        return out

    def previews(self, site: str, instrument: str, *, complete_only: bool = True) -> xr.Dataset:
        """The uint8 previews (lazy), restricted to finished images by default."""
        ds = self._open_xr(self._prev_path(site, instrument))
        if complete_only:
            done = self.image_ledger(site, instrument).done_mask()
            ds = ds.isel(time=np.flatnonzero(done[: ds.sizes["time"]]))
        return ds

    # -- sensors ---------------------------------------------------------------------------

    def write_sensors(self, site: str, network: str, ds: xr.Dataset, *,
                      provenance: dict | None = None) -> xr.Dataset:
        """Merge a ``(time, station)`` dataset into ``/<site>/sensors/<network>``.

        New values take precedence where both exist; times and stations are the union, so
        writing the same file twice gives the same table (idempotent). The whole table is
        rewritten (sensor tables are small). Quarantine notes in ``ds.attrs["quarantine"]`` are
        moved to the site's quarantine records.

        Returns
        -------
        xarray.Dataset
            The merged table as stored.
        """
        self._writable()
        if site not in self.sites():
            self.ensure_site(site)
        if "time" not in ds.dims or "station" not in ds.dims:
            raise BadInputError(f"{network}", f"sensor dataset dims {dict(ds.sizes)} lack "
                                "(time, station)")
        ds = ds.copy()
        # any datetime64 resolution (pandas 3 defaults to microseconds) -> UTC nanoseconds
        ds = ds.assign_coords(time=("time", from_ns(to_ns(ds["time"].values)),
                                    dict(ds["time"].attrs)))
        notes = list(ds.attrs.pop("quarantine", []) or [])
        path = f"{site}/sensors/{network}"
        sources = list(ds.attrs.get("source_files", []))
        if self._has(path):
            old = self._open_xr(path).load()
            sources = sorted(set(old.attrs.get("source_files", [])) | set(sources))
            merged = ds.combine_first(old)
            for v in merged.data_vars:
                merged[v].attrs = {**(old[v].attrs if v in old else {}),
                                   **(ds[v].attrs if v in ds else {})}
            merged.attrs = {**old.attrs, **ds.attrs}
            ds = merged
        ds = ds.sortby("time")
        t = ds["time"].values.astype("int64")
        if (np.diff(t) <= 0).any():
            raise BadInputError(path, "merged sensor times are not strictly increasing")
        ds.attrs.update({
            "source_files": sources,
            "network": network,
            "skycast_version": __version__,
            **({"provenance": json.dumps(provenance, default=str)} if provenance else {}),
        })
        ds["time"].attrs.update({k: v for k, v in TIME_ATTRS.items()
                                 if k not in ("units", "calendar")})
        ds["time"].encoding = {"units": "nanoseconds since 1970-01-01", "dtype": "int64"}
        for c in ds.coords:  # variable-length strings (fixed-width ones have no v3 spec)
            if ds[c].dtype.kind == "U":
                ds[c] = ds[c].astype(object)
        ds = ds.load()
        for v in ds.data_vars:
            ds[v].encoding = {"chunks": (min(ds.sizes["time"], 86400), ds.sizes["station"])}
        ds.to_zarr(self.store, group=path, mode="w", zarr_format=3, consolidated=False)
        for n in notes:
            self.quarantine(site, n.get("source", network), n.get("reason", ""), kind="sensors",
                            consolidate=False)
        self.consolidate()
        return ds

    def sensors(self, site: str, network: str) -> xr.Dataset:
        """The stored ``(time, station)`` table of a sensor network (lazy)."""
        ds = self._open_xr(f"{site}/sensors/{network}")
        ds["time"].attrs["timezone"] = "UTC"
        return ds

    def networks(self, site: str) -> list[str]:
        """Sensor networks of a site."""
        return self._members(site, "sensors")

    def instruments(self, site: str) -> list[str]:
        """Instruments with an image cube at a site."""
        return self._members(site, "images")

    # -- products and calibrations ---------------------------------------------------------

    def _write_ds(self, path: str, ds: xr.Dataset, region: dict | str | None,
                  provenance: dict | None) -> None:
        self._writable()
        ds = ds.copy()
        if provenance:
            ds.attrs["provenance"] = json.dumps(provenance, sort_keys=True, default=str)
        ds.attrs.setdefault("skycast_version", __version__)
        if region is None:
            ds.to_zarr(self.store, group=path, mode="w", zarr_format=3, consolidated=False)
            self.consolidate()
        else:
            if not self._has(path):
                raise KeyError(f"{self.url}: region write to /{path} needs a template first "
                               "(write_product_template)")
            ds = ds.drop_vars([v for v in ds.variables
                               if not any(d in (region if isinstance(region, dict) else ds.dims)
                                          for d in ds[v].dims)])
            ds.attrs = {}
            ds.to_zarr(self.store, group=path, mode="r+", region=region, zarr_format=3,
                       consolidated=False)

    def write_product_template(self, site: str, name: str, template: xr.Dataset, *,
                               ledger_dim: str = "time") -> None:
        """Create the product's arrays (metadata only, no chunk data) for later region writes.

        ``template`` must be chunked (dask) the way region writes will be aligned. When it has
        ``ledger_dim``, a ledger with one entry per chunk along that dimension is created
        (``product_ledger``); region writes clear and then mark the entries they cover.
        """
        self._writable()
        if site not in self.sites():
            self.ensure_site(site)
        path = f"{site}/products/{name}"
        template.to_zarr(self.store, group=path, mode="w", compute=False, zarr_format=3,
                         consolidated=False)
        chunks = template.chunks.get(ledger_dim) if template.chunks else None
        if chunks:
            if len(set(chunks[:-1])) > 1:
                raise ValueError(f"product {name}: chunks along {ledger_dim} must be uniform")
            g = self._group(path)
            ChunkLedger.create(g, len(chunks), name="ledger", dim=f"{ledger_dim}_chunk",
                               tracks=ledger_dim)
            g.attrs.update({"ledger_dim": ledger_dim, "ledger_chunk_size": int(chunks[0])})
        self.consolidate()

    def _region_chunks(self, g: zarr.Group, region: dict | str | None, n: int) -> range:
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
        """Write a product dataset to ``/<site>/products/<name>``.

        ``region=None`` (re)writes the whole product; a region (``{"time": slice(a, b)}`` with
        chunk-aligned bounds) writes into an existing template (``write_product_template``), so
        a rerun overwrites exactly those chunks; the ledger entries of those chunks are cleared
        before and marked after the write.
        """
        if site not in self.sites():
            self.ensure_site(site)
        path = f"{site}/products/{name}"
        marks = range(0)
        if region is not None and self._has(path):
            g = self._group(path)
            dim = g.attrs.get("ledger_dim")
            n = int(self.root[f"{path}/{dim}"].shape[0]) if dim and dim in g else 0
            marks = self._region_chunks(g, region, n)
            led = ChunkLedger(g) if marks else None
            for i in marks:
                led.clear(i)
        self._write_ds(path, ds, region, provenance)
        if marks:
            led = ChunkLedger(self._group(path))
            for i in marks:
                led.mark(i)

    def product_ledger(self, site: str, name: str) -> ChunkLedger:
        """The finished-chunk ledger of a product made from a template."""
        return ChunkLedger(self._group(f"{site}/products/{name}"))

    def product(self, site: str, name: str) -> xr.Dataset:
        """A stored product (lazy; the ledger, if any, is left out)."""
        ds = self._open_xr(f"{site}/products/{name}")
        return ds.drop_vars(["ledger"], errors="ignore")

    def products(self, site: str) -> list[str]:
        return self._members(site, "products")

    def write_calibration(self, site: str, instrument: str, ds: xr.Dataset, *,
                          provenance: dict | None = None) -> None:
        """Write a calibration dataset to ``/<site>/calibrations/<instrument>``."""
        if site not in self.sites():
            self.ensure_site(site)
        self._write_ds(f"{site}/calibrations/{instrument}", ds, None, provenance)

    def calibration(self, site: str, instrument: str) -> xr.Dataset:
        return self._open_xr(f"{site}/calibrations/{instrument}")

    # -- quarantine ------------------------------------------------------------------------

    def quarantine(self, site: str, source: str, reason: str, *, kind: str = "image",
                   consolidate: bool = True) -> dict:
        """Record an input that was not ingested, with the reason. Repeats are not duplicated.

        Call from one process at a time (the records are one attribute list).
        """
        self._writable()
        if site not in self.sites():
            self.ensure_site(site)
        g = self.root.require_group(f"{site}/quarantine")
        recs = list(g.attrs.get("records", []))
        rec = {"source": str(source), "reason": str(reason), "kind": kind,
               "recorded": pd.Timestamp.now("UTC").isoformat()}
        if not any(r["source"] == rec["source"] and r["reason"] == rec["reason"] for r in recs):
            recs.append(rec)
            g.attrs["records"] = recs
            if consolidate:
                self.consolidate()
        return rec

    def quarantined(self, site: str) -> list[dict]:
        """Quarantine records of a site (source, reason, kind, recorded)."""
        if not self._has(f"{site}/quarantine"):
            return []
        return list(self._group(f"{site}/quarantine").attrs.get("records", []))

    # -- summary ---------------------------------------------------------------------------

    def _dataset_row(self, site: str, kind: str, name: str) -> dict:
        """Summary row of an xarray-written group (product, calibration)."""
        row = {"site": site, "kind": kind, "name": name, "start": None, "end": None,
               "count": None, "gaps": None, "detail": ""}
        try:
            ds = self._open_xr(f"{site}/{kind}/{name}")
        except Exception as exc:  # noqa: BLE001 - a summary never fails on one odd group
            row["detail"] = f"unreadable: {exc}"
            return row
        tdim = next((d for d in ("time", "issue_time") if d in ds.coords), None)
        if tdim is not None and np.issubdtype(ds[tdim].dtype, np.datetime64):
            t = ds[tdim].values
            row.update(start=_first_last(t)[0], end=_first_last(t)[1], count=int(t.size),
                       gaps=_gaps(t.astype("datetime64[ns]")))
        vars_ = sorted(v for v in ds.data_vars if v != "ledger")
        detail = ", ".join(vars_)
        if "ledger" in ds:
            done = int((ds["ledger"].values > 0).sum())
            detail += f"; {done}/{ds['ledger'].size} chunks finished"
        row["detail"] = detail
        return row

    def summary(self) -> list[dict]:
        """One row per image cube, sensor network, product and quarantine list.

        Keys: ``site, kind, name, start, end, count, gaps, detail``. ``count`` is finished
        images / time steps; ``gaps`` counts intervals longer than 1.5 x the median interval.
        """
        rows: list[dict] = []
        for site in self.sites():
            for inst in self.instruments(site):
                g = self._group(self._img_path(site, inst))
                t = np.asarray(g["time"][:], dtype="int64")
                done = ChunkLedger(g).done_mask()[: t.size]
                td = t[done]
                shp = g["image"].shape
                rows.append({
                    "site": site, "kind": "images", "name": inst,
                    "start": pd.Timestamp(int(td[0])) if td.size else None,
                    "end": pd.Timestamp(int(td[-1])) if td.size else None,
                    "count": int(td.size), "gaps": _gaps(td),
                    "detail": f"{shp[1]}x{shp[2]}x{shp[3]} uint16, {t.size - td.size} unfinished",
                })
            for net in self.networks(site):
                a = self._group(f"{site}/sensors/{net}")
                t = np.asarray(a["time"][:], dtype="int64")
                nst = a["station"].shape[0]
                vars_ = sorted(k for k, arr in a.arrays()
                               if tuple(arr.metadata.dimension_names or ()) == ("time", "station"))
                rows.append({
                    "site": site, "kind": "sensors", "name": net,
                    "start": pd.Timestamp(int(t[0])) if t.size else None,
                    "end": pd.Timestamp(int(t[-1])) if t.size else None,
                    "count": int(t.size), "gaps": _gaps(t),
                    "detail": f"{nst} stations: {', '.join(vars_)}",
                })
            for kind in ("products", "calibrations"):
                for name in self._members(site, kind):
                    rows.append(self._dataset_row(site, kind, name))
            q = self.quarantined(site)
            if q:
                rows.append({"site": site, "kind": "quarantine", "name": "", "start": None,
                             "end": None, "count": len(q), "gaps": None,
                             "detail": "; ".join(sorted({r["kind"] for r in q}))})
        return rows


def _first_last(t: np.ndarray) -> tuple[Any, Any]:
    return (pd.Timestamp(t[0]), pd.Timestamp(t[-1])) if t.size else (None, None)


def open_archive(url: str, mode: str = "r", **kw: Any) -> Archive:
    """Shorthand for :class:`Archive`."""
    return Archive(url, mode, **kw)


def sorted_unique_times(times: Sequence[Any]) -> np.ndarray:
    """Sorted unique UTC times as datetime64[ns]."""
    return from_ns(np.unique(to_ns(list(times))))


