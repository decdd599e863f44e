"""Folders of plain sky images (no site, no timestamps) and class-mask PNGs, for folder mode.

:func:`list_folder_images` finds the JPEG / PNG files of a folder and refuses two inputs with
the same stem (``IMG.jpg`` and ``IMG.png`` would both become ``IMG.png``);
:func:`read_rgb8` reads one image as 8-bit RGB and says clearly what is wrong with a file that
cannot be classified (unreadable or corrupt, 16-bit, greyscale, too small);
:func:`write_class_png` writes a class raster (0 clear, 1 thin, 2 thick, 255 not sky) as a
palette PNG (mode ``P``): the pixel values *are* the class codes (:func:`read_class_png`, PIL's
``np.asarray(Image.open(p))`` or any reader that keeps palette indices return them), and the
palette gives them visible colours (:data:`CLASS_COLOURS`) so a viewer shows blue sky, pale thin
and white thick cloud on black; :func:`write_preview` writes an image with its classes laid over
it. OpenCV's ``imread`` expands palettes to colours: read masks with :func:`read_class_png`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skycast.errors import BadInputError

__all__ = ["FOLDER_SUFFIXES", "list_folder_images", "read_rgb8", "read_sky_mask",
           "write_class_png", "read_class_png", "write_preview", "CLASS_COLOURS", "MIN_SIDE_PX"]

CLASS_COLOURS = {0: (45, 115, 215), 1: (175, 205, 240), 2: (250, 250, 250), 255: (0, 0, 0)}
"""Palette colours (RGB) of the class codes: 0 clear (blue), 1 thin (pale blue-grey), 2 thick
(white), 255 not sky (black); other indices are black."""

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


def _palette() -> list[int]:
    pal = np.zeros((256, 3), np.uint8)
    for code, rgb in CLASS_COLOURS.items():
        pal[code] = rgb
    return pal.ravel().tolist()


def write_class_png(path: str | Path, classes: np.ndarray) -> None:
    """Write a (h, w) uint8 class raster as a palette PNG (mode ``P``, indices = class codes,
    colours :data:`CLASS_COLOURS`), atomically (a temporary file renamed into place)."""
    import os

    from PIL import Image

    c = np.asarray(classes)
    if c.dtype != np.uint8 or c.ndim != 2:
        raise ValueError(f"class raster must be (h, w) uint8, got {c.dtype} {c.shape}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    im = Image.frombytes("P", (c.shape[1], c.shape[0]), np.ascontiguousarray(c).tobytes())
    im.putpalette(_palette())
    tmp = p.with_name(p.name + ".tmp")
    try:
        im.save(tmp, format="PNG", optimize=False)
        os.replace(tmp, p)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise BadInputError(str(p), f"could not write the PNG ({exc.strerror or exc})") from None


def read_class_png(path: str | Path) -> np.ndarray:
    """A class raster (h, w) uint8 from :func:`write_class_png`'s palette PNG (or an older
    single-channel one): the pixel values, never the palette colours."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            if im.mode not in ("P", "L"):
                raise BadInputError(str(path), f"not a class mask (PNG mode {im.mode}; masks "
                                    "are palette or 8-bit grey PNGs of the codes 0/1/2/255)")
            return np.asarray(im).astype(np.uint8, copy=True)
    except (OSError, UnidentifiedImageError) as exc:
        raise BadInputError(str(path), f"cannot read the mask ({exc})") from None


def write_preview(path: str | Path, rgb: np.ndarray, classes: np.ndarray, *,
                  alpha: float = 0.45, max_side_px: int = 1200) -> None:
    """Write a JPEG of ``rgb`` (8-bit RGB) with the class colours laid over the sky at
    ``alpha`` and not-sky darkened, at most ``max_side_px`` on its long side."""
    import os

    import cv2

    img = np.asarray(rgb, np.float32)
    c = np.asarray(classes)
    over = np.zeros_like(img)
    for code, col in CLASS_COLOURS.items():
        over[c == code] = col
    sky = c != 255
    out = img.copy()
    out[sky] = (1 - alpha) * img[sky] + alpha * over[sky]
    out[~sky] = 0.35 * img[~sky]
    out = np.clip(out, 0, 255).astype(np.uint8)
    scale = max_side_px / max(out.shape[:2])
    if scale < 1:
        out = cv2.resize(out, (round(out.shape[1] * scale), round(out.shape[0] * scale)),
                         interpolation=cv2.INTER_AREA)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 88])
    if not ok:
        raise BadInputError(str(p), "could not encode the preview JPEG")
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_bytes(buf.tobytes())
    os.replace(tmp, p)
