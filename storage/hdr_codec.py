"""Predictive lossless coding of demosaiced HDR image chunks: a Zarr v3 array-to-bytes codec.

A stored USI image is a bilinear demosaic of one Bayer frame (seed section 2.5.7): in each band
one site of the 2 x 2 tile (two for green) is measured and the others are the mean of their
measured neighbours. A general-purpose codec (Blosc bit shuffle + LZ4/Zstd) sees neither that
redundancy nor the smoothness of the sky. :class:`PredictiveHDRCodec` codes every chunk
``(..., H, W, bands)`` of uint16 codes losslessly in three steps, per band and per tile site
(a "plane", ``codes[y::2, x::2, band]``):

1. **palette**: the distinct codes of the plane, sorted; each pixel becomes its index in the
   palette (noise-bounded codes, :mod:`skycast.imaging.quantise`, take a few hundred to a few
   thousand values, so the index is the code in steps of the pixel's noise);
2. **prediction**: the measured sites' indices from their left neighbour in the plane (the
   first column from the one above); the other sites' from the palette entry nearest to the
   integer mean of the band's measured codes in their 3 x 3 neighbourhood (the demosaic's own
   interpolation, decoded first); missing codes (65535) are left out of the mean;
3. **entropy coding**: the zig-zag residual in the smallest unsigned integer type that holds
   it, Blosc Zstd with bit shuffle.

Decoding inverts the steps exactly (cumulative sums for the measured planes, the same integer
prediction for the others), so any uint16 chunk round-trips bit for bit; images that are not
a demosaic (a reduced archive's block means, an 8-bit camera) are coded correctly, with the
interpolation as a plain spatial predictor. ``bayer_pattern`` names the measured sites (None:
site (0, 0) of every band).

Chunk layout (little-endian): the uint32 header ``MAGIC, n_images, H, W, bands``; for every image
and band the uint32 count of measured sites and their ``y, x``; then for every plane (measured
sites first, the others in tile order) uint32 ``palette size, residual item size, compressed
bytes``, the palette (uint16) and the compressed residuals. The chunk names its measured sites,
so it decodes whatever the codec's configuration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numcodecs import Blosc
from zarr.abc.codec import ArrayBytesCodec
from zarr.core.common import parse_named_configuration
from zarr.registry import register_codec

from skycast.errors import BadInputError

if TYPE_CHECKING:
    from typing import Self

    from zarr.core.array_spec import ArraySpec
    from zarr.core.buffer import Buffer, NDBuffer

__all__ = ["CODEC_NAME", "PredictiveHDRCodec", "encode_images", "decode_images",
           "measured_sites"]

CODEC_NAME = "skycast.hdr_predictive"
"""Name of the codec in the Zarr metadata (registered on import and as a ``zarr.codecs``
entry point of the skycast package)."""
MAGIC = 0x31504B53  # b"SKP1"
MISSING = 65535
_TILE = ((0, 0), (0, 1), (1, 0), (1, 1))
_ITEM = {1: np.uint8, 2: np.uint16, 4: np.uint32}


def measured_sites(bayer_pattern: str | None, bands: int) -> list[list[tuple[int, int]]]:
    """The tile sites ``(y, x)`` measured in each band: R, G, B of ``bayer_pattern`` for
    three bands; site (0, 0) of every band for None or another band count."""
    if bayer_pattern is None or bands != 3:
        return [[(0, 0)] for _ in range(bands)]
    if bayer_pattern not in ("RGGB", "BGGR", "GRBG", "GBRG"):
        raise BadInputError("bayer_pattern", f"{bayer_pattern!r}: use RGGB, BGGR, GRBG or GBRG")
    return [[_TILE[k] for k, c in enumerate(bayer_pattern) if c == colour] for colour in "RGB"]


def _zigzag(d: np.ndarray) -> np.ndarray:
    d = d.astype(np.int64)
    return ((d << 1) ^ (d >> 63)).astype(np.uint64)


def _unzigzag(z: np.ndarray) -> np.ndarray:
    z = z.astype(np.int64)
    return (z >> 1) ^ -(z & 1)


def _left_residual(i: np.ndarray) -> np.ndarray:
    r = i.copy()
    r[:, 1:] -= i[:, :-1]
    r[1:, 0] -= i[:-1, 0]
    return r


def _left_decode(r: np.ndarray) -> np.ndarray:
    r = r.copy()
    r[:, 0] = np.cumsum(r[:, 0])
    return np.cumsum(r, axis=1)


def _padded_measured(band: np.ndarray, sites: list[tuple[int, int]]) -> tuple:
    """The band's valid measured codes (int64, 0 elsewhere) and their mask, padded by one."""
    measured = np.zeros(band.shape, bool)
    for y, x in sites:
        measured[y::2, x::2] = True
    ok = measured & (band != MISSING)
    return np.pad(np.where(ok, band, 0).astype(np.int64), 1), np.pad(ok, 1)


def _interpolated(padded: tuple, sites: list[tuple[int, int]], y: int, x: int,
                  shape: tuple[int, int]) -> np.ndarray:
    """Integer mean (rounded half up) of the valid measured codes in the 3 x 3 neighbourhood
    of every pixel of site ``(y, x)`` [codes]; 0 where there are none. (ph, pw) int64."""
    v, m = padded
    ph, pw = shape
    s = np.zeros(shape, np.int64)
    n = np.zeros(shape, np.int64)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if (dy or dx) and ((y + dy) % 2, (x + dx) % 2) in sites:
                s += v[1 + y + dy::2, 1 + x + dx::2][:ph, :pw]
                n += m[1 + y + dy::2, 1 + x + dx::2][:ph, :pw]
    return np.where(n > 0, (2 * s + n) // np.maximum(2 * n, 1), 0)


def _nearest(palette: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Index of the palette entry nearest to each value in 0..65535 (the lower on a tie)."""
    p = palette.astype(np.int64)
    v = np.arange(65536)
    hi = np.clip(np.searchsorted(p, v), 0, p.size - 1)
    lo = np.clip(hi - 1, 0, None)
    table = np.where(np.abs(p[lo] - v) <= np.abs(p[hi] - v), lo, hi)
    return table[value]


def _order(sites: list[tuple[int, int]]) -> list[tuple[int, int]]:
    return list(sites) + [s for s in _TILE if s not in sites]


def _compress(z: np.ndarray, clevel: int) -> tuple[int, bytes]:
    top = int(z.max()) if z.size else 0
    item = 1 if top < 2 ** 8 else 2 if top < 2 ** 16 else 4
    data = np.ascontiguousarray(z.astype(_ITEM[item]))
    return item, bytes(Blosc(cname="zstd", clevel=clevel, shuffle=Blosc.BITSHUFFLE).encode(data))


def encode_images(codes, bayer_pattern: str | None = None, *, clevel: int = 5) -> bytes:
    """Code ``(..., H, W, bands)`` uint16 images losslessly (module docstring)."""
    c = np.asarray(codes)
    if c.dtype != np.uint16 or c.ndim < 3:
        raise BadInputError("codes", f"dtype {c.dtype}, shape {c.shape}: expected uint16 "
                            "(..., H, W, bands)")
    h, w, nb = c.shape[-3:]
    imgs = c.reshape(-1, h, w, nb)
    sites = measured_sites(bayer_pattern, nb)
    out = [np.array([MAGIC, imgs.shape[0], h, w, nb], "<u4").tobytes()]
    for img in imgs:
        for b in range(nb):
            band = img[:, :, b]
            out.append(np.array([len(sites[b]), *(v for s in sites[b] for v in s)],
                                "<u4").tobytes())
            padded = None
            for y, x in _order(sites[b]):
                p = band[y::2, x::2]
                if p.size == 0:
                    out.append(np.array([0, 1, 0], "<u4").tobytes())
                    continue
                present = np.bincount(p.ravel(), minlength=65536) > 0
                pal = np.flatnonzero(present).astype("<u2")
                idx = (np.cumsum(present) - 1)[p]
                if (y, x) in sites[b]:
                    res = _left_residual(idx)
                else:
                    if padded is None:
                        padded = _padded_measured(band, sites[b])
                    res = idx - _nearest(pal, _interpolated(padded, sites[b], y, x, p.shape))
                item, blob = _compress(_zigzag(res), clevel)
                out += [np.array([pal.size, item, len(blob)], "<u4").tobytes(), pal.tobytes(),
                        blob]
    return b"".join(out)


def decode_images(data: bytes, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Inverse of :func:`encode_images`: uint16 images ``(n, H, W, bands)``, or ``shape``."""
    buf = memoryview(bytes(data))
    head = np.frombuffer(buf[:20], "<u4")
    if head.size < 5 or int(head[0]) != MAGIC:
        raise BadInputError("chunk", f"not a {CODEC_NAME} chunk (bad header)")
    n, h, w, nb = (int(v) for v in head[1:])
    out = np.empty((n, h, w, nb), np.uint16)
    pos = 20
    blosc = Blosc()
    for k in range(n):
        for b in range(nb):
            pos = _decode_band(buf, pos, out[k, :, :, b], blosc, h, w)
    return out.reshape(shape) if shape is not None else out


def _decode_band(buf: memoryview, pos: int, band: np.ndarray, blosc: Blosc, h: int,
                 w: int) -> int:
    n_meas = int(np.frombuffer(buf[pos:pos + 4], "<u4")[0])
    pos += 4
    sites = [tuple(int(v) for v in np.frombuffer(buf[pos + 8 * i:pos + 8 * i + 8], "<u4"))
             for i in range(n_meas)]
    pos += 8 * n_meas
    padded = None
    for y, x in _order(sites):
        npal, item, nbytes = (int(v) for v in np.frombuffer(buf[pos:pos + 12], "<u4"))
        pos += 12
        if npal == 0:
            continue
        pal = np.frombuffer(buf[pos:pos + 2 * npal], "<u2")
        pos += 2 * npal
        ph, pw = len(range(y, h, 2)), len(range(x, w, 2))
        z = np.frombuffer(blosc.decode(buf[pos:pos + nbytes]), _ITEM[item]).reshape(ph, pw)
        pos += nbytes
        res = _unzigzag(z)
        if (y, x) in sites:
            idx = _left_decode(res)
        else:
            if padded is None:
                padded = _padded_measured(band, sites)
            idx = res + _nearest(pal, _interpolated(padded, sites, y, x, (ph, pw)))
        band[y::2, x::2] = pal[idx]
    return pos


@dataclass(frozen=True)
class PredictiveHDRCodec(ArrayBytesCodec):
    """Zarr v3 array-to-bytes codec of :func:`encode_images` (uint16 ``(..., H, W, bands)``
    chunks; lossless). Configuration: ``bayer_pattern`` (the measured sites; None: site (0, 0)
    of every band) and the Zstd ``clevel``."""

    is_fixed_size = False

    bayer_pattern: str | None = None
    clevel: int = 5

    def __init__(self, *, bayer_pattern: str | None = None, clevel: int = 5) -> None:
        measured_sites(bayer_pattern, 3)  # checks the pattern
        object.__setattr__(self, "bayer_pattern", bayer_pattern)
        object.__setattr__(self, "clevel", int(clevel))

    @classmethod
    def from_dict(cls, data) -> Self:
        _, conf = parse_named_configuration(data, CODEC_NAME, require_configuration=False)
        return cls(**(conf or {}))

    def to_dict(self) -> dict:
        return {"name": CODEC_NAME,
                "configuration": {"bayer_pattern": self.bayer_pattern, "clevel": self.clevel}}

    def evolve_from_array_spec(self, array_spec: ArraySpec) -> Self:
        dt = np.dtype(array_spec.dtype.to_native_dtype())
        if dt != np.uint16 or len(array_spec.shape) < 3:
            raise BadInputError(CODEC_NAME, f"dtype {dt}, chunk shape {array_spec.shape}: "
                                "expected uint16 (..., H, W, bands)")
        return self

    def _decode_sync(self, chunk_bytes: Buffer, chunk_spec: ArraySpec) -> NDBuffer:
        arr = decode_images(chunk_bytes.to_bytes(), tuple(chunk_spec.shape))
        return chunk_spec.prototype.nd_buffer.from_numpy_array(arr)

    async def _decode_single(self, chunk_bytes: Buffer, chunk_spec: ArraySpec) -> NDBuffer:
        return self._decode_sync(chunk_bytes, chunk_spec)

    def _encode_sync(self, chunk_array: NDBuffer, chunk_spec: ArraySpec) -> Buffer | None:
        data = encode_images(np.asarray(chunk_array.as_numpy_array(), np.uint16),
                             self.bayer_pattern, clevel=self.clevel)
        return chunk_spec.prototype.buffer.from_bytes(data)

    async def _encode_single(self, chunk_array: NDBuffer, chunk_spec: ArraySpec
                             ) -> Buffer | None:
        return self._encode_sync(chunk_array, chunk_spec)

    def compute_encoded_size(self, input_byte_length: int, _chunk_spec: ArraySpec) -> int:
        """Not a stub: zarr's ``ArrayBytesCodec`` contract for a codec whose output size depends
        on the data (``zarr.abc.codec``: "Raises a NotImplementedError for codecs with
        variable-sized outputs (e.g. compressors)"), as zarr's own Blosc and Zstd codecs do; zarr
        calls it only for sharding's fixed-size index, which this codec never encodes."""
        raise NotImplementedError(f"{CODEC_NAME} chunks have a data-dependent size")


register_codec(CODEC_NAME, PredictiveHDRCodec)
