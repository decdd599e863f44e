"""Static obstruction mask from many images of one twin camera with planted obstructions."""

import numpy as np
import pandas as pd
import pytest
from detect_twin import CU, render, scene

from skycast.detect.obstruction import ObstructionAccumulator


@pytest.fixture(scope="module")
def planted():
    """24 twin frames (every 15 min, 17-23 UTC, broken cumulus) with a bright white wall in
    the west and a dark building in the north painted on, lit by the frame's GHI."""
    times = pd.date_range("2024-05-01 17:00", periods=24, freq="15min", tz="UTC")
    frames = render(scene([CU], size=120), times)
    v = frames[0][3]
    zen, az = v.zenith_deg, v.azimuth_deg
    sky = np.isfinite(zen) & (zen < 90) & v.valid
    wall = sky & (zen > 72) & (az > 250) & (az < 290)
    building = sky & (zen > 78) & ((az > 345) | (az < 15))
    rng = np.random.default_rng(0)
    images = []
    for st, rad, cls, _ in frames:
        img = np.nan_to_num(rad).astype(np.float32)
        lit = st.ghi / np.pi  # a Lambertian surface under the day's global light
        img[wall] = 0.7 * lit * np.array([1.0, 1.0, 1.05], np.float32)  # white paint
        img[building] = 0.04 * lit * np.array([1.1, 1.0, 0.9], np.float32)
        img *= 1.0 + 0.01 * rng.standard_normal(img.shape).astype(np.float32)
        images.append((img, cls))
    return sky, wall, building, images


def test_planted_wall_and_building_are_found(planted):
    sky, wall, building, images = planted
    acc = ObstructionAccumulator(sky.shape, sky, encoding="linear")
    for img, cls in images:
        acc.add(img, valid=cls != 255)  # the sun disc left out
    res = acc.mask()
    assert res.rules == ("dark", "static") and res.n_images == 24, res.sky_rbr_std
    truth = wall | building
    got = res.obstructed
    assert (got & wall).sum() / wall.sum() > 0.9  # the white wall (cloud-coloured)
    assert (got & building).sum() / building.sum() > 0.9
    assert (got & sky & ~truth).sum() / (sky & ~truth).sum() < 0.005  # sky kept


def test_few_images_only_the_dark_rule(planted):
    sky, wall, building, images = planted
    acc = ObstructionAccumulator(sky.shape, sky, encoding="linear")
    for img, cls in images[:5]:
        acc.add(img, valid=cls != 255)
    res = acc.mask()
    assert res.rules == ("dark",) and "only dark" in res.notes[0]
    assert (res.obstructed & building).sum() / building.sum() > 0.9
    assert (res.obstructed & wall).sum() / wall.sum() < 0.1
    with pytest.raises(ValueError, match="does not match"):
        acc.add(np.zeros((10, 10, 3), np.float32))


@pytest.mark.parametrize("use_numba", [False, True])
def test_accumulated_statistics_equal_the_plain_per_pixel_sums(use_numba):
    """The accumulator's sums (computed in place, band by band, or in one compiled pass)
    equal the per-pixel formulas of the module docstring over each image's valid pixels."""
    from skycast.detect.obstruction import ObstructionAccumulator

    rng = np.random.default_rng(0)
    fov = rng.random((60, 50)) > 0.1
    acc = ObstructionAccumulator(fov.shape, fov, encoding="linear", use_numba=use_numba)
    n = np.zeros(fov.shape, int)
    s1 = np.zeros(fov.shape)
    s2 = np.zeros(fov.shape)
    dark = np.zeros(fov.shape, int)
    for _ in range(12):
        img = (rng.random((60, 50, 3)) * 3.7).astype(np.float32)
        img[rng.random((60, 50)) < 0.05, rng.integers(0, 3)] = np.nan
        valid = rng.random((60, 50)) > 0.05
        acc.add(img, valid=valid)
        ok = fov & np.isfinite(img).all(axis=-1) & valid
        q = (img[..., 0] + np.float32(1e-3)) / (img[..., 2] + np.float32(1e-3))
        bright = img.mean(axis=-1)
        n += ok
        s1 += np.where(ok, q, 0.0)
        s2 += np.where(ok, q.astype(np.float64) ** 2, 0.0)
        dark += ok & (bright < 0.3 * float(np.median(bright[ok])))
    assert np.array_equal(acc.n, n) and np.array_equal(acc.n_dark, dark)
    assert np.array_equal(acc.s1, s1) and np.array_equal(acc.s2, s2)
    assert dark.sum() > 0 and acc.n_images == 12


@pytest.mark.parametrize("encoding", ["linear", "display"])
def test_compiled_pass_equals_the_numpy_reference_bit_for_bit(encoding):
    """The compiled accumulation (the default where numba is installed) gives the numpy
    reference's sums, counts and mask exactly: NaN and infinite bands, per-image masks, an
    image with no usable pixel (not counted) and a sky that varies (rule 2 applies)."""
    from skycast.detect._kernels import HAVE_NUMBA

    if not HAVE_NUMBA:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(4)
    h, w = 70, 64
    yy, xx = np.mgrid[:h, :w]
    fov = (yy - h / 2) ** 2 + (xx - w / 2) ** 2 < (0.48 * w) ** 2
    accs = [ObstructionAccumulator((h, w), fov, encoding=encoding, use_numba=u)
            for u in (False, True)]
    scale = 255.0 if encoding == "display" else 2.0
    for k in range(25):
        img = (rng.random((h, w, 3)) * scale).astype(np.float32)
        img[:, :6] = np.float32(0.2 * scale)  # a static wall on the rim
        img[rng.random((h, w)) < 0.03, rng.integers(0, 3)] = np.nan
        img[rng.random((h, w)) < 0.01, 1] = np.inf
        valid = None if k % 3 == 0 else rng.random((h, w)) > 0.1
        if k == 7:
            valid = np.zeros((h, w), bool)  # nothing usable: the image is not counted
        for acc in accs:
            acc.add(img, valid=valid)
    ref, fast = accs
    assert ref.n_images == fast.n_images == 24
    for v in ("n", "s1", "s2", "n_dark"):
        assert np.array_equal(getattr(ref, v), getattr(fast, v)), v
    m_ref, m_fast = ref.mask(), fast.mask()
    assert np.array_equal(m_ref.obstructed, m_fast.obstructed) and m_ref.rules == m_fast.rules
    assert "static" in m_ref.rules and m_ref.obstructed.any()  # the comparison compared a mask
