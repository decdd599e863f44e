"""Block sums and block-bootstrap intervals (skycast.verify.blocks) against direct computation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from scipy import stats

from skycast.errors import BadInputError
from skycast.verify import blocks as vb
from skycast.verify.accumulate import records, verify_arrays

T0 = np.datetime64("2014-11-03T17:30:00", "ns")


def _samples(n_issues=600, horizons=(0, 300, 600), seed=1, cadence_s=30):
    """Paired samples: an AR(1) observed clear-sky index, persistence and two forecasts."""
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(n_issues) * np.timedelta64(cadence_s, "s")
    o_series = np.empty(n_issues + 40)
    o_series[0] = 0.7
    for i in range(1, o_series.size):
        o_series[i] = 0.7 + 0.9 * (o_series[i - 1] - 0.7) + rng.normal(0, 0.08)
    cols = {k: [] for k in ("t", "h", "o", "P", "A", "B")}
    for h in horizons:
        k = h // cadence_s
        o = o_series[k:k + n_issues]
        p = o_series[:n_issues]
        cols["t"].append(t)
        cols["h"].append(np.full(n_issues, h))
        cols["o"].append(o)
        cols["P"].append(p)
        cols["A"].append(o + rng.normal(0, 0.05 + h / 6000, n_issues))
        cols["B"].append(0.5 * o + 0.5 * p + rng.normal(0, 0.06, n_issues))
    out = {k: np.concatenate(v) for k, v in cols.items()}
    out["B"][::37] = np.nan  # missing samples of one forecast: left out of every forecast
    return out


def _state(s, sel=slice(None)):
    st = vb.init(["A", "B", "P"])
    return vb.accumulate(st, issue_time=s["t"][sel], horizon_s=s["h"][sel],
                         observed=s["o"][sel], forecasts={k: s[k][sel] for k in "ABP"})


def test_point_metrics_equal_the_verify_accumulators_and_scipy():
    s = _samples()
    pm = vb.point_metrics(_state(s), reference="P").set_index(["forecast", "horizon_s"])
    ok = np.isfinite(s["B"])
    for name in "AB":
        res = records(verify_arrays(horizon_s=s["h"][ok], forecast=s[name][ok],
                                    observed=s["o"][ok], reference=s["P"][ok],
                                    metrics=("errors", "pearson"), units="1"))
        for r in res:
            got = pm.loc[(name, r["horizon_s"])]
            assert got["n"] == r["n"]
            for k in ("mbe", "mae", "rmse", "nmae", "pearson", "skill"):
                assert got[k] == pytest.approx(r[k], rel=1e-9, abs=1e-12, nan_ok=True), k
    for h in (0, 300, 600):
        m = ok & (s["h"] == h)
        assert pm.loc[("A", h), "pearson"] == pytest.approx(
            stats.pearsonr(s["A"][m], s["o"][m])[0], rel=1e-10)


def _direct(s, reference, name, metric, n_resamples, seed, confidence=0.9, other=None):
    """The bootstrap done the slow way: concatenate the raw samples of the drawn blocks."""
    ok = np.isfinite(s["o"]) & np.isfinite(s["A"]) & np.isfinite(s["B"]) & np.isfinite(s["P"])
    blk = np.floor_divide(s["t"].astype(np.int64), 3600 * 10**9)
    ub = np.unique(blk[ok])
    w = vb.resample_counts(len(ub), n_resamples, seed)
    out = {}
    for h in np.unique(s["h"]):
        if metric == "skill" and h == 0:
            continue
        vals = []
        for r in range(n_resamples):
            idx = np.concatenate([np.flatnonzero(ok & (s["h"] == h) & (blk == b))
                                  for b, c in zip(ub, w[r], strict=True)
                                  for _ in range(int(c))])

            def m(nm, idx=idx):
                f, o = s[nm][idx], s["o"][idx]
                if metric == "pearson":
                    return stats.pearsonr(f, o)[0]
                return 1 - np.sqrt(np.mean((f - o) ** 2) / np.mean((s[reference][idx] - o) ** 2))

            vals.append(m(name) - (m(other) if other else 0.0))
        out[int(h)] = np.quantile(vals, [(1 - confidence) / 2, (1 + confidence) / 2])
    return out


@pytest.mark.parametrize("metric", ["skill", "pearson"])
def test_intervals_equal_a_direct_bootstrap_of_the_raw_samples(metric):
    s = _samples(n_issues=480)  # 4 hours from 17:30: 5 blocks (the first and last are half blocks)
    bt = vb.bootstrap(_state(s), reference="P", pairs=[("A", "B")], n_resamples=60, seed=5)
    bt = bt.set_index(["metric", "forecast", "horizon_s"])
    for name, other in (("A", None), ("B", None), ("A", "B")):
        label = name if other is None else f"{name} - {other}"
        direct = _direct(s, "P", name, metric, 60, 5, other=other)
        for h, (lo, hi) in direct.items():
            row = bt.loc[(metric, label, h)]
            if metric == "skill" and h == 0:  # persistence is exact at 0: skill undefined
                assert np.isnan(row["estimate"]) and np.isnan(row["lo"])
                continue
            assert row["lo"] == pytest.approx(lo, abs=1e-9)
            assert row["hi"] == pytest.approx(hi, abs=1e-9)
            assert row["n_blocks"] == 5


def test_merge_of_chunks_equals_one_pass():
    s = _samples()
    one = _state(s)
    n = s["t"].size
    rng = np.random.default_rng(3)
    cuts = np.sort(rng.choice(np.arange(1, n), 6, replace=False))  # cuts inside hours
    parts = [_state(s, slice(a, b)) for a, b in zip([0, *cuts], [*cuts, n], strict=True)]
    merged = parts[3]
    for p in parts[:3][::-1] + parts[4:]:  # any order
        merged = vb.merge(merged, p)
    assert set(merged.sums) == set(one.sums)
    for k, v in one.sums.items():
        np.testing.assert_allclose(merged.sums[k], v, rtol=1e-12, atol=1e-12)
    a = vb.bootstrap(one, reference="P", pairs=[("A", "B")], n_resamples=200)
    b = vb.bootstrap(merged, reference="P", pairs=[("A", "B")], n_resamples=200)
    pd.testing.assert_frame_equal(a, b, rtol=1e-10, atol=1e-12)


def test_identical_blocks_give_a_zero_width_interval_and_self_difference_is_zero():
    s = _samples(n_issues=120)  # one hour: 17:30-18:00 and 18:00-18:30
    s = {k: v[s["t"] < T0 + np.timedelta64(1800, "s")] for k, v in s.items()}
    copies = []
    for d in range(5):  # the same half hour on five days: five identical blocks
        copies.append({**s, "t": s["t"] + np.timedelta64(d, "D")})
    s5 = {k: np.concatenate([c[k] for c in copies]) for k in s}
    st = vb.init(["A", "B", "P"])
    vb.accumulate(st, issue_time=s5["t"], horizon_s=s5["h"], observed=s5["o"],
                  forecasts={k: s5[k] for k in "ABP"})
    bt = vb.bootstrap(st, reference="P", pairs=[("A", "A")], n_resamples=100)
    assert (bt["n_blocks"] == 5).all()
    np.testing.assert_allclose(bt["lo"], bt["estimate"], atol=1e-12)
    np.testing.assert_allclose(bt["hi"], bt["estimate"], atol=1e-12)
    self_diff = bt[(bt["forecast"] == "A - A") & ~((bt["metric"] == "skill") & (bt["horizon_s"] == 0))]
    np.testing.assert_allclose(self_diff[["estimate", "lo", "hi"]].to_numpy(), 0.0, atol=1e-15)


def test_interval_covers_the_true_correlation_about_as_often_as_stated():
    """Independent blocks of bivariate normal samples with correlation 0.6: the 90 % interval
    covers 0.6 in 80-97 % of 150 replications (binomial 1-sigma at 90 %: 2.4 %)."""
    rng = np.random.default_rng(11)
    hit = 0
    for _ in range(150):
        n_blocks, per = 24, 30
        z = rng.multivariate_normal([0, 0], [[1, 0.6], [0.6, 1]], size=n_blocks * per)
        t = T0 + np.repeat(np.arange(n_blocks), per) * np.timedelta64(3600, "s")
        st = vb.init(["F", "R"])
        vb.accumulate(st, issue_time=t, horizon_s=np.zeros(t.size), observed=z[:, 1],
                      forecasts={"F": z[:, 0], "R": z[:, 0] + rng.normal(0, 1, t.size)})
        row = vb.bootstrap(st, reference="R", forecasts=["F"], n_resamples=300)
        row = row[row["metric"] == "pearson"].iloc[0]
        hit += row["lo"] <= 0.6 <= row["hi"]
    assert 0.80 <= hit / 150 <= 0.97


def test_select_blocks_gives_one_day():
    s = _samples(n_issues=480)
    two = {k: np.concatenate([v, v]) for k, v in s.items()}
    two["t"][s["t"].size:] += np.timedelta64(1, "D")
    st = vb.init(["A", "B", "P"])
    vb.accumulate(st, issue_time=two["t"], horizon_s=two["h"], observed=two["o"],
                  forecasts={k: two[k] for k in "ABP"})
    day = vb.select_blocks(st, lambda t: str(t.date()) == "2014-11-04")
    pd.testing.assert_frame_equal(vb.point_metrics(day, reference="P"),
                                  vb.point_metrics(_state(s), reference="P"))


def test_bad_input_names_the_field():
    st = vb.init(["A", "P"])
    with pytest.raises(BadInputError, match="forecasts"):
        vb.accumulate(st, issue_time=[T0], horizon_s=[0], observed=[1.0], forecasts={"A": [1]})
    with pytest.raises(BadInputError, match="reference"):
        vb.bootstrap(st, reference="X")
    with pytest.raises(BadInputError, match="merge"):
        vb.merge(st, vb.init(["A", "P"], block_s=1800))


# -- skycast.verify.compare: the comparison over forecast and observation tables ---------------

def _tables(n_issues=240, horizons_s=(0, 300, 600), seed=4):
    """Two instruments' forecast cubes (issue_time, horizon, target) and an observation table."""
    rng = np.random.default_rng(seed)
    t_obs = T0 + np.arange(n_issues + 40) * np.timedelta64(30, "s")
    kt = np.clip(0.7 + 0.3 * np.sin(np.arange(t_obs.size) / 15.0)
                 + rng.normal(0, 0.05, t_obs.size), 0.05, 1.2)
    obs = xr.DataArray(kt[:, None], dims=("time", "target"),
                       coords={"time": t_obs, "target": ["plant"]})
    issue = t_obs[:n_issues]
    hz = np.asarray(horizons_s) * np.timedelta64(1, "s")
    k = np.asarray(horizons_s) // 30
    truth = np.stack([kt[k_ + np.arange(n_issues)] for k_ in k], axis=1)  # (issue, horizon)
    pers = np.repeat(kt[:n_issues, None], len(k), axis=1)
    fcs = {}
    for name, noise in (("USI", 0.04), ("TSI", 0.08)):
        f = truth + rng.normal(0, noise, truth.shape)
        fcs[name] = xr.Dataset({"kt": (("issue_time", "horizon", "target"), f[..., None]),
                                "kt_persistence": (("issue_time", "horizon", "target"),
                                                   pers[..., None])},
                               coords={"issue_time": issue, "horizon": hz,
                                       "target": ["plant"]})
    return fcs, obs, truth, pers


def test_compare_instruments_pairs_samples_and_matches_the_block_sums():
    from skycast.verify.compare import compare_instruments

    fcs, obs, truth, pers = _tables()
    fcs["TSI"]["kt"][5, 1, 0] = np.nan  # one missing TSI sample: left out for the USI too
    fcs["TSI"] = fcs["TSI"].isel(issue_time=slice(2, None))  # two issues only the USI has
    cmp, counts = compare_instruments(fcs, obs, observed_average_s=None, n_resamples=200,
                                      table_horizons_s=(300, 600))
    assert counts["n_issue_times"] == 238
    assert counts["n_issue_times_dropped"] == {"USI": 2, "TSI": 0}
    assert counts["reference_max_abs_difference"] == 0.0
    cur = cmp.curves.set_index(["forecast", "horizon_s"])
    # exact time matching: the observed value at issue + h is the truth used above
    keep = np.ones((240, 3), bool)
    keep[:2] = False
    keep[5, 1] = False
    for name in ("USI", "TSI"):
        for j, h in enumerate((0, 300, 600)):
            sel = keep[:, j]
            ff = (fcs["USI"]["kt"].values[sel, j, 0] if name == "USI" else
                  np.concatenate([[np.nan, np.nan], fcs["TSI"]["kt"].values[:, j, 0]])[sel])
            o, p = truth[sel, j], pers[sel, j]
            assert cur.loc[(name, h), "n"] == sel.sum()
            assert cur.loc[(name, h), "rmse"] == pytest.approx(np.sqrt(np.mean((ff - o) ** 2)),
                                                               rel=1e-10)
            if h:
                assert cur.loc[(name, h), "skill"] == pytest.approx(
                    1 - np.sqrt(np.mean((ff - o) ** 2) / np.mean((p - o) ** 2)), rel=1e-10)
    iv = cmp.intervals.set_index(["metric", "forecast", "horizon_s"])
    d = iv.loc[("skill", "USI - TSI", 300)]
    assert d["lo"] <= d["estimate"] <= d["hi"]
    assert d["estimate"] == pytest.approx(cur.loc[("USI", 300), "skill"]
                                          - cur.loc[("TSI", 300), "skill"], abs=1e-12)
    assert list(cmp.table_6_3["day"]) == ["2014-11-03", "all days"]
    assert cmp.table_6_3.loc[1, "USI SI 5 min"] == pytest.approx(cur.loc[("USI", 300), "nmae"])


def test_compare_day_by_day_equals_one_shot():
    from skycast.verify.compare import (
        compare_accumulate,
        compare_compute,
        compare_init,
        compare_instruments,
    )

    fcs, obs, _, _ = _tables(n_issues=300)
    one, _ = compare_instruments(fcs, obs, n_resamples=100)
    parts = []
    for a, b in ((0, 70), (70, 190), (190, 300)):  # cut inside hours
        st = compare_init(["USI", "TSI"])
        compare_accumulate(st, {k: v.isel(issue_time=slice(a, b)) for k, v in fcs.items()},
                           obs)
        parts.append(st)
    from skycast.verify.compare import compare_merge

    st = compare_merge(compare_merge(parts[2], parts[0]), parts[1])
    two = compare_compute(st, n_resamples=100)
    pd.testing.assert_frame_equal(one.intervals, two.intervals, rtol=1e-10, atol=1e-12)
    pd.testing.assert_frame_equal(one.table_6_3, two.table_6_3, rtol=1e-10, atol=1e-12)


def test_compare_refuses_different_horizons():
    from skycast.verify.compare import compare_instruments

    fcs, obs, _, _ = _tables()
    fcs["TSI"] = fcs["TSI"].isel(horizon=[0, 1])
    with pytest.raises(BadInputError, match="forecast TSI"):
        compare_instruments(fcs, obs)
