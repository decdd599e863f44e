"""Folder mode: the motion check on an image sequence from an unknown, uncalibrated camera.

No site, calibration or mask is given. From the images themselves:

1. **Sky region** (:func:`skycast.detect.sky_region.find_sky_region`): the sky circle and the
   dark obstructions touching its rim, on a median of up to 15 images spread over the
   sequence; a pixel is sky when the circle holds it and it is unobstructed in most of them.
2. **Fisheye geometry**: motion in raw fisheye pixels is not a translation (a cloud shrinks
   and slows toward the horizon), so an **assumed** ideal equisolid lens (eq. 3.8d) is fitted to
   the circle: centre at the circle's centre, the 90 deg zenith ring on its radius, optical axis
   vertical, image up = north (``CameraModel.simple``). Each image is remapped to a
   pseudo-Cartesian map (eq. 6.1) at an **assumed** layer height of 1000 m (the height cancels:
   the map is the angular image rescaled, so agreement in pixel space does not depend on it;
   velocities are reported in map cells only). Cells beyond 75 deg zenith are left out.
3. **Cloud mask** per image: the detection stage's default method (no geometry,
   :data:`skycast.detect.interface.DEFAULT_METHOD`), the sun disc and glare found per image
   left out; the motion field is estimated on the red-blue ratio map.
4. For each image with a predecessor within 1.5 cadences: motion from the pair, the current
   cloud mask advected on the map to each horizon (:func:`skycast.motion.advect.advect_many`),
   sampled back to image pixels, and compared with the mask observed at that horizon (an image
   within half a cadence of the target time) against persistence (the unchanged mask).

Agreement is the fraction of evaluated pixels whose clear / cloud state matches the observed
mask: pixels in the sky region, not sun or not-sky in either mask, within 75 deg zenith, and
whose advected value did not come from outside the map (those are left out of both the
advected and the persistence score). It is averaged over the pairs of each horizon.

Night frames (median sky brightness below 8 % of full scale) are skipped and counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skycast.camera.model import CameraModel
from skycast.detect.frame import NIGHT_LEVEL  # one night level for every mode
from skycast.errors import BadInputError
from skycast.motion.advect import advect_many
from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector

__all__ = ["FolderGeometry", "FrameData", "estimate_geometry", "prepare_frame", "PairResult",
           "evaluate_pair", "ASSUMED_HEIGHT_M", "MAX_ZENITH_DEG", "NIGHT_LEVEL"]

ASSUMED_HEIGHT_M = 1000.0
"""Layer height of the folder-mode cloud maps [m]; cancels for pixel-space agreement."""
MAX_ZENITH_DEG = 75.0


@dataclass(frozen=True)
class FolderGeometry:
    """Sky region and assumed equisolid geometry shared by a folder's images."""

    shape: tuple[int, int]
    circle: tuple[float, float, float]
    sky: np.ndarray  # (h, w) bool: inside the circle, unobstructed, within MAX_ZENITH_DEG
    obstruction: np.ndarray  # (h, w) bool
    projector: CloudMapProjector
    notes: list[str] = field(default_factory=list)

    @property
    def model(self) -> CameraModel:
        return self.projector.model


def estimate_geometry(images: list[np.ndarray], *, map_px: int = 256,
                      height_m: float = ASSUMED_HEIGHT_M,
                      max_zenith_deg: float = MAX_ZENITH_DEG) -> FolderGeometry:
    """Sky region and equisolid geometry of a folder from a sample of its images (step 1-2).

    Parameters
    ----------
    images : list of ndarray (h, w, 3) uint8
        Daytime images of the sequence, all of the same shape.
    map_px : int
        Cloud map grid size [cells].
    """
    from skycast.detect.sky_region import find_obstructions, find_sky_circle

    if not images:
        raise BadInputError("folder", "no daytime image to find the sky circle in")
    shape = images[0].shape[:2]
    if any(im.shape[:2] != shape for im in images):
        raise BadInputError("folder", "images of different sizes in one folder")
    med = np.median(np.stack(images), axis=0).astype(np.uint8)
    circle = find_sky_circle(med)
    obst_votes = np.zeros(shape, np.int32)
    for im in images:
        obst_votes += find_obstructions(im, circle)
    obstruction = obst_votes > len(images) / 2
    h, w = shape
    model = CameraModel.simple(projection="equisolid", image_size=(w, h),
                               center_xy_px=(circle[0], circle[1]), radius_px=circle[2])
    grid = CloudMapGrid.covering(height_m, max_zenith_deg=max_zenith_deg, n=map_px)
    proj = CloudMapProjector(model, height_m, grid, max_zenith_deg=max_zenith_deg)
    zen, _ = model.view_directions(h, w)
    with np.errstate(invalid="ignore"):
        sky = np.isfinite(zen) & (zen <= max_zenith_deg) & ~obstruction
    notes = [f"sky circle x={circle[0]:.1f} y={circle[1]:.1f} r={circle[2]:.1f} px "
             f"(median of {len(images)} images)",
             f"obstructions {obstruction.sum() / max(1, (np.isfinite(zen)).sum()):.1%} of the "
             "circle",
             f"assumed equisolid lens, zenith-up, layer at {height_m:.0f} m, map {map_px} cells "
             f"to {max_zenith_deg:.0f} deg zenith"]
    return FolderGeometry(shape, circle, sky, obstruction, proj, notes)


@dataclass(frozen=True)
class FrameData:
    """What the check keeps of one image: masks in image pixels and on the map."""

    night: bool
    mask: np.ndarray | None  # (h, w) uint8: 0 clear, 1 cloud, 255 not evaluated
    cloud_map: np.ndarray | None  # (rows, cols) uint8 0/1/255
    field_map: np.ndarray | None  # (rows, cols) float32 red-blue ratio, NaN outside
    cloud_fraction: float


def prepare_frame(rgb: np.ndarray, geom: FolderGeometry, *, detect_method: str | None = None
                  ) -> FrameData:
    """Cloud mask (binary), its map and the red-blue-ratio map of one image (step 3): the
    per-image step :func:`skycast.detect.frame.detect_frame` on the folder's sky, the sun found
    in the image, night frames skipped."""
    from skycast.detect.frame import detect_frame
    from skycast.detect.interface import DEFAULT_METHOD, binary_cloud

    a = np.asarray(rgb)
    if a.shape[:2] != geom.shape:
        raise BadInputError("image", f"size {a.shape[1]}x{a.shape[0]} differs from the "
                            f"folder's {geom.shape[1]}x{geom.shape[0]}")
    fr = detect_frame(a, encoding="display", sky=geom.sky,
                      method=detect_method or DEFAULT_METHOD,
                      sun_px_per_deg=geom.circle[2] / 90.0, night_level=NIGHT_LEVEL,
                      projector=geom.projector)
    if fr.night:
        return FrameData(True, None, None, None, np.nan)
    return FrameData(False, binary_cloud(fr.classes), binary_cloud(fr.cloud_map), fr.ratio_map,
                     fr.total_cloud_fraction)


@dataclass(frozen=True)
class PairResult:
    """One image's evaluation: motion and, per horizon, the two agreements (NaN: no target)."""

    u_cells_s: float
    v_cells_s: float
    n_vectors: int
    advected: list[float]
    persistence: list[float]
    n_pixels: list[int]


def evaluate_pair(prev: FrameData, cur: FrameData, targets: list[FrameData | None],
                  dt_s: float, horizons_s: list[float], geom: FolderGeometry, *,
                  method: str) -> PairResult:
    """Motion from (prev, cur) and the agreement at each horizon (module docstring, step 4)."""
    from skycast.motion.interface import get_method

    dx = geom.projector.grid.spacing_m
    est = get_method(method)(prev.field_map, cur.field_map, dt_s, spacing_m=dx)
    vel = est.velocity_for_advection()
    if not (np.isfinite(est.u_ms) and np.isfinite(est.v_ms)):
        vel = np.zeros(2)  # no motion measured: the advected mask is the persisted one
    vel = np.nan_to_num(np.asarray(vel, dtype=float))
    adv_maps = advect_many(cur.cloud_map, vel, horizons_s, spacing_m=dx)
    adv_out, per_out, n_out = [], [], []
    for tgt, am in zip(targets, adv_maps, strict=True):
        if tgt is None or tgt.night or tgt.mask is None:
            adv_out.append(np.nan)
            per_out.append(np.nan)
            n_out.append(0)
            continue
        adv_img = geom.projector.to_image(am)
        sel = ((cur.mask != 255) & (tgt.mask != 255) & (adv_img != 255) & geom.sky)
        n = int(sel.sum())
        if n == 0:
            adv_out.append(np.nan)
            per_out.append(np.nan)
            n_out.append(0)
            continue
        obs = tgt.mask[sel]
        adv_out.append(float(np.mean(adv_img[sel] == obs)))
        per_out.append(float(np.mean(cur.mask[sel] == obs)))
        n_out.append(n)
    return PairResult(float(est.u_ms / dx), float(est.v_ms / dx), int(est.n_vectors), adv_out,
                      per_out, n_out)
