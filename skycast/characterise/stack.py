"""Streaming statistics of frame stacks: one exposure level at a time, never the whole series.

A characterisation series (seed section 2.5: "25 different integration times ... repeated ten
times for a total of 250 images") arrives as *levels*: all repeats at one integration time.
:class:`Level` holds the integration time and an iterator of ``(source, frame)`` pairs (the
source names the file in errors); :func:`level_stats` folds one level into a per-pixel mean and
unbiased temporal variance with Welford's update (one fused, multi-threaded pass per frame with
numba; the numpy path is the reference), so memory holds two float64 maps and one frame.

References
----------
Welford, B. P. (1962). Note on a method for calculating corrected sums of squares and products.
Technometrics 4(3), 419-420. doi:10.1080/00401706.1962.10490022
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from skycast.errors import BadInputError
from skycast.imaging._checks import check_pattern
from skycast.imaging.radiometry import cfa_channel_index

__all__ = [
    "Level",
    "LevelStats",
    "level_stats",
    "levels_from_arrays",
    "channel_index",
    "channel_names",
    "sample_indices",
    "robust_sigma",
]

try:  # numba is a declared dependency; the numpy path is the reference implementation
    import numba

    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    _HAVE_NUMBA = False


@dataclass
class Level:
    """All repeats of one integration time.

    Attributes
    ----------
    exposure_s : float, integration time [s]
    frames : iterable of (source, (H, W) integer array [counts]); read lazily
    """

    exposure_s: float
    frames: Iterable[tuple[str, np.ndarray]]


@dataclass
class LevelStats:
    """Per-pixel statistics of one level.

    Attributes
    ----------
    exposure_s : float [s]
    n : int, frames folded in
    mean : (H, W) float64 [counts]
    m2 : (H, W) float64 sum of squared deviations [counts^2] (``var = m2 / (n - 1)``)
    sources : list of str, in order
    frame_means : list of float, spatial mean of every frame [counts]
    saturated_fraction : list of float, share of pixels at full scale in every frame
    """

    exposure_s: float
    n: int
    mean: np.ndarray
    m2: np.ndarray
    sources: list[str] = field(default_factory=list)
    frame_means: list[float] = field(default_factory=list)
    saturated_fraction: list[float] = field(default_factory=list)

    @property
    def var(self) -> np.ndarray:
        """Unbiased temporal variance [counts^2] (NaN for a single frame)."""
        if self.n < 2:
            return np.full(self.mean.shape, np.nan)
        return self.m2 / (self.n - 1)


if _HAVE_NUMBA:

    @numba.njit(parallel=True, cache=True, nogil=True)
    def _welford_kernel(frame, mean, m2, inv_n, full_scale, row_sum, row_sat):  # pragma: no cover
        h, w = frame.shape
        for i in numba.prange(h):
            s = 0.0
            k = 0
            for j in range(w):
                v = frame[i, j]
                x = np.float64(v)
                d = x - mean[i, j]
                mean[i, j] += d * inv_n
                m2[i, j] += d * (x - mean[i, j])
                s += x
                if v >= full_scale:
                    k += 1
            row_sum[i] = s
            row_sat[i] = k


def _welford_numpy(frame, mean, m2, inv_n, full_scale):
    x = frame.astype(np.float64)
    d = x - mean
    mean += d * inv_n
    m2 += d * (x - mean)
    return float(x.sum()), int(np.count_nonzero(frame >= full_scale))


def welford_update(frame: np.ndarray, mean: np.ndarray, m2: np.ndarray, n: int,
                   full_scale: float, *, method: str = "auto") -> tuple[float, int]:
    """Fold frame number ``n`` (1-based) into ``mean`` and ``m2`` in place.

    Returns the frame's sum [counts] and its number of pixels at or above ``full_scale``.
    """
    if method == "auto":  # threads pay off on large frames only
        method = "numba" if _HAVE_NUMBA and frame.size >= 1 << 20 else "numpy"
    if method == "numba":
        h = frame.shape[0]
        row_sum = np.empty(h, np.float64)
        row_sat = np.empty(h, np.int64)
        _welford_kernel(np.ascontiguousarray(frame), mean, m2, 1.0 / n, np.int64(full_scale),
                        row_sum, row_sat)
        return float(row_sum.sum()), int(row_sat.sum())
    return _welford_numpy(frame, mean, m2, 1.0 / n, full_scale)


def check_frame(src: str, frame: np.ndarray, shape: tuple[int, int] | None,
                full_scale: float) -> np.ndarray:
    """A 2-D integer frame of the series' shape with counts in 0..full_scale, else an error."""
    a = np.asarray(frame)
    if a.ndim != 2:
        raise BadInputError(src, f"expected a single-channel frame, got shape {a.shape}")
    if a.dtype.kind not in "ui":
        raise BadInputError(src, f"frames must hold integer counts, got dtype {a.dtype}")
    if shape is not None and a.shape != tuple(shape):
        raise BadInputError(src, f"frame is {a.shape[1]}x{a.shape[0]} px but the series is "
                            f"{shape[1]}x{shape[0]} px (mixed sizes)")
    return a


def level_stats(level: Level, *, shape: tuple[int, int] | None, full_scale: float,
                on_frame: Callable[[str, np.ndarray, int], None] | None = None,
                method: str = "auto") -> LevelStats:
    """Per-pixel mean and temporal variance of one level, folding one frame at a time.

    Parameters
    ----------
    level : Level
    shape : (H, W) every frame must have; None takes the first frame's
    full_scale : largest valid count; larger values are bad input (wrong bit depth or shift)
    on_frame : optional callback ``(source, frame, index)`` seeing every frame once (for
        histograms of single frames)
    method : 'auto', 'numba' or 'numpy' (same result to rounding)

    Raises
    ------
    BadInputError
        No frames, a frame of another size, non-integer data, counts above ``full_scale``.
    """
    mean = m2 = None
    out = LevelStats(float(level.exposure_s), 0, np.empty(0), np.empty(0))
    for i, (src, frame) in enumerate(level.frames):
        a = check_frame(src, frame, shape, full_scale)
        if mean is None:
            shape = a.shape
            mean = np.zeros(shape, np.float64)
            m2 = np.zeros(shape, np.float64)
        total, n_sat = welford_update(a, mean, m2, i + 1, full_scale, method=method)
        mx = int(a.max()) if n_sat else 0
        if mx > full_scale:
            raise BadInputError(src, f"count {mx} exceeds the full scale {int(full_scale)}: "
                                "wrong bit depth, or MSB-aligned data (read it with a right shift)")
        out.sources.append(src)
        out.frame_means.append(total / a.size)
        out.saturated_fraction.append(n_sat / a.size)
        if on_frame is not None:
            on_frame(src, a, i)
        out.n = i + 1
    if mean is None:
        raise BadInputError(f"{level.exposure_s * 1e3:g} ms", "no frames at this exposure")
    out.mean, out.m2 = mean, m2
    return out


def levels_from_arrays(exposure_times_s: Sequence[float], stacks: Sequence[np.ndarray], *,
                       prefix: str = "frame") -> Iterator[Level]:
    """Levels from in-memory stacks (tests, notebooks): ``stacks[k]`` is (R, H, W) at time k."""
    for t, st in zip(exposure_times_s, stacks, strict=True):
        ms = t * 1e3
        yield Level(float(t), ((f"{prefix} {ms:g}ms_{r:02d}", st[r]) for r in range(len(st))))


def channel_index(shape: tuple[int, int], pattern: str | None) -> np.ndarray:
    """(H, W) uint8 channel of every pixel: 0/1/2 = R/G/B for a Bayer pattern, 0 without."""
    if pattern is None:
        return np.zeros(shape, np.uint8)
    return cfa_channel_index(shape, check_pattern(pattern))


def channel_names(pattern: str | None) -> list[str]:
    """Names of the channels of :func:`channel_index`: ``['R', 'G', 'B']`` or ``['mono']``."""
    return ["mono"] if pattern is None else ["R", "G", "B"]


def sample_indices(shape: tuple[int, int], n: int, *, pattern: str | None = None,
                   seed: int = 0) -> np.ndarray:
    """A reproducible random subset of flat pixel indices, equally many per channel, sorted."""
    h, w = shape
    idx = channel_index(shape, pattern).ravel()
    rng = np.random.default_rng(seed)
    chans = np.unique(idx)
    per = max(1, n // len(chans))
    out = []
    for c in chans:
        cand = np.flatnonzero(idx == c)
        out.append(cand if cand.size <= per else rng.choice(cand, per, replace=False))
    return np.sort(np.concatenate(out))


def robust_sigma(x: np.ndarray) -> float:
    """1.4826 x the median absolute deviation (a Gaussian's sigma, robust to outliers)."""
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan")
    med = np.median(x)
    return float(1.4826 * np.median(np.abs(x - med)))
