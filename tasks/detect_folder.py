"""``skycast detect-folder``: folders of plain sky images to class-mask PNGs (palette index = class
code: 0 clear, 1 thin, 2 thick, 255 not sky), with optional previews; no archive
(docs/DETECT.md). The archive's detection stage is :mod:`skycast.tasks.detect`.
"""

from __future__ import annotations

import time as _time
from pathlib import Path

import numpy as np

from skycast.errors import BadInputError
from skycast.tasks.detect import method_options

__all__ = ["FOLDER_DEFAULT_METHOD", "detect_folder"]

FOLDER_DEFAULT_METHOD = "auto"
"""The method of ``skycast detect-folder`` when none is named (docs/DETECT.md)."""

_REF_PX = 400
"""Longest side of the copy each image's camera-reference sample is drawn from [px]."""


def _folder_sky(rgb, alpha, fixed_sky, f):
    """(sky, sun, kind) of one folder image: the given mask, else the image circle (no rim
    shrink) less obstructions, with the sun's disc and glare as their own pixels."""
    from skycast.detect.sky_region import find_sky_region

    if fixed_sky is not None:
        if fixed_sky.shape != rgb.shape[:2]:
            raise BadInputError(str(f), f"image {rgb.shape[1]}x{rgb.shape[0]} px does "
                                f"not match the sky mask {fixed_sky.shape[1]}x"
                                f"{fixed_sky.shape[0]} px")
        sky, kind = fixed_sky, "mask"
        sun = np.zeros(sky.shape, bool)
    else:
        reg = find_sky_region(rgb, shrink=0.0)
        sky, sun, kind = reg.sky | reg.sun_mask, reg.sun_mask, reg.kind
    if alpha is not None:
        sky = sky & alpha
    return sky, sun, kind


def _folder_references(files, method: str, fixed_sky) -> dict:
    """Per-file options from the whole folder (the camera reference of ``adaptive`` /
    ``auto``, one per image size), from small copies of the images; {} for other methods."""
    import cv2

    from skycast.detect.interface import folder_options
    from skycast.storage.folder_images import read_rgb8

    if method not in ("adaptive", "auto"):
        return {}
    smalls, skies, sizes, names = [], [], [], []
    for f in files:
        try:
            rgb, alpha = read_rgb8(f)
            if fixed_sky is not None and fixed_sky.shape != rgb.shape[:2]:
                continue  # reported (or skipped) by the classification pass
            h, w = rgb.shape[:2]
            s = max(h, w) / _REF_PX
            fs = fixed_sky
            if s > 1:
                size = (max(1, round(w / s)), max(1, round(h / s)))

                def small(a, size=size):
                    return cv2.resize(a.astype(np.uint8), size,
                                      interpolation=cv2.INTER_NEAREST).astype(bool)

                rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
                alpha = None if alpha is None else small(alpha)
                fs = None if fs is None else small(fs)
            sky, sun, _ = _folder_sky(rgb, alpha, fs, f)
        except BadInputError:
            continue  # reported (or skipped) by the classification pass
        smalls.append(rgb)
        skies.append(sky & ~sun)
        sizes.append((h, w))
        names.append(str(f))
    # group by the full-resolution size: one camera per image size
    groups: dict = {}
    for k, hw in enumerate(sizes):
        groups.setdefault(hw, []).append(k)
    out = {}
    for idx in groups.values():
        opts = folder_options(method, [smalls[k] for k in idx], [skies[k] for k in idx])
        static = _static_obstructions([smalls[k] for k in idx], [skies[k] for k in idx])
        for k, o in zip(idx, opts, strict=True):
            out[names[k]] = {**o, **({"_static": static} if static is not None else {})}
    return out


def _static_obstructions(smalls, skies):
    """A camera's static obstructions (:class:`skycast.detect.obstruction.ObstructionAccumulator`)
    from the small copies of at least 20 of its images, or None (too few images, no rule
    applied beyond the per-image dark rule, or nothing found)."""
    from skycast.detect.obstruction import ObstructionAccumulator

    if len(smalls) < 20:
        return None
    fov = np.logical_or.reduce(skies)
    acc = ObstructionAccumulator(smalls[0].shape[:2], fov)
    for im, sk in zip(smalls, skies, strict=True):
        acc.add(im, valid=sk)
    m = acc.mask()
    if "static" not in m.rules or not m.obstructed.any():
        return None
    return m.obstructed


def detect_folder(images_dir: str, out_dir: str, *, method: str | None = None,
                  sky_mask: str | None = None, skip_bad: bool = False,
                  on_image=None, on_start=None, preview_dir: str | None = None,
                  model: str | None = None) -> dict:
    """Classify every JPEG / PNG image of a folder and write ``OUT/<stem>.png`` class masks
    (palette PNGs: the pixel values are the class codes 0/1/2/255, the palette colours them;
    ``skycast.storage.folder_images.write_class_png``) and, with ``preview_dir``,
    ``PREVIEW/<stem>.jpg`` overlays. ``on_start(n_files)`` is called once before the first
    image, ``on_image(record)`` after each (None for a skipped one; progress bars).

    Each image is an 8-bit RGB sky image from any camera; whether it is a whole fisheye frame
    or a sky patch, its sky circle, sun and obstructions are found from the image
    (:func:`skycast.detect.sky_region.find_sky_region`) unless ``sky_mask`` (a PNG, non-zero
    = sky, the images' size) is given. Methods needing solar geometry are refused.

    Returns ``{"method", "written", "skipped" [{file, reason}], "images" [{file, kind,
    cloud_fraction, thin_fraction, thick_fraction, seconds}], "seconds"}``.

    Raises
    ------
    BadInputError
        Duplicate stems; a bad image when not ``skip_bad``; a method that needs geometry.
    """
    from skycast.detect import CLEAR
    from skycast.detect.frame import detect_frame
    from skycast.detect.interface import GeometryRequiredError, cloud_fraction, needs_geometry
    from skycast.storage.folder_images import (
        list_folder_images,
        read_rgb8,
        read_sky_mask,
        write_class_png,
        write_preview,
    )

    method = method or FOLDER_DEFAULT_METHOD
    if needs_geometry(method):
        raise GeometryRequiredError(f"--method {method}", "needs a calibration and solar "
                                    "geometry, which a plain folder of images does not have; "
                                    "use a method without geometry (auto, adaptive, learned, "
                                    "hyta, rbr, nrbr, saturation)")
    files = list_folder_images(images_dir)
    opts = method_options(method, model=model)
    fixed_sky = read_sky_mask(sky_mask) if sky_mask else None
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = _time.perf_counter()
    images, skipped = [], []
    refs = _folder_references(files, method, fixed_sky)
    if on_start is not None:
        on_start(len(files))
    for f in files:
        t1 = _time.perf_counter()
        try:
            rgb, alpha = read_rgb8(f)
            sky, sun, kind = _folder_sky(rgb, alpha, fixed_sky, f)
            ref = dict(refs.get(str(f), {}))
            static = ref.pop("_static", None)
            if static is not None and fixed_sky is None:
                import cv2

                full = cv2.resize(static.astype(np.uint8), (rgb.shape[1], rgb.shape[0]),
                                  interpolation=cv2.INTER_NEAREST).astype(bool)
                sky = sky & ~full
                sun = sun & ~full
            cls = detect_frame(rgb, encoding="display", sky=sky, method=method,
                               method_options={**opts, **ref}).classes
            cls[sun & sky] = CLEAR  # the sun's pixels get a class, not 255 (docs/DETECT.md)
        except BadInputError as exc:
            if not skip_bad:
                raise
            skipped.append({"file": str(f), "reason": exc.reason})
            if on_image is not None:
                on_image(None)
            continue
        write_class_png(out / f"{f.stem}.png", cls)
        if preview_dir is not None:
            write_preview(Path(preview_dir) / f"{f.stem}.jpg", rgb, cls)
        cf = cloud_fraction(cls)
        rec = {"file": str(f), "out": str(out / f"{f.stem}.png"), "kind": kind,
               "width": int(rgb.shape[1]), "height": int(rgb.shape[0]),
               "cloud_fraction": cf["total"], "thin_fraction": cf["thin"],
               "thick_fraction": cf["thick"], "seconds": round(_time.perf_counter() - t1, 3)}
        images.append(rec)
        if on_image is not None:
            on_image(rec)
    if not images and skipped:
        raise BadInputError(str(images_dir), f"none of the {len(files)} images could be "
                            f"classified; first: {skipped[0]['file']}: {skipped[0]['reason']}")
    return {"method": method, "written": len(images), "skipped": skipped, "images": images,
            "seconds": round(_time.perf_counter() - t0, 2)}
