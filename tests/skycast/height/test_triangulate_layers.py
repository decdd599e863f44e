"""Triangulation (Hartley and Sturm 1997, mid-point), layers and the ceilometer table 5.1."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from skycast.height.ceilometer import comparison_table, table_summary
from skycast.height.layers import height_percentiles, separate_layers
from skycast.height.pseudo_camera import PseudoView, pseudo_camera
from skycast.height.rectify import fundamental_matrix, rectify_pair
from skycast.height.triangulate import midpoint, optimal_correction, triangulate_pair


def test_midpoint_of_meeting_and_skew_rays():
    c1, c2 = np.zeros(3), np.array([1000.0, 0.0, 0.0])
    X = np.array([[300.0, 200.0, 1500.0], [-400.0, 900.0, 3000.0]])
    pts, dist = midpoint(c1, X - c1, c2, X - c2)
    assert np.allclose(pts, X, atol=1e-6) and np.allclose(dist, 0.0, atol=1e-6)
    off = np.cross(X - c1, X - c2)  # perpendicular to both rays
    off /= np.linalg.norm(off, axis=1, keepdims=True)
    pts, dist = midpoint(c1, X - c1, c2 + 30.0 * off, X - c2)  # ray 2 moved 30 m off
    assert np.allclose(dist, 30.0, rtol=1e-9)
    assert np.allclose(pts, X + 15.0 * off, atol=1e-6)
    pts, _ = midpoint(c1, -(X - c1), c2, X - c2)  # meeting behind camera 1
    assert np.isnan(pts).all()


def test_optimal_correction_matches_opencv():
    """Hartley-Sturm optimal correction against OpenCV's ``correctMatches``."""
    import cv2

    cam1 = pseudo_camera(PseudoView(20.0, 60.0, 80.0, 80.0, 400, 400), np.zeros(3))
    cam2 = pseudo_camera(PseudoView(25.0, 50.0, 80.0, 80.0, 400, 400),
                         np.array([800.0, 300.0, -5.0]))
    F = fundamental_matrix(cam1.P, cam2.P)
    rng = np.random.default_rng(3)
    X = np.c_[rng.uniform(-500, 2500, 200), rng.uniform(0, 3000, 200),
              rng.uniform(1500, 5000, 200)]

    def proj(P):
        x = np.c_[X, np.ones(200)] @ P.T
        return x[:, :2] / x[:, 2:]

    x1 = proj(cam1.P) + rng.normal(0, 1.5, (200, 2))
    x2 = proj(cam2.P) + rng.normal(0, 1.5, (200, 2))
    y1, y2 = optimal_correction(x1, x2, F)
    r1, r2 = cv2.correctMatches(F, x1[None], x2[None])
    assert np.allclose(y1, r1[0], atol=1e-4) and np.allclose(y2, r2[0], atol=1e-4)
    h1, h2 = np.c_[y1, np.ones(200)], np.c_[y2, np.ones(200)]
    assert np.max(np.abs(np.einsum("ij,jk,ik->i", h2, F / np.linalg.norm(F), h1))) < 1e-8


def test_triangulate_rectified_matches_recovers_points():
    cam1 = pseudo_camera(PseudoView(0.0, 80.0, 100.0, 100.0, 300, 300), np.zeros(3))
    cam2 = pseudo_camera(PseudoView(0.0, 80.0, 100.0, 100.0, 300, 300),
                         np.array([985.0, 174.0, -4.0]))
    pair = rectify_pair(cam1, cam2)
    rng = np.random.default_rng(8)
    X = np.c_[rng.uniform(-800, 1800, 50), rng.uniform(-1000, 1000, 50),
              rng.uniform(800, 6000, 50)]

    def proj(P):
        x = np.c_[X, np.ones(50)] @ P.T
        return x[:, :2] / x[:, 2:]

    for method in ("optimal", "midpoint"):
        pts, dist, ok = triangulate_pair(pair, proj(pair.P1), proj(pair.P2), method=method)
        assert ok.all() and np.allclose(pts, X, atol=1e-3) and np.max(dist) < 1e-3
    with pytest.raises(ValueError):
        triangulate_pair(pair, proj(pair.P1), proj(pair.P2), method="nearest")


def test_percentiles_and_layers():
    rng = np.random.default_rng(0)
    one = rng.lognormal(np.log(1500.0), 0.05, 4000)
    assert len(separate_layers(one)) == 1
    two = np.r_[rng.normal(1400.0, 40.0, 3000), rng.normal(6900.0, 150.0, 1200)]
    lay = separate_layers(two)
    assert len(lay) == 2
    assert lay[0].height_m == pytest.approx(1400.0, abs=10) and lay[0].fraction == \
        pytest.approx(3000 / 4200, abs=0.01)
    assert lay[1].height_m == pytest.approx(6900.0, abs=30)
    # a small second group (5 %) is not a layer
    few = np.r_[rng.normal(1400.0, 40.0, 3800), rng.normal(6900.0, 150.0, 200)]
    assert len(separate_layers(few)) == 1
    p = height_percentiles(np.r_[np.arange(1.0, 101.0), np.nan])
    assert p["n_points"] == 100 and p["height_p50_m"] == pytest.approx(50.5)
    assert separate_layers([]) == [] and height_percentiles([])["n_points"] == 0


# Seed table 5.1: ceilometer mean, P20, P80 and imager P50, P20, P80 [m] (lowsparse-07 has no
# ceilometer values and is left out of the summary, as in the text).
TABLE_5_1 = [
    ("altocumulus-01", 4360, 4095, 4545, 4575, 4464, 4670),
    ("broken-02", 1295, 615, 1335, 1408, 1369, 1438),
    ("cirrocumulus-03", 3805, 3465, 4035, 3996, 3945, 4073),
    ("cirrus-04", 5656, 5385, 5895, 5988, 5525, 6455),
    ("cumulus-05", 2353, 2235, 2655, 2486, 2318, 2680),
    ("cumulus-06", 955, 825, 1095, 996, 909, 1090),
    ("lowsparse-08", 1380, 1275, 1485, 1411, 1326, 2112),
    ("overcast-09", 558, 225, 645, 636, 575, 826),
    ("twolayers-10", 1318, 1155, 1425, 1369, 1283, 1456),
    ("(unnamed last row)", 5014, 4695, 5145, 5190, 5106, 5539),
]


def test_table_summary_reproduces_the_seed_mean_differences():
    """Section 5.4: mean differences 136 m (P50 - mean), 285 m (P20), 208 m (P80)."""
    t = pd.DataFrame([r[1:] for r in TABLE_5_1],
                     columns=["ceil_mean_m", "ceil_p20_m", "ceil_p80_m", "usi_p50_m",
                              "usi_p20_m", "usi_p80_m"])
    s = table_summary(t)
    assert s["p50_minus_mean"]["mean_m"] == pytest.approx(136.0, abs=1.0)
    assert s["p20"]["mean_m"] == pytest.approx(285.0, abs=1.0)
    assert s["p80"]["mean_m"] == pytest.approx(208.0, abs=1.0)
    for v in s.values():
        assert v["rmsd_m"] >= abs(v["mean_m"]) and v["n"] == 10
    # table 5.1's bias column: P50 - mean
    assert list((t["usi_p50_m"] - t["ceil_mean_m"]).astype(int)) == \
        [215, 113, 191, 332, 133, 41, 31, 78, 51, 176]


def test_comparison_table_windows_the_ceilometer():
    from skycast.storage.ceilometer import ceilometer_dataset

    t0 = pd.Timestamp("2013-04-09T00:04:00Z")
    tt = t0 + pd.to_timedelta(np.arange(-30, 31) * 30, unit="s")  # +-15 min every 30 s
    bases = np.full((tt.size, 3), np.nan)
    bases[:, 0] = 1200.0 + 10.0 * np.arange(tt.size)  # rising base
    bases[::4, 1] = 3000.0  # an occasional second layer
    ceil = ceilometer_dataset(tt, bases, np.ones(tt.size), source="test")
    imager = pd.DataFrame({"height_p20_m": [1300.0], "height_p50_m": [1500.0],
                           "height_p80_m": [1700.0]}, index=pd.DatetimeIndex([t0]))
    tab = comparison_table(imager, ceil, window_s=600.0, height_offset_m=12.0)
    inwin = np.abs((tt - t0).total_seconds()) <= 600
    v = np.r_[bases[inwin, 0], bases[inwin, 1][np.isfinite(bases[inwin, 1])]] + 12.0
    assert tab["ceil_mean_m"].iloc[0] == pytest.approx(v.mean())
    assert tab["ceil_p20_m"].iloc[0] == pytest.approx(np.percentile(v, 20))
    assert tab["bias_m"].iloc[0] == pytest.approx(1500.0 - v.mean())
    assert tab["ceil_n"].iloc[0] == v.size
