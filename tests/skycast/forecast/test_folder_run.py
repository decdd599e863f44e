"""The folder forecast's pure pipeline (skycast.forecast.folder_run): its three forecasts and
its in-sample scores through skycast.verify against a direct computation."""

from __future__ import annotations

import numpy as np
import pytest
from test_no_peeking import _folder_inputs

from skycast.forecast.folder_run import forecast_folder_series, score_folder_forecast

KW = dict(latitude=32.8801, longitude=-117.234, altitude_m=120.0, height_m=1500.0,
          horizons_min=[1.0, 5.0, 10.0], max_image_age_s=120.0, meas_cadence_s=10.0)


@pytest.fixture(scope="module")
def run():
    frames, grid, m_t, ghi = _folder_inputs(7)
    return forecast_folder_series(frames, m_t, ghi, grid=grid, **KW), m_t, ghi


def test_three_forecasts_per_issue_and_horizon(run):
    fc, m_t, _ = run
    p, q = fc.issue_ns.size, 3
    assert p >= 15 and (np.diff(fc.issue_ns) >= 60e9 - 1).all()
    for a in (fc.ghi, fc.ghi_images, fc.ghi_statistics, fc.ghi_smart_persistence):
        assert a.shape == (p, q)
    assert np.isfinite(fc.ghi).all() and np.isfinite(fc.ghi_statistics).all()
    assert ((fc.ghi >= 0) & (fc.ghi <= 1.2 * fc.ghi_clear + 1)).all()
    # the statistics-only predictor lies between smart persistence and the two-hour mean
    lo = np.minimum(fc.ghi_smart_persistence, fc.ghi_mean_2h) - 1e-6
    hi = np.maximum(fc.ghi_smart_persistence, fc.ghi_mean_2h) + 1e-6
    assert ((fc.ghi_statistics >= lo) & (fc.ghi_statistics <= hi)).all()
    assert sum(fc.fallbacks.values()) == 0  # sun up, an image and motion at every issue


def test_scores_match_a_direct_computation(run):
    fc, m_t, ghi = run
    out = score_folder_forecast(fc, m_t, ghi)
    pos = np.clip(np.searchsorted(m_t, fc.valid_ns), 0, m_t.size - 1)
    obs = np.where(m_t[pos] == fc.valid_ns, ghi[pos], np.nan)
    for k, row in enumerate(out["horizons"]):
        sel = np.isfinite(obs[:, k]) & (fc.sun_zenith_deg[:, k] < 80.0)
        assert row["n"] == int(sel.sum()) > 10
        e = fc.ghi[sel, k] - obs[sel, k]
        r_sp = np.sqrt(np.mean((fc.ghi_smart_persistence[sel, k] - obs[sel, k]) ** 2))
        assert row["rmse_forecast"] == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-9)
        assert row["mae_forecast"] == pytest.approx(np.mean(np.abs(e)), rel=1e-9)
        assert row["skill_forecast_vs_smart_persistence"] == pytest.approx(
            1 - np.sqrt(np.mean(e ** 2)) / r_sp, rel=1e-9)


def _folder_sky(n: int = 161):
    """An 8-bit clear sky (R/B 0.4) with a white cloud band and a saturated sun disc at
    (60, 110) px, its camera circle (radius 78 px) and the sky inside 80 deg."""
    from skycast.camera.model import CameraModel

    model = CameraModel.simple(projection="equisolid", image_size=(n, n),
                               center_xy_px=(80.0, 80.0), radius_px=78.0)
    zen, _ = model.view_directions(n, n)
    sky = np.isfinite(zen) & (zen < 80)
    img = np.zeros((n, n, 3), np.uint8)
    img[...] = (70, 120, 175)
    img[20:50] = (200, 200, 200)
    yy, xx = np.mgrid[:n, :n]
    img[(yy - 110) ** 2 + (xx - 60) ** 2 <= 64] = (255, 255, 255)
    return model, sky, img


def test_folder_frame_records_night_unreadable_and_pair_motion():
    """The folder's per-image step (skycast.forecast.folder_run.folder_frame): the per-image
    step's classes on the map, the sun found in the image, the pair motion only within
    max_pair_dt_s of the previous image, nothing carried past a night or unreadable frame."""
    from skycast.forecast.folder import sun_in_frame
    from skycast.forecast.folder_run import folder_frame
    from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector
    from skycast.motion.folder import is_daytime_sample
    from skycast.motion.interface import get_method

    model, sky, img = _folder_sky()
    proj = CloudMapProjector(model, 1500.0, CloudMapGrid.covering(1500.0, max_zenith_deg=75.0,
                                                                  n=48), max_zenith_deg=75.0)
    calls = []

    def motion(a, b, dt, **k):
        calls.append(dt)
        return get_method("ncc")(a, b, dt, **k)

    kw = dict(sky=sky, sun_px_per_deg=78.0 / 90.0, projector=proj, motion_fn=motion,
              max_pair_dt_s=45.0)
    a, prev = folder_frame(img, 0.0, previous=None, **kw)
    assert a.state == "ok" and np.isnan(a.u_ms) and a.n_vectors == 0
    assert 0.05 < a.cloud_fraction < 0.5 and a.cloud_map.shape == proj.grid.shape
    b, prev2 = folder_frame(np.roll(img, 2, axis=1), 30.0, previous=prev, **kw)
    assert b.state == "ok" and prev2[0] == 30.0 and calls == [30.0]
    far, _ = folder_frame(img, 100.0, previous=prev2, **kw)  # 70 s after: no pair
    assert np.isnan(far.u_ms) and far.n_vectors == 0 and calls == [30.0]
    night, p_night = folder_frame((img * 0.03).astype(np.uint8), 130.0, previous=prev2, **kw)
    assert night.state == "night" and p_night is None and night.cloud_map is None
    bad, p_bad = folder_frame(None, 160.0, previous=prev2, **kw)
    assert bad.state == "unreadable" and p_bad is None
    # the geometry fit's sun and the sky-circle sample's night test
    assert sun_in_frame(img, sky, px_per_deg=78.0 / 90.0) == pytest.approx((60.0, 110.0),
                                                                            abs=2.0)
    assert sun_in_frame((img * 0.03).astype(np.uint8), sky, px_per_deg=78.0 / 90.0) is None
    assert is_daytime_sample(img) and not is_daytime_sample((img * 0.03).astype(np.uint8))
