"""No forecast reads a measurement made after its issue time (issue 21, item 4).

Property tests (hypothesis) over random measurement series and random, unaligned issue times
(any nanosecond, not on the 30-s bins of the fill or the 1-s grid of the measurements): every
measurement strictly after one issue time is replaced by other values, and every forecast issued
at or before that time must be unchanged, to the bit.

Paths covered: the fill of unknown sky (:func:`skycast.forecast.fill.lag_autocorrelation`,
whose 30-s bin holding the issue once read up to 29 s past it); every method of the archive
forecast's registry (:func:`skycast.forecast.interface.get_method`: the ray trace with a cloud
observation, kt modes, fill and the baselines); the folder forecast's measurement side
(:func:`skycast.forecast.baselines.carried_kt`, :func:`skycast.forecast.kt_modes.kt_modes_at`,
the blend weights fitted on earlier verified forecasts,
:func:`skycast.forecast.folder.blend_weights`, and the whole folder pipeline
:func:`skycast.forecast.folder_run.forecast_folder_series`); and the trailing window of the comparison's
persistence series (:func:`skycast.forecast.series.window_mean`). The archive forecast's other
two inputs are tested the same way: the cloud height of each issue
(:func:`skycast.height.ladder.height_at` over stereo and ceilometer heights, every rung of its
ladder) and the filtered cloud motion (:func:`skycast.motion.filter.filter_series`, eq. 4.2,
which the motion product stores and the forecast reads at or before each issue).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skycast.forecast.baselines import ClearSky, carried_kt
from skycast.forecast.fill import lag_autocorrelation
from skycast.forecast.folder import blend_weights
from skycast.forecast.folder_run import FolderFrame, forecast_folder_series
from skycast.forecast.interface import ForecastInputs, get_method, method_names
from skycast.forecast.kt_modes import kt_modes_at
from skycast.forecast.raytrace import CloudObservation
from skycast.forecast.series import window_mean
from skycast.forecast.targets import point_targets
from skycast.height.ladder import height_at, height_series, map_height_at
from skycast.motion.cloudmap import CloudMapGrid
from skycast.motion.filter import filter_series

T0 = int(pd.Timestamp("2014-11-09T19:00Z").value)  # late morning at UCSD: the sun is up
CS = ClearSky(32.8801, -117.234, 120.0, linke_turbidity=3.0)
SETTINGS = settings(max_examples=15, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def _series(seed: int, n: int, cadence_s: float, n_targets: int = 2):
    """Measurement times (1-s-aligned, with jitter) and a kt series with gaps."""
    rng = np.random.default_rng(seed)
    t = T0 + (np.arange(n) * cadence_s * 1e9).astype(np.int64) \
        + rng.integers(0, int(0.5 * cadence_s * 1e9), n)
    t = np.unique(t)
    kt = np.clip(0.6 + np.cumsum(rng.normal(0, 0.05, (t.size, n_targets)), axis=0), 0.05, 1.2)
    kt[rng.random(kt.shape) < 0.05] = np.nan
    return t, kt


def _issues(t: np.ndarray, offsets: list[int]) -> np.ndarray:
    """Unaligned issue times inside the second half of the series (ns offsets)."""
    span = int(t[-1] - t[0])
    it = np.unique(t[0] + span // 2 + np.asarray(offsets, np.int64) % (span // 2))
    return it


def _tampered(t: np.ndarray, kt: np.ndarray, cut_ns: int, seed: int) -> np.ndarray:
    """``kt`` with every value measured strictly after ``cut_ns`` replaced."""
    rng = np.random.default_rng(seed + 1)
    out = kt.copy()
    after = t > cut_ns
    out[after] = rng.uniform(0.0, 1.5, (int(after.sum()), kt.shape[1]))
    return out


seeds = st.integers(0, 2**31 - 1)
offsets = st.lists(st.integers(0, 2**62), min_size=1, max_size=4)


@SETTINGS
@given(seed=seeds, offs=offsets, pick=st.integers(0, 3))
def test_fill_autocorrelation_reads_nothing_after_the_issue(seed, offs, pick):
    t, kt = _series(seed, 2400, 3.0)  # 2 h at 3 s: every 30-s bin holds measurements
    it = _issues(t, offs)
    cut = int(it[pick % it.size])
    lags = np.array([30.0, 300.0, 900.0])
    a = lag_autocorrelation(t, kt, it, lags, window_s=3600.0, min_pairs=5)
    b = lag_autocorrelation(t, _tampered(t, kt, cut, seed), it, lags, window_s=3600.0,
                            min_pairs=5)
    early = it <= cut
    np.testing.assert_array_equal(a[early], b[early])


def test_fill_uses_the_bin_ending_at_the_issue_not_the_one_holding_it():
    """An issue 1 s into a 30-s bin: that bin's value (measured 29 s after the issue, at the
    bin's end) is not read. Before the fix the bin holding the issue entered the window, and
    changing that value changed r (0.98 against 0.08)."""
    step = 30 * 10**9
    t = T0 - T0 % step + np.arange(1, 241, dtype=np.int64) * step  # one value per bin, at its end
    x = np.linspace(0.3, 0.9, t.size)
    issue = np.array([t[200] + 1 * 10**9])  # 1 s into bin 201, whose value is at t[201]
    x2 = x.copy()
    x2[201:] = 5.0
    a = lag_autocorrelation(t, x, issue, [30.0], window_s=3600.0, min_pairs=5)
    b = lag_autocorrelation(t, x2, issue, [30.0], window_s=3600.0, min_pairs=5)
    np.testing.assert_array_equal(a, b)


def _cloud_obs(t_ns: int, seed: int) -> CloudObservation:
    rng = np.random.default_rng(seed)
    # a small map (2 km radius) and fast motion: unknown sky (the fill) from the first minutes
    grid = CloudMapGrid.covering(1200.0, max_zenith_deg=60.0, n=32)
    cmap = (rng.random(grid.shape) < 0.4).astype(np.uint8) * 2
    cmap[:4] = 255
    return CloudObservation(pd.Timestamp(int(t_ns), tz="UTC"), cmap, grid, 1200.0,
                            np.array([15.0, -5.0]), float(np.mean(cmap == 2)))


@SETTINGS
@given(seed=seeds, offs=offsets, pick=st.integers(0, 3),
       method=st.sampled_from(sorted(method_names())))
def test_archive_forecast_methods_read_nothing_after_the_issue(seed, offs, pick, method):
    t, kt = _series(seed, 4000, 2.0)
    it = _issues(t, offs)
    cut = int(it[pick % it.size])
    targets = point_targets(["a", "b"], np.array([[0.0, 0.0, 0.0], [300.0, -200.0, 0.0]]))
    clouds = {int(x): _cloud_obs(int(x), seed + k) for k, x in enumerate(it)}
    horizons = np.array([0.0, 60.0, 300.0, 900.0])
    fn = get_method(method)
    a = fn(ForecastInputs(it, t, kt, clouds), targets, horizons, clear_sky=CS)
    b = fn(ForecastInputs(it, t, _tampered(t, kt, cut, seed), clouds), targets, horizons,
           clear_sky=CS)
    early = it <= cut
    np.testing.assert_array_equal(a.kt[early], b.kt[early])


@SETTINGS
@given(seed=seeds, offs=offsets, pick=st.integers(0, 3),
       name=st.sampled_from(["persistence", "smart_persistence", "window_mean_kt"]))
def test_folder_carried_kt_and_kt_modes_read_nothing_after_the_issue(seed, offs, pick, name):
    t, kt = _series(seed, 600, 15.0, n_targets=1)
    it = _issues(t, offs)
    cut = int(it[pick % it.size])
    kt2 = _tampered(t, kt, cut, seed)
    early = it <= cut
    np.testing.assert_array_equal(carried_kt(name, t, kt, it)[early],
                                  carried_kt(name, t, kt2, it)[early])
    ma = kt_modes_at(t.astype("datetime64[ns]"), kt, it.astype("datetime64[ns]"))
    mb = kt_modes_at(t.astype("datetime64[ns]"), kt2, it.astype("datetime64[ns]"))
    for i in np.flatnonzero(early):
        assert ma[i] == mb[i]


@SETTINGS
@given(seed=seeds, pick=st.integers(0, 59))
def test_folder_blend_weights_use_only_verified_forecasts(seed, pick):
    """The weights at an issue come from forecasts whose valid time has passed by then:
    the observation at any later valid time may be anything."""
    rng = np.random.default_rng(seed)
    p, hz = 60, np.array([60.0, 300.0, 900.0])
    issue = T0 + np.cumsum(rng.integers(20, 40, p) * 10**9 + rng.integers(0, 10**9, p))
    valid = issue[:, None] + (hz * 1e9).astype(np.int64)[None]
    comps = rng.uniform(0.2, 1.1, (p, hz.size, 3))
    obs = rng.uniform(0.2, 1.1, (p, hz.size))
    wt = rng.uniform(100.0, 900.0, (p, hz.size)) ** 2
    cut = int(issue[pick])
    obs2 = np.where(valid > cut, rng.uniform(0.0, 1.5, obs.shape), obs)
    a = blend_weights(comps, obs, issue, valid, wt, min_pairs=3)
    b = blend_weights(comps, obs2, issue, valid, wt, min_pairs=3)
    early = issue <= cut
    np.testing.assert_array_equal(a[early], b[early])
    assert np.any(a[early] != 0) or early.sum() < 10  # the fit ran, not only the prior


@SETTINGS
@given(seed=seeds, offs=offsets, pick=st.integers(0, 3))
def test_trailing_window_mean_reads_nothing_after_the_issue(seed, offs, pick):
    """The persistence series of the comparison: the trailing 60-s mean up to each issue."""
    t, kt = _series(seed, 400, 5.0, n_targets=1)
    it = _issues(t, offs)
    cut = int(it[pick % it.size])
    kt2 = _tampered(t, kt, cut, seed)
    ts = pd.DatetimeIndex(t).tz_localize("UTC")
    its = pd.DatetimeIndex(it).tz_localize("UTC")
    a = window_mean(ts, kt[:, 0], its, window_s=60.0)
    b = window_mean(ts, kt2[:, 0], its, window_s=60.0)
    early = it <= cut
    np.testing.assert_array_equal(a[early], b[early])


def _folder_inputs(seed: int):
    """A folder's frames (30 s apart for 20 min, random thick cloud moving east) and a 10-s
    GHI series starting two hours before the first image (valid times are series times)."""
    from skycast.forecast.baselines import ClearSky as CSk

    rng = np.random.default_rng(seed)
    grid = CloudMapGrid.covering(1500.0, max_zenith_deg=75.0, n=48)
    t_img = (T0 + 2 * 3600 * 10**9) / 1e9 + np.arange(40) * 30.0 + rng.uniform(0, 3)
    frames = [FolderFrame(float(t), "ok", (rng.random(grid.shape) < 0.3).astype(np.uint8) * 2,
                          0.3, 6.0, 1.0, 20) for t in t_img]
    # a regular 10-s series 7 s off the 30-s bins: issues (measurement times) are unaligned
    m_t = T0 + (np.arange(0, int(2.4 * 3600), 10, dtype=np.int64) + 7) * 10**9
    kt = np.clip(0.7 + np.cumsum(rng.normal(0, 0.03, m_t.size)), 0.1, 1.1)
    ghi = kt * CSk(32.8801, -117.234, 120.0).ghi(m_t.astype("datetime64[ns]"))
    return frames, grid, m_t, ghi


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=seeds, pick=st.integers(0, 10**6))
def test_folder_forecast_reads_nothing_after_the_issue(seed, pick):
    """The whole folder pipeline (skycast.forecast.folder_run): the final forecast, the image
    forecast and the statistics-only predictor at an issue ignore every later measurement."""
    frames, grid, m_t, ghi = _folder_inputs(seed)
    kw = dict(latitude=32.8801, longitude=-117.234, altitude_m=120.0, grid=grid,
              height_m=1500.0, horizons_min=[1.0, 5.0, 10.0], max_image_age_s=120.0,
              meas_cadence_s=10.0, learn_transmissivities=True)  # the fuller path
    a = forecast_folder_series(frames, m_t, ghi, **kw)
    cut = int(a.issue_ns[pick % a.issue_ns.size])
    ghi2 = np.where(m_t > cut, np.random.default_rng(seed).uniform(0, 1000, m_t.size), ghi)
    b = forecast_folder_series(frames, m_t, ghi2, **kw)
    early = a.issue_ns <= cut
    np.testing.assert_array_equal(a.issue_ns, b.issue_ns)
    for name in ("ghi", "ghi_images", "ghi_statistics", "weights", "transmissivities"):
        np.testing.assert_array_equal(getattr(a, name)[early], getattr(b, name)[early],
                                      err_msg=name)
    assert np.isfinite(a.ghi_images).mean() > 0.5  # the images took part
    if (~early).any():  # later issues do read the changed measurements: the test has power
        assert not np.array_equal(a.ghi[~early], b.ghi[~early])


def _heights(seed: int, n: int, cadence_s: float, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Height times (jittered) over 2 h and heights [m] with gaps and non-positive values."""
    rng = np.random.default_rng(seed)
    t = np.unique(T0 + (np.arange(n) * cadence_s * 1e9).astype(np.int64)
                  + rng.integers(0, int(0.5 * cadence_s * 1e9), n))
    h = rng.uniform(300.0, 4000.0, (t.size, cols))
    h[rng.random(h.shape) < 0.3] = np.nan  # clear sky overhead: the ladder falls through
    h[rng.random(h.shape) < 0.05] = 0.0
    return t, h


@SETTINGS
@given(seed=seeds, offs=offsets, pick=st.integers(0, 3), configured=st.booleans(),
       max_age_s=st.sampled_from([60.0, 600.0, 1800.0]))
def test_cloud_height_ladder_reads_nothing_after_the_issue(seed, offs, pick, configured,
                                                           max_age_s):
    """Every rung (stereo product, ceilometer, configured, stale, none) at unaligned issues:
    heights measured after an issue never change that issue's height or its source."""
    tp, hp = _heights(seed, 240, 30.0, 1)
    tc, hc = _heights(seed + 7, 480, 15.0, 3)
    it = _issues(np.concatenate([tp, tc]), offs)
    cut = int(it[pick % it.size])
    rng = np.random.default_rng(seed + 3)
    hp2 = np.where((tp > cut)[:, None], rng.uniform(-100.0, 9000.0, hp.shape), hp)
    hc2 = np.where((tc > cut)[:, None], rng.uniform(-100.0, 9000.0, hc.shape), hc)
    kw = dict(height_m=1500.0 if configured else None, max_age_s=max_age_s,
              stale_age_s=3600.0)
    for i in it[it <= cut]:
        a = height_at(int(i), product=height_series(tp, hp, "stereo"),
                      ceilometer=height_series(tc, hc, "ceilometer"), **kw)
        b = height_at(int(i), product=height_series(tp, hp2, "stereo"),
                      ceilometer=height_series(tc, hc2, "ceilometer"), **kw)
        assert a[1] == b[1]
        np.testing.assert_array_equal(a[0], b[0])


@SETTINGS
@given(seed=seeds, pick=st.integers(0, 10**6), frac=st.floats(0.0, 1.0))
def test_motion_filter_reads_nothing_after_the_issue(seed, pick, frac):
    """The eq. 4.2 filter of the motion product at an image time ignores every later raw
    vector, count and cloud fraction (an issue between images reads the latest one before)."""
    rng = np.random.default_rng(seed)
    n = 120
    t = np.cumsum(rng.uniform(20.0, 40.0, n))
    u = 6.0 + np.cumsum(rng.normal(0, 0.3, n))
    v = -2.0 + np.cumsum(rng.normal(0, 0.3, n))
    u[rng.random(n) < 0.1] = np.nan
    n_raw = rng.integers(0, 60, n)
    cf = rng.uniform(0.0, 1.0, n)
    issue = t[0] + frac * (t[-1] - t[0]) + 1e-3 * (pick % 997)  # unaligned with the images
    after = t > issue
    u2, v2 = u.copy(), v.copy()
    u2[after] = rng.uniform(-30.0, 30.0, int(after.sum()))
    v2[after] = rng.uniform(-30.0, 30.0, int(after.sum()))
    n2 = np.where(after, rng.integers(0, 60, n), n_raw)
    cf2 = np.where(after, rng.uniform(0.0, 1.0, n), cf)
    a = filter_series(t, u, v, n_raw=n_raw, cloud_fraction=cf)
    b = filter_series(t, u2, v2, n_raw=n2, cloud_fraction=cf2)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x[~after], y[~after])
    assert np.isfinite(a[0][~after]).any() or (~after).sum() < 5  # the filter ran


@SETTINGS
@given(seed=seeds, offs=offsets, pick=st.integers(0, 3))
def test_motion_map_height_reads_nothing_after_the_block(seed, offs, pick):
    """The motion stage's cloud-map height of a block (skycast.height.ladder.map_height_at, the
    start of the block; tasks.motion.block_heights) ignores every later ceilometer record: a
    later cloud base cannot change an earlier motion estimate's speed limits."""
    tc, hc = _heights(seed + 11, 480, 15.0, 3)
    it = _issues(tc, offs)
    cut = int(it[pick % it.size])
    rng = np.random.default_rng(seed + 5)
    hc2 = np.where((tc > cut)[:, None], rng.uniform(-100.0, 9000.0, hc.shape), hc)
    seen = set()
    for i in it[it <= cut]:
        a = map_height_at(int(i), ceilometer=height_series(tc, hc, "ceilometer"))
        b = map_height_at(int(i), ceilometer=height_series(tc, hc2, "ceilometer"))
        assert a == b
        seen.add(a[1].split(" ")[0])
    # before any record: the assumed height, labelled
    first = map_height_at(int(tc[0]) - 10**9, ceilometer=height_series(tc, hc, "ceilometer"))
    assert first[0] == 1500.0 and first[1].startswith("assumed")
