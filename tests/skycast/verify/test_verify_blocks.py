"""Block sums and block-bootstrap intervals (skycast.verify.blocks) against direct computation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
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
