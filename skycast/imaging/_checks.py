"""Input validation shared by the imaging functions (raise BadInputError naming the problem)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skycast.errors import BadInputError

BAYER_PATTERNS = ("RGGB", "BGGR", "GRBG", "GBRG")


def check_exposure_times(exposure_times_s, n_frames: int, *, source: str = "bracket") -> np.ndarray:
    """Return exposure times as float64, checking count, positivity, finiteness and order."""
    try:
        t = np.asarray(exposure_times_s, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise BadInputError(source, f"exposure times {exposure_times_s!r} are not numbers") from None
    if t.size == 0:
        raise BadInputError(source, "no exposure times given")
    if t.size != n_frames:
        raise BadInputError(
            source,
            f"{n_frames} exposures but {t.size} exposure times: a bracket member is missing",
        )
    if not np.all(np.isfinite(t)) or np.any(t <= 0):
        raise BadInputError(source, f"exposure times must be positive and finite, got {t.tolist()}")
    if np.any(np.diff(t) <= 0):
        raise BadInputError(
            source,
            f"exposure times must be strictly increasing (shortest first), got {t.tolist()}",
        )
    return t


def check_window(window: Sequence[float], *, source: str = "bracket") -> tuple[float, float]:
    """Return (low, high) fractions of full scale with 0 <= low < high <= 1."""
    try:
        lo, hi = (float(w) for w in window)
    except (TypeError, ValueError):
        raise BadInputError(source, f"window {window!r} must be two fractions (low, high)") from None
    if not 0.0 <= lo < hi <= 1.0:
        raise BadInputError(source, f"window {window!r} must satisfy 0 <= low < high <= 1")
    return lo, hi


def check_raw_frames(frames, full_scale: float, *, source: str = "bracket") -> np.ndarray:
    """Check a stack of raw single-channel frames (n, H, W) of integer counts <= full_scale."""
    if isinstance(frames, (list, tuple)):
        shapes = {np.shape(f) for f in frames}
        if len(shapes) > 1:
            raise BadInputError(
                source, f"exposures of one bracket differ in size: {sorted(shapes)}"
            )
        frames = np.stack([np.asarray(f) for f in frames]) if frames else np.empty((0, 0, 0))
    frames = np.asarray(frames)
    if frames.ndim != 3:
        raise BadInputError(
            source, f"raw frames must be a (n, H, W) stack, got shape {frames.shape}"
        )
    if frames.shape[0] == 0:
        raise BadInputError(source, "bracket holds no exposures")
    if frames.shape[1] < 2 or frames.shape[2] < 2:
        raise BadInputError(source, f"frames of shape {frames.shape[1:]} are too small")
    if frames.dtype.kind not in "ui":
        raise BadInputError(
            source, f"raw frames must hold integer counts (uint16), got dtype {frames.dtype}"
        )
    if not np.isfinite(full_scale) or full_scale <= 0:
        raise BadInputError(source, f"full_scale must be a positive count, got {full_scale}")
    mx = int(frames.max())
    mn = int(frames.min())
    if mx > full_scale:
        raise BadInputError(
            source,
            f"pixel value {mx} exceeds full_scale {full_scale}: wrong bit depth "
            "(e.g. 16-bit-shifted 12-bit data)?",
        )
    if mn < 0:
        raise BadInputError(source, f"negative raw count {mn}")
    return frames


def check_reference(ref, shape: tuple[int, int], name: str, *, source: str = "bracket"):
    """Check a dark or flat reference: None, a scalar or an (H, W) array; return float32 or None."""
    if ref is None:
        return None
    arr = np.asarray(ref, dtype=np.float32)
    if arr.ndim == 0:
        if not np.isfinite(arr):
            raise BadInputError(source, f"{name} is not finite")
        return arr
    if arr.shape != tuple(shape):
        raise BadInputError(
            source, f"{name} has shape {arr.shape} but the frames are {tuple(shape)}"
        )
    if not np.all(np.isfinite(arr)):
        raise BadInputError(source, f"{name} holds {int((~np.isfinite(arr)).sum())} non-finite values")
    return arr


def check_pattern(pattern: str, *, source: str = "cfa") -> str:
    p = str(pattern).upper()
    if p not in BAYER_PATTERNS:
        raise BadInputError(source, f"unknown Bayer pattern {pattern!r}; known: {BAYER_PATTERNS}")
    return p


def check_rgb(rgb, *, source: str = "image", name: str = "image") -> np.ndarray:
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise BadInputError(source, f"{name} must be an (H, W, 3) RGB array, got shape {arr.shape}")
    return arr


def check_ldr_bracket(images, *, source: str = "bracket") -> np.ndarray:
    """Check a list/stack of 8-bit RGB exposures -> (n, H, W, 3) uint8."""
    if isinstance(images, (list, tuple)):
        if not images:
            raise BadInputError(source, "bracket holds no exposures")
        shapes = {np.shape(im) for im in images}
        if len(shapes) > 1:
            raise BadInputError(source, f"exposures of one bracket differ in size: {sorted(shapes)}")
        dtypes = {np.asarray(im).dtype for im in images}
        if dtypes != {np.dtype(np.uint8)}:
            raise BadInputError(source, f"8-bit exposures must be uint8, got {sorted(map(str, dtypes))}")
        images = np.stack([np.asarray(im) for im in images])
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3:
        raise BadInputError(
            source, f"8-bit exposures must be a (n, H, W, 3) stack, got shape {images.shape}"
        )
    if images.shape[0] == 0:
        raise BadInputError(source, "bracket holds no exposures")
    if images.dtype != np.uint8:
        raise BadInputError(source, f"8-bit exposures must be uint8, got dtype {images.dtype}")
    return images
