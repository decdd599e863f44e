"""Sun detection (seed appendix 3.1) on synthetic HDR / 8-bit / TSI-like skies and on WAHRSIS."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from skycast.camera.solar import sun_position
from skycast.camera.sun import detect_sun
from skycast.errors import BadInputError

SUN = (201.3, 155.7)


def _sky(h=400, w=400, sun=SUN, sun_peak=2000.0, r_sun=5.0, veil=0.0, clouds=()):
    """Relative radiance: blue-sky gradient, a sun disc with aureole, optional veil/clouds."""
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    sky = 0.05 + 0.1 * yy / h
    if sun is not None:
        d = np.hypot(xx - sun[0], yy - sun[1])
        # limb-darkened disc (linear law, u = 0.6) with an anti-aliased edge
        mu = np.sqrt(np.clip(1.0 - (d / r_sun) ** 2, 0.0, 1.0))
        disc = sun_peak * (1.0 - 0.6 * (1.0 - mu)) * np.clip(r_sun + 0.5 - d, 0.0, 1.0)
        sky = sky + disc
        sky = sky + 0.4 * np.exp(-d / 15.0)  # aureole
        if veil:
            # thin cloud: the direct beam is dimmed to 2 %, forward scattering brightens the
            # circumsolar sky
            sky = sky - 0.98 * disc
            sky = sky + veil * np.exp(-(d / 60.0) ** 2)
    for cx, cy, amp, s in clouds:
        sky = sky + amp * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * s * s))
    return sky


def _to_jpeg(rad, exposure=400.0, spikes=True, smear_col=None):
    img = rad * exposure
    if spikes and SUN is not None:
        c, r = int(round(SUN[0])), int(round(SUN[1]))
        img[r, c - 40:c + 41] += 600.0  # diffraction spikes (one pixel wide)
        img[r - 40:r + 41, c] += 600.0
    if smear_col is not None:
        img[:, smear_col] += 60.0  # CCD smear column
    img = np.clip(img, 0, 255).astype(np.uint8)
    return np.repeat(img[:, :, None], 3, axis=2)


def test_hdr_subpixel():
    d = detect_sun(_sky(), kind="hdr")
    assert d.ok, d.reason
    assert abs(d.x_px - SUN[0]) < 0.1 and abs(d.y_px - SUN[1]) < 0.1
    assert d.radius_px == pytest.approx(5.0, abs=1.5)


def test_jpeg_with_spikes_and_smear():
    d = detect_sun(_to_jpeg(_sky(), smear_col=int(round(SUN[0]))), kind="jpeg")
    assert d.ok, d.reason
    assert abs(d.x_px - SUN[0]) < 0.5 and abs(d.y_px - SUN[1]) < 0.5


def test_veiled_sun_is_rejected():
    veiled = _sky(veil=1.2)
    d = detect_sun(_to_jpeg(veiled), kind="jpeg")
    assert not d.ok and "veiled" in d.reason
    d = detect_sun(veiled, kind="hdr", min_confidence=0.5)
    assert not d.ok and "veiled" in d.reason


def test_occluded_sun_is_rejected():
    cloudy = _sky(sun=None, clouds=[(100, 300, 0.4, 30)])
    d = detect_sun(_to_jpeg(cloudy, spikes=False), kind="jpeg")
    assert not d.ok and "occluded" in d.reason


def test_bright_cloud_elsewhere_does_not_win_with_search_window():
    # a saturating cloud far from the sun; the expected position keeps the search on the sun
    rad = _sky(clouds=[(330, 320, 3.0, 25)])
    img = _to_jpeg(rad, spikes=False)
    d = detect_sun(img, kind="jpeg", expected_xy=(205.0, 150.0), search_radius_px=40.0)
    assert d.ok and abs(d.x_px - SUN[0]) < 0.5 and abs(d.y_px - SUN[1]) < 0.5


def test_tsi_shadowband_mask():
    """TSI-like image: mirrored, with a shadowband strip; masked band hiding the sun -> not ok."""
    img = _to_jpeg(_sky(), spikes=False)[:, ::-1]  # a mirror image
    sun_x = 399 - SUN[0]
    yy, xx = np.mgrid[0:400, 0:400]
    band = np.abs(xx - sun_x) < 12  # band through the sun
    img_band = img.copy()
    img_band[band] = 20
    d = detect_sun(img_band, kind="tsi", mask=band)
    assert not d.ok
    other = np.abs(xx - 60) < 12  # band elsewhere
    img_other = img.copy()
    img_other[other] = 20
    d = detect_sun(img_other, kind="tsi", mask=other)
    assert d.ok and abs(d.x_px - sun_x) < 0.5 and abs(d.y_px - SUN[1]) < 0.5


def test_bad_inputs():
    with pytest.raises(BadInputError, match="kind"):
        detect_sun(np.zeros((20, 20)), kind="raw")
    with pytest.raises(BadInputError, match="8x8"):
        detect_sun(np.zeros((4, 4)))
    with pytest.raises(BadInputError, match="mask shape"):
        detect_sun(np.zeros((20, 20)), mask=np.zeros((10, 10), bool))
    assert not detect_sun(np.zeros((20, 20))).ok


def wahrsis_published_sun_pixel(zenith_deg, azimuth_deg, R, t, center_rc, radius):
    """The sun pixel predicted by the published WAHRSIS geometry (Savoy et al.): world frame
    north-east-down, camera ray R^T (ray - t), equisolid r = radius / sin 45 * sin(theta / 2),
    row = r sin(phi), column = r cos(phi) with phi = atan2(c0, c1)."""
    alt = np.radians(90.0 - zenith_deg)
    az = np.radians(azimuth_deg)
    ray = np.array([np.cos(alt) * np.cos(az), np.cos(alt) * np.sin(az), -np.sin(alt)])
    c = np.asarray(R).T @ (ray - np.asarray(t))
    phi = np.arctan2(c[0], c[1])
    theta = np.arccos(-c[2] / np.linalg.norm(c))
    r = radius / np.sin(np.pi / 4) * np.sin(theta / 2)
    return center_rc[1] + r * np.cos(phi), center_rc[0] + r * np.sin(phi), c / np.linalg.norm(c)


@pytest.mark.data
def test_wahrsis4_sun_against_published_geometry(shared_data):
    """WAHRSIS 4 low exposure (BSD-3, Savoy et al., FSavoy/cloud-base-reconstruction)."""
    import cv2
    import yaml

    d = shared_data / "wahrsis-stereo"
    geo = yaml.safe_load((d / "geometry.yaml").read_text())
    w4 = geo["imagers"]["wahrsis4"]
    img = cv2.imread(str(d / "wahrsis4" / "2015-10-29-12-58-01-wahrsis4-low.jpg"))[:, :, ::-1]
    det = detect_sun(img, kind="jpeg")
    assert det.ok, det.reason
    # the other two exposures saturate a halo and are rejected
    med = cv2.imread(str(d / "wahrsis4" / "2015-10-29-12-58-01-wahrsis4-med.jpg"))[:, :, ::-1]
    assert not detect_sun(med, kind="jpeg").ok
    t = pd.DatetimeIndex([pd.Timestamp(geo["capture_time_local"], tz="Asia/Singapore")])
    w3 = geo["imagers"]["wahrsis3"]
    zen, az = sun_position(t, w3["latitude_deg"], w3["longitude_deg"], w3["altitude_m"])
    x, y, c = wahrsis_published_sun_pixel(zen[0], az[0], w4["rotation_published"],
                                          w4["translation_published"], w4["circle_center_px"],
                                          w4["circle_radius_px"])
    off = float(np.hypot(det.x_px - x, det.y_px - y))
    # measured: 71 px (3.5 deg) between the detected sun and the published geometry's sun
    assert 50.0 < off < 90.0


@pytest.mark.data
@pytest.mark.slow
def test_wahrsis4_hdr_composite(shared_data):
    """The sun in the HDR composite of the WAHRSIS 4 bracket (its plateau is clipped at the
    bracket's largest radiance) agrees with the low-exposure detection."""
    import cv2

    from skycast.imaging.pipeline import process_jpeg_bracket

    d = shared_data / "wahrsis-stereo" / "wahrsis4"
    ims = [cv2.imread(str(d / f"2015-10-29-12-58-01-wahrsis4-{e}.jpg"))[:, :, ::-1]
           for e in ("low", "med", "high")]
    small = [cv2.resize(np.ascontiguousarray(i), (750, 500), interpolation=cv2.INTER_AREA)
             for i in ims]
    hdr = process_jpeg_bracket(small, [0.0008, 0.003125, 0.0125])
    a = detect_sun(hdr, kind="hdr")
    b = detect_sun(small[0], kind="jpeg")
    assert a.ok and b.ok
    assert abs(a.x_px - b.x_px) < 0.3 and abs(a.y_px - b.y_px) < 0.3


def test_stored_codes_and_their_float_copy_give_the_same_detection():
    # the calibration stage passes the archive's uint16 codes as they are (no float copy):
    # the detector is scale-free and every code is exact in float32, so the same result
    rgb = np.stack([_sky(r_sun=9.0) * k for k in (0.9, 1.0, 1.2)], axis=2)
    codes = np.round(rgb / rgb.max() * 60000).astype(np.uint16)
    a, b = detect_sun(codes, kind="hdr"), detect_sun(codes.astype(float), kind="hdr")
    assert a.ok and b.ok
    assert (a.x_px, a.y_px, a.confidence, a.radius_px) == (b.x_px, b.y_px, b.confidence,
                                                          b.radius_px)
    assert abs(a.x_px - SUN[0]) < 0.2 and abs(a.y_px - SUN[1]) < 0.2


def test_opening_on_the_component_box_equals_the_whole_window():
    import cv2

    from skycast.camera.sun import _open_component

    rng = np.random.default_rng(3)
    for r_open, shape in ((1, (60, 80)), (4, (120, 120)), (9, (200, 150)), (18, (260, 240))):
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r_open + 1, 2 * r_open + 1))
        for _ in range(20):
            # a blob with spikes, sometimes touching the window's edge
            cy, cx = rng.uniform(0, shape[0]), rng.uniform(0, shape[1])
            yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
            comp = np.hypot(yy - cy, xx - cx) < rng.uniform(2, 4 * r_open + 3)
            comp[int(cy) % shape[0], :] |= rng.random(shape[1]) < 0.5
            full = cv2.morphologyEx(comp.astype(np.uint8), cv2.MORPH_OPEN, k).astype(bool)
            np.testing.assert_array_equal(_open_component(comp, k, r_open), full)
            ys, xs = np.nonzero(comp)  # the box passed in, as the detector does
            bb = (int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1)
            np.testing.assert_array_equal(_open_component(comp, k, r_open, bb), full)


def test_row_by_row_morphology_equals_opencvs_2d_kernel():
    # the opening's erosion and dilation kernel row by row (OpenCV's ellipses and
    # rectangles are rows of runs centred on the anchor) against cv2's 2-D kernel, border
    # rules included (erosion: outside set; dilation: outside unset)
    import cv2

    from skycast.camera.sun import _morph_rows, _row_runs

    rng = np.random.default_rng(7)
    for shape_kind in (cv2.MORPH_ELLIPSE, cv2.MORPH_RECT, cv2.MORPH_CROSS):
        for r in (1, 2, 5, 12, 18):
            k = cv2.getStructuringElement(shape_kind, (2 * r + 1, 2 * r + 1))
            runs = _row_runs(k)
            if shape_kind == cv2.MORPH_CROSS and r > 0:
                assert runs is not None  # a cross's rows are centred runs too
            box = (rng.random((3 * r + 20, 2 * r + 31)) < 0.7).astype(np.uint8)
            np.testing.assert_array_equal(_morph_rows(box, runs, r, True), cv2.erode(box, k))
            np.testing.assert_array_equal(_morph_rows(box, runs, r, False), cv2.dilate(box, k))
    off = np.zeros((5, 5), np.uint8)
    off[2, 3:] = 1  # a run not centred on the anchor: not row runs
    assert _row_runs(off) is None


def test_seed_flood_fill_equals_the_seeds_connected_component():
    import cv2

    from skycast.camera.sun import _seed_component

    rng = np.random.default_rng(11)
    for p in (0.3, 0.5, 0.6):
        b = (rng.random((90, 70)) < p).astype(np.uint8)
        _, lab = cv2.connectedComponents(b, connectivity=8)
        for iy, ix in zip(*np.nonzero(b)[:2], strict=True):
            if rng.random() > 0.05:
                continue
            comp, (y0, y1, x0, x1) = _seed_component(b, iy, ix)
            ref = lab == lab[iy, ix]
            np.testing.assert_array_equal(comp, ref)
            ys, xs = np.nonzero(ref)
            assert (y0, y1, x0, x1) == (ys.min(), ys.max() + 1, xs.min(), xs.max() + 1)


def test_large_glare_and_spiked_suns_give_the_same_detection_from_codes_and_floats():
    # the window grows (a glare region of 60 px radius in a 400 px image) and the opening
    # cuts the spikes off a large disc: the uint16 path (one OpenCV channel sum, no masking)
    # and the float path (channel loop, masked passes) agree field by field
    for r_sun, veil in ((60.0, 0.0), (25.0, 0.0), (12.0, 3.0)):
        rgb = np.stack([_sky(r_sun=r_sun, veil=veil) * k for k in (0.9, 1.0, 1.2)], axis=2)
        c, r = int(round(SUN[0])), int(round(SUN[1]))
        rgb[r, c - 90:c + 91] += 3000.0
        rgb[r - 90:r + 91, c] += 3000.0
        codes = np.round(rgb / rgb.max() * 60000).astype(np.uint16)
        a, b = detect_sun(codes, kind="hdr"), detect_sun(codes.astype(float), kind="hdr")
        assert (a.x_px, a.y_px, a.confidence, a.ok, a.reason, a.radius_px) == \
            (b.x_px, b.y_px, b.confidence, b.ok, b.reason, b.radius_px)
        assert a.scores == b.scores
