"""The nightly stereo working size and the cached stereo geometry (seed chapter 5).

The nightly run matches pseudo-images of 384 px on the longest side (``height.working_size_px``,
seed section 5.3.5) instead of the dp method's 512; the full-scale issue allows a reduced
resolution while the median height error on the twin stays within 2 %. The image-independent
geometry (rectification, Algorithms 2-3; the sampling maps of Algorithm 4; the disparity band;
the dominant-height grid) is cached per camera pair and view and must give the same heights,
bit for bit, as a fresh computation.
"""

from __future__ import annotations

import numpy as np
import pytest

from skycast.height.dense import height_dp
from skycast.height.gpm import dominant_height, saturation
from skycast.height.pair import GEOMETRY_CACHE, prepare_rectified
from skycast.height.twin_pairs import layer, render_pair, stereo_scene

HEIGHT_M = 1500.0


@pytest.fixture(scope="module")
def pair500():
    """Two 500 px cameras 1 km apart under cumulus at 1.5 km: the automatic pseudo-images
    reach the dp method's 512 px cap, as at the nightly run's 1000 px."""
    return render_pair(stereo_scene(1000.0, [layer(HEIGHT_M, "cumulus")], size_px=500))


def _dp(pair, **kw):
    f1, f2 = pair
    return height_dp(f1.radiance, f2.radiance, f1.camera, f2.camera, cloud1=f1.cloud_class,
                     cloud2=f2.cloud_class, **kw)


@pytest.fixture(scope="module")
def cirrus500():
    """The nightly demo scene's high layer: cirrus at 7 km over the same cameras."""
    return render_pair(stereo_scene(1000.0, [layer(7000.0, "cirrus")], size_px=500))


def test_nightly_default_working_size_is_tested():
    from skycast.nightly_config import HeightOptions

    assert HeightOptions().working_size_px == 384


@pytest.mark.parametrize("size_px", [256, 384])  # 384: the nightly default (HeightOptions)
@pytest.mark.parametrize("which,height_m,measured", [
    # median errors measured at 256 / 512 px: 0.10 % / 0.13 % (1.4 m / 2.0 m) under cumulus,
    # 0.17 % / 0.18 % (11.8 m / 12.4 m) under cirrus
    ("pair500", HEIGHT_M, 0.005), ("cirrus500", 7000.0, 0.005)])
def test_reduced_working_size_keeps_the_median_height_error_within_2_percent(
        which, height_m, measured, size_px, request):
    pair = request.getfixturevalue(which)
    full = _dp(pair)
    red = _dp(pair, max_size_px=size_px)
    assert max(full.info["pseudo_image_px"]) == 512
    assert max(red.info["pseudo_image_px"]) == size_px
    e_full = np.abs(full.heights_m - height_m)
    e_red = np.abs(red.heights_m - height_m)
    assert red.heights_m.size > 5000, "too few triangulated points at the working size"
    med_red, med_full = float(np.median(e_red)), float(np.median(e_full))
    # the rule: within 2 % (30 m at 1.5 km, 140 m at 7 km) ...
    assert med_red <= 0.02 * height_m, f"median error {med_red:.1f} m"
    # ... and what was measured, with room for the platform (0.5 %: 7.5 m, 35 m)
    assert med_red <= measured * height_m and med_full <= measured * height_m
    assert abs(red.summary()["height_p50_m"] - full.summary()["height_p50_m"]) <= \
        0.02 * height_m


def test_cached_geometry_gives_the_same_heights_bit_for_bit(pair500):
    f1, f2 = pair500
    size = GEOMETRY_CACHE.size
    try:
        GEOMETRY_CACHE.clear()
        GEOMETRY_CACHE.size = 0  # every geometry computed afresh
        fresh = _dp(pair500, max_size_px=256)
        GEOMETRY_CACHE.size = size
        first = _dp(pair500, max_size_px=256)
        misses = GEOMETRY_CACHE.misses
        again = _dp(pair500, max_size_px=256)
        assert GEOMETRY_CACHE.misses == misses and GEOMETRY_CACHE.hits >= 2
        for res in (first, again):
            np.testing.assert_array_equal(res.points_enu_m, fresh.points_enu_m)
            np.testing.assert_array_equal(res.rows, fresh.rows)
        rect = prepare_rectified(f1.radiance, f2.radiance, f1.camera, f2.camera,
                                 cloud1=f1.cloud_class, cloud2=f2.cloud_class, max_size_px=256)
        with pytest.raises(ValueError):  # shared between pairs: read-only
            rect.k_lo[0, 0] = 0
    finally:
        GEOMETRY_CACHE.size = size
        GEOMETRY_CACHE.clear()


def test_dominant_height_with_cached_grid_maps(pair500):
    f1, f2 = pair500
    kw = dict(cloud1=f1.cloud_class, cloud2=f2.cloud_class)
    size = GEOMETRY_CACHE.size
    try:
        GEOMETRY_CACHE.size = 0
        h0 = dominant_height(f1.radiance, f2.radiance, f1.camera, f2.camera, **kw)
        GEOMETRY_CACHE.size = size
        h1 = dominant_height(f1.radiance, f2.radiance, f1.camera, f2.camera, **kw)
        h2 = dominant_height(f1.radiance, f2.radiance, f1.camera, f2.camera, **kw)
    finally:
        GEOMETRY_CACHE.size = size
        GEOMETRY_CACHE.clear()
    assert h0 == h1 == h2
    assert h0 == pytest.approx(HEIGHT_M, rel=0.05)  # the 5 % level spacing


def test_saturation_channel_by_channel_equals_the_reduction():
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 2, (20, 30, 3)).astype(np.float32)
    img[0, 0] = np.nan
    img[1, 1] = 0.0
    mx, mn = img.max(axis=-1), img.min(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ref = np.where(mx > 0, 1.0 - mn / mx, np.nan).astype(np.float32)
    np.testing.assert_array_equal(saturation(img), ref)


def test_matching_image_of_rgb_equals_the_mean_of_the_channels():
    from skycast.height.pair import matching_image

    rng = np.random.default_rng(1)
    img = rng.uniform(0, 5, (40, 50, 3)).astype(np.float32)
    img[0, 0, 1] = np.nan
    img[2, 3] = 0.0
    g = img.mean(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ref = np.where(g > 0, np.log(np.maximum(g, 1e-30)), np.nan).astype(np.float32)
    np.testing.assert_array_equal(matching_image(img), ref)
