"""``skycast evaluate-table``: the JSON contract against numpy / scipy and on bad input.

The real table is persistence (seed section 6.5.2.1) against the two-hour mean kt on the ARM SGP
SIRS C1 day 2004-01-01 (ARM-DOE/arm-test-data, MIT), 1-min GHI.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
import scipy.stats as st
from typer.testing import CliRunner

from skycast.flows.cli import app

KEYS = {"horizon_s", "n", "mbe", "mae", "rmse", "nmbe", "nmae", "nrmse", "pearson", "spearman",
        "skill", "reference_mbe", "reference_mae", "reference_rmse", "reference_nmbe",
        "reference_nmae", "reference_nrmse"}


def _run(*args):
    return CliRunner().invoke(app, ["evaluate-table", *map(str, args)])


def _write(path, rows, header="time_utc,horizon_s,forecast,observed,reference"):
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def sgp_persistence_table(data_dir, path, horizons_s=(60, 300, 600, 900), *,
                          shuffle: bool = True, missing_every: int | None = 97) -> int:
    """Write the evaluate-table CSV of persistence against the two-hour mean kt on ARM SGP C1
    2004-01-01 (issues every minute 14:30-22:00 UTC); rows shuffled, every ``missing_every``-th
    forecast blank. Returns the row count (docs/verify_real_days.py writes VERIFY.md's example
    with horizons 300, 900 and no blanks)."""
    from skycast.forecast.baselines import ClearSky, persistence, window_mean_kt
    from skycast.storage.sensors import read_sensor_file

    ds = read_sensor_file(data_dir / "irradiance" / "arm" /
                          "sgpsirsC1.b1.20040101.000000.cdf").isel(station=0)
    t, g = ds["time"].values, ds["ghi"].values
    cs = ClearSky(36.605, -97.485, 318.0)
    issue = t[(t >= np.datetime64("2004-01-01T14:30")) & (t <= np.datetime64("2004-01-01T22:00"))]
    h = np.asarray(horizons_s)
    fc = persistence(t, g, issue, h, clear_sky=cs)["ghi"].values
    rf = window_mean_kt(t, g, issue, h, clear_sky=cs)["ghi"].values
    obs = pd.Series(g, index=pd.DatetimeIndex(t))
    rows = []
    for j, hh in enumerate(h):
        valid = issue + np.timedelta64(int(hh), "s")
        o = obs.reindex(pd.DatetimeIndex(valid)).to_numpy()
        for i, tv in enumerate(valid):
            rows.append((pd.Timestamp(tv).isoformat() + "Z", hh, fc[i, j], o[i], rf[i, j]))
    df = pd.DataFrame(rows, columns=["time_utc", "horizon_s", "forecast", "observed",
                                     "reference"])
    if shuffle:
        df = df.sample(frac=1.0, random_state=1)
    if missing_every:
        df.iloc[::missing_every, 2] = np.nan  # some missing forecasts
    df.to_csv(path, index=False, float_format="%.6f")
    return len(df)


@pytest.fixture(scope="module")
def real_table(shared_data, tmp_path_factory):
    path = tmp_path_factory.mktemp("eval") / "table.csv"
    sgp_persistence_table(shared_data, path)
    return path


@pytest.mark.data
def test_contract_against_numpy_and_scipy(real_table):
    res = _run(real_table, "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    df = pd.read_csv(real_table)
    assert out["n_rows"] == len(df)
    assert out["n_dropped"] == df.isna().any(axis=1).sum() > 0
    assert [h["horizon_s"] for h in out["horizons"]] == [60, 300, 600, 900]
    for rec in out["horizons"]:
        assert KEYS <= rec.keys()
        d = df[(df.horizon_s == rec["horizon_s"])].dropna()
        f, o, r = (d[c].to_numpy() for c in ("forecast", "observed", "reference"))
        assert rec["n"] == len(d)
        assert rec["mbe"] == pytest.approx(np.mean(f - o), rel=1e-9, abs=1e-9)
        assert rec["mae"] == pytest.approx(np.mean(np.abs(f - o)), rel=1e-9)
        rmse = math.sqrt(np.mean((f - o) ** 2))
        assert rec["rmse"] == pytest.approx(rmse, rel=1e-9)
        assert rec["nrmse"] == pytest.approx(rmse / o.mean(), rel=1e-9)  # a fraction
        assert rec["nmae"] == pytest.approx(np.mean(np.abs(f - o)) / o.mean(), rel=1e-9)
        assert rec["nmbe"] == pytest.approx(np.mean(f - o) / o.mean(), rel=1e-9, abs=1e-12)
        assert rec["pearson"] == pytest.approx(st.pearsonr(f, o).statistic, rel=1e-9)
        assert rec["spearman"] == pytest.approx(st.spearmanr(f, o).statistic, rel=1e-9)
        rref = math.sqrt(np.mean((r - o) ** 2))
        assert rec["reference_rmse"] == pytest.approx(rref, rel=1e-9)
        assert rec["reference_nrmse"] == pytest.approx(rref / o.mean(), rel=1e-9)
        assert rec["skill"] == pytest.approx(1 - rmse / rref, rel=1e-9, abs=1e-12)
        assert 0 < rec["nrmse"] < 1.5  # plain fractions, never percent


def test_missing_rows_counted_and_empty_horizon_skipped(tmp_path):
    p = _write(tmp_path / "t.csv", [
        "2024-05-01T18:00:00Z,30,500,510,505",
        "2024-05-01T18:00:30Z,30,520,515,",
        "2024-05-01T18:01:00Z,30,540,530,520",
        "2024-05-01 18:01:30,30,560,535,530",  # no offset: UTC by the column's name
        "2024-05-01T18:00:00Z,60,nan,510,500",
        "2024-05-01T18:00:30Z,60,NA,515,510",
    ])
    res = _run(p, "--json")
    assert res.exit_code == 1  # mixed offset and no offset in one column is refused
    p = _write(tmp_path / "t.csv", [
        "2024-05-01T18:00:00Z,30,500,510,505",
        "2024-05-01T18:00:30Z,30,520,515,",
        "2024-05-01T18:01:00Z,30,540,530,520",
        "2024-05-01T18:00:00Z,60,nan,510,500",
        "2024-05-01T18:00:30Z,60,NA,515,510",
    ])
    res = _run(p, "--json")
    assert res.exit_code == 3, res.output  # partial: horizon 60 s has no usable row
    out = json.loads(res.stdout)
    assert out["partial"] == [{"stage": "evaluate-table", "horizon_s": 60,
                               "reason": "all 2 rows have a missing value"}]
    assert out["n_dropped"] == 3 and out["n_used"] == 2
    assert out["dropped_by_column"]["forecast"] == 2
    h30, h60 = out["horizons"]
    assert h30["n"] == 2 and h30["n_dropped"] == 1
    # used rows: (500, 510) and (540, 530): errors -10 and +10, mean observation 520
    assert h30["mbe"] == pytest.approx(0.0, abs=1e-12)
    assert h30["mae"] == pytest.approx(10.0) and h30["rmse"] == pytest.approx(10.0)
    assert h30["nmae"] == pytest.approx(10.0 / 520)
    assert h60["n"] == 0 and h60["rmse"] is None and h60["skill"] is None
    assert out["skipped_horizons"] == [{"horizon_s": 60,
                                        "reason": "all 2 rows have a missing value"}]


@pytest.mark.parametrize("rows, message", [
    (["2024-05-01T18:00:00Z,30,1,2,3", "2024-05-01T18:00:30Z,30,1,2,3",
      "2024-05-01T20:00:00+02:00,30.0,1,2,3"],
     "lines 2 and 4 have the same time_utc 2024-05-01T18:00:00Z and horizon_s 30"),
    (["2024-05-01T18:00:00Z,30,abc,2,3"], "line 2, column forecast: not a number"),
    (["2024-05-01T18:00:00Z,30,1,2,3", "yesterday,30,1,2,3"], "line 3, column time_utc"),
    (["2024-05-01T18:00:00Z,30.5,1,2,3"], "not a whole number of seconds"),
    (["2024-05-01T18:00:00Z,-30,1,2,3"], "negative horizon"),
    (["2024-05-01T18:00:00Z,30,,2,3"], "no usable rows"),
])
def test_bad_tables_are_errors(tmp_path, rows, message):
    res = _run(_write(tmp_path / "bad.csv", rows), "--json")
    assert res.exit_code == 1
    assert res.stdout == ""
    assert message in res.stderr
    assert "Traceback" not in res.output


def test_missing_column_and_file(tmp_path):
    p = _write(tmp_path / "c.csv", ["2024-05-01T18:00:00Z,30,1,2"],
               header="time_utc,horizon_s,forecast,observed")
    res = _run(p, "--json")
    assert res.exit_code == 1 and "missing column(s) ['reference']" in res.stderr
    res = _run(tmp_path / "none.csv", "--json")
    assert res.exit_code == 2 and "not found" in res.stderr


def test_human_table_fits_80_columns_and_names_its_columns(real_table):
    import os
    import subprocess
    import sys

    env = {**os.environ, "COLUMNS": "80"}
    p = subprocess.run([sys.executable, "-m", "skycast.flows.cli", "evaluate-table",
                        str(real_table)], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert max(len(ln.rstrip()) for ln in lines) <= 80
    head = next(ln for ln in lines if "RMSE" in ln and "skill" in ln)
    assert head.split() == ["h", "(s)", "n", "MBE", "MAE", "RMSE", "nRMSE", "r", "rho", "ref",
                            "RMSE", "skill"]
    out = json.loads(_run(real_table, "--json").stdout)
    first = next(ln for ln in lines if ln.split() and ln.split()[0] ==
                 str(out["horizons"][0]["horizon_s"]))
    assert first.split()[4] == f"{out['horizons'][0]['rmse']:.1f}"  # not cut, W m-2 to 0.1
    assert "Pearson" in p.stdout and "skill = 1 - RMSE / ref RMSE" in " ".join(
        p.stdout.split())
