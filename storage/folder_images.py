"""Folders of plain sky images (no site, no timestamps) and class-mask PNGs, for folder mode.

:func:`list_folder_images` finds the JPEG / PNG files of a folder and refuses two inputs with
the same stem (``IMG.jpg`` and ``IMG.png`` would both become ``IMG.png``);
:func:`read_rgb8` reads one image as 8-bit RGB and says clearly what is wrong with a file that
cannot be classified (unreadable or corrupt, 16-bit, greyscale, too small);
:func:`write_class_png` writes a class raster (0 clear, 1 thin, 2 thick, 255 not sky) as an
8-bit single-channel PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skycast.errors import BadInputError

__all__ = ["FOLDER_SUFFIXES", "list_folder_images", "read_rgb8", "read_sky_mask",
           "write_class_png", "MIN_SIDE_PX"]

FOLDER_SUFFIXES = (".jpg", ".jpeg", ".png")
MIN_SIDE_PX = 8
"""Images with a side below this are refused (no sky to classify) [px]."""


def list_folder_images(folder: str | Path) -> list[Path]:
    """JPEG and PNG files of ``folder`` (not recursive), sorted by name.

    Raises
    ------
    BadInputError
        If the folder does not exist, holds no image, or two images share a stem.
    """
    root = Path(folder)
    if not root.is_dir():
        raise BadInputError(str(root), "not a folder")
    files = sorted(p for p in root.iterdir()
                   if p.is_file() and p.suffix.lower() in FOLDER_SUFFIXES)
    if not files:
        raise BadInputError(str(root), f"no {'/'.join(FOLDER_SUFFIXES)} images in the folder")
    stems: dict[str, list[str]] = {}
    for p in files:
        stems.setdefault(p.stem, []).append(p.name)
    dup = {k: v for k, v in stems.items() if len(v) > 1}
    if dup:
        first = sorted(dup)[0]
        raise BadInputError(str(root), f"{len(dup)} image stem(s) used by more than one file "
                            f"(each output is STEM.png), first {first!r}: "
                            f"{', '.join(dup[first])}; rename or move one of them")
    return files


def read_rgb8(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """One image as (h, w, 3) uint8 RGB, and its alpha-derived sky mask (alpha > 0) or None.

    Raises
    ------
    BadInputError
        Unreadable or corrupt files, 16-bit images, greyscale images, images smaller than
        :data:`MIN_SIDE_PX`; the reason says which.
    """
    import cv2

    p = Path(path)
    data = np.fromfile(str(p), dtype=np.uint8) if p.is_file() else None
    if data is None or data.size == 0:
        raise BadInputError(str(p), "empty or missing file")
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise BadInputError(str(p), "not a readable JPEG/PNG image (corrupt or truncated)")
    if img.dtype != np.uint8:
        raise BadInputError(str(p), f"{img.dtype.itemsize * 8}-bit image: only 8-bit RGB "
                            "images are supported (convert it to 8 bits per channel)")
    if img.ndim == 2 or (img.ndim == 3 and img.shape[2] < 3):
        raise BadInputError(str(p), "greyscale image: cloud detection needs colour (RGB)")
    h, w = img.shape[:2]
    if min(h, w) < MIN_SIDE_PX:
        raise BadInputError(str(p), f"image of {w}x{h} px is too small (at least "
                            f"{MIN_SIDE_PX} px a side)")
    alpha = None
    if img.shape[2] == 4:
        alpha = img[..., 3] > 0
        img = img[..., :3]
    rgb = np.ascontiguousarray(img[..., ::-1])
    # a JPEG whose data ends early decodes with a grey tail: warn through the reason? OpenCV
    # fills it silently, so check the end-of-image marker of JPEG files
    if p.suffix.lower() in (".jpg", ".jpeg") and not (data[-2:] == [0xFF, 0xD9]).all():
        raise BadInputError(str(p), "truncated JPEG (no end-of-image marker)")
    return rgb, alpha


def read_sky_mask(path: str | Path) -> np.ndarray:
    """A sky mask image: (h, w) bool, True where the pixel value is non-zero."""
    import cv2

    m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if m is None:
        raise BadInputError(str(path), "sky mask is not a readable image")
    return m > 0


def write_class_png(path: str | Path, classes: np.ndarray) -> None:
    """Write a (h, w) uint8 class raster as a single-channel 8-bit PNG."""
    import cv2

    c = np.asarray(classes)
    if c.dtype != np.uint8 or c.ndim != 2:
        raise ValueError(f"class raster must be (h, w) uint8, got {c.dtype} {c.shape}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(p), c):
        raise BadInputError(str(p), "could not write the PNG")
