"""Tasks of the height stage: table 5.1 against a ceilometer for an archive's height product."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from skycast.errors import BadInputError
from skycast.storage.archive import Archive
from skycast.storage.heights import write_heights
from skycast.tasks.height import compare_with_ceilometer


def test_compare_with_the_twin_ceilometer(tmp_path):
    url = str(tmp_path / "a.zarr")
    arc = Archive(url, "a")
    arc.ensure_site("s")
    t = pd.date_range("2024-05-01T18:00:00Z", periods=41, freq="30s")
    base = 1400.0 + 5.0 * np.arange(41)
    ceil = xr.Dataset({"cloud_base_height": (("time", "station"), base[:, None])},
                      coords={"time": t.tz_localize(None).values,
                              "station": np.array(["ceil1"], dtype=object)})
    arc.write_product("s", "truth_ceilometer", ceil)
    recs = [{"time": t[20].isoformat(), "height_p20_m": 1450.0, "height_p50_m": 1500.0,
             "height_p80_m": 1550.0, "n_points": 100, "seconds": 1.0, "layers": []}]
    write_heights(arc, "s", "p", recs, method="dp")
    out = compare_with_ceilometer(url, "s", "p", window_s=600.0)
    row = out["rows"][0]
    assert row["ceil_mean_m"] == pytest.approx(base.mean())  # +-10 min covers all 41 records
    assert row["bias_m"] == pytest.approx(1500.0 - base.mean())
    assert out["summary"]["p50_minus_mean"]["n"] == 1
    with pytest.raises(BadInputError, match="no height product"):
        compare_with_ceilometer(url, "s", "other")
