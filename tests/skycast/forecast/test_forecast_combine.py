"""The images' place in the forecast: class clear-sky indices learned from the images' own
verified forecasts (skycast.forecast.folder.learned_transmissivities), the statistics-only
predictor of the archive forecast and the archive blend (skycast.forecast.combine), seed
sections 6.2-6.4."""

from __future__ import annotations

import numpy as np
import pytest

from skycast.forecast.combine import blend_archive_kt, verified_outcomes
from skycast.forecast.folder import learned_transmissivities

T0 = 1_415_000_000 * 10**9


def _pairs(seed: int, p: int = 120, q: int = 2, thin_true: float = 0.35):
    """Issues 60 s apart, footprint fractions, and outcomes made with known indices
    (clear 1.0, 'thin' thin_true, thick 0.3) plus a little noise."""
    rng = np.random.default_rng(seed)
    issue = T0 + np.arange(p, dtype=np.int64) * 60 * 10**9
    hz = np.array([300.0, 600.0])[:q]
    valid = issue[:, None] + (hz * 1e9).astype(np.int64)[None]
    f = rng.dirichlet([1.0, 1.0, 1.0, 0.3], size=(p, q))
    fill = rng.uniform(0.5, 0.9, (p, q))
    obs = f[..., 0] * 1.0 + f[..., 1] * thin_true + f[..., 2] * 0.3 + f[..., 3] * fill \
        + rng.normal(0, 0.01, (p, q))
    return f, fill, obs, issue, valid


def test_learned_indices_recover_a_mislabelled_class():
    """A detector that calls thick cloud 'thin' (the real images): the modes' thin index
    (the midpoint 0.725) is replaced by what the verified forecasts support (0.35)."""
    f, fill, obs, issue, valid = _pairs(1)
    prior = np.tile([1.0, 0.725, 0.45], (issue.size, 1))
    tr = learned_transmissivities(f, fill, obs, issue, valid, prior, np.ones(obs.shape))
    late = tr[-20:]
    assert late[..., 1] == pytest.approx(0.35, abs=0.04)
    assert late[..., 2] == pytest.approx(0.30, abs=0.04)
    assert late[..., 0] == pytest.approx(1.00, abs=0.04)
    # too few verified forecasts at the first issues: the prior
    np.testing.assert_array_equal(tr[0], prior[:1].repeat(2, axis=0))
    assert (tr[..., 2] <= tr[..., 1]).all() and (tr[..., 1] <= tr[..., 0]).all()


def test_learned_indices_use_only_verified_forecasts():
    f, fill, obs, issue, valid = _pairs(2)
    prior = np.tile([1.0, 0.725, 0.45], (issue.size, 1))
    cut = int(issue[70])
    obs2 = np.where(valid > cut, 5.0, obs)
    a = learned_transmissivities(f, fill, obs, issue, valid, prior, np.ones(obs.shape))
    b = learned_transmissivities(f, fill, obs2, issue, valid, prior, np.ones(obs.shape))
    early = issue <= cut
    np.testing.assert_array_equal(a[early], b[early])
    assert not np.array_equal(a[~early], b[~early])


def test_verified_outcomes_are_the_measurement_at_the_valid_issue():
    it = T0 + np.arange(10, dtype=np.int64) * 30 * 10**9
    k = np.arange(10, dtype=float)[:, None] * np.array([[1.0, 2.0]])
    obs, known = verified_outcomes(k, it, [0.0, 60.0, 600.0])
    assert obs[3, 1, 1] == 2.0 * 5 and known[3, 1] == it[5]
    assert np.isnan(obs[3, 2]).all() and known[3, 2] == np.iinfo(np.int64).max
    np.testing.assert_array_equal(obs[:, 0], k)


def test_archive_blend_leans_on_what_verifies():
    """Two targets, images that verify (the outcome) and images that do not (noise): the
    image weight is high in the first case and falls toward zero in the second, and the
    blend reads nothing after its issue."""
    rng = np.random.default_rng(3)
    p, hz = 200, np.array([0.0, 60.0, 300.0])
    it = T0 + np.arange(p, dtype=np.int64) * 30 * 10**9
    truth = np.clip(0.7 + np.cumsum(rng.normal(0, 0.05, (p + 20, 2)), axis=0), 0.2, 1.1)
    at_issue = truth[:p]
    steps = (hz / 30).astype(int)
    future = np.stack([truth[np.arange(p) + s] for s in steps], axis=1)  # (p, q, T)
    kp = np.broadcast_to(at_issue[:, None, :], future.shape).copy()
    km = np.full(future.shape, float(truth.mean()))
    gc = np.full((p, hz.size), 800.0)
    good, wg = blend_archive_kt(future, kp, km, at_issue, it, hz, gc)
    bad, wb = blend_archive_kt(rng.uniform(0.2, 1.1, future.shape), kp, km, at_issue, it, hz,
                               gc)
    assert wg[-50:, 2, 1].mean() > 0.8
    assert wb[-50:, 2, 1].mean() < 0.3
    assert good.shape == future.shape
    cut = int(it[120])
    at2 = np.where((it > cut)[:, None], 0.0, at_issue)
    b2, _ = blend_archive_kt(future, kp, km, at2, it, hz, gc)
    np.testing.assert_array_equal(good[it <= cut], b2[it <= cut])


def test_statistics_method_lies_between_persistence_and_the_two_hour_mean():
    """The archive forecast's statistics-only predictor (registry ``statistics``): persistence
    relaxed toward the two-hour mean by the measured autocorrelation (fill of section 6.2)."""
    from skycast.forecast.baselines import ClearSky
    from skycast.forecast.interface import ForecastInputs, get_method
    from skycast.forecast.targets import point_targets

    rng = np.random.default_rng(4)
    t = T0 + np.arange(0, 3 * 3600, 10, dtype=np.int64) * 10**9
    kt = np.clip(0.7 + np.cumsum(rng.normal(0, 0.02, (t.size, 2)), axis=0), 0.1, 1.2)
    it = t[-200::20]
    inp = ForecastInputs(it, t, kt, {})
    tg = point_targets(["a", "b"], np.array([[0.0, 0.0, 0.0], [200.0, 0.0, 0.0]]))
    cs = ClearSky(32.88, -117.23, 120.0)
    h = np.array([0.0, 300.0, 900.0])
    st = get_method("statistics")(inp, tg, h, clear_sky=cs).kt
    pe = get_method("persistence")(inp, tg, h, clear_sky=cs).kt
    mn = get_method("window_mean_kt")(inp, tg, h, clear_sky=cs).kt
    assert st.shape == (it.size, 3, 2)
    assert (st >= np.minimum(pe, mn) - 1e-12).all() and (st <= np.maximum(pe, mn) + 1e-12).all()
    # relaxation grows with the horizon: farther from persistence at 15 min than at 5
    d5, d15 = np.abs(st[:, 1] - pe[:, 1]), np.abs(st[:, 2] - pe[:, 2])
    assert (d15 >= d5 - 1e-12).all() and d15.mean() > d5.mean()


def test_blend_weights_of_chosen_rows_equal_the_full_fit():
    """Fitting only some rows (one per issue in the archive blend) gives those rows the very
    weights of the full fit, trained on every row, and leaves the others at the prior."""
    from skycast.forecast.folder import blend_weights

    rng = np.random.default_rng(3)
    p, q = 90, 3
    issue = T0 + np.arange(p, dtype=np.int64) * 30 * 10**9
    valid = issue[:, None] + (np.array([60.0, 300.0, 600.0]) * 1e9).astype(np.int64)[None]
    comps = rng.uniform(0.3, 1.0, (p, q, 3))
    obs = 0.4 * comps[..., 2] + 0.6 * comps[..., 0] + rng.normal(0, 0.02, (p, q))
    wt = rng.uniform(0.5, 1.0, (p, q))
    prior = np.zeros((p, q, 2))
    prior[..., 1] = 1.0
    full = blend_weights(comps, obs, issue, valid, wt, min_pairs=10, prior=prior)
    rows = np.arange(0, p, 4)
    part = blend_weights(comps, obs, issue, valid, wt, min_pairs=10, prior=prior, rows=rows)
    np.testing.assert_array_equal(part[rows], full[rows])
    rest = np.setdiff1d(np.arange(p), rows)
    np.testing.assert_array_equal(part[rest], prior[rest])
    assert not np.array_equal(full[rows], prior[rows])  # the late rows were fitted


def _blend_weights_row_by_row(comps, obs, issue, valid, wt, *, prior, rows=None, **kw):
    """Every training set selected row by row (the path of times out of order) at every
    horizon: the reference of the running sums."""
    from skycast.forecast.folder import _blend_weights

    return _blend_weights(comps, obs, issue, valid, wt, prior=prior, rows=rows, ridge=0.1,
                          running_sums=False, **kw)


def test_blend_weights_from_running_sums_equal_the_row_by_row_fit():
    """The training window's sums taken as differences of running sums (rows in time order:
    linear in the rows) give the weights of the row-by-row selection and solve, to 1e-9,
    with several rows per issue (targets), gaps in the measurements, unknown outcomes (int64
    max) and a subset of rows fitted; times out of order take the row-by-row path."""
    from skycast.forecast.folder import blend_weights

    rng = np.random.default_rng(11)
    n_issue, n_t, q = 400, 3, 4
    issue = np.repeat(T0 + np.arange(n_issue, dtype=np.int64) * 30 * 10**9, n_t)
    p = issue.size
    h = (np.array([0.0, 300.0, 600.0, 900.0]) * 1e9).astype(np.int64)
    valid = issue[:, None] + h[None]
    comps = rng.uniform(0.2, 1.1, (p, q, 3))
    comps[rng.random((p, q)) < 0.1, 2] = np.nan  # no image forecast: counts as k_sp
    obs = 0.5 * comps[..., 2] + 0.5 * comps[..., 1] + rng.normal(0, 0.05, (p, q))
    obs[np.isnan(comps[..., 2])] = comps[np.isnan(comps[..., 2]), 0]
    gap = rng.random((p, q)) < 0.15
    obs[gap] = np.nan
    valid[gap] = np.iinfo(np.int64).max  # an outcome never measured is never known
    wt = rng.uniform(1e4, 1e6, (p, q))
    prior = np.zeros((p, q, 2))
    prior[..., 1] = 1.0
    kw = dict(window_s=3600.0, min_pairs=20)
    for rows in (None, np.arange(0, p, n_t)):
        fast = blend_weights(comps, obs, issue, valid, wt, prior=prior, rows=rows, **kw)
        ref = _blend_weights_row_by_row(comps, obs, issue, valid, wt, prior=prior, rows=rows,
                                        **kw)
        np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9)
        fitted = np.arange(p) if rows is None else rows
        assert (np.abs(fast[fitted] - prior[fitted]) > 1e-3).any(axis=-1).mean() > 0.5
    # out of order (one outcome time stepping back): the row-by-row path, the same answer
    valid2 = valid.copy()
    first = np.flatnonzero(~gap[:, 1])[10]
    valid2[first, 1] = valid2[first, 1] + 7200 * 10**9
    fast = blend_weights(comps, obs, issue, valid2, wt, prior=prior, **kw)
    ref = _blend_weights_row_by_row(comps, obs, issue, valid2, wt, prior=prior, **kw)
    np.testing.assert_array_equal(fast[:, 1], ref[:, 1])  # that horizon row by row
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9)
