"""Image cubes and previews of an archive (``/<site>/images/<instrument>``, ``/<site>/previews/...``).

Slots are in arrival order: a slot is appended for every new capture time, in time order within
one run, and never moved, so images that arrive late (yesterday's after today's) are appended
without touching what is stored. ``time(slot)`` holds each slot's UTC time;
:meth:`ImageCubeMixin.images` and :meth:`~ImageCubeMixin.previews` return finished slots sorted
by time on a ``time`` dimension. A slot is finished when its ``ledger`` entry is set, which
happens in the same commit as its image: an ingest run never commits a slot without its image
(``docs/ARCHIVE.md``). Image chunks are one image each (``(1, H, W, bands)``), so parallel
workers write disjoint chunks.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from skycast import __version__
from skycast.config import InstrumentConfig, config_hash
from skycast.errors import BadInputError
from skycast.storage.cf import NAT, TIME_ATTRS, cf_attrs, from_json_text, json_text
from skycast.storage.image_codecs import (  # noqa: F401 - re-exported: the encodings
    IMAGE_COMPRESSORS,
    IMAGE_FILL,
    NOISE_BOUNDED_COMPRESSORS,
    SlotReader,
    decode_radiance,
    encoding_of,
    image_codecs,
    noise_bounded_serializer,
    read_slots,
)
from skycast.storage.ledger import ChunkLedger
from skycast.times import from_ns, to_ns

TIME_CHUNK = 4096
"""Chunk length of ``time(slot)``: written by the one process that plans a run's slots (the
per-slot arrays that parallel workers write are chunked by 1)."""
BAND_NAMES = ("R", "G", "B")



def _times_ns(times: Any, source: str) -> np.ndarray:
    """UTC ns of archive times (``skycast.times`` rule).

    Tz-aware values of any kind are converted; naive datetime values (numpy ``datetime64``,
    pandas timestamps, the form in which the archive itself returns its coordinates) are the
    archive's UTC (``CONVENTIONS.md``). Naive text is refused: its zone is unknown.
    """
    if not isinstance(times, pd.Index | pd.Series) and hasattr(times, "values"):
        # (pandas first: hasattr would read DatetimeIndex.values, deprecated for tz-aware)
        times = times.values  # xarray
    if isinstance(times, np.ndarray) and times.size == 0:
        return np.zeros(0, "int64")
    flat = np.asarray(times, dtype=object).ravel() if np.ndim(times) else [times]
    text = any(isinstance(v, str) for v in flat)
    return to_ns(times, source=source, timezone=None if text else "UTC")


class ImageCubeMixin:
    """Image-cube methods of :class:`skycast.storage.archive.Archive`."""

    # -- paths and metadata ----------------------------------------------------------------

    @staticmethod
    def _img_path(site: str, instrument: str) -> str:
        return f"{site}/images/{instrument}"

    @staticmethod
    def _prev_path(site: str, instrument: str) -> str:
        return f"{site}/previews/{instrument}"

    def instruments(self, site: str) -> list[str]:
        """Instruments with an image cube at a site."""
        return self._members(site, "images")

    def instrument_config(self, site: str, instrument: str) -> InstrumentConfig | None:
        """The instrument config stored with an image cube at ingestion, None if absent."""
        path = self._img_path(site, instrument)
        if not self._has(path):
            return None
        d = from_json_text(self._group(path).attrs.get("instrument"))
        return InstrumentConfig.model_validate(d) if d else None

    def image_shape(self, site: str, instrument: str) -> tuple[int, int, int]:
        """Shape of one stored image ``(height, width, bands)`` [px]."""
        if self._wroot is not None:  # a writer: its open arrays know the shape
            return tuple(self._cube_arrays(site, instrument)["image"].shape[1:])
        return tuple(self._group(self._img_path(site, instrument))["image"].shape[1:])

    def preview_shape(self, site: str, instrument: str) -> tuple[int, int]:
        """Shape ``(height, width)`` of the cube's previews [px]."""
        if self._wroot is not None:
            return tuple(self._cube_arrays(site, instrument)["preview"].shape[1:3])
        return tuple(self._group(self._prev_path(site, instrument))["preview"].shape[1:3])

    def _cube_arrays(self, site: str, instrument: str, *, slot: int = 0) -> dict:
        """The writable arrays of one cube, opened once per session (``self._cache``).

        Opening a Zarr array reads its metadata from the store; a worker that writes hundreds
        of images into one fork opens them once. The images are written with
        ``write_empty_chunks`` on: every image chunk is stored as it is, without the
        comparison against the fill value (the stored bytes read back the same either way).
        Re-opened when ``slot`` lies beyond the cached shape (the cube grew in this session).
        """
        path = self._img_path(site, instrument)
        key = ("arrays", path)
        arrs = self._cache.get(key)
        if arrs is None or slot >= arrs["image"].shape[0]:
            root = self._wroot
            g, pg = root[path], root[self._prev_path(site, instrument)]
            full = {"write_empty_chunks": True}
            arrs = {"image": g["image"].with_config(full),
                    "preview": pg["preview"].with_config(full),
                    "scale_factor": g["scale_factor"], "provenance": g["provenance"],
                    "ledger": ChunkLedger(g)}
            self._cache[key] = arrs
        return arrs

    def _slot_times(self, site: str, instrument: str) -> np.ndarray:
        """int64 UTC ns of every slot, in slot (arrival) order (cached per snapshot)."""
        path = self._img_path(site, instrument)
        key = ("slots", path)
        if key not in self._cache:
            if not self._has(path):
                return np.zeros(0, "int64")
            self._cache[key] = np.asarray(self._group(path)["time"][:], dtype="int64")
        return self._cache[key]

    def image_times(self, site: str, instrument: str) -> np.ndarray:
        """Every slot's time (datetime64[ns] UTC), in slot order, finished or not."""
        return from_ns(self._slot_times(site, instrument))

    # -- template --------------------------------------------------------------------------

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
    ) -> np.ndarray:
        """Create the image cube if absent and give every time a slot; returns the slots.

        Times already present keep their slot (a rerun overwrites the same chunks); new times
        get new slots appended in time order, whether they are later or earlier than the stored
        ones (late data): nothing stored moves. Call it inside the transaction (or run) that
        writes the images, so that a failed run leaves no empty slot behind.

        Parameters
        ----------
        site, instrument_cfg
            The site id (``ensure_site`` first) and instrument.
        times : iterable of datetimes
            UTC times (tz-aware, or naive datetime64 meaning UTC).
        height, width, bands : int
            Shape of one stored image [px]. Must match an existing cube.
        preview_size : (height, width), optional
            Shape of the uint8 previews; default: the longest side scaled to 512 px.

        Returns
        -------
        numpy.ndarray of int, shape (n,)
            The slot index of each input time.
        """
        self._writable()
        if site not in self.sites():
            raise KeyError(f"{self.url}: no site {site!r}; call ensure_site first")
        inst = instrument_cfg.id
        req = _times_ns(times if isinstance(times, np.ndarray | pd.DatetimeIndex)
                        else list(times), f"{self.url}/{site}/images/{inst}")
        if preview_size is None:
            s = 512 / max(height, width)
            preview_size = (max(1, round(height * s)), max(1, round(width * s)))
        path = self._img_path(site, inst)
        attrs = cf_attrs({
            "title": f"sky images of {site}/{inst}",
            "instrument": json_text(instrument_cfg.model_dump(mode="json")),
            "instrument_config_hash": config_hash(instrument_cfg),
            "exposure_times_s": [float(x) for x in instrument_cfg.exposure_times_s] or "[]",
            "skycast_version": __version__,
        })
        with self._write(f"image cube {path}") as root:
            if not self._has(path):
                compressors, serializer = image_codecs(instrument_cfg)
                self._create_cube(root, site, inst, attrs, (height, width, bands), preview_size,
                                  compressors=compressors, serializer=serializer)
            g = root[path]
            shp = g["image"].shape
            if shp[1:] != (height, width, bands):
                raise BadInputError(f"{self.url}/{path}", f"image shape {(height, width, bands)}"
                                    f" does not match the cube's {shp[1:]}")
            if g.attrs.get("instrument_config_hash") != attrs["instrument_config_hash"]:
                g.attrs.update(attrs)
            existing = self._slot_times(site, inst)
            pos = {int(t): i for i, t in enumerate(existing)}
            new = sorted({int(t) for t in req} - set(pos))
            if new:
                n0, n1 = existing.size, existing.size + len(new)
                pg = root[self._prev_path(site, inst)]
                for a in (g["image"], g["scale_factor"], g["provenance"], g["time"],
                          g["ledger"], pg["preview"], pg["time"]):
                    a.resize((n1, *a.shape[1:]))
                vals = np.asarray(new, dtype="int64")
                g["time"][n0:n1] = vals
                pg["time"][n0:n1] = vals
                for i, t in enumerate(new):
                    pos[t] = n0 + i
                self._cache[("slots", path)] = np.concatenate([existing, vals])
                self._cache.pop(("arrays", path), None)
        return np.asarray([pos[int(t)] for t in req], dtype="int64")

    def _create_cube(self, root, site: str, inst: str, attrs: dict, shape: tuple,
                     preview_size: tuple[int, int], *,
                     compressors: tuple = IMAGE_COMPRESSORS, serializer="auto") -> None:
        height, width, bands = shape
        names = list(BAND_NAMES[:bands]) if bands == 3 else [str(b) for b in range(bands)]
        g = root.require_group(self._img_path(site, inst))
        g.attrs.update(attrs)
        g.create_array("image", shape=(0, height, width, bands),
                       chunks=(1, height, width, bands), dtype="uint16", fill_value=IMAGE_FILL,
                       compressors=compressors, serializer=serializer,
                       dimension_names=["slot", "y", "x", "band"]).attrs.update({
            "long_name": "sky image (HDR radiance = image * scale_factor, relative units)",
            "units": "1", "_FillValue": IMAGE_FILL, "coordinates": "time",
            "comment": "code 65535: missing pixel or unfinished slot (ledger 0)",
            "skycast_encoding": "radiance_uint16"})
        self._slot_time_array(g)
        self._band_array(g, names)
        g.create_array("scale_factor", shape=(0,), chunks=(1,), dtype="float64",
                       fill_value=np.nan, dimension_names=["slot"]).attrs.update({
            "long_name": "radiance per image count: radiance = image * scale_factor",
            "units": "1", "coordinates": "time"})
        g.create_array("provenance", shape=(0,), chunks=(1,), dtype=str, fill_value="",
                       dimension_names=["slot"]).attrs.update({
            "long_name": "JSON provenance of the image (source files, code version, "
                         "config hash)", "coordinates": "time"})
        ChunkLedger.create(g, 0, dim="slot", tracks="image")
        g["ledger"].attrs["coordinates"] = "time"
        pg = root.require_group(self._prev_path(site, inst))
        pg.attrs.update(cf_attrs({"title": f"previews of {site}/{inst}",
                                  "instrument_config_hash": attrs["instrument_config_hash"]}))
        ph, pw = preview_size
        pg.create_array("preview", shape=(0, ph, pw, bands), chunks=(1, ph, pw, bands),
                        dtype="uint8", fill_value=0, compressors=IMAGE_COMPRESSORS,
                        dimension_names=["slot", "y", "x", "band"]).attrs.update({
            "long_name": "tone-mapped 8-bit preview of the sky image", "units": "1",
            "coordinates": "time",
            "comment": "display only; a slot is finished where the image cube's ledger is set"})
        self._slot_time_array(pg)
        self._band_array(pg, names)

    @staticmethod
    def _slot_time_array(g) -> None:
        g.create_array("time", shape=(0,), chunks=(TIME_CHUNK,), dtype="int64", fill_value=NAT,
                       dimension_names=["slot"]).attrs.update(TIME_ATTRS)

    @staticmethod
    def _band_array(g, names: list[str]) -> None:
        b = g.create_array("band", shape=(len(names),), chunks=(len(names),), dtype=str,
                           fill_value="", dimension_names=["band"])
        b[:] = np.asarray(names, dtype=object)
        b.attrs.update({"long_name": "colour band"})

    # -- slots -----------------------------------------------------------------------------

    def _slot(self, site: str, instrument: str, time: Any) -> int:
        path = self._img_path(site, instrument)
        t = int(_times_ns(time, f"{self.url}/{path}")[0])
        key = ("slot_index", path)
        for attempt in (0, 1):  # re-read once on a miss (another writer may have added it)
            if attempt:
                self._cache.pop(("slots", path), None)
                self._cache.pop(key, None)
            if key not in self._cache:
                self._cache[key] = {int(v): i for i, v in
                                    enumerate(self._slot_times(site, instrument))}
            i = self._cache[key].get(t)
            if i is not None:
                return i
        raise KeyError(f"{self.url}: no slot for {pd.Timestamp(t).isoformat()}Z in /{path} "
                       "(ensure_image_cube adds it)")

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
        """Write one image into its slot (idempotent): image, preview, scale factor, provenance
        and ledger mark in one transaction.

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
        shape = self.image_shape(site, instrument)
        img = np.asarray(image_uint16)
        if img.dtype != np.uint16:
            raise BadInputError(f"{self.url}/{path}", f"image dtype {img.dtype}, expected uint16")
        if img.shape != shape:
            raise BadInputError(f"{self.url}/{path}", f"image shape {img.shape}, expected {shape}")
        pv = None
        if preview is not None:
            pv = np.asarray(preview)
            pshape = (*self.preview_shape(site, instrument), shape[2])
            if pv.dtype != np.uint8 or pv.shape != pshape:
                raise BadInputError(f"{self.url}/{path}", f"preview {pv.dtype} {pv.shape}, "
                                    f"expected uint8 {pshape}")
        i = self._slot(site, instrument, time)
        prov = {**(provenance or {}), "code_version": __version__,
                "written": pd.Timestamp.now("UTC").isoformat()}
        releaser = self._chunk_releaser()
        if releaser is not None:
            releaser.start()
        with self._write(f"image {path} slot {i}"):
            a = self._cube_arrays(site, instrument, slot=i)
            # a (1, H, W, bands) selection is the whole chunk: zarr encodes the image as it is
            # (an integer index would make it copy the image into a new fill-valued chunk)
            a["image"][i:i + 1] = img[None]
            if pv is not None:
                a["preview"][i:i + 1] = pv[None]
            a["scale_factor"][i] = float(scale_factor)
            a["provenance"][i] = json_text(prov)
            a["ledger"].mark(i)
        if releaser is not None:  # the image's chunk file: to disk, out of the page cache
            releaser.release()
        return i

    def drop_unfinished_slots(self, site: str, instrument: str, *, since: int) -> int:
        """Remove unfinished slots at index >= ``since`` by moving later finished ones down.

        For a run that added slots ``since..`` and could not fill some of them (bad inputs
        quarantined under ``--skip-bad``), before it commits: slots below ``since`` (stored)
        are never touched. Returns the number of slots removed.
        """
        path = self._img_path(site, instrument)
        with self._write(f"compact {path}") as root:
            g, pg = root[path], root[self._prev_path(site, instrument)]
            done = np.asarray(g["ledger"][since:]) > 0
            if done.all():
                return 0
            keep = since + np.flatnonzero(done)
            for k, src in enumerate(keep):
                dst = since + k
                if dst != src:
                    for a in (g["image"], g["scale_factor"], g["provenance"], g["time"],
                              g["ledger"], pg["preview"], pg["time"]):
                        a[dst] = a[src]
            n1 = since + keep.size
            for a in (g["image"], g["scale_factor"], g["provenance"], g["time"], g["ledger"],
                      pg["preview"], pg["time"]):
                a.resize((n1, *a.shape[1:]))
            self._cache.pop(("slots", path), None)
            self._cache.pop(("slot_index", path), None)
            self._cache.pop(("arrays", path), None)
            return int(done.size - keep.size)

    def has_image(self, site: str, instrument: str, time: Any) -> bool:
        """Whether a finished image is stored at ``time``."""
        if not self._has(self._img_path(site, instrument)):
            return False
        try:
            i = self._slot(site, instrument, time)
        except KeyError:
            return False
        return self.image_ledger(site, instrument).done(i)

    def image_ledger(self, site: str, instrument: str) -> ChunkLedger:
        """The ledger of an image cube (one entry per slot)."""
        return ChunkLedger(self._group(self._img_path(site, instrument)))

    def finished_slots(self, site: str, instrument: str) -> np.ndarray:
        """Slot indices of the finished images, sorted by time."""
        done = np.flatnonzero(self.image_ledger(site, instrument).done_mask())
        t = self._slot_times(site, instrument)[done]
        return done[np.argsort(t, kind="stable")]

    def _sorted_view(self, ds: xr.Dataset, slots: np.ndarray, first: str) -> xr.Dataset:
        ds = ds[[first, *sorted(v for v in ds.data_vars if v != first)]]  # the image var first
        ds = ds.isel(slot=slots)
        ds = ds.assign_coords(slot=("slot", slots))
        out = ds.swap_dims(slot="time")
        out["time"].attrs["timezone"] = "UTC"
        return out

    def images(self, site: str, instrument: str, *, complete_only: bool = True) -> xr.Dataset:
        """The image cube as a lazy (dask) dataset on ``time``, sorted by time.

        ``complete_only`` keeps finished slots only; ``slot`` stays as a coordinate (the index
        products aligned with the cube use). Codes are returned as stored (uint16, 65535 =
        missing pixel).
        """
        path = self._img_path(site, instrument)
        ds = self._open_xr(path, mask_and_scale=False)
        if complete_only:
            slots = self.finished_slots(site, instrument)
        else:
            slots = np.argsort(self._slot_times(site, instrument), kind="stable")
        return self._sorted_view(ds, slots, "image")

    def previews(self, site: str, instrument: str, *, complete_only: bool = True) -> xr.Dataset:
        """The uint8 previews (lazy) on ``time``, sorted, finished images only by default."""
        ds = self._open_xr(self._prev_path(site, instrument), mask_and_scale=False)
        if complete_only:
            slots = self.finished_slots(site, instrument)
        else:
            slots = np.argsort(self._slot_times(site, instrument), kind="stable")
        return self._sorted_view(ds, slots, "preview")

    def preview(self, site: str, instrument: str, time: Any) -> np.ndarray:
        """One finished preview ``(h, w, bands)`` uint8."""
        i = self._finished_slot(site, instrument, time)
        return np.asarray(self._group(self._prev_path(site, instrument))["preview"][i])

    def _finished_slot(self, site: str, instrument: str, time: Any) -> int:
        path = self._img_path(site, instrument)
        i = self._slot(site, instrument, time)
        if not self.image_ledger(site, instrument).done(i):
            t = pd.Timestamp(int(_times_ns(time, path)[0]))
            raise KeyError(f"{self.url}: image at {t.isoformat()}Z in /{path} is not "
                           "(completely) written")
        return i

    def radiance(self, site: str, instrument: str, time: Any) -> np.ndarray:
        """One finished image decoded to float32 ``(H, W, bands)``: ``image * scale_factor``.

        Code 65535 (``skycast.imaging.encode.FILL_VALUE``, a missing pixel) decodes to NaN.

        Raises
        ------
        KeyError
            If there is no finished image at ``time``.
        """
        i = self._finished_slot(site, instrument, time)
        return self.radiance_slot(site, instrument, i)

    def radiance_slot(self, site: str, instrument: str, slot: int) -> np.ndarray:
        """The image of a slot decoded like :meth:`radiance` (:func:`decode_radiance`)."""
        g = self._group(self._img_path(site, instrument))
        return decode_radiance(g["image"][int(slot)], g["scale_factor"][int(slot)])

    def slot_reader(self, site: str, instrument: str, slots) -> SlotReader:
        """A reader of the images of ``slots`` (a block): the cube's arrays opened once and
        every slot's ``scale_factor`` and provenance read in one selection each (one-element
        chunks: read one image at a time, they cost as much again as the image's own read).
        Its :meth:`SlotReader.radiance` and :meth:`SlotReader.encoding` give what
        :meth:`radiance_slot` and :meth:`image_encoding` give."""
        return read_slots(self._group(self._img_path(site, instrument)), slots)

    def image_encoding(self, site: str, instrument: str, slot: int | None = None,
                       time: Any = None) -> str:
        """``"display"`` or ``"linear"``: what the image of a slot (or of a finished image's
        ``time``) holds, from its provenance (:func:`encoding_of`)."""
        i = self._finished_slot(site, instrument, time) if slot is None else int(slot)
        return encoding_of(self._group(self._img_path(site, instrument))["provenance"][i])
