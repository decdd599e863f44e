"""skycast.jsonable.clean_json: strict JSON from results holding NaN, numpy and datetimes."""

import datetime as dt
import json
from pathlib import Path

import numpy as np
import pandas as pd

from skycast.jsonable import clean_json


def test_nan_numpy_keys_dates_and_paths():
    obj = {"a": float("nan"), 1: np.float32(2.5), "arr": np.array([1.0, np.inf, -np.inf]),
           "i": np.int64(3), "b": np.bool_(True), "t": pd.Timestamp("2014-05-12T17:30Z"),
           "d": dt.date(2014, 5, 12), "p": Path("/x/y.png"), "s": {4}, "n": None,
           "nested": [(np.nan, "x")]}
    out = clean_json(obj)
    assert out == {"a": None, "1": 2.5, "arr": [1.0, None, None], "i": 3, "b": True,
                   "t": "2014-05-12T17:30:00+00:00", "d": "2014-05-12", "p": "/x/y.png",
                   "s": [4], "n": None, "nested": [[None, "x"]]}
    assert type(out["i"]) is int and type(out["b"]) is bool
    json.dumps(out, allow_nan=False)  # strict JSON


def test_digits_rounds_floats_everywhere_and_leaves_the_rest():
    obj = {"x": 0.123456789, "arr": np.array([1.234567891, np.nan]), "i": np.int64(7),
           "nested": [{"y": np.float32(2.25)}], "b": True}
    out = clean_json(obj, digits=5)
    assert out == {"x": 0.12346, "arr": [1.23457, None], "i": 7, "nested": [{"y": 2.25}],
                   "b": True}
    assert type(out["i"]) is int and type(out["b"]) is bool
    assert clean_json(0.123456789) == 0.123456789  # whole without digits
