"""Scoring detection across sources: labelled items, folder-mode classification, confusion.

A *source* is a set of labelled images from one kind of camera (the twin's randomised
cameras, SWIMSEG's patches, SWIMCAT's category patches). Each item carries truth codes
0 clear, 1 thin, 2 thick, 3 cloud of unknown thickness (binary labels), 255 unlabelled.
Items are classified the way ``skycast detect-folder`` classifies a folder
(:func:`classify_folder`: the sky region of each image, the camera's reference from the
folder's own images, the sun's pixels given a class), and scored with pixel accuracy (a
labelled pixel given 255 is an error) and a truth x detected confusion.

No file I/O here: the readers are :mod:`skycast.storage.labels`, the script
``docs/detect_transfer.py``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from skycast.detect import CLEAR, NOT_SKY, THICK, THIN

__all__ = ["CLOUD_ANY", "Item", "FolderRegion", "folder_region", "classify_folder",
           "confusion4", "summary", "swimcat_truth"]

CLOUD_ANY = 3
"""Truth code of a cloud pixel whose thickness is not labelled (binary masks)."""


@dataclass
class Item:
    """One labelled image of a source: ``truth`` (h, w) uint8 codes (module docstring),
    ``group`` (capture day or frame, for splits), ``label`` (patch category or None)."""

    source: str
    name: str
    image: np.ndarray
    truth: np.ndarray
    group: str
    label: str | None = None


@dataclass
class FolderRegion:
    """The pixels detect-folder classifies (``sky``: the image circle or the whole patch, less
    obstructions) and, among them, the sun's (``sun``: disc and saturated glare)."""

    sky: np.ndarray
    sun: np.ndarray
    kind: str


def folder_region(image: np.ndarray) -> FolderRegion:
    """Sky and sun pixels of one 8-bit image as folder mode uses them: the whole image circle
    (no rim shrink), obstructions out, the sun's pixels kept for a class of their own."""
    from skycast.detect.sky_region import find_sky_region

    reg = find_sky_region(image, shrink=0.0)
    return FolderRegion(reg.sky | reg.sun_mask, reg.sun_mask, reg.kind)


def swimcat_truth(label: str, shape: tuple[int, int]) -> np.ndarray:
    """Truth codes of a SWIMCAT patch from its category: A-sky clear, E-veil thin,
    C-thick-dark / D-thick-white thick; B-pattern (patterned cloud with sky between, not
    labelled per pixel) unlabelled (255)."""
    code = {"A-sky": CLEAR, "B-pattern": NOT_SKY, "C-thick-dark": THICK,
            "D-thick-white": THICK, "E-veil": THIN}[label]
    return np.full(shape, code, np.uint8)


def classify_folder(images: Sequence[np.ndarray], method: str, *,
                    regions: Sequence[FolderRegion] | None = None,
                    options: dict | None = None, sun_class: int = CLEAR,
                    on_image: Callable[[int, np.ndarray], None] | None = None
                    ) -> list[np.ndarray]:
    """Classify a folder's images as ``detect-folder`` does (module docstring).

    The camera references of ``adaptive`` / ``auto`` are built from the images themselves,
    one per image size (a folder may hold several cameras).
    """
    from skycast.detect.interface import detect, folder_options

    regs = list(regions) if regions is not None else [folder_region(im) for im in images]
    opts = dict(options or {})
    per_image = folder_options(method, images, [r.sky & ~r.sun for r in regs], **opts)
    out = []
    for k, (im, r) in enumerate(zip(images, regs, strict=True)):
        kw = {**opts, **per_image[k]}
        cls = detect(im, method, sky=r.sky, encoding="display", **kw)
        cls[r.sun & r.sky] = sun_class
        out.append(cls)
        if on_image is not None:
            on_image(k, cls)
    return out


def confusion4(truth: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """(4, 4) int64 counts: rows truth clear / thin / thick / cloud-any, columns detected
    clear / thin / thick / 255, over the labelled pixels."""
    t = np.asarray(truth).ravel()
    p = np.asarray(pred).ravel()
    keep = t != NOT_SKY
    t, p = t[keep].astype(np.int64), p[keep].astype(np.int64)
    p = np.where(p == NOT_SKY, 3, p)
    return np.bincount(t * 4 + p, minlength=16)[:16].reshape(4, 4)


def summary(conf: np.ndarray) -> dict:
    """Binary pixel accuracy (255 an error), thin/thick figures of a :func:`confusion4`."""
    c = np.asarray(conf, np.float64)
    n = c.sum()
    clear_ok = c[0, 0]
    cloud_ok = c[1:, 1:3].sum()
    out = {"pixels": int(n), "pixel_accuracy": float((clear_ok + cloud_ok) / n) if n else None,
           "not_sky_given": float(c[:, 3].sum() / n) if n else None}
    thin, thick = c[1], c[2]
    if thin[1:3].sum() + thick[1:3].sum() > 0:
        out["thin_called_thick"] = float(thin[2] / max(1.0, thin[1:3].sum()))
        out["thick_called_thin"] = float(thick[1] / max(1.0, thick[1:3].sum()))
        tot = thin[1:3].sum() + thick[1:3].sum()
        out["thin_thick_accuracy"] = float((thin[1] + thick[2]) / tot)
    cloud = c[1:].sum(axis=0)
    if cloud[1:3].sum() > 0:
        out["cloud_called_thin"] = float(cloud[1] / cloud[1:3].sum())
    return out
