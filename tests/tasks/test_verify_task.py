"""The verify task (undecorated function) on an in-memory archive holding a forecast product
and the HOPE-Melpitz 1 Hz network (Macke et al. 2017; solarspatialtools demos, BSD-3-Clause) as
observations: it must equal the pure cube verification it wraps, and store its result."""

from __future__ import annotations

import numpy as np
import pytest

from skycast.config import SiteConfig
from skycast.errors import BadInputError
from skycast.forecast.baselines import ClearSky, persistence, smart_persistence
from skycast.storage.archive import Archive
from skycast.storage.sensors import read_sensor_file
from skycast.tasks.verify import verify_forecast_fn
from skycast.verify.accumulate import records
from skycast.verify.cube import verify_cube

SITE = dict(id="melpitz", latitude=51.525, longitude=12.93, altitude_m=87.0)


@pytest.fixture(scope="module")
def archive(shared_data):
    url = "memory://verify-task.zarr"
    arc = Archive(url, mode="w")
    arc.ensure_site(SiteConfig(**SITE))
    ds = read_sensor_file(shared_data / "irradiance" / "hope-melpitz" / "hope_melpitz_1s.h5")
    ds = ds.isel(station=slice(0, 8))
    arc.write_sensors("melpitz", "hope", ds)
    t = ds["time"].values
    cs = ClearSky(SITE["latitude"], SITE["longitude"], SITE["altitude_m"])
    ids = [str(s) for s in ds["station"].values]
    issue, h = t[60:2700:30], np.arange(0, 901, 60)
    fc = smart_persistence(t, ds["ghi"].values, issue, h, clear_sky=cs, targets=ids)
    ref = persistence(t, ds["ghi"].values, issue, h, clear_sky=cs, targets=ids)
    prod = fc[["ghi"]].assign(ghi_persistence=ref["ghi"])
    prod = prod.assign(cloud_fraction=("issue_time", np.linspace(0, 1, issue.size)))
    arc.write_product("melpitz", "forecast", prod.chunk({"issue_time": 20}))
    return url, ds, prod


@pytest.mark.data
def test_task_equals_the_pure_function_and_stores_it(archive):
    url, ds, prod = archive
    out = verify_forecast_fn(url, "melpitz", "2013-09-08", "2013-09-08",
                             metrics=["errors", "spearman"], by_sky_condition=True)
    direct, _ = verify_cube(prod, ds["ghi"].rename(station="target"),
                            reference="ghi_persistence", metrics=("errors", "spearman"),
                            by_sky_condition=True, cloud_fraction=prod["cloud_fraction"],
                            zenith_site=(51.525, 12.93, 87.0), observed_average_s=30.0)
    assert out["n_issue_times"] == prod.sizes["issue_time"]
    for a, b in zip(out["horizons"], records(direct), strict=True):
        assert a["n"] == b["n"] > 0
        for k in ("rmse", "nmae", "skill", "spearman", "reference_spearman"):
            assert a[k] == pytest.approx(b[k], rel=1e-9), k
    stored = Archive(url, mode="r").product("melpitz", "forecast_verification")
    assert set(stored["sky_condition"].values) == {"all", "clear", "partly_cloudy",
                                                   "overcast", "unclassified"}
    np.testing.assert_allclose(stored["rmse"].sel(sky_condition="all").values,
                               [r["rmse"] for r in out["horizons"]], rtol=1e-12)


@pytest.mark.data
def test_task_bad_input(archive):
    url, _, _ = archive
    with pytest.raises(BadInputError, match="no forecast product"):
        verify_forecast_fn(url, "melpitz", "2013-09-08", "2013-09-08", product="nope")
    with pytest.raises(BadInputError, match="no variable 'ghi_smart'"):
        verify_forecast_fn(url, "melpitz", "2013-09-08", "2013-09-08", reference="ghi_smart")
    with pytest.raises(BadInputError, match="no issue times"):
        verify_forecast_fn(url, "melpitz", "2014-01-01", "2014-01-02")
