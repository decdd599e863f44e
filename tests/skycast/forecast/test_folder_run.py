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
