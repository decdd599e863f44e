"""How an archive's HDR images are encoded and decoded (``docs/ARCHIVE.md``): the codecs of an
image cube (lossless Blosc LZ4, or the optional noise-bounded :mod:`skycast.storage.hdr_codec`
with Zstd), the stored codes' decoding to radiance with each image's scale factor, each image's
encoding from its provenance, and batched readers of a block of slots. The cubes themselves are
:mod:`skycast.storage.image_cube` (which re-exports these names).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from zarr.codecs import BloscCodec

from skycast.storage.hdr_codec import PredictiveHDRCodec  # registers the codec for readers

__all__ = ["IMAGE_COMPRESSORS", "NOISE_BOUNDED_COMPRESSORS", "noise_bounded_serializer",
           "image_codecs", "decode_radiance", "encoding_of", "SlotReader", "read_slots"]

IMAGE_COMPRESSORS = (BloscCodec(cname="lz4", clevel=5, shuffle="bitshuffle"),)
"""Codec of image and preview chunks: Blosc LZ4 with bit shuffle (a core Zarr v3 codec). On a
noisy 1748x1748x3 uint16 HDR image it wrote in about 52 ms to 11.5 MB, against 84 ms and
16.0 MB for zarr's default Zstd level 0 (2-core machine, see docs/ARCHIVE.md)."""
NOISE_BOUNDED_COMPRESSORS = (BloscCodec(cname="zstd", clevel=5, shuffle="bitshuffle"),)
"""Codec of the images of an instrument with ``quantisation`` in cubes created before
:func:`noise_bounded_serializer` (Blosc Zstd 5 bit shuffle on the codes); such cubes keep it
and read as before."""


def noise_bounded_serializer(instrument_cfg):
    """Array-to-bytes codec of a new image cube of an instrument with ``quantisation``
    (noise-bounded codes, :mod:`skycast.imaging.quantise`): the predictive lossless codec
    :class:`skycast.storage.hdr_codec.PredictiveHDRCodec` with the instrument's Bayer pattern
    (about 3.2 MB per 1748 px image at ``noise_fraction`` 1 against 6.5 MB under
    :data:`NOISE_BOUNDED_COMPRESSORS`; ``python bench/storage_noise_bounded.py``)."""
    return PredictiveHDRCodec(bayer_pattern=getattr(instrument_cfg, "bayer_pattern", None))


def image_codecs(instrument_cfg) -> tuple[tuple, Any]:
    """``(compressors, serializer)`` of a new image cube of ``instrument_cfg``: Blosc LZ4 bit
    shuffle for lossless images (the default), :func:`noise_bounded_serializer` alone for an
    instrument with ``quantisation``. An existing cube keeps the codecs it was created with
    (they are in its Zarr metadata), so cubes written before a change read as before."""
    if getattr(instrument_cfg, "quantisation", None) is not None:
        return (), noise_bounded_serializer(instrument_cfg)
    return IMAGE_COMPRESSORS, "auto"
IMAGE_FILL = 65535
"""Fill value of ``image``: the missing-pixel code (``skycast.imaging.encode.FILL_VALUE``)."""

def decode_radiance(codes, scale_factor) -> np.ndarray:
    """Stored uint16 image codes to float32 radiance ``codes * scale_factor`` (H, W, bands)
    (:func:`skycast.imaging.encode.from_uint16`); the missing-pixel code :data:`IMAGE_FILL`
    decodes to NaN. 8-bit display images are stored with
    ``scale_factor`` 1 and never hold the fill code, so they decode to their codes."""
    from skycast.imaging.encode import from_uint16

    return from_uint16(np.asarray(codes), float(np.asarray(scale_factor)))


def encoding_of(provenance: str) -> str:
    """``"display"`` for an image ingested as a single 8-bit frame (provenance method
    ``single-8bit``: JPEG codes, not radiance), else ``"linear"`` (HDR radiance)."""
    import json

    try:
        method = json.loads(str(provenance) or "{}").get("method", "")
    except (json.JSONDecodeError, AttributeError):
        method = ""
    return "display" if method == "single-8bit" else "linear"


class SlotReader:
    """The images of a block of slots of one cube (:meth:`ImageCubeMixin.slot_reader`)."""

    def __init__(self, image, scale: dict[int, Any], encodings: dict[int, str]):
        self._image, self._scale, self._enc = image, scale, encodings

    def radiance(self, slot: int) -> np.ndarray:
        """The slot's image decoded like :meth:`ImageCubeMixin.radiance_slot`."""
        return decode_radiance(self._image[int(slot)], self._scale[int(slot)])

    def encoding(self, slot: int) -> str:
        """The slot's encoding like :meth:`ImageCubeMixin.image_encoding`."""
        return self._enc[int(slot)]


def read_slots(g, slots) -> SlotReader:
    """:meth:`ImageCubeMixin.slot_reader` on an open image cube group ``g``."""
    idx = np.asarray([int(s) for s in slots], dtype=np.int64)
    if idx.size:
        scale = np.asarray(g["scale_factor"].oindex[idx])
        prov = np.asarray(g["provenance"].oindex[idx])
    else:
        scale = prov = np.zeros(0)
    return SlotReader(g["image"], {int(s): scale[k] for k, s in enumerate(idx)},
                      {int(s): encoding_of(prov[k]) for k, s in enumerate(idx)})
