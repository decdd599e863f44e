"""Per-image height statistics (table 5.1) and the separation of two cloud layers.

The seed reports the 20th, 50th and 80th percentiles of the triangulated heights of an image
(table 5.1, "P20, P50, P80"); case twolayers-10 has two layers whose heights are determined
separately. :func:`separate_layers` splits the heights into two layers when they form two
clearly separate groups: the two-class split of ``log(height)`` with the largest
between-class variance (Otsu 1979) is accepted when each class holds at least
``min_fraction`` of the points, the class medians differ by a factor ``min_ratio`` or more and
the split explains at least ``min_separability`` of the variance (a single Gaussian-like layer
gives 2/pi = 0.64).

References
----------
Urquhart, B. (2014), table 5.1 and section 5.4.1 (twolayers-10).
Otsu, N. (1979). A threshold selection method from gray-level histograms. IEEE Trans. Syst. Man
Cybern. 9(1), 62-66. doi:10.1109/TSMC.1979.4310076
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Layer", "height_percentiles", "separate_layers"]


@dataclass(frozen=True)
class Layer:
    """One cloud layer found in an image.

    Attributes
    ----------
    height_m : float, median height of its points [m]
    p20_m, p80_m : float, 20th and 80th percentiles [m]
    fraction : float, share of the image's points
    n_points : int
    """

    height_m: float
    p20_m: float
    p80_m: float
    fraction: float
    n_points: int


def height_percentiles(heights_m: np.ndarray) -> dict[str, float]:
    """P20, P50, P80 [m] and the number of finite heights (table 5.1); NaN when none."""
    h = np.asarray(heights_m, float)
    h = h[np.isfinite(h)]
    if h.size == 0:
        return {"height_p20_m": np.nan, "height_p50_m": np.nan, "height_p80_m": np.nan,
                "n_points": 0}
    p = np.percentile(h, [20, 50, 80])
    return {"height_p20_m": float(p[0]), "height_p50_m": float(p[1]),
            "height_p80_m": float(p[2]), "n_points": int(h.size)}


def _layer(h: np.ndarray, total: int) -> Layer:
    p = np.percentile(h, [20, 50, 80])
    return Layer(float(p[1]), float(p[0]), float(p[2]), h.size / total, int(h.size))


def separate_layers(heights_m: np.ndarray, *, min_fraction: float = 0.1,
                    min_ratio: float = 1.5, min_separability: float = 0.8,
                    min_points: int = 50) -> list[Layer]:
    """One or two layers from the heights of an image (module docstring), lowest first.

    Parameters
    ----------
    heights_m : array_like
        Heights of the triangulated points [m]; non-finite and non-positive values are ignored.
    min_fraction : float
        Smallest share of the points in each layer.
    min_ratio : float
        Smallest ratio of the upper to the lower layer's median height.
    min_separability : float
        Smallest between-class share of the variance of ``log(height)``.
    min_points : int
        Fewer points than this give one layer (or none when there are no points).
    """
    h = np.asarray(heights_m, float)
    h = np.sort(h[np.isfinite(h) & (h > 0)])
    n = h.size
    if n == 0:
        return []
    if n < max(min_points, 4):
        return [_layer(h, n)]
    x = np.log(h)
    cs = np.cumsum(x)
    k = np.arange(1, n)  # split after k points
    w0 = k / n
    mu0 = cs[:-1] / k
    mu1 = (cs[-1] - cs[:-1]) / (n - k)
    between = w0 * (1 - w0) * (mu0 - mu1) ** 2
    lo = max(1, int(np.ceil(min_fraction * n)))
    hi = min(n - 1, int(np.floor((1 - min_fraction) * n)))
    total = x.var()
    if hi < lo or total <= 0:
        return [_layer(h, n)]
    best = lo - 1 + int(np.argmax(between[lo - 1:hi]))
    split = best + 1
    sep = between[best] / total
    low, high = h[:split], h[split:]
    if sep >= min_separability and np.median(high) >= min_ratio * np.median(low):
        return [_layer(low, n), _layer(high, n)]
    return [_layer(h, n)]
