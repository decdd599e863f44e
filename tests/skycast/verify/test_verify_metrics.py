"""Verification metrics against independent definitions and against merging.

References checked:

- the Solar Forecast Arbiter's published deterministic metrics (solarforecastarbiter.org
  /metrics: MBE, MAE, RMSE, forecast skill ``1 - RMSE_f / RMSE_ref``, Pearson ``r``), written
  out below from those formulas (its package pins an old pvlib and is not installed);
- numpy and ``scipy.stats`` (``pearsonr``, ``spearmanr``, ``rankdata`` fractional ranks,
  ``numpy.percentile``);
- the seed: eq. 7.2 (PCC), 7.3 (SCC of fractional ranks), 7.4 (Euclidean distance to a line,
  the 1:1 line and the P5-P95 line of section 7.3.7), section 6.5.2.1 (normalisation by the mean
  measured value over zenith < 80 deg), table 6.2 (binary nowcast contingency).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats as st
from hypothesis import given, settings
from hypothesis import strategies as hs

from skycast.errors import BadInputError
from skycast.registry import UnknownMethodError
from skycast.verify import accumulate as acc
from skycast.verify.accumulate import records, verify_arrays
from skycast.verify.interface import METHODS
from skycast.verify.moments import Moments, ValueTable

ALL_METRICS = ("errors", "pearson", "spearman", "dispersion", "dispersion_p5p95")


# -- Solar Forecast Arbiter definitions, written from its documentation -----------------------


def sfa_mbe(obs, fx):
    return np.sum(fx - obs) / obs.size


def sfa_mae(obs, fx):
    return np.sum(np.abs(fx - obs)) / obs.size


def sfa_rmse(obs, fx):
    return math.sqrt(np.sum((fx - obs) ** 2) / obs.size)


def sfa_skill(obs, fx, ref):
    return 1.0 - sfa_rmse(obs, fx) / sfa_rmse(obs, ref)


def sfa_pearson(obs, fx):
    a = np.sum((fx - fx.mean()) * (obs - obs.mean()))
    b = math.sqrt(np.sum((fx - fx.mean()) ** 2))
    c = math.sqrt(np.sum((obs - obs.mean()) ** 2))
    return a / (b * c)


def _sample(n=4000, seed=0, horizons=(30, 300, 900)):
    rng = np.random.default_rng(seed)
    h = rng.choice(horizons, n)
    o = np.round(rng.uniform(0, 1000, n), 1)  # 0.1 W m-2 logger steps: ties
    f = np.round(o + rng.normal(0, 40, n) + 0.05 * h, 1)
    r = np.round(o + rng.normal(0, 60, n), 1)
    return h, f, o, r


def test_registry_holds_every_group():
    assert set(METHODS.names()) == {"errors", "pearson", "spearman", "dispersion",
                                    "dispersion_p5p95", "contingency"}
    with pytest.raises(UnknownMethodError, match="valid names: errors"):
        acc.init(("errors", "crps"))


def test_against_sfa_numpy_scipy():
    h, f, o, r = _sample()
    res = verify_arrays(horizon_s=h, forecast=f, observed=o, reference=r,
                        metrics=ALL_METRICS, n_chunks=5)
    for rec in records(res):
        m = h == rec["horizon_s"]
        fo, oo, ro = f[m], o[m], r[m]
        assert rec["n"] == m.sum()
        assert rec["mbe"] == pytest.approx(sfa_mbe(oo, fo), rel=1e-9, abs=1e-9)
        assert rec["mae"] == pytest.approx(sfa_mae(oo, fo), rel=1e-12)
        assert rec["rmse"] == pytest.approx(sfa_rmse(oo, fo), rel=1e-12)
        assert rec["skill"] == pytest.approx(sfa_skill(oo, fo, ro), rel=1e-12)
        assert rec["pearson"] == pytest.approx(sfa_pearson(oo, fo), rel=1e-12)
        assert rec["pearson"] == pytest.approx(st.pearsonr(fo, oo).statistic, rel=1e-12)
        assert rec["reference_pearson"] == pytest.approx(st.pearsonr(ro, oo).statistic,
                                                         rel=1e-12)
        assert rec["spearman"] == pytest.approx(st.spearmanr(fo, oo).statistic, rel=1e-12)
        assert rec["reference_spearman"] == pytest.approx(st.spearmanr(ro, oo).statistic,
                                                          rel=1e-12)
        # normalised by the mean measured value (section 6.5.2.1), as fractions
        for k, fn in (("mbe", sfa_mbe), ("mae", sfa_mae), ("rmse", sfa_rmse)):
            assert rec["n" + k] == pytest.approx(fn(oo, fo) / oo.mean(), rel=1e-9, abs=1e-12)
            assert rec["reference_n" + k] == pytest.approx(fn(oo, ro) / oo.mean(), rel=1e-9,
                                                           abs=1e-12)
        # eq. 7.4 about the 1:1 line (a, b, c) = (1, -1, 0)
        d = np.abs(fo - oo) / math.sqrt(2)
        assert rec["mad_1to1"] == pytest.approx(d.mean(), rel=1e-12)
        assert rec["rmsd_1to1"] == pytest.approx(np.sqrt(np.mean(d ** 2)), rel=1e-12)
        # eq. 7.4 about the line through (0, P5) and (1, P95) of the observations
        p5, p95 = np.percentile(oo, [5, 95])
        a, b, c = p95 - p5, -1.0, p5
        dl = np.abs(a * fo + b * oo + c) / math.hypot(a, b)
        assert (rec["p5"], rec["p95"]) == (pytest.approx(p5, rel=1e-12),
                                           pytest.approx(p95, rel=1e-12))
        assert rec["mad_p5p95"] == pytest.approx(dl.mean(), rel=1e-12)
        assert rec["rmsd_p5p95"] == pytest.approx(np.sqrt(np.mean(dl ** 2)), rel=1e-10)


def test_value_table_ranks_and_percentiles():
    rng = np.random.default_rng(3)
    x = rng.integers(0, 40, 500).astype("float64") / 4
    parts = np.array_split(x, 7)
    tab = ValueTable.empty()
    for p in parts:
        tab = tab.merge(ValueTable.of(p))
    np.testing.assert_array_equal(tab.rank_of(x), st.rankdata(x, method="average"))
    for q in (0, 5, 37.5, 50, 95, 100):
        assert tab.percentile(q) == pytest.approx(np.percentile(x, q), rel=1e-14)
    r = st.rankdata(x) - (x.size + 1) / 2
    assert tab.centred_rank_ss() == pytest.approx(np.sum(r ** 2), rel=1e-14)


# -- merging equals one pass -------------------------------------------------------------------

MOMENT_KEYS = ("mbe", "mae", "rmse", "nmbe", "nmae", "nrmse", "reference_mbe", "reference_mae",
               "reference_rmse", "skill", "pearson", "reference_pearson", "mad_1to1",
               "rmsd_1to1", "rmsd_p5p95")
EXACT_KEYS = ("spearman", "reference_spearman", "p5", "p95", "mad_p5p95")


def _states(cols, cuts, metrics=ALL_METRICS):
    """Accumulate the pieces between ``cuts`` separately (both passes), merge in a random
    tree, and return the finished Dataset."""
    n = cols["forecast"].size
    bounds = [0, *sorted(cuts), n]
    pieces = [{k: v[a:b] for k, v in cols.items()} for a, b in zip(bounds[:-1], bounds[1:],
                                                                     strict=True)]
    states = []
    for p in pieces:
        s = acc.init(metrics)
        acc.accumulate(s, **p)
        states.append(s)
    while len(states) > 1:  # merge neighbours: a tree, not a left fold
        states = [acc.merge(states[i], states[i + 1]) if i + 1 < len(states) else states[i]
                  for i in range(0, len(states), 2)]
    sp = acc.second_pass(states[0])
    sums = [acc.accumulate_second(sp.empty(), **p).sums for p in pieces]
    total = sums[0]
    for s in sums[1:]:
        total = acc.merge_second_sums(total, s)
    return acc.finish(states[0], acc.SecondPass(sp.spec, sp.lookup, sp.lines, total))


@settings(max_examples=60, deadline=None)
@given(seed=hs.integers(0, 2**32 - 1), n=hs.integers(3, 400),
       cuts=hs.lists(hs.floats(0, 1), max_size=8), scale=hs.sampled_from([1.0, 0.01, 1000.0]),
       step=hs.sampled_from([0.0, 0.1, 1.0]), dtype=hs.sampled_from(["float64", "float32"]))
def test_random_splits_merge_to_one_pass(seed, n, cuts, scale, step, dtype):
    rng = np.random.default_rng(seed)
    o = rng.gamma(2.0, 200.0, n) * scale
    f = o + rng.normal(0, 50 * scale, n)
    r = o + rng.normal(0, 80 * scale, n)
    if step:  # quantised values: many ties for the ranks and percentiles
        o, f, r = (np.round(v / (step * scale)) * step * scale for v in (o, f, r))
    o, f, r = (v.astype(dtype) for v in (o, f, r))
    cols = {"horizon_s": rng.choice([0, 30, 60], n), "forecast": f, "observed": o,
            "reference": r}
    one = _states(cols, [])
    split = _states(cols, [int(c * n) for c in cuts])
    np.testing.assert_array_equal(one["n"].values, split["n"].values)
    for k in MOMENT_KEYS:
        a, b = one[k].values, split[k].values
        assert np.array_equal(np.isnan(a), np.isnan(b)), k
        ok = ~np.isnan(a)
        # 1e-9 relative; an absolute floor where a metric is zero up to rounding (a bias of 0)
        floor = 1e-9 * (scale * 1000 if k in ("mbe", "mae", "rmse", "reference_mbe",
                                                "reference_mae", "reference_rmse",
                                                "mad_1to1", "rmsd_1to1", "rmsd_p5p95")
                        else 1e-3)
        np.testing.assert_allclose(b[ok], a[ok], rtol=1e-9, atol=floor, err_msg=k)
    for k in EXACT_KEYS:
        a, b = one[k].values, split[k].values
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * scale * 1000, err_msg=k)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("kind", ["decimal", "continuous"])
def test_value_tables_and_ranks_every_kernel(dtype, kind):
    """Decimal codes (values k / 10**d, checked exactly) and sorting (packed float32 keys,
    float64 argsort) give the same tables and ranks as numpy and scipy."""
    from skycast.verify._sorting import CodeTable, decimal_codes, ranks_in, value_counts

    rng = np.random.default_rng(11)
    x = rng.normal(300, 200, 5000)
    if kind == "decimal":
        x = np.round(x, 1)
        x[:3] = [0.0, -0.0, -0.0]  # one zero
    x = x.astype(dtype)
    assert (decimal_codes(x) is not None) == (kind == "decimal")
    v, c = value_counts(x)
    uv, uc = np.unique(x, return_counts=True)
    np.testing.assert_array_equal(v, uv)
    np.testing.assert_array_equal(c, uc)
    assert v.dtype == x.dtype
    tab = ValueTable(v, c)
    centred = tab.ranks() - (tab.n + 1) / 2
    want = st.rankdata(x) - (x.size + 1) / 2
    for lk in (CodeTable(v, centred), (v, centred)):
        (got,) = ranks_in(x[::-1], [lk], "test")
        np.testing.assert_allclose(got, want[::-1], rtol=0, atol=1e-9)
    with pytest.raises(BadInputError, match="did not see"):
        ranks_in(np.asarray([v[0] + 0.05 * abs(v[0]) + 0.05], dtype=x.dtype),
                 [CodeTable(v, centred)], "test")


def test_decimal_codes_refuse_values_off_the_grid():
    from skycast.verify._sorting import decimal_codes

    assert decimal_codes(np.array([0.1, 0.2, 0.30000000000000004])) is None
    k, kmin, kmax, d = decimal_codes(np.array([512.3, 0.1, 1000.0]))
    assert d == 1 and (kmin, kmax) == (1, 10000)
    assert decimal_codes(np.array([1e9, 0.5])) is None  # code range too wide: sorting path


def test_moments_merge_matches_numpy():
    rng = np.random.default_rng(5)
    x = rng.normal(1e3, 1.0, size=(1000, 3))  # large mean, small spread: cancellation-prone
    m = Moments.empty(3)
    for part in np.array_split(x, 13):
        m = m.merge(Moments.of(part))
    np.testing.assert_allclose(m.m2 / m.n, np.cov(x.T, bias=True), rtol=1e-10)
    np.testing.assert_allclose(m.mean, x.mean(axis=0), rtol=1e-14)


# -- daylight filter, sky conditions, missing data ---------------------------------------------


def test_zenith_filter_and_normalisation():
    h, f, o, r = _sample(n=3000, seed=2)
    zen = np.random.default_rng(1).uniform(20, 95, h.size)
    res = verify_arrays(horizon_s=h, forecast=f, observed=o, reference=r, zenith_deg=zen,
                        metrics=("errors",))
    for rec in records(res):
        m = h == rec["horizon_s"]
        day = m & (zen < 80)
        assert rec["n"] == day.sum() and rec["n_zenith_excluded"] == (m & (zen >= 80)).sum()
        assert rec["nrmse"] == pytest.approx(sfa_rmse(o[day], f[day]) / o[day].mean(),
                                             rel=1e-12)


def test_sky_conditions_split_and_all():
    h, f, o, r = _sample(n=3000, seed=4)
    cf = np.random.default_rng(9).uniform(0, 1, h.size)
    cf[::50] = np.nan
    res = verify_arrays(horizon_s=h, forecast=f, observed=o, reference=r, cloud_fraction=cf,
                        by_sky_condition=True, metrics=("errors", "spearman"))
    whole = verify_arrays(horizon_s=h, forecast=f, observed=o, reference=r,
                          metrics=("errors", "spearman"))
    for k in ("n", "rmse", "spearman", "skill"):
        np.testing.assert_allclose(res[k].sel(sky_condition="all").values,
                                   whole[k].sel(sky_condition="all").values, rtol=1e-12)
    masks = {"clear": cf < 0.2, "partly_cloudy": (cf >= 0.2) & (cf <= 0.8),
             "overcast": cf > 0.8, "unclassified": np.isnan(cf)}
    for cond, mk in masks.items():
        sub = verify_arrays(horizon_s=h[mk], forecast=f[mk], observed=o[mk], reference=r[mk],
                            metrics=("errors", "spearman"))
        for k in ("n", "rmse", "spearman"):
            np.testing.assert_allclose(res[k].sel(sky_condition=cond).values,
                                       sub[k].sel(sky_condition="all").values, rtol=1e-12)
    with pytest.raises(BadInputError, match="needs cloud_fraction or sky_condition"):
        verify_arrays(horizon_s=h, forecast=f, observed=o, by_sky_condition=True)


def test_missing_values_counted_never_zero():
    h, f, o, r = _sample(n=600, seed=6)
    f = f.copy()
    f[h == 300] = np.nan  # one horizon without any forecast
    r[:7] = np.nan
    res = verify_arrays(horizon_s=h, forecast=f, observed=o, reference=r,
                        metrics=ALL_METRICS)
    by_h = {rec["horizon_s"]: rec for rec in records(res)}
    assert by_h[300]["n"] == 0 and by_h[300]["n_missing"] == (h == 300).sum()
    for k in ("mbe", "rmse", "nrmse", "pearson", "spearman", "skill", "mad_p5p95"):
        assert math.isnan(by_h[300][k]), k
    lost = (~np.isfinite(f) | ~np.isfinite(r))
    for hh in (30, 900):
        assert by_h[hh]["n_missing"] == (lost & (h == hh)).sum()
        assert by_h[hh]["n"] == (~lost & (h == hh)).sum()


def test_undefined_values_are_nan():
    o = np.full(10, 500.0)
    res = verify_arrays(horizon_s=np.zeros(10), forecast=o + 1, observed=o, reference=o,
                        metrics=("errors", "pearson", "spearman"))
    rec = records(res)[0]
    assert rec["rmse"] == pytest.approx(1.0) and rec["reference_rmse"] == 0.0
    assert math.isnan(rec["skill"]) and math.isnan(rec["pearson"])
    assert math.isnan(rec["spearman"])
    night = verify_arrays(horizon_s=np.zeros(4), forecast=np.ones(4), observed=np.zeros(4),
                          metrics=("errors",))
    assert math.isnan(records(night)[0]["nrmse"])  # mean observation 0: no normalisation


def test_bad_input_errors():
    h, f, o, r = _sample(n=50)
    with pytest.raises(BadInputError, match="whole number of seconds"):
        verify_arrays(horizon_s=h + 0.5, forecast=f, observed=o)
    with pytest.raises(BadInputError, match="do not broadcast"):
        verify_arrays(horizon_s=h, forecast=f[:-1], observed=o)
    st0 = acc.init(("errors",))
    with pytest.raises(BadInputError, match="pass the reference"):
        acc.accumulate(st0, horizon_s=h, forecast=f, observed=o)
    st1 = acc.init(("spearman",), reference=False)
    acc.accumulate(st1, horizon_s=h, forecast=f, observed=o)
    with pytest.raises(ValueError, match="need the second pass"):
        acc.finish(st1)
    sp = acc.second_pass(st1)
    with pytest.raises(BadInputError, match="did not see"):
        acc.accumulate_second(sp, horizon_s=h, forecast=f + 0.01, observed=o)
    with pytest.raises(ValueError, match="different specs"):
        acc.merge(st0, st1)
    with pytest.raises(BadInputError, match="contingency"):
        verify_arrays(horizon_s=h, forecast=f, observed=o, metrics=("contingency",))


# -- table 6.2 -----------------------------------------------------------------------------------

# (CLR/CLR %, CLR_m, CLD/CLD %, CLD_m, % correct) per day of table 6.2
TABLE_6_2 = {"2009-09-14": (47.1, 594, 71.7, 368, 56.6), "2009-10-04": (76.2, 441, 89.7, 419, 82.8),
             "2010-03-04": (63.1, 157, 66.7, 144, 64.8), "2010-03-10": (52.7, 110, 93.0, 201, 78.8)}
TABLE_6_2_TOTAL = (59.4, 1302, 81.5, 1132, 69.7)


def _table_day(clr_clr_pct, clr_m, cld_cld_pct, cld_m, rng):
    """Samples with the day's counts (measured kt, forecast kt, cloud fraction in range),
    plus samples outside 0.2 <= cf <= 0.8 that the table leaves out."""
    cc = round(clr_clr_pct / 100 * clr_m)
    dd = round(cld_cld_pct / 100 * cld_m)
    obs = np.r_[np.full(clr_m, 0.95), np.full(cld_m, 0.4)]
    fc = np.r_[np.full(cc, 1.0), np.full(clr_m - cc, 0.5), np.full(dd, 0.3),
               np.full(cld_m - dd, 0.9)]
    cf = rng.uniform(0.2, 0.8, obs.size)
    extra = 200  # nearly clear / overcast images: excluded by the cloud-fraction rule
    obs = np.r_[obs, np.full(extra, 0.4)]
    fc = np.r_[fc, np.full(extra, 1.0)]
    cf = np.r_[cf, rng.choice([0.05, 0.95], extra)]
    return fc, obs, cf


def test_table_6_2_contingency_and_total_by_merge():
    rng = np.random.default_rng(62)
    states = []
    for (clr_clr, clr_m, cld_cld, cld_m, correct) in TABLE_6_2.values():
        fc, obs, cf = _table_day(clr_clr, clr_m, cld_cld, cld_m, rng)
        s = acc.init(("contingency",), reference=False)
        acc.accumulate(s, horizon_s=0, forecast=fc, observed=obs, forecast_kt=fc,
                       observed_kt=obs, cloud_fraction=cf)
        rec = records(acc.finish(s))[0]
        assert (rec["clr_m"], rec["cld_m"]) == (clr_m, cld_m)
        assert 100 * rec["clr_clr"] == pytest.approx(clr_clr, abs=0.05)
        assert 100 * rec["clr_cld"] == pytest.approx(100 - clr_clr, abs=0.05)
        assert 100 * rec["cld_cld"] == pytest.approx(cld_cld, abs=0.05)
        # the seed's per-day % correct is rounded from unpublished counts: 0.1 point
        assert 100 * rec["fraction_correct"] == pytest.approx(correct, abs=0.1)
        states.append(s)
    tot = states[0]
    for s in states[1:]:
        tot = acc.merge(tot, s)
    rec = records(acc.finish(tot))[0]
    clr_clr, clr_m, cld_cld, cld_m, correct = TABLE_6_2_TOTAL
    assert (rec["clr_m"], rec["cld_m"]) == (clr_m, cld_m)
    assert 100 * rec["clr_clr"] == pytest.approx(clr_clr, abs=0.05)
    assert 100 * rec["cld_cld"] == pytest.approx(cld_cld, abs=0.05)
    assert 100 * rec["fraction_correct"] == pytest.approx(correct, abs=0.05)
