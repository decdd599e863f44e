"""The predictive lossless image codec (skycast.storage.hdr_codec): bit-exact round trips of any
uint16 chunk, through Zarr, and the noise bound of noise-bounded codes (seed eq. 2.7, section
2.5.6) kept per pixel after storage."""

from __future__ import annotations

import numpy as np
import pytest
import zarr

from skycast.config import QuantisationConfig
from skycast.errors import BadInputError
from skycast.imaging import encode, pipeline
from skycast.imaging.quantise import pixel_noise_counts
from skycast.storage.hdr_codec import (
    CODEC_NAME,
    PredictiveHDRCodec,
    decode_images,
    encode_images,
    measured_sites,
)

TIMES = (0.003, 0.012, 0.048)  # the USI bracket: t, 4t, 16t (seed section 2.5)
GAIN, READ, BIAS = 0.174, 3.6, 40.0


@pytest.mark.parametrize("pattern", [None, "RGGB", "BGGR", "GRBG", "GBRG"])
@pytest.mark.parametrize("shape", [(1, 7, 9, 3), (2, 16, 15, 3), (1, 5, 4, 1), (1, 1, 1, 3)])
def test_any_uint16_chunk_round_trips_bit_for_bit(pattern, shape):
    """Random codes over the full range (the missing code 65535 and 0 included), odd sizes,
    several images per chunk and one band: decoding returns the input exactly."""
    rng = np.random.default_rng(sum(shape))
    x = rng.integers(0, 65536, shape).astype(np.uint16)
    x.reshape(-1)[:: 5] = 65535
    x.reshape(-1)[1:: 7] = 0
    assert np.array_equal(decode_images(encode_images(x, pattern), shape), x)


def test_measured_sites_of_the_bayer_patterns():
    assert measured_sites("RGGB", 3) == [[(0, 0)], [(0, 1), (1, 0)], [(1, 1)]]
    assert measured_sites("GBRG", 3) == [[(1, 0)], [(0, 0), (1, 1)], [(0, 1)]]
    assert measured_sites(None, 2) == [[(0, 0)], [(0, 0)]]
    with pytest.raises(BadInputError, match="bayer_pattern"):
        measured_sites("RGBG", 3)
    with pytest.raises(BadInputError, match="header"):
        decode_images(b"\0" * 40)


def _noise_bounded_image(fraction: float, size: int = 96):
    """A demosaiced HDR image of a smooth sky-like radiance (50 to 60,000 counts across the
    image) with simulated shot and read noise, its lossless codes and its noise-bounded
    codes at ``fraction``."""
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:size, 0:size] / size
    level = 50.0 + 60000.0 * (0.5 * xx + 0.5 * yy) ** 3
    frames = []
    for t in TIMES:
        mean = level * t / TIMES[-1]
        e = rng.poisson(mean / GAIN)
        frames.append(np.clip(np.rint(e * GAIN + rng.normal(0.0, READ, e.shape) + BIAS),
                              0, 4095).astype(np.uint16))
    rad = pipeline.process_raw_bracket(np.stack(frames), TIMES, bayer_pattern="RGGB",
                                       full_scale=4095, dark=BIAS)
    lossless, scale = encode.to_uint16(rad)
    q = QuantisationConfig(noise_fraction=fraction, bias_counts=BIAS)
    bounded, scale_q = pipeline.noise_bounded_codes(rad, TIMES, q, full_scale=4095,
                                                    bayer_pattern="RGGB")
    assert scale_q == scale
    noise = pixel_noise_counts(rad, TIMES, full_scale=4095, bias_counts=BIAS,
                               gain_counts_per_e=GAIN, read_noise_counts=READ,
                               bayer_pattern="RGGB")
    return lossless, bounded, scale, noise


@pytest.mark.parametrize("fraction", [0.5, 1.0, 2.0])
def test_stored_noise_bounded_codes_stay_within_the_stated_fraction_of_the_noise(fraction):
    """Noise-bounded codes written through a Zarr array with the codec read back exactly, so
    the stored error stays at most ``noise_fraction / 2`` of the predicted pixel noise in
    every pixel (eq. 2.7), and the chunk is smaller than the lossless codes' LZ4 chunk."""
    lossless, bounded, scale, noise = _noise_bounded_image(fraction)
    h, w, b = bounded.shape
    codec = PredictiveHDRCodec(bayer_pattern="RGGB")
    arr = zarr.create_array(zarr.storage.MemoryStore(), shape=(2, h, w, b),
                            chunks=(1, h, w, b), dtype="uint16", fill_value=65535,
                            serializer=codec, compressors=())
    arr[0] = bounded
    arr[1] = lossless
    back = arr[0]
    assert np.array_equal(back, bounded) and np.array_equal(arr[1], lossless)
    err = np.abs(back.astype(np.float64) - lossless) * scale
    ok = lossless != encode.FILL_VALUE
    assert (err[ok] <= fraction / 2 * noise[ok] + 1e-6).all()
    assert err[ok].max() > 0.25 * fraction / 2 * noise[ok].min()  # it did quantise
    lz4 = zarr.create_array(zarr.storage.MemoryStore(), shape=(1, h, w, b),
                            chunks=(1, h, w, b), dtype="uint16", fill_value=65535)
    lz4[0] = lossless
    assert len(encode_images(bounded[None], "RGGB")) < 0.8 * lz4.nbytes_stored()
    assert arr.metadata.codecs[0].to_dict() == {
        "name": CODEC_NAME, "configuration": {"bayer_pattern": "RGGB", "clevel": 5}}


def test_codec_configuration_round_trips_and_refuses_other_dtypes():
    c = PredictiveHDRCodec(bayer_pattern="GRBG", clevel=7)
    assert PredictiveHDRCodec.from_dict(c.to_dict()) == c
    with pytest.raises(BadInputError, match="uint16"):
        zarr.create_array(zarr.storage.MemoryStore(), shape=(1, 4, 4, 3), dtype="float32",
                          serializer=c, compressors=())
