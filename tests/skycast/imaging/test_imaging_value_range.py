"""value_range: the one-pass (numba) range used to validate brackets, references and radiance."""

import numpy as np
import pytest

from skycast.imaging._checks import value_range


def _ref(a):
    a = np.asarray(a)
    f = a.astype(np.float64)
    n_nan = int(np.isnan(f).sum())
    if n_nan == f.size:
        return 0.0, 0.0, n_nan
    return float(np.nanmin(f)), float(np.nanmax(f)), n_nan


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_float_with_nan_and_inf_matches_numpy(dtype):
    rng = np.random.default_rng(3)
    a = rng.normal(100, 30, (257, 131)).astype(dtype)
    a[rng.random(a.shape) < 0.01] = np.nan
    a[5, :] = np.nan  # a row of NaN only
    assert value_range(a) == _ref(a)
    a[7, 3] = np.inf
    a[9, 4] = -np.inf
    assert value_range(a) == (-np.inf, np.inf, _ref(a)[2])


@pytest.mark.parametrize("dtype", ["uint8", "uint16", "int16", "int32", "int64"])
def test_integers_exact(dtype):
    rng = np.random.default_rng(4)
    info = np.iinfo(dtype)
    lo, hi = max(info.min, -5000), min(info.max, 5000)
    a = rng.integers(lo, hi, (3, 64, 65), endpoint=True).astype(dtype)
    a[1, 2, 3] = hi
    a[2, 3, 4] = lo
    assert value_range(a) == (float(lo), float(hi), 0)


def test_edge_shapes_and_fallback_dtypes():
    assert value_range(np.zeros((0, 4), np.float32)) == (0.0, 0.0, 0)
    assert value_range(np.float32(2.5)) == (2.5, 2.5, 0)
    assert value_range(np.full((4, 4), np.nan, np.float32)) == (0.0, 0.0, 16)
    assert value_range(np.arange(7.0)) == (0.0, 6.0, 0)  # 1-D
    h = np.array([[1, np.nan, -3]], np.float16)  # no numba kernel: the numpy path
    assert value_range(h) == (-3.0, 1.0, 1)
    assert value_range(np.array([True, False])) == (0.0, 1.0, 0)
    strided = np.arange(40, dtype=np.float32).reshape(4, 10)[:, ::3]  # not contiguous
    assert value_range(strided) == (0.0, 39.0, 0)
