"""A nightly run's forecast product over days: each day's cube replaces its own span of issue
times in ``forecast/<instrument>`` and the other days stay (seed chapter 6 forecasts, verified
and compared over many days as in chapter 7)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import xarray as xr

from skycast.storage.archive import Archive
from skycast.tasks.forecast import merge_stored_issues


def _cube(day: str, value: float, n: int = 4, targets=("plant", "p01")) -> xr.Dataset:
    it = pd.date_range(f"{day}T17:30:00", periods=n, freq="240s")
    hz = pd.to_timedelta(np.arange(0, 900 + 1, 300), unit="s")
    kt = np.full((n, hz.size, len(targets)), value, np.float32)
    return xr.Dataset({"kt": (("issue_time", "horizon", "target"), kt, {"units": "1"}),
                       "u": ("issue_time", np.full(n, value, np.float32))},
                      coords={"issue_time": it.values, "horizon": hz.values,
                              "target": np.array(targets, dtype=object),
                              "horizon_s": ("horizon", hz.total_seconds().to_numpy())},
                      attrs={"day": day})


def test_each_day_replaces_its_span_and_the_other_days_stay(tmp_path):
    arc = Archive(str(tmp_path / "a.zarr"), "a")
    arc.ensure_site("s")
    ds, kept = merge_stored_issues(arc, "s", "forecast/u", _cube("2014-11-03", 1.0))
    assert kept == 0  # nothing stored yet
    arc.write_product("s", "forecast/u", ds)
    for day, value in (("2014-11-05", 3.0), ("2014-11-04", 2.0), ("2014-11-05", 5.0)):
        ds, kept = merge_stored_issues(arc, "s", "forecast/u", _cube(day, value))
        arc.write_product("s", "forecast/u", ds)
    assert kept == 8  # the rerun of 11-05 kept 11-03 and 11-04, replaced its own four issues
    out = arc.product("s", "forecast/u").load()
    days = pd.DatetimeIndex(out["issue_time"].values).strftime("%Y-%m-%d")
    assert list(days) == ["2014-11-03"] * 4 + ["2014-11-04"] * 4 + ["2014-11-05"] * 4
    np.testing.assert_array_equal(out["u"].values, [1.0] * 4 + [2.0] * 4 + [5.0] * 4)
    assert out["kt"].dtype == np.float32 and out["kt"].attrs["units"] == "1"
    assert out.attrs["day"] == "2014-11-05"  # the latest run's own attributes


def test_a_cube_of_other_targets_replaces_the_product(tmp_path):
    arc = Archive(str(tmp_path / "a.zarr"), "a")
    arc.ensure_site("s")
    arc.write_product("s", "forecast/u", _cube("2014-11-03", 1.0))
    ds, kept = merge_stored_issues(arc, "s", "forecast/u",
                                   _cube("2014-11-04", 2.0, targets=("plant",)))
    assert kept is None and ds.sizes["issue_time"] == 4
