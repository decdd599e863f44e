"""The one time rule (skycast.times): naive refused unless a zone is named; DST gaps are errors."""

import datetime as dt

import numpy as np
import pandas as pd
import pytest

from skycast.errors import BadInputError
from skycast.times import (
    first_unordered,
    from_ns,
    resolve_timezone,
    to_datetime64,
    to_ns,
    to_utc,
)


def test_aware_inputs_convert_to_utc():
    idx = to_utc(["2024-01-01T00:00Z", "2024-01-01T08:00+08:00"])
    assert str(idx.tz) == "UTC"
    assert (idx == pd.Timestamp("2024-01-01T00:00Z")).all()
    assert to_utc(dt.datetime(2024, 1, 1, 8, tzinfo=dt.timezone(dt.timedelta(hours=8))))[0] == \
        pd.Timestamp("2024-01-01T00:00Z")
    assert to_utc(pd.DatetimeIndex(["2024-06-01 12:00"], tz="Asia/Singapore"))[0].hour == 4


def test_naive_refused_without_zone_and_named():
    with pytest.raises(BadInputError, match="site.yaml: times must be timezone-aware"):
        to_utc("2024-01-01 10:00", source="site.yaml")
    with pytest.raises(BadInputError, match="naive"):
        to_ns(np.array(["2024-01-01T00:00"], dtype="datetime64[ns]"))


def test_naive_in_named_zone():
    # Singapore is UTC+8 all year: 10:00 local is 02:00 UTC
    assert to_utc("2024-01-01 10:00", timezone="Asia/Singapore")[0] == pd.Timestamp(
        "2024-01-01T02:00Z")
    assert to_utc("2024-01-01 10:00", timezone="UTC+08:00")[0] == pd.Timestamp("2024-01-01T02:00Z")
    ns = to_ns(np.array(["2024-01-01T00:00"], dtype="datetime64[ns]"), timezone="UTC")
    assert ns[0] == 1704067200 * 10**9
    assert from_ns(ns)[0] == np.datetime64("2024-01-01T00:00", "ns")
    assert to_datetime64("2024-01-01T00:00Z").dtype == np.dtype("datetime64[ns]")


@pytest.mark.parametrize("local, word", [("2024-03-10 02:30", "does not exist"),
                                         ("2024-11-03 01:30", "is ambiguous")])
def test_dst_gap_and_overlap_are_bad_input(local, word):
    # US Pacific: 2024-03-10 02:00-03:00 is skipped, 2024-11-03 01:00-02:00 happens twice
    with pytest.raises(BadInputError, match=f"cam.jpg: local time 2024-.* {word} in time zone"):
        to_utc(local, timezone="America/Los_Angeles", source="cam.jpg")


def test_unknown_zone_and_unparseable_value():
    with pytest.raises(BadInputError, match="unknown time zone 'Mars/Base'"):
        to_utc("2024-01-01 00:00", timezone="Mars/Base")
    with pytest.raises(BadInputError, match="unparseable time '2024-13-45'"):
        to_utc(["2024-01-01", "2024-13-45"], timezone="UTC", source="--start")
    with pytest.raises(BadInputError, match="mix values with and without"):
        to_utc(["2024-01-01T00:00Z", "2024-01-01 00:00"])
    with pytest.raises(ValueError, match="UTC-14 to UTC\\+14"):
        resolve_timezone("UTC+15")


def test_first_unordered_names_the_first_duplicate_or_step_back():
    assert first_unordered(np.array([1, 2, 3])) is None
    assert first_unordered(np.array([1, 2, 2, 1])) == (2, "duplicate")
    assert first_unordered(np.array([1, 3, 2, 2])) == (2, "decreasing")
    t = np.array(["2024-01-01T00:00", "2024-01-01T00:01", "2024-01-01T00:00:30"],
                 "datetime64[ns]")
    assert first_unordered(t) == (2, "decreasing")
    assert first_unordered(np.array([0, 60, 60], "timedelta64[s]")) == (2, "duplicate")


def test_no_times_give_an_empty_utc_array():
    """An empty list has nothing to be naive about: an empty array, not a refusal."""
    assert to_datetime64([]).dtype == np.dtype("datetime64[ns]")
    assert to_datetime64([]).shape == (0,)
    assert to_ns([]).dtype == np.dtype("int64") and to_ns([]).size == 0
    assert str(to_utc([]).tz) == "UTC"
    with pytest.raises(BadInputError, match="naive"):
        to_utc(["2014-05-12T17:30:00"])  # one naive time is still refused
