"""Clear-sky library (seed 4.2.2-4.2.4) on twin truth: clear, hazy and cloudy skies."""

import numpy as np
import pandas as pd
import pytest
from detect_twin import CU, render, scene

from skycast.detect.csl import (
    ClearSkyLibrary,
    CslClassifier,
    clear_images_from_sensors,
    clear_times_from_sensors,
    empty_library,
    is_clear_image,
)
from skycast.detect.evaluate import confusion, scores
from skycast.detect.interface import SolarGeometry, detect
from skycast.geometry.rays import scattering_angle_deg


def test_library_shape_follows_seed_fig_4_4(library):
    # away from sun and horizon the clear RBR is low and uniform; near the horizon and the
    # sun it rises (fig. 4.4a)
    t = library.table(30.0)
    zc = (np.arange(t.shape[0]) + 0.5) * library.zenith_step_deg
    cc = (np.arange(t.shape[1]) + 0.5) * library.scattering_step_deg
    away = t[np.ix_(zc < 50, (cc > 60) & (cc < 120))]
    horizon = t[np.ix_(zc > 80, (cc > 60) & (cc < 120))]
    near_sun = t[np.ix_(zc < 60, cc < 10)]
    assert 0.45 < np.median(away) < 0.75
    assert np.median(horizon) > np.median(away) + 0.05
    assert np.median(near_sun) > np.median(away) + 0.1
    assert np.isfinite(library.filled_mean()).all()
    assert library.n_images == 4 and library.source_days == ["2024-05-01"]


def test_clear_images_are_clear(library, clear_frames):
    st, img, cls, v = clear_frames[1]  # not used to build the library
    geo = SolarGeometry(v.zenith_deg, v.azimuth_deg, st.sun_zenith_deg, st.sun_azimuth_deg)
    p = detect(img, "csl", sky=cls != 255, encoding="linear", geometry=geo, library=library)
    chi = scattering_angle_deg(v.zenith_deg, v.azimuth_deg, st.sun_zenith_deg,
                               st.sun_azimuth_deg)
    m = (p != 255) & (chi > 5)
    assert (p[m] == 0).mean() > 0.97
    assert is_clear_image(img, sky=cls != 255, scattering_deg=chi, zenith_deg=v.zenith_deg)


def test_haze_correction_removes_false_thin_cloud(library):
    # a clear day with much more aerosol than the library's (section 4.2.4)
    st, img, cls, v = render(scene(haze=0.6), [pd.Timestamp("2024-05-02 19:00", tz="UTC")])[0]
    clf = CslClassifier(library, v.zenith_deg, v.azimuth_deg, cls != 255)
    with_hcf = clf(img, st.sun_zenith_deg, st.sun_azimuth_deg)
    hcf = clf.last["haze_correction_factor"]
    without = clf(img, st.sun_zenith_deg, st.sun_azimuth_deg, haze_correction=False)
    sky = with_hcf != 255
    assert hcf > 1.03
    assert (without[sky] > 0).mean() > 0.3
    assert (with_hcf[sky] > 0).mean() < 0.5 * (without[sky] > 0).mean()


def test_cloud_detected_and_kernels_agree(library):
    st, img, truth, v = render(scene([CU]), [pd.Timestamp("2024-05-02 19:30", tz="UTC")])[0]
    fast = CslClassifier(library, v.zenith_deg, v.azimuth_deg, truth != 255)
    slow = CslClassifier(library, v.zenith_deg, v.azimuth_deg, truth != 255, use_numba=False)
    a = fast(img, st.sun_zenith_deg, st.sun_azimuth_deg)
    b = slow(img, st.sun_zenith_deg, st.sun_azimuth_deg)
    assert (a == b).mean() > 0.999  # float32 rounding at bin edges only
    chi = scattering_angle_deg(v.zenith_deg, v.azimuth_deg, st.sun_zenith_deg,
                               st.sun_azimuth_deg)
    # pixels within 2 px of truth cloud are mixed in the image (lens blur, sub-threshold edge
    # optical depth): scored apart
    import cv2

    cloud = ((truth == 1) | (truth == 2)).astype(np.uint8)
    edge = cv2.dilate(cloud, np.ones((5, 5), np.uint8)).astype(bool) & (truth == 0)
    s = scores(confusion(truth, a, (chi > 5) & ~edge))
    # thick cumulus against the clear background: thick found, clear kept clear
    assert s["confusion"][2][0] < 0.1
    assert s["confusion"][0][0] > 0.97
    assert s["binary_accuracy"] > 0.88  # thin cloud at the cumulus edges is the loss


def test_storage_round_trip_and_merge(library):
    ds = library.to_dataset()
    back = ClearSkyLibrary.from_dataset(ds)
    assert np.array_equal(back.count, library.count)
    assert back.source_days == library.source_days and back.q10_clear == library.q10_clear
    other = empty_library("usi1", "linear")
    other.count[:] = library.count
    other.rbr_sum[:] = library.rbr_sum
    other.rbr_sumsq[:] = library.rbr_sumsq
    other.source_days = ["2024-05-09"]
    merged = library.merge(other)
    assert merged.version == library.version + 1
    assert merged.source_days == ["2024-05-01", "2024-05-09"]
    assert np.allclose(merged.mean(), library.mean(), equal_nan=True)
    same = merged.merge(other)  # a day already in the library is not added twice
    assert np.array_equal(same.count, merged.count)
    with pytest.raises(ValueError, match="cannot merge"):
        library.merge(empty_library("other", "linear"))


def test_clear_times_from_sensors():
    kt = np.r_[np.full(10, 1.0), 0.5, np.full(10, 1.01)]
    c = clear_times_from_sensors(kt)
    assert c[2:8].all() and not c[8:13].any() and c[14:19].all()


def test_clear_images_from_sensors_median_and_nearest_sample():
    """The median over stations decides; each image takes the sample nearest it within 60 s
    (1 clear, 0 not, NaN: no sample near or its index unknown)."""
    s = 10**9
    t = np.arange(21, dtype=np.int64) * 30 * s  # a 30-s series
    base = np.r_[np.full(10, 1.0), 0.5, np.full(10, 1.01)]  # a dip at sample 10
    kt = np.c_[base, base, base, np.full(21, np.nan)]
    kt[3, 1] = 0.2  # one station's dip at sample 3 does not move the median of three
    images = np.array([4 * 30 * s + 5 * s, 10 * 30 * s - 14 * s, 30 * 30 * s, 16 * 30 * s])
    got = clear_images_from_sensors(t, kt, images)
    np.testing.assert_array_equal(got[[0, 1, 3]], [1.0, 0.0, 1.0])
    assert np.isnan(got[2])  # 10 samples past the record
    kt[16, :] = np.nan
    assert np.isnan(clear_images_from_sensors(t, kt, images[3:])[0])


def test_kernel_scattering_bins_equal_the_arccos_bins():
    """The numba pass finds each pixel's scattering bin from the bins' edge cosines (no
    arccos): on 3 million random view directions and a random library table, the library
    values it picks equal those of ``floor(degrees(arccos(cos chi)) / step)`` except at a
    handful of float32 ties on bin edges."""
    from skycast.detect._kernels import HAVE_NUMBA

    if not HAVE_NUMBA:
        pytest.skip("numba is not installed")
    from skycast.detect._kernels import csl_pass1

    rng = np.random.default_rng(0)
    n, step, nb = 3_000_000, 2.0, 90
    img = rng.integers(0, 60000, (n, 3)).astype(np.uint16)
    v = rng.normal(size=(n, 3)).astype(np.float32)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    sun = np.array([0.3, 0.4, 0.866], np.float32)
    sun /= np.linalg.norm(sun)
    zbin = rng.integers(0, 45, n).astype(np.int64)
    table = rng.random((45, nb)).astype(np.float32)
    clf = CslClassifier.__new__(CslClassifier)
    clf._edges = None
    edges, lut = clf._bin_edges(step, nb)
    rbr, csl, cos = (np.empty(n, np.float32) for _ in range(3))
    csl_pass1(img, np.arange(n, dtype=np.int64), np.float32(1.0), zbin, v, sun, edges, lut,
              table, rbr, csl, cos)
    d = np.clip(v @ sun, -1.0, 1.0)
    ref = table[zbin, np.minimum((np.degrees(np.arccos(d)) / np.float32(step)).astype(np.int64),
                                 nb - 1)]
    np.testing.assert_allclose(cos, d, atol=1e-6)
    assert (csl == ref).mean() > 0.99999


def test_detect_csl_never_reuses_a_classifier_built_for_another_sky_mask(library):
    """A TSI's sky mask (its shadowband strip left out) is a new array for every image; the
    classifier cache must not take a freed mask's reused id for the same mask (it did, so the
    classes depended on memory reuse and two runs of one detection differed)."""
    from skycast.detect.csl import detect_csl

    st, img, truth, v = render(scene([CU]), [pd.Timestamp("2024-05-02 19:30", tz="UTC")])[0]
    geo = SolarGeometry(v.zenith_deg, v.azimuth_deg, st.sun_zenith_deg, st.sun_azimuth_deg,
                        None)
    sky = truth != 255
    half = sky.copy()
    half[:, : sky.shape[1] // 2] = False  # another mask of the same shape
    for k in range(6):  # freed masks' ids are reused by the next ones of the same size
        m = (sky if k % 2 == 0 else half).copy()
        got = detect_csl(img, library, geo, sky=m)
        want = CslClassifier(library, v.zenith_deg, v.azimuth_deg, m)(
            img, st.sun_zenith_deg, st.sun_azimuth_deg)
        assert np.array_equal(got, want), f"image {k}: classes of another sky mask"
        del m, got


def test_shadowband_mask_from_its_prefilter_equals_the_rule_on_every_pixel():
    """The band is found from a float32 prefilter and the float64 rule on its candidates
    (seed section 2.2.2); it equals the rule on the whole image, for any sun azimuth."""
    from skycast.detect.sky_region import _band, shadowband_mask

    yy, xx = np.mgrid[0:300, 0:320]
    r = np.hypot(xx - 160.3, yy - 149.7) / 145 * 95
    zen = np.where(r < 95, r, np.nan)
    az = np.degrees(np.arctan2(xx - 160.3, yy - 149.7)) % 360
    for saz in (0.0, 37.5, 90.0, 179.99, 271.0, 359.999):
        for z, a in ((zen, az), (zen.astype(np.float32), az.astype(np.float32))):
            want = _band(np.asarray(z, np.float64), np.asarray(a, np.float64), saz, 14.0)
            got = shadowband_mask(z, a, saz)
            assert np.array_equal(got, want), saz
            assert 0.05 < want[np.isfinite(zen)].mean() < 0.3  # a band, not all or nothing


def test_detect_csl_reuses_its_classifier_for_an_equal_library_only(library):
    """The archive detection reads the library again for every block of images: a library
    equal in its statistics (here through the stored form, seed sections 4.2.2-4.2.4) reuses
    the cached classifier and gives the classes a fresh one gives; a library changed since
    (in place, the cached one) or another one never does."""
    from skycast.detect import csl as csl_mod
    from skycast.detect.csl import detect_csl

    st, img, truth, v = render(scene([CU]), [pd.Timestamp("2024-05-02 19:30", tz="UTC")])[0]
    geo = SolarGeometry(v.zenith_deg, v.azimuth_deg, st.sun_zenith_deg, st.sun_azimuth_deg,
                        None)
    sky = truth != 255
    csl_mod._CLASSIFIERS.clear()

    def fresh(lib):
        return CslClassifier(lib, v.zenith_deg, v.azimuth_deg, None)(
            img, st.sun_zenith_deg, st.sun_azimuth_deg, sky=sky)

    lib_a = ClearSkyLibrary.from_dataset(library.to_dataset())
    first = detect_csl(img, lib_a, geo, sky=sky)
    assert np.array_equal(first, fresh(lib_a))
    lib_b = ClearSkyLibrary.from_dataset(library.to_dataset())  # read again: equal, not same
    clf_a = next(iter(csl_mod._CLASSIFIERS.values()))[2]
    assert np.array_equal(detect_csl(img, lib_b, geo, sky=sky), first)
    assert len(csl_mod._CLASSIFIERS) == 1 and clf_a.library is lib_a  # reused
    # the cached library changed in place: an equal copy of its old self must not reuse it
    lib_c = ClearSkyLibrary.from_dataset(library.to_dataset())
    lib_a.rbr_sum *= 1.2
    lib_a.__dict__.pop("_cache", None)
    assert np.array_equal(detect_csl(img, lib_c, geo, sky=sky), fresh(lib_c))
    # another library: its own classes
    lib_d = ClearSkyLibrary.from_dataset(library.to_dataset())
    lib_d.rbr_sum *= 0.8
    got = detect_csl(img, lib_d, geo, sky=sky)
    assert np.array_equal(got, fresh(lib_d)) and not np.array_equal(got, first)


def test_compiled_library_sums_equal_the_bincount_sums():
    """:meth:`ClearSkyLibrary.add_image` through the compiled pass against the ``np.bincount``
    reference, to the bit: counts, sums, sums of squares, the haze percentile and the days,
    over images with missing pixels, zeniths and scattering angles exactly on bin edges and at
    the sun-disc limit, float32 and float64 angles, with and without a sky mask, and an image
    with no usable pixel."""
    from skycast.detect._kernels import HAVE_NUMBA
    from skycast.detect.csl import empty_library

    if not HAVE_NUMBA:
        pytest.skip("numba is not installed: only the reference runs")
    rng = np.random.default_rng(6)
    h = w = 96
    # bins of 1.7 / 2.3 deg: steps that do not divide exactly (the division's precision shows)
    libs = [empty_library("cam", "linear", zenith_step_deg=1.7, scattering_step_deg=2.3)
            for _ in range(2)]
    step_z, step_c = libs[0].zenith_step_deg, libs[0].scattering_step_deg
    for k in range(14):
        img = rng.uniform(0.02, 0.3, (h, w, 3)).astype(np.float32)
        img[rng.random((h, w)) < 0.03, 0] = np.nan
        zen = rng.uniform(0, 95, (h, w)).astype(np.float32)
        edges = (np.arange(w) % 50 * np.float32(step_z)).astype(np.float32)
        zen[:2] = edges  # on the bin edges, and just below them (float32 division decides)
        zen[2:4] = np.nextafter(edges, np.float32(0))
        zen[4, :5] = np.nan
        chi = rng.uniform(0, 180, (h, w))
        chi[5] = np.arange(w) % 75 * step_c
        chi[9] = np.nextafter(np.arange(w) % 75 * step_c, 0)
        chi[6, :10] = 2.5  # the sun-disc limit, kept
        chi[6, 10:12] = np.inf
        chi[7, :10] = 35.0  # the far limit, not far
        chi[8, :3] = np.nan
        if k % 2:
            chi = chi.astype(np.float32)
        sky = None if k % 3 == 0 else rng.random((h, w)) < 0.8
        if k == 13:
            sky = np.zeros((h, w), bool)  # nothing usable: the library is left as it was
        sz, saz = float(rng.uniform(10, 80)), float(rng.uniform(0, 360))
        for lib, numba_on in zip(libs, (True, False), strict=True):
            lib.add_image(img, zen, None, sz, saz, sky=sky, day=f"2014-05-{10 + k % 4}",
                          scattering_deg=chi, use_numba=numba_on)
    a, b = libs
    for name in ("count", "rbr_sum", "rbr_sumsq"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_equal((a.q_sum, a.q_n, a.source_days), (b.q_sum, b.q_n, b.source_days))
    assert a.q_n > 5 and a.count.sum() > 50_000 and np.isfinite(a.q_sum)


def test_library_table_after_each_image_equals_the_table_of_the_filled_mean():
    """The background table read while a library is built (each filled slice kept, the one
    an image goes to filled again) against the table interpolated from a fresh
    :meth:`ClearSkyLibrary.filled_mean` after every image, to the bit: suns that move between
    solar-zenith slices, slices still empty (copies of their nearest filled one), and a
    library changed in place behind its back."""
    from skycast.detect.csl import empty_library

    def fresh_table(lib, sz):
        fm = lib.filled_mean()
        x = sz / lib.sun_zenith_step_deg - 0.5
        i0 = int(np.clip(np.floor(x), 0, fm.shape[0] - 1))
        i1 = min(i0 + 1, fm.shape[0] - 1)
        w = float(np.clip(x - i0, 0.0, 1.0)) if i1 > i0 else 0.0
        return ((1 - w) * fm[i0] + w * fm[i1]).astype(np.float32)

    rng = np.random.default_rng(9)
    lib = empty_library("cam", "linear")
    zen = rng.uniform(0, 89, (64, 64)).astype(np.float32)
    for k in range(24):
        img = rng.uniform(0.02, 0.3, (64, 64, 3)).astype(np.float32)
        sz = float([20.0, 21.0, 33.0, 47.5, 62.0, 20.5][k % 6] + rng.uniform(-1, 1))
        lib.add_image(img, zen, None, sz, 0.0, scattering_deg=rng.uniform(0, 180, (64, 64)))
        for probe in (sz, 5.0, 40.0, 88.0):
            np.testing.assert_array_equal(lib.table(probe), fresh_table(lib, probe))
    lib.rbr_sum[4] *= 1.5  # in place, not through add_image, count unchanged
    lib.count[4, 0, 0] += 1  # the cache key sees the count
    np.testing.assert_array_equal(lib.table(22.0), fresh_table(lib, 22.0))
