"""The two-layer split's seeding (seed section 4.3 vectors, :mod:`skycast.motion.layers`): its
neighbour counts by k-d tree equal the direct ``hypot(...) < radius`` comparison, also for
points exactly on the radius, so the layers are those of the direct computation."""

import numpy as np

from skycast.motion.layers import _neighbours


def _direct(x, sub, radius):
    return (np.hypot(x[:, None, 0] - sub[None, :, 0], x[:, None, 1] - sub[None, :, 1])
            < radius).sum(axis=1)


def test_neighbour_counts_equal_the_direct_comparison():
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.normal((3.0, 1.0), 0.4, (600, 2)),
                        rng.normal((6.0, 3.0), 0.3, (300, 2)), rng.uniform(-20, 20, (20, 2))])
    sub = x[::2]
    for radius in (0.05, 0.3, 0.7, 5.0):
        got = _neighbours(x, sub, radius)
        assert np.array_equal(got, _direct(x, sub, radius))
        assert got.min() >= 0 and got.max() <= len(sub)


def test_points_exactly_on_the_radius_are_outside():
    g = np.stack(np.meshgrid(np.arange(6.0), np.arange(6.0)), -1).reshape(-1, 2)
    got = _neighbours(g, g, 1.0)  # unit grid: the 4 nearest neighbours sit exactly at 1.0
    assert np.array_equal(got, _direct(g, g, 1.0))
    assert got.max() == 1  # only the point itself lies closer than 1.0
    assert np.array_equal(_neighbours(g, g, 1.0 + 1e-12), _direct(g, g, 1.0 + 1e-12))
    assert _neighbours(g, g, 1.0 + 1e-12).max() == 5
