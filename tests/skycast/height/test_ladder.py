"""The cloud-height fallback ladder of a forecast (skycast.height.ladder): order of the
sources, their age limits, and that nothing after the issue time is read."""

import numpy as np
import pandas as pd

from skycast.height.ladder import height_at, height_series


def _t(s: str) -> int:
    return pd.Timestamp(s).value


def _ceil():
    t = pd.date_range("2014-11-05T19:00Z", periods=7, freq="1min").as_unit("ns")
    v = np.array([1600.0, np.nan, 1580.0, np.nan, 1620.0, np.nan, np.nan])
    return height_series(t.asi8, v, "ceilometer sensors/twin")


def test_height_falls_back_to_the_last_seen_cloud_base():
    """A ceilometer under clear sky for more than half an hour: the last cloud base it saw
    (up to 3 h old) is the height, not none (which would leave the issue without a map)."""
    c = _ceil()
    h, src = height_at(_t("2014-11-05T19:10Z"), ceilometer=c)
    assert h == 1600.0 and src == "ceilometer sensors/twin"      # median of the last 30 min
    h, src = height_at(_t("2014-11-05T19:44Z"), ceilometer=c)
    assert h == 1620.0 and "last seen 40 min before" in src
    h, src = height_at(_t("2014-11-05T23:00Z"), ceilometer=c)
    assert np.isnan(h) and src == "none"                          # older than 3 h


def test_stereo_product_comes_first_within_its_age_then_the_ceilometer():
    prod = height_series([_t("2014-11-05T19:03Z"), _t("2014-11-05T19:05Z")],
                         [[2100.0, 6000.0], [np.nan, 6000.0]], "height/pair")
    c = _ceil()
    # the latest positive lowest layer at or before the issue (the NaN row is skipped)
    assert height_at(_t("2014-11-05T19:06Z"), product=prod, ceilometer=c) == \
        (2100.0, "height/pair")
    # older than max_age_s: the ceilometer's median of its window instead
    h, src = height_at(_t("2014-11-05T19:06Z"), product=prod, ceilometer=c, max_age_s=120.0)
    assert src == "ceilometer sensors/twin" and h == 1620.0
    # a fixed height skips the ladder
    assert height_at(_t("2014-11-05T19:06Z"), product=prod, fixed_m=900.0) == \
        (900.0, "configured")


def test_configured_height_before_a_stale_measurement():
    c = _ceil()
    h, src = height_at(_t("2014-11-05T19:44Z"), ceilometer=c, height_m=1000.0)
    assert h == 1000.0 and src == "configured (no recent measurement)"


def test_no_measurement_after_the_issue_is_read():
    """Heights stamped after the issue change nothing (no peeking)."""
    c = _ceil()
    issue = _t("2014-11-05T19:03:30Z")
    base = height_at(issue, ceilometer=c)
    late = height_series(np.r_[c.time_ns, _t("2014-11-05T19:04Z")],
                         np.r_[c.height_m[:, 0], 9000.0], c.name)
    assert height_at(issue, ceilometer=late) == base
    prod = height_series([_t("2014-11-05T19:03:31Z")], [500.0], "height/pair")
    assert height_at(issue, product=prod, ceilometer=c) == base
