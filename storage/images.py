"""Sky-image files read and checked: validated images, captures and calibration references.

Merging a bracket into HDR radiance is ``skycast.imaging`` (called by ``skycast.tasks.ingest``).
Finding, timing and grouping the files is :mod:`skycast.storage.image_discovery`, whose names
this module re-exports, so ``from skycast.storage.images import discover`` keeps working.

Bad input (each raises :class:`~skycast.errors.BadInputError` naming the file): truncated or
corrupt files, a wrong image size, a wrong bit depth or number of channels, bracket members whose
EXIF exposure time contradicts the configuration or whose shapes differ.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from skycast.config import InstrumentConfig
from skycast.errors import BadInputError
from skycast.storage import image_discovery
from skycast.storage.image_discovery import (  # noqa: F401 - re-exported (image_discovery.__all__)
    IMAGE_SUFFIXES,
    Capture,
    Discovery,
    ImageFile,
    Rejected,
    discover,
    exif_time,
    exposure_label,
    file_time,
    parse_filename_time,
)

__all__ = [*image_discovery.__all__, "read_image", "read_capture", "exif_exposure_s",
           "check_exposures", "stored_shape", "read_reference"]


def _pil_read(path: Path, reduce: int) -> tuple[np.ndarray, tuple[int, int]]:
    from PIL import Image
    from PIL import ImageFile as PILImageFile

    PILImageFile.LOAD_TRUNCATED_IMAGES = False
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # PIL warns (not raises) on some damaged files
        with Image.open(path) as im:
            size = im.size  # (width, height) of the full image
            if reduce > 1 and im.format == "JPEG":
                im.draft(im.mode, (size[0] // reduce, size[1] // reduce))
            im.load()
            arr = np.asarray(im)
            mode = im.mode
    if mode in ("I;16", "I;16B", "I;16L", "I"):
        arr = arr.astype(np.uint16, copy=False)
    elif mode not in ("RGB", "L", "RGBA"):
        raise BadInputError(str(path), f"unsupported image mode {mode!r}")
    if mode == "RGBA":
        arr = arr[..., :3]
    return arr, size


def read_image(
    path: str | Path,
    instrument: InstrumentConfig,
    *,
    reduce: int = 1,
) -> np.ndarray:
    """Read and check one image file.

    Parameters
    ----------
    path : path
        JPEG/PNG/TIFF (8-bit RGB or 16-bit single-channel raw) or ``.npy`` (2-D uint16 raw).
    instrument : InstrumentConfig
        Expected size (``image_size``, before reduction), bit depth and kind: ``usi`` expects
        single-channel raw Bayer frames with values <= 2**bit_depth - 1; others 8-bit RGB.
    reduce : int
        Integer down-scaling factor (block average; JPEGs are decoded at reduced scale by the
        DCT, as ``PIL.Image.draft`` allows). Raw Bayer frames are never reduced here (that would
        mix the colour filter array); reduce them after demosaicing.

    Returns
    -------
    numpy.ndarray
        ``(H, W, 3)`` uint8 RGB, or ``(H, W)`` uint16 raw counts.

    Raises
    ------
    BadInputError
        Truncated/corrupt file, wrong size, wrong bit depth or channel count.
    """
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise BadInputError(src, "image file not found")
    raw_expected = instrument.kind == "usi" or instrument.bayer_pattern is not None
    try:
        if p.suffix.lower() == ".npy":
            try:
                arr = np.load(p, allow_pickle=False)
            except (ValueError, OSError, EOFError) as exc:
                raise BadInputError(src, f"corrupt or truncated .npy file: {exc}") from None
            size = (arr.shape[1], arr.shape[0]) if arr.ndim >= 2 else (0, 0)
        else:
            if p.suffix.lower() == ".png":
                with open(p, "rb") as fh:
                    head = fh.read(26)
                    fh.seek(max(0, p.stat().st_size - 12))
                    if b"IEND" not in fh.read():
                        raise BadInputError(src, "truncated or corrupt image file (PNG without "
                                            "its IEND chunk)")
                # IHDR bit depth (byte 24): Pillow reads 16-bit RGB PNGs as 8-bit RGB silently
                if len(head) == 26 and head[12:16] == b"IHDR" and head[24] == 16 \
                        and head[25] != 0 and not raw_expected:
                    raise BadInputError(src, "wrong bit depth: 16-bit colour PNG, expected "
                                        "8-bit RGB")
            arr, size = _pil_read(p, 1 if raw_expected else reduce)
    except BadInputError:
        raise
    except Exception as exc:  # noqa: BLE001 - PIL: OSError/SyntaxError/UserWarning/...
        raise BadInputError(src, f"truncated or corrupt image file ({type(exc).__name__}: "
                            f"{exc})") from None
    if tuple(size) != tuple(instrument.image_size):
        raise BadInputError(src, f"wrong image size {size[0]}x{size[1]} px, expected "
                            f"{instrument.width}x{instrument.height} (instrument "
                            f"{instrument.id})")
    if raw_expected:
        if arr.ndim != 2:
            raise BadInputError(src, f"expected a single-channel raw Bayer frame, got shape "
                                f"{arr.shape}")
        if arr.dtype != np.uint16:
            raise BadInputError(src, f"wrong bit depth: {arr.dtype} raw frame, expected "
                                f"{instrument.bit_depth}-bit counts in uint16")
        mx = int(arr.max())
        if mx > instrument.full_scale:
            raise BadInputError(src, f"wrong bit depth: value {mx} exceeds the "
                                f"{instrument.bit_depth}-bit full scale {instrument.full_scale}")
        return arr
    if arr.dtype != np.uint8:
        raise BadInputError(src, f"wrong bit depth: {arr.dtype} image, expected 8-bit RGB")
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise BadInputError(src, f"expected 3 colour channels, got shape {arr.shape}")
    if reduce > 1:
        h, w = instrument.height // reduce, instrument.width // reduce
        if arr.shape[:2] != (h, w):
            import cv2

            arr = cv2.resize(arr, (w, h), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(arr)


def exif_exposure_s(path: str | Path) -> float | None:
    """EXIF ``ExposureTime`` [s] of a JPEG/TIFF, None when the file has none."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            v = im.getexif().get_ifd(0x8769).get(0x829A)
    except Exception:  # noqa: BLE001 - unreadable files are reported by read_image
        return None
    try:
        return float(v) if v is not None else None
    except (TypeError, ValueError, ZeroDivisionError):
        return None


def check_exposures(capture: Capture, *, rtol: float = 0.05) -> None:
    """Check EXIF exposure times of a bracket against the configured ones (mislabelled files).

    Raises
    ------
    BadInputError
        Naming the file whose EXIF ``ExposureTime`` differs by more than ``rtol``.
    """
    if not capture.is_bracket:
        return
    for f, t in zip(capture.files, capture.exposure_times_s, strict=True):
        e = exif_exposure_s(f)
        if e is not None and e > 0 and abs(e - t) > rtol * t:
            raise BadInputError(str(f), f"EXIF exposure time {e:g} s differs from the "
                                f"configured {t:g} s for this bracket member")


def read_capture(capture: Capture, instrument: InstrumentConfig, *,
                 reduce: int = 1) -> list[np.ndarray]:
    """Read every file of a capture (see :func:`read_image`); all must have the same shape.

    Bracket members whose EXIF exposure time contradicts the configuration are bad input
    (:func:`check_exposures`).
    """
    check_exposures(capture)
    frames = [read_image(f, instrument, reduce=reduce) for f in capture.files]
    shapes = {a.shape for a in frames}
    if len(shapes) > 1:
        raise BadInputError(", ".join(map(str, capture.files)),
                            f"bracket members differ in shape: {sorted(shapes)}")
    return frames


def stored_shape(instrument: InstrumentConfig, *, reduce: int = 1) -> tuple[int, int]:
    """(height, width) of the stored image for an instrument and reduction factor."""
    return instrument.height // reduce, instrument.width // reduce


def read_reference(path: str | Path) -> np.ndarray:
    """Read a calibration reference (dark frame, flat/PRNU map, obstruction mask).

    ``.npy`` files keep their dtype (float flats); images are read as stored (16-bit PNG/TIFF
    dark frames, 8-bit masks).
    """
    p = Path(path)
    if not p.is_file():
        raise BadInputError(str(p), "reference file not found")
    if p.suffix.lower() == ".npy":
        try:
            return np.load(p, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise BadInputError(str(p), f"corrupt reference .npy: {exc}") from None
    try:
        from PIL import Image

        with Image.open(p) as im:
            im.load()
            return np.asarray(im).copy()
    except Exception as exc:  # noqa: BLE001
        raise BadInputError(str(p), f"corrupt reference image: {exc}") from None
