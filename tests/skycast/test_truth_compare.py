"""The equality rules of the truth-removal check (issue 21: integers exactly, floats to a
relative 1e-6; attributes likewise, so a wall-clock time outside a ledger shows up)."""

from __future__ import annotations

import numpy as np

from skycast.truth import arrays_equal, compare_arrays, compare_attrs, values_equal


def test_arrays_equal_integers_exactly_floats_relative():
    a = np.array([1.0, 1e6, np.nan])
    assert arrays_equal(a, a * (1 + 5e-7))
    assert not arrays_equal(a, a * (1 + 5e-6))
    assert not arrays_equal(np.array([3], "int64"), np.array([4], "int64"))
    assert not arrays_equal(np.array([1.0]), np.array([1], "int64"))  # dtype kind
    assert not arrays_equal(np.zeros(3), np.zeros(4))


def test_compare_arrays_names_missing_and_different():
    r = compare_arrays({"a": np.ones(2), "b": np.ones(2), "c": np.ones(1)},
                       {"a": np.ones(2), "b": np.zeros(2), "d": np.ones(1)})
    assert r == {"n_first": 3, "n_second": 3, "only_first": ["c"], "only_second": ["d"],
                 "different": ["b"], "equal": 1}


def test_compare_attrs_catches_a_clock_and_a_changed_source():
    first = {"motion/t1": {"camera_source": "nominal", "h": 1500.0, "n": [1, 2]},
             "forecast/u1": {"written": "2024-05-02T19:00:01"}}
    second = {"motion/t1": {"camera_source": "truth", "h": 1500.0 * (1 + 1e-7), "n": [1, 2]},
              "forecast/u1": {"written": "2024-05-02T19:00:07"}}
    r = compare_attrs(first, second)
    assert r["different"] == ["forecast/u1:written", "motion/t1:camera_source"]
    assert r["equal"] == 2
    assert compare_attrs(first, {**first, "x": {}})["only_second"] == ["x"]
    assert compare_attrs({"p": {"k": 1}}, {"p": {}})["different"] == ["p:k"]
    assert not values_equal(True, 1) and values_equal({"a": [1.0]}, {"a": [1.0 + 1e-9]})
