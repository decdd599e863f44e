"""Noise-bounded storage (skycast.imaging.quantise): the noise model checked against simulated
sensor noise through the real HDR chain (seed sec. 2.5.6, eq. 2.7; 2.5.7), and the per-pixel
error bound of the quantised codes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from skycast.config import InstrumentConfig, QuantisationConfig, config_hash
from skycast.errors import BadInputError
from skycast.imaging import encode, pipeline
from skycast.imaging.demosaic import demosaic
from skycast.imaging.quantise import (
    demosaic_noise_factor,
    noise_steps,
    pixel_noise_counts,
    quantise_to_noise,
)

GAIN, READ, BIAS = 0.174, 3.6, 40.0  # seed section 2.5 (USI): counts per e-, counts, counts
TIMES = (0.003, 0.012, 0.048)  # t, 4t, 16t


@pytest.mark.parametrize("pattern", ["RGGB", "BGGR", "GRBG", "GBRG"])
def test_demosaic_factor_matches_the_bilinear_demosaic_of_white_noise(pattern):
    """Unit-variance independent CFA noise through the real bilinear demosaic: the measured
    standard deviation at each site class equals the factor (1, 1/sqrt 2, 1/2) within 3 %."""
    rng = np.random.default_rng(1)
    cfa = rng.normal(0.0, 1.0, (256, 256))
    rgb = demosaic(cfa, pattern)[4:-4, 4:-4]
    fac = demosaic_noise_factor((256, 256), pattern)[4:-4, 4:-4]
    for band in range(3):
        for f in np.unique(fac[..., band]):
            sel = fac[..., band] == f
            sd = float(rgb[..., band][sel].std())
            assert sd == pytest.approx(float(f), rel=0.03), (pattern, band, f, sd)


def _bracket(level_counts: float, rng, shape=(64, 64)):
    """Three 12-bit raw frames of a flat scene of ``level_counts`` at the longest exposure:
    Poisson electrons at the USI gain, Gaussian read noise, the dark bias (eq. 2.7's model)."""
    frames = []
    for t in TIMES:
        mean = level_counts * t / TIMES[-1]
        e = rng.poisson(mean / GAIN, shape)
        raw = e * GAIN + rng.normal(0.0, READ, shape) + BIAS
        frames.append(np.clip(np.rint(raw), 0, 4095).astype(np.uint16))
    return np.stack(frames)


@pytest.mark.parametrize("level", [600.0, 3000.0, 12000.0, 50000.0])
def test_noise_model_is_a_floor_of_the_simulated_noise(level):
    """The predicted pixel noise is at most the noise a simulated sensor shows after the
    pipeline's HDR merge and demosaic (so the stated bound holds), and not far below it
    (within 25 %, so the saving is real), at four levels across the bracket's range."""
    rng = np.random.default_rng(int(level))
    rad = pipeline.process_raw_bracket(_bracket(level, rng, (128, 128)), TIMES,
                                       bayer_pattern="RGGB", full_scale=4095, dark=BIAS)
    rad = rad[4:-4, 4:-4]
    model = pixel_noise_counts(np.full_like(rad, np.median(rad)), TIMES, full_scale=4095,
                               bias_counts=BIAS, gain_counts_per_e=GAIN,
                               read_noise_counts=READ, bayer_pattern="RGGB")
    fac = demosaic_noise_factor((128, 128), "RGGB")[4:-4, 4:-4]
    for band in range(3):
        for f in np.unique(fac[..., band]):
            sel = fac[..., band] == f
            measured = float(rad[..., band][sel].std())
            predicted = float(np.median(model[..., band][sel]))
            assert predicted <= 1.03 * measured, (level, band, f, predicted, measured)
            assert predicted >= 0.75 * measured, (level, band, f, predicted, measured)


def test_quantised_codes_stay_within_the_stated_fraction_of_the_noise():
    rng = np.random.default_rng(3)
    rad = rng.uniform(0, 60000, (64, 64, 3)).astype(np.float32)
    rad[0, 0, 0] = np.nan
    codes, scale = encode.to_uint16(rad)
    noise = pixel_noise_counts(rad, TIMES, full_scale=4095, bayer_pattern="RGGB")
    for f in (0.25, 1.0, 2.0):
        q = quantise_to_noise(codes, scale, noise, noise_fraction=f)
        ok = codes != encode.FILL_VALUE
        err = np.abs(q.astype(float) - codes.astype(float))[ok] * scale
        assert (err <= f * noise[ok] / 2 + 1e-9).all()
        assert q[0, 0, 0] == encode.FILL_VALUE
        step = noise_steps(noise / scale, noise_fraction=f)
        assert ((q.astype(np.int64)[ok] % step[ok]) == 0).sum() >= 0.999 * ok.sum()
        assert np.array_equal(quantise_to_noise(q, scale, noise, noise_fraction=f), q)
    # the lower bit planes are zero: fewer distinct low bits than lossless
    q = quantise_to_noise(codes, scale, noise, noise_fraction=1.0)
    assert (q[codes > 20000] % 8 == 0).mean() > 0.99


def test_top_codes_and_quiet_pixels_are_kept():
    codes = np.array([[[65534, 65530, 3]]], np.uint16)
    noise = np.array([[[400.0, 400.0, 0.2]]])
    q = quantise_to_noise(codes, 1.0, noise, noise_fraction=1.0)
    assert q[0, 0, 2] == 3  # noise below one code: lossless
    assert q[0, 0, 0] == 65534 and q[0, 0, 1] == 65530  # rounding up would pass MAX_CODE
    with pytest.raises(BadInputError, match="noise_fraction"):
        noise_steps(np.ones(3), noise_fraction=3.0)
    with pytest.raises(BadInputError, match="uint16"):
        quantise_to_noise(codes.astype(np.int32), 1.0, noise)


def test_capture_with_quantisation_is_marked_and_bounded():
    rng = np.random.default_rng(5)
    raw = _bracket(8000.0, rng, (48, 48))
    base = dict(id="usi9", site="s", kind="usi", image_size=(48, 48), bit_depth=12,
                bayer_pattern="RGGB", exposure_times_s=TIMES)
    lossless = InstrumentConfig(**base)
    noisy = InstrumentConfig(**base, quantisation=QuantisationConfig(noise_fraction=1.0))
    c0, s0, _, m0 = pipeline.process_capture(list(raw), TIMES, lossless, image_shape=(48, 48),
                                                 preview_shape=(24, 24))
    c1, s1, _, m1 = pipeline.process_capture(list(raw), TIMES, noisy, image_shape=(48, 48),
                                                 preview_shape=(24, 24))
    assert m0 == "raw-hdr" and m1 == "raw-hdr+noise-bounded" and s0 == s1
    # the bound holds against the noise of the unrounded radiance (not only of the codes)
    rad = pipeline.process_raw_bracket(raw, TIMES, bayer_pattern="RGGB", full_scale=4095)
    noise = pixel_noise_counts(rad, TIMES, full_scale=4095)
    assert (np.abs(c1.astype(float) - c0) * s0 <= noise / 2 + 1e-6).all()
    # and the steps are those of the per-pixel model almost everywhere (the lookup takes the
    # smaller noise of neighbouring codes where the model steps)
    per_pixel = quantise_to_noise(c0, s0, noise, noise_fraction=1.0)
    assert (c1 == per_pixel).mean() > 0.99
    assert not np.array_equal(c0, c1)
    # configs without quantisation keep the hash they had before the field existed
    d = lossless.model_dump(mode="json")
    d.pop("quantisation")
    import hashlib
    import json

    blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
    assert config_hash(lossless) == hashlib.sha256(blob.encode()).hexdigest()[:16]
    assert config_hash(noisy) != config_hash(lossless)


def _store(tmp_path, name, inst, raw, t):
    import icechunk
    import zarr

    from skycast.config import SiteConfig
    from skycast.storage.archive import Archive

    site = SiteConfig(id="site", latitude=32.88, longitude=-117.23, altitude_m=100)
    codes, scale, prev, method = pipeline.process_capture(
        list(raw), TIMES, inst, image_shape=raw.shape[1:], preview_shape=(48, 48))
    url = str(tmp_path / f"{name}.zarr")
    a = Archive(url, "w")
    a.ensure_site(site)
    with a.transaction("images"):
        a.ensure_image_cube("site", inst, t, height=raw.shape[1], width=raw.shape[2],
                            preview_size=(48, 48))
        a.write_image("site", inst.id, t[0], codes, scale_factor=scale, preview=prev,
                      provenance={"method": method})
    store = icechunk.Repository.open(icechunk.local_filesystem_storage(url)
                                     ).readonly_session("main").store
    return codes, scale, zarr.open_group(store, mode="r")[f"site/images/{inst.id}/image"], url


def test_archive_stores_noise_bounded_cubes_with_the_predictive_codec(tmp_path):
    """An instrument with ``quantisation`` gets an image cube coded by the predictive codec
    (skycast.storage.hdr_codec); its codes come back exactly and the chunk is smaller than
    the lossless cube's (LZ4 bit shuffle) and than the previous Zstd bit shuffle of the same
    noise-bounded codes."""
    from numcodecs import Blosc

    rng = np.random.default_rng(7)
    raw = _bracket(6000.0, rng, (96, 96))
    t = pd.date_range("2024-06-01 18:00", periods=1, freq="30s", tz="UTC")
    sizes = {}
    for name, q in (("lossless", None), ("bounded", QuantisationConfig())):
        inst = InstrumentConfig(id=f"cam-{name}", site="site", kind="usi", image_size=(96, 96),
                                bit_depth=12, bayer_pattern="RGGB", exposure_times_s=TIMES,
                                quantisation=q)
        codes, _, arr, _ = _store(tmp_path, name, inst, raw, t)
        names = [c.to_dict()["name"] for c in arr.metadata.codecs]
        assert names == (["skycast.hdr_predictive"] if q else ["bytes", "blosc"])
        assert np.array_equal(arr[0], codes)
        sizes[name] = arr.nbytes_stored()
        if q:
            sizes["zstd"] = len(Blosc(cname="zstd", clevel=5, shuffle=Blosc.BITSHUFFLE)
                                .encode(np.ascontiguousarray(codes)))
    assert sizes["bounded"] < 0.9 * sizes["zstd"] < 0.9 * sizes["lossless"]


def test_noise_bounded_cube_of_the_previous_encoding_still_reads_and_appends(tmp_path,
                                                                              monkeypatch):
    """A cube created before the predictive codec (Blosc Zstd 5 bit shuffle on the codes,
    NOISE_BOUNDED_COMPRESSORS) reads back exactly with the current code, and images appended
    to it keep its codec."""
    from skycast.storage import image_cube
    from skycast.storage.archive import Archive

    rng = np.random.default_rng(8)
    raw = _bracket(6000.0, rng, (64, 64))
    t = pd.date_range("2024-06-01 18:00", periods=2, freq="30s", tz="UTC")
    inst = InstrumentConfig(id="old", site="site", kind="usi", image_size=(64, 64),
                            bit_depth=12, bayer_pattern="RGGB", exposure_times_s=TIMES,
                            quantisation=QuantisationConfig())
    with monkeypatch.context() as m:  # the writer as it was
        m.setattr(image_cube, "image_codecs",
                  lambda cfg: (image_cube.NOISE_BOUNDED_COMPRESSORS, "auto"))
        codes, scale, arr, url = _store(tmp_path, "old", inst, raw, t[:1])
    assert [c.to_dict()["name"] for c in arr.metadata.codecs] == ["bytes", "blosc"]
    a = Archive(url, "a")
    with a.transaction("images"):
        a.ensure_image_cube("site", inst, t, height=64, width=64, preview_size=(48, 48))
        a.write_image("site", inst.id, t[1], codes, scale_factor=scale,
                      preview=np.zeros((48, 48, 3), np.uint8), provenance={"method": "x"})
    img = Archive(url, "r").images("site", inst.id)
    assert img.sizes["time"] == 2
    for k in range(2):
        assert np.array_equal(np.asarray(img["image"][k]), codes)
    import icechunk
    import zarr

    store = icechunk.Repository.open(icechunk.local_filesystem_storage(url)
                                     ).readonly_session("main").store
    arr = zarr.open_group(store, mode="r")[f"site/images/{inst.id}/image"]
    assert [c.to_dict()["name"] for c in arr.metadata.codecs] == ["bytes", "blosc"]


def test_twin_camera_passes_its_quantisation_to_the_stored_instrument():
    from pathlib import Path

    from skycast.twin.scene import instrument_config, parse_scene

    text = (Path(__file__).resolve().parents[3] / "configs" / "twin" / "demo.yaml").read_text()
    scene = parse_scene(text)
    cam = scene.cameras[0].model_copy(update={"quantisation": QuantisationConfig(
        noise_fraction=0.5)})
    assert instrument_config(scene, cam).quantisation.noise_fraction == 0.5
    assert instrument_config(scene, scene.cameras[0]).quantisation is None
