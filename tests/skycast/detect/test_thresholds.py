"""Fixed thresholds, the minimum-cross-entropy threshold and the hybrid method (seed 4.2.1)."""

import numpy as np
import pytest

from skycast.detect import CLEAR, NOT_SKY, THICK, THIN
from skycast.detect.features import colour_features, nrbr, rbr, saturation
from skycast.detect.interface import (
    DEFAULT_METHOD,
    GeometryRequiredError,
    binary_cloud,
    cloud_fraction,
    detect,
    get_method,
    needs_geometry,
)
from skycast.detect.thresholds import detect_hyta, detect_rbr, min_cross_entropy_threshold

BLUE = (60.0, 110.0, 200.0)  # R / B = 0.3: clear sky in an 8-bit camera image
GREY = (190.0, 195.0, 200.0)  # R / B = 0.95: thick cloud
VEIL = (140.0, 160.0, 200.0)  # R / B = 0.7: thin cloud


def _patch(colours, size=40):
    img = np.zeros((size, size * len(colours), 3), np.float32)
    for i, c in enumerate(colours):
        img[:, i * size:(i + 1) * size] = c
    return img


def test_features_match_definitions():
    img = _patch([BLUE])
    r = rbr(img)
    assert np.allclose(r, 61.0 / 201.0)  # one code added to both (8-bit)
    assert np.allclose(nrbr(img), (200 - 60) / (200 + 60 + 2.0))
    # eq. 4.1: S = 1 - 3 min / (R + G + B)
    assert np.allclose(saturation(img), 1 - 3 * 60.0 / (370.0 + 1.0), atol=1e-6)
    f = colour_features(img)
    assert f.shape == (40, 40, 11) and np.isfinite(f).all()
    assert np.allclose(f[..., 3], 1.0)  # intensity relative to the sky median


def test_rbr_fixed_thresholds_classify_three_colours():
    img = _patch([BLUE, VEIL, GREY])
    c = detect_rbr(img)
    assert (c[:, :40] == CLEAR).all()
    assert (c[:, 40:80] == THIN).all()
    assert (c[:, 80:] == THICK).all()
    sky = np.ones(c.shape, bool)
    sky[:5] = False
    assert (detect_rbr(img, sky=sky)[:5] == NOT_SKY).all()


def test_min_cross_entropy_matches_brute_force():
    rng = np.random.default_rng(1)
    v = np.r_[rng.normal(0.05, 0.03, 4000), rng.normal(0.35, 0.05, 6000)]
    t = min_cross_entropy_threshold(v)
    # brute force of the Li and Lee (1993) criterion on the same shifted histogram
    hist, edges = np.histogram(v, bins=256)
    lo, hi = v.min(), v.max()
    c = 0.5 * (edges[:-1] + edges[1:]) - lo + (hi - lo) / 256
    best, arg = np.inf, None
    for k in range(5, 250):
        a, b = slice(0, k), slice(k, None)
        ma, mb = hist[a] @ c[a], hist[b] @ c[b]
        eta = -ma * np.log(ma / hist[a].sum()) - mb * np.log(mb / hist[b].sum())
        if eta < best:
            best, arg = eta, edges[k]
    assert abs(t - arg) < 3 * (hi - lo) / 256  # the iteration's fixed point, to 3 bins
    assert 0.1 < t < 0.3  # between the modes


def test_hyta_unimodal_and_bimodal():
    rng = np.random.default_rng(2)
    clear = _patch([BLUE]) + rng.normal(0, 1.0, (40, 40, 3))
    assert (detect_hyta(clear) == CLEAR).all()  # std < 0.03: fixed threshold 0.25
    overcast = _patch([GREY]) + rng.normal(0, 1.0, (40, 40, 3))
    assert (detect_hyta(overcast) == THICK).all()
    mixed = _patch([BLUE, GREY]) + rng.normal(0, 2.0, (40, 80, 3))
    c = detect_hyta(mixed)
    assert (c[:, :40] == CLEAR).mean() > 0.99 and (c[:, 40:] != CLEAR).mean() > 0.99


def test_registry_contract_and_helpers():
    assert not needs_geometry(DEFAULT_METHOD)
    assert needs_geometry("csl")
    img = _patch([BLUE, GREY])
    with pytest.raises(GeometryRequiredError, match="needs solar geometry"):
        detect(img, "csl")
    c = detect(img, "rbr")
    assert c.dtype == np.uint8 and c.shape == img.shape[:2]
    b = binary_cloud(c)
    assert set(np.unique(b)) == {0, 1}
    cf = cloud_fraction(c)
    assert cf["total"] == pytest.approx(0.5) and cf["thick"] == pytest.approx(0.5)
    assert np.isnan(cloud_fraction(np.full((3, 3), NOT_SKY, np.uint8))["total"])
    assert get_method("hyta") is get_method("HYTA ")


def test_two_thresholds_give_the_classes_assigned_mask_by_mask():
    """:func:`classify_two_thresholds` against the three classes assigned through their masks
    in turn (clear on the sky, thin where past ``thin``, thick where past ``thick``): noisy
    values with NaN, a sky mask, both directions, and a thick threshold on either side of the
    thin one."""
    from skycast.detect.thresholds import classify_two_thresholds

    rng = np.random.default_rng(4)
    v = rng.normal(0.15, 0.12, (120, 170)).astype(np.float32)
    v[rng.random(v.shape) < 0.05] = np.nan
    sky = rng.random(v.shape) < 0.7
    for thin, thick in ((0.1, -0.04), (0.1, 0.25), (0.2, 0.2)):
        for rises in (False, True):
            with np.errstate(invalid="ignore"):
                cloud = v > thin if rises else v < thin
                dense = v > thick if rises else v < thick
            ok = sky & np.isfinite(v)
            want = np.full(v.shape, NOT_SKY, np.uint8)
            want[ok] = CLEAR
            want[ok & cloud] = THIN
            want[ok & dense] = THICK
            got = classify_two_thresholds(v, thin, thick, rises=rises, sky=sky)
            assert got.dtype == np.uint8
            np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(classify_two_thresholds(v, 0.1, 0.0, rises=False),
                                  classify_two_thresholds(v, 0.1, 0.0, rises=False,
                                                          sky=np.ones(v.shape, bool)))
