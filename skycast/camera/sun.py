"""Sun detection in sky images (seed appendix 3.1, simplified and with a confidence).

The seed takes the median of five detectors (three kernel convolutions, a Foerstner operator and
the smear column) on USI HDR images. Here one detector serves HDR composites, 8-bit JPEGs and
TSI-like (dome-mirror) images:

1. luminance (channel mean), lightly smoothed; the brightest sky pixel seeds the search
   (optionally only within ``search_radius_px`` of an expected position, and outside a mask of
   non-sky pixels such as a TSI shadowband);
2. the sun region: pixels above a level (``hdr``: half the peak; ``jpeg``/``tsi``: the
   saturation level) connected to the seed, opened with a disc of about a third of its
   radius, which removes diffraction spikes and the one-pixel-wide CCD smear columns of
   appendix 3.1;
3. the position: intensity-weighted centroid of the region above the level (HDR) or centroid
   of the saturated plateau (8-bit, and HDR composites whose sun is clipped at the bracket's
   largest radiance), sub-pixel, pixel centres at integers;
4. the confidence: the product of a roundness score (axis ratio of the region's second
   moments), a contrast score (how much darker the sky is in an annulus at 3-6 sun radii than
   the sun level: a veiling cloud brightens the annulus), and a size score (a glare region far
   larger than a sun disc means a cloud-scattered halo). ``ok`` requires confidence >= 0.5.

A detection that is not ``ok`` keeps its position estimate (NaN when no candidate was found) and
says why in ``reason``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from skycast.errors import BadInputError

__all__ = ["SunDetection", "detect_sun"]


@dataclasses.dataclass(frozen=True)
class SunDetection:
    """Result of :func:`detect_sun`.

    Attributes
    ----------
    x_px, y_px : float
        Sun centre, column and row (NaN if no candidate).
    confidence : float
        0..1; product of roundness, contrast and size scores.
    ok : bool
        True when the sun is visible and usable for calibration.
    reason : str
        "ok" or why the detection was rejected.
    radius_px : float
        Equivalent radius of the sun region [px].
    scores : dict
        The individual scores.
    """

    x_px: float
    y_px: float
    confidence: float
    ok: bool
    reason: str
    radius_px: float = math.nan
    scores: dict = dataclasses.field(default_factory=dict)


def _ramp(v: float, lo: float, hi: float) -> float:
    """0 at lo, 1 at hi, linear between (lo > hi allowed for a falling ramp)."""
    if hi == lo:
        return float(v >= hi)
    return float(np.clip((v - lo) / (hi - lo), 0.0, 1.0))


def _row_runs(kernel: np.ndarray) -> list[tuple[int, int]] | None:
    """(row offset, half width) of each non-empty row of a structuring element whose rows are
    runs centred on its anchor column (OpenCV's ellipses and rectangles); None otherwise."""
    kh, kw = kernel.shape
    ay, ax = kh // 2, kw // 2
    runs = []
    for r in range(kh):
        nz = np.flatnonzero(kernel[r])
        if nz.size == 0:
            continue
        w = ax - int(nz[0])
        if int(nz[-1]) != ax + w or nz.size != 2 * w + 1 or w < 0:
            return None
        runs.append((r - ay, w))
    return runs


def _morph_rows(box: np.ndarray, runs: list[tuple[int, int]], r: int, erode: bool
                ) -> np.ndarray:
    """Binary erosion (``erode``; outside counts as set, OpenCV's default border) or dilation
    (outside unset) of the 0/1 ``box`` with the kernel given by its row ``runs``: per kernel row
    a horizontal run (a one-row rectangle, which OpenCV filters in one pass) shifted by the row
    offset, combined with AND (erosion) or OR (dilation). The same set as the 2-D kernel."""
    import cv2

    h, w = box.shape
    pad = np.full((h + 2 * r, w + 2 * r), 1 if erode else 0, np.uint8)
    pad[r:r + h, r:r + w] = box
    op = cv2.erode if erode else cv2.dilate
    flat: dict[int, np.ndarray] = {}
    out = None
    for dy, hw in runs:
        f = flat.get(hw)
        if f is None:
            f = pad if hw == 0 else op(pad, np.ones((1, 2 * hw + 1), np.uint8),
                                       borderType=cv2.BORDER_CONSTANT,
                                       borderValue=1 if erode else 0)
            flat[hw] = f
        part = f[r + dy:r + dy + h, r:r + w]
        out = part.copy() if out is None else (np.minimum(out, part, out=out) if erode else
                                               np.maximum(out, part, out=out))
    return out


def _open_component(comp: np.ndarray, kernel: np.ndarray, r_open: int,
                    bbox: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Morphological opening of the one-component mask ``comp`` with ``kernel`` (radius
    ``r_open``), computed on the component's bounding box grown by ``r_open + 2`` px: the
    eroded set lies inside the component and its dilation within ``r_open`` of it, and the
    margin keeps OpenCV's border rule (outside counts as set for the erosion) away from it, so
    the result equals the opening of the whole window. A kernel of centred row runs (the
    ellipse) is applied row by row (:func:`_morph_rows`, the same sets; a disc of radius 18
    costs a 2-D kernel of about 1,000 points per pixel). ``bbox``: the component's bounding
    box (y0, y1, x0, x1), when known."""
    import cv2

    if bbox is None:
        ys, xs = np.nonzero(comp)
        if ys.size == 0:
            return comp.copy()
        bbox = (int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1)
    m = r_open + 2
    y0, y1 = max(0, bbox[0] - m), min(comp.shape[0], bbox[1] + m)
    x0, x1 = max(0, bbox[2] - m), min(comp.shape[1], bbox[3] + m)
    out = np.zeros(comp.shape, dtype=bool)
    box = comp[y0:y1, x0:x1].astype(np.uint8)
    runs = _row_runs(kernel)
    r = max(kernel.shape) // 2
    if runs is None or kernel.shape[0] != kernel.shape[1] or kernel.shape[0] % 2 == 0:
        out[y0:y1, x0:x1] = cv2.morphologyEx(box, cv2.MORPH_OPEN, kernel).astype(bool)
    else:
        out[y0:y1, x0:x1] = _morph_rows(_morph_rows(box, runs, r, True), runs, r,
                                        False).astype(bool)
    return out


def _seed_component(binary: np.ndarray, iy: int, ix: int
                    ) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """The 8-connected component of the 0/1 uint8 ``binary`` holding pixel (iy, ix) (which must
    be 1), as a boolean mask, and its bounding box (y0, y1, x0, x1): a flood fill from the
    seed, whose cost is the component's, not the window's (the same set as
    ``lab == lab[iy, ix]`` of ``cv2.connectedComponents(binary, connectivity=8)``)."""
    import cv2

    h, w = binary.shape
    fill = np.zeros((h + 2, w + 2), np.uint8)
    _, _, _, (bx, by, bw, bh) = cv2.floodFill(binary, fill, (int(ix), int(iy)), 1, 0, 0,
                                              8 | cv2.FLOODFILL_MASK_ONLY | (1 << 8))
    return fill[1:-1, 1:-1].view(bool), (by, by + bh, bx, bx + bw)


def detect_sun(image: np.ndarray, *, kind: str = "hdr", mask: np.ndarray | None = None,
               expected_xy: tuple[float, float] | None = None,
               search_radius_px: float | None = None, saturation: float | None = None,
               min_confidence: float = 0.5, max_radius_frac: float = 0.06) -> SunDetection:
    """Find the sun's image position (seed appendix 3.1).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C)
        HDR radiance (``kind="hdr"``, any positive scale), or 8-bit counts (``"jpeg"``,
        ``"tsi"``). NaN pixels are ignored.
    kind : {"hdr", "jpeg", "tsi"}
        Image type. ``tsi``: a dome-mirror image with a shadowband; pass the band and the
        camera arm as ``mask`` (the sun is then usually hidden and the result not ``ok``).
    mask : ndarray of bool, shape (H, W), optional
        True where a pixel is not sky (obstruction, shadowband); excluded from the search.
    expected_xy : (float, float), optional
        Predicted sun pixel (e.g. from the current calibration); with ``search_radius_px`` the
        search is restricted to that disc.
    search_radius_px : float, optional
        Radius of the search disc around ``expected_xy`` [px].
    saturation : float, optional
        Saturation level of 8-bit images (default 0.98 * 255; pass the clip level of cameras
        whose JPEGs saturate lower).
    min_confidence : float
        Threshold on the confidence for ``ok``.
    max_radius_frac : float
        Sun regions larger than this fraction of the image's smaller side score 0 on size.

    Returns
    -------
    SunDetection

    References
    ----------
    Urquhart, B. (2014), PhD dissertation, UC San Diego, appendix 3.1.
    """
    import cv2

    if kind not in ("hdr", "jpeg", "tsi"):
        raise BadInputError("detect_sun", f"unknown kind {kind!r}; use 'hdr', 'jpeg' or 'tsi'")
    img = np.asarray(image)
    if img.ndim == 3 and img.dtype == np.uint8 and img.shape[2] in (3, 4):
        # channel mean of 8-bit colour images, fast and rounded to counts
        img = cv2.transform(np.ascontiguousarray(img[:, :, :3]),
                            np.full((1, 3), 1.0 / 3.0, np.float32)).astype(np.float32)
    elif img.ndim == 3 and img.dtype.kind in "ui" and img.dtype.itemsize <= 2 and \
            2 <= img.shape[2] <= 4:
        # integer codes: the channel sum is an integer below 2**24, exact in float32 in any
        # order, so one OpenCV pass gives the same sum as the loop below, then the same division
        s = cv2.transform(img.astype(np.float32), np.ones((1, img.shape[2]), np.float32))
        img = np.divide(s, np.float32(img.shape[2]), out=s)
    elif img.ndim == 3:
        # the channel mean in float32, channel by channel (the same sums as
        # ``mean(axis=2, dtype=float32)`` without its strided reduction)
        acc = img[:, :, 0].astype(np.float32)
        for c in range(1, img.shape[2]):
            acc += img[:, :, c].astype(np.float32)
        img = acc / np.float32(img.shape[2])
    else:
        img = img.astype(np.float32)
    if img.ndim != 2 or min(img.shape) < 8:
        raise BadInputError("detect_sun", f"expected an image of at least 8x8 px, got "
                            f"{np.shape(image)}")
    H, W = img.shape
    valid = np.isfinite(img) if np.issubdtype(np.asarray(image).dtype, np.floating) else \
        np.ones(img.shape, bool)
    # integer codes, no mask and no search disc: every pixel is valid, and the full-image
    # passes below skip their masking (the same values)
    all_valid = not np.issubdtype(np.asarray(image).dtype, np.floating) and mask is None and \
        (expected_xy is None or search_radius_px is None)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (H, W):
            raise BadInputError("detect_sun", f"mask shape {mask.shape} differs from the image "
                                f"{(H, W)}")
        valid &= ~mask
    if expected_xy is not None and search_radius_px is not None:
        yy, xx = np.ogrid[0:H, 0:W]
        valid &= (xx - expected_xy[0]) ** 2 + (yy - expected_xy[1]) ** 2 <= search_radius_px**2
    if not valid.any():
        return SunDetection(math.nan, math.nan, 0.0, False, "no sky pixels to search")
    L = img if all_valid else np.where(valid, img, np.float32(0.0))
    nan = math.nan
    smooth = cv2.GaussianBlur(L, (0, 0), 1.0)
    if not all_valid:
        smooth[~valid] = -np.inf
    iy, ix = np.unravel_index(int(np.argmax(smooth)), smooth.shape)
    peak = float(smooth[iy, ix])
    if not np.isfinite(peak) or peak <= 0:
        return SunDetection(nan, nan, 0.0, False, "image has no bright pixels")

    clipped = kind != "hdr"
    if kind == "hdr":
        # HDR composites of brackets in which the sun saturates even the shortest exposure
        # carry a flat plateau at the largest radiance: treat them like a saturated sun
        vmax = float(np.max(L if all_valid else np.where(valid, L, -np.inf)))
        # (the plateau carries the flat-field and demosaicing noise of a few per cent)
        top = L[L >= 0.9 * vmax]
        clipped = top.size >= 6 and float(np.median(top)) >= 0.97 * vmax
        level = 0.9 * vmax if clipped else 0.5 * peak
        if clipped:
            iy, ix = np.unravel_index(int(np.argmax(L if all_valid else
                                                    np.where(valid, L, -np.inf))), L.shape)
    else:
        if saturation is None:
            saturation = 0.98 * 255.0
        if peak < 0.9 * saturation:
            return SunDetection(float(ix), float(iy), 0.0, False,
                                "no saturated sun region: the sun is occluded (cloud or "
                                "shadowband) or outside the search area")
        level = saturation
        iy, ix = np.unravel_index(int(np.argmax(L if all_valid else
                                                np.where(valid, L, -np.inf))), L.shape)
    # work in a window around the seed (grown while the sun region touches its border)
    half = max(16, int(0.08 * min(H, W)))
    while True:
        y0, y1 = max(0, iy - half), min(H, iy + half + 1)
        x0, x1 = max(0, ix - half), min(W, ix + half + 1)
        sub = (L[y0:y1, x0:x1] >= level) if all_valid else \
            (L[y0:y1, x0:x1] >= level) & valid[y0:y1, x0:x1]
        sub = sub.view(np.uint8)
        sub[iy - y0, ix - x0] = 1
        c, (cy0, cy1, cx0, cx1) = _seed_component(sub, iy - y0, ix - x0)
        touches = (cy0 == 0 and y0 > 0) or (cy1 == y1 - y0 and y1 < H) or \
            (cx0 == 0 and x0 > 0) or (cx1 == x1 - x0 and x1 < W)
        if not touches or half >= max(H, W):
            break
        half *= 2
    # the annulus test needs room for 6 sun radii
    r_guess = math.sqrt(float(c.sum()) / math.pi)
    half = max(half, int(7 * r_guess) + 2)
    y0, y1 = max(0, iy - half), min(H, iy + half + 1)
    x0, x1 = max(0, ix - half), min(W, ix + half + 1)
    L, valid = L[y0:y1, x0:x1], valid[y0:y1, x0:x1]
    iy, ix = iy - y0, ix - x0
    H_img, W_img = H, W
    H, W = L.shape
    binary = ((L >= level) if all_valid else (L >= level) & valid).view(np.uint8)
    if not binary[iy, ix]:
        binary[iy, ix] = 1
    comp, (by0, by1, bx0, bx1) = _seed_component(binary, iy, ix)
    area = float(np.count_nonzero(comp[by0:by1, bx0:bx1]))
    r_eq = math.sqrt(area / math.pi)
    # opening with a disc removes thin spikes and smear columns
    r_open = int(max(1, round(0.35 * r_eq)))
    if r_eq >= 3:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r_open + 1, 2 * r_open + 1))
        opened = _open_component(comp, k, r_open, (by0, by1, bx0, bx1))
        # the opening lies inside the component's box: label only that box (the same
        # pieces in the same raster order, so the same largest piece)
        ob = opened[by0:by1, bx0:bx1]
        if ob.any():
            n2, lab2 = cv2.connectedComponents(ob.view(np.uint8), connectivity=8)
            if n2 > 2:  # keep the largest piece
                sizes = np.bincount(lab2.ravel())[1:]
                ob = lab2 == (1 + int(np.argmax(sizes)))
            comp = np.zeros(comp.shape, bool)
            comp[by0:by1, bx0:bx1] = ob
            area = float(np.count_nonzero(ob))
            r_eq = math.sqrt(area / math.pi)
    ys, xs = np.nonzero(comp[by0:by1, bx0:bx1])
    ys, xs = ys + by0, xs + bx0
    if not clipped:
        w = L[ys, xs] - level
        w = np.where(w > 0, w, 0.0) + 1e-12
    else:
        w = np.ones(xs.size)
    cx = float(np.sum(w * xs) / np.sum(w))
    cy = float(np.sum(w * ys) / np.sum(w))

    # --- confidence ------------------------------------------------------------------------
    if xs.size >= 3:
        cov = np.cov(np.stack([xs, ys]).astype(float), aweights=None)
        ev = np.linalg.eigvalsh(cov)
        axis_ratio = math.sqrt(max(ev[0], 1e-12) / max(ev[1], 1e-12))
    else:
        axis_ratio = 1.0
    roundness = _ramp(axis_ratio, 0.4, 0.8)
    r_in, r_out = max(3.0 * r_eq, 3.0), max(6.0 * r_eq, 6.0)
    # the annulus lies in the box of its outer circle: test only that box (the same pixels)
    ay0, ay1 = max(0, int(math.floor(cy - r_out)) - 1), min(H, int(math.ceil(cy + r_out)) + 2)
    ax0, ax1 = max(0, int(math.floor(cx - r_out)) - 1), min(W, int(math.ceil(cx + r_out)) + 2)
    yy, xx = np.ogrid[ay0:ay1, ax0:ax1]
    rr2 = (xx - cx) ** 2 + (yy - cy) ** 2
    ann = valid[ay0:ay1, ax0:ax1] & (rr2 >= r_in**2) & (rr2 <= r_out**2)
    if ann.sum() >= 8:
        ann_level = float(np.median(L[ay0:ay1, ax0:ax1][ann]))
        ratio = ann_level / level
        # 8-bit: the clear sky beside a saturated sun stays well below saturation; HDR: the
        # clear circumsolar sky is orders of magnitude darker than the sun disc, a veiling
        # cloud dims the disc and brightens the aureole
        contrast = _ramp(ratio, 0.85, 0.5) if clipped else _ramp(ratio, 0.05, 0.005)
    else:
        ratio = nan
        contrast = 0.5
    side = min(H_img, W_img)
    size = _ramp(r_eq, max_radius_frac * side, 0.6 * max_radius_frac * side)
    confidence = roundness * contrast * size
    scores = {"roundness": roundness, "axis_ratio": axis_ratio, "contrast": contrast,
              "annulus_to_sun": ratio, "size": size}
    if confidence >= min_confidence:
        reason = "ok"
    elif size < 0.5:
        reason = "glare region too large: sun veiled by cloud"
    elif contrast < 0.5:
        reason = "sky around the sun too bright: sun veiled by thin cloud"
    elif roundness < 0.5:
        reason = "sun region not round: partly occluded by cloud or obstruction"
    else:
        reason = f"low confidence {confidence:.2f}"
    return SunDetection(cx + x0, cy + y0, float(confidence), confidence >= min_confidence, reason,
                        radius_px=r_eq, scores=scores)
