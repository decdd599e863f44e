"""A folder of timestamped whole-sky JPEG / PNG images (``skycast motion-folder``).

The time of each image comes from its file name through a ``strptime`` pattern that must match
the **whole** name (``%Y-%m-%d_%H_%M.jpg``). Names that do not match are not part of the
sequence (counted, not read). Pattern times carry no zone: they are read in the ``timezone``
given (default UTC; ``forecast-folder --timezone`` or the site's ``camera_timezone``) and
converted to UTC (only the intervals between images matter to the folder check). Images are decoded at a reduced size
(OpenCV's reduced JPEG decoding, then an area resize) so that the longest side is at most
``max_side_px``; a file that cannot be decoded is reported, not raised.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from skycast.errors import BadInputError
from skycast.times import to_utc

__all__ = ["TimedImage", "FolderListing", "list_timed_images", "read_rgb"]

SUFFIXES = (".jpg", ".jpeg", ".png")


@dataclass(frozen=True)
class TimedImage:
    path: str
    time_s: float  # seconds since 1970 UTC


@dataclass(frozen=True)
class FolderListing:
    images: list[TimedImage]  # sorted by time, duplicates of a time dropped
    n_unmatched: int
    n_duplicate: int


def list_timed_images(folder: str | Path, pattern: str, *,
                      timezone: str = "UTC") -> FolderListing:
    """The images of ``folder`` whose whole name matches ``pattern`` (strptime), by time.

    File-name times are read in ``timezone`` (an IANA name or ``UTC+08:00``; a pattern with
    ``%z`` carries its own offset) and converted to UTC.

    Raises
    ------
    BadInputError
        The folder does not exist, or no file name matches the pattern.
    """
    d = Path(folder)
    if not d.is_dir():
        raise BadInputError(str(folder), "not a folder")
    if "%" not in pattern:
        raise BadInputError("--time-pattern", f"{pattern!r} has no strptime field (%Y, %H, ...)")
    found: dict[float, str] = {}
    unmatched = dup = 0
    for p in sorted(d.iterdir()):
        if not p.is_file() or p.suffix.lower() not in SUFFIXES:
            continue
        try:
            naive = datetime.strptime(p.name, pattern)
        except ValueError:
            unmatched += 1
            continue
        t = float(to_utc(naive, source=str(p), timezone=timezone)[0].value) / 1e9
        if t in found:
            dup += 1
            continue
        found[t] = str(p)
    if not found:
        raise BadInputError(str(folder), f"no JPEG/PNG file name matches --time-pattern "
                            f"{pattern!r} ({unmatched} image files did not)")
    imgs = [TimedImage(found[t], t) for t in sorted(found)]
    return FolderListing(imgs, unmatched, dup)


def read_rgb(path: str, *, max_side_px: int = 640) -> np.ndarray | None:
    """The image as (h, w, 3) uint8 RGB with its longest side at most ``max_side_px``.

    Returns None when the file cannot be decoded (truncated, corrupt, not an image).
    """
    import cv2

    buf = np.fromfile(path, dtype=np.uint8)
    if buf.size < 4:
        return None
    if Path(path).suffix.lower() in (".jpg", ".jpeg") and not (
            buf[:2].tolist() == [0xFF, 0xD8] and buf[-2:].tolist() == [0xFF, 0xD9]):
        return None  # truncated JPEG: OpenCV would decode it with a grey tail
    img = None
    for flag, f in ((cv2.IMREAD_REDUCED_COLOR_8, 8), (cv2.IMREAD_REDUCED_COLOR_4, 4),
                    (cv2.IMREAD_REDUCED_COLOR_2, 2), (cv2.IMREAD_COLOR, 1)):
        img = cv2.imdecode(buf, flag)
        if img is None:
            return None
        if max(img.shape[:2]) >= max_side_px or f == 1:
            break
    if img is None or img.ndim != 3:
        return None
    h, w = img.shape[:2]
    s = max_side_px / max(h, w)
    if s < 1.0:
        img = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))),
                         interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img[..., ::-1])
