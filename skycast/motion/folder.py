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
4. For each image with a predecessor within 1.5 cadences: the regional motion of the pair
   (:func:`skycast.motion.regional.regional_motion`: forward-backward checked dense flow, one or
   two layers with their own vectors, a per-cell confidence), the current mask advected along
   it and blended with persistence (:mod:`skycast.motion.blend`) for each candidate weight,
   sampled back to image pixels and compared with the mask observed at that horizon (an image
   within half a cadence of the target time).
5. In the task, in time order: the pair's dominant-layer vector screened by level 2 of table
   4.1 (:class:`skycast.motion.filter.CMVFilter`; a screened pair is persistence), and each
   horizon's weight chosen from the issues already verified
   (:func:`skycast.motion.blend.causal_weights`).

Agreement is the fraction of scored pixels whose clear / cloud state matches the observed
mask. Scored: pixels of the sky region (within 75 deg zenith), visible (not sun, not
obstructed) in the current mask and in the target's. The advected, blended and persistence
forecasts are scored on the same pixels; where the advected value would come from unseen sky
(outside the map, sun, obstruction) the forecast keeps persistence. It is averaged over the
pairs of each horizon.

Night frames (median sky brightness below 8 % of full scale) are skipped and counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skycast.camera.model import CameraModel
from skycast.detect.frame import NIGHT_LEVEL  # one night level for every mode
from skycast.errors import BadInputError
from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector

__all__ = ["FolderGeometry", "FrameData", "estimate_geometry", "prepare_frame", "PairResult",
           "evaluate_pair", "score_sequence", "is_daytime_sample", "ASSUMED_HEIGHT_M",
           "MAX_ZENITH_DEG", "NIGHT_LEVEL", "SCORED_ON", "FORECAST_NOTE"]

ASSUMED_HEIGHT_M = 1000.0
"""Layer height of the folder-mode cloud maps [m]; cancels for pixel-space agreement."""
MAX_ZENITH_DEG = 75.0
SCORED_ON = ("sky-region pixels within 75 deg zenith visible (not sun, not obstructed) in the "
             "issue image and at the target; advected, blended and persistence forecasts on the "
             "same pixels; where the advected value would come from unseen sky the forecast "
             "keeps persistence")
FORECAST_NOTE = ("advected_agreement: confidence-weighted blend of advection and persistence "
                 "thresholded at 0.5, weight per horizon from the issues verified before each "
                 "issue, table 4.1 level-2 screened pairs kept as persistence "
                 "(skycast.motion.blend)")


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


def is_daytime_sample(rgb: np.ndarray) -> bool:
    """Whether an image may serve to find a folder's sky circle: its central third (the sky
    circle is not known yet) is not night (:func:`skycast.detect.frame.is_night`, the one
    night level of every mode)."""
    from skycast.detect.frame import is_night

    a = np.asarray(rgb)
    h, w = a.shape[:2]
    centre = np.zeros((h, w), bool)
    centre[h // 3: 2 * h // 3, w // 3: 2 * w // 3] = True
    return not is_night(a, centre, level=NIGHT_LEVEL)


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
    """One image's evaluation: motion, QC inputs and, per horizon, the agreement curves.

    ``curves[j]`` holds the agreement of each candidate of
    :func:`skycast.motion.blend.agreement_curve` at horizon ``j`` (entry 0: persistence, the
    last: full advection), NaN without a target; ``advection_only[j]`` is that last entry (the
    advected probability thresholded at 0.5, unknown sources keeping persistence).
    ``layers_ms``: the apparent (u, v) of each layer [m s-1], most vectors first.
    """

    u_ms: float
    v_ms: float
    n_vectors: int
    n_layers: int
    mean_confidence: float
    spacing_m: float
    curves: list[np.ndarray]
    advection_only: list[float]
    n_pixels: list[int]
    layers_ms: list[tuple[float, float]] = field(default_factory=list)

    @property
    def persistence(self) -> list[float]:
        return [float(c[0]) for c in self.curves]

    @property
    def u_cells_s(self) -> float:
        return self.u_ms / self.spacing_m

    @property
    def v_cells_s(self) -> float:
        return self.v_ms / self.spacing_m


def evaluate_pair(prev: FrameData, cur: FrameData, targets: list[FrameData | None],
                  dt_s: float, horizons_s: list[float], geom: FolderGeometry, *,
                  method: str) -> PairResult:
    """Regional motion from (prev, cur) and the agreement curves at each horizon (step 4).

    Scored pixels: sky (the folder's sky region within 75 deg zenith) visible in the current
    mask and in the target's (``scored_on`` of the CLI): the same pixels for persistence and
    every blend weight; where the advected value comes from unseen sky the forecast is
    persistence (:mod:`skycast.motion.blend`).
    """
    from skycast.motion.blend import N_CANDIDATES, advected_probability, agreement_curve
    from skycast.motion.regional import regional_motion

    dx = geom.projector.grid.spacing_m
    nk = N_CANDIDATES
    rm = regional_motion(prev.field_map, cur.field_map, dt_s, spacing_m=dx, method=method)
    adv = advected_probability(cur.cloud_map, rm.velocity_ms, rm.confidence, horizons_s,
                               spacing_m=dx, spread_ms=rm.spread_ms if rm.layers else 0.0)
    curves, adv_only, n_out = [], [], []
    for tgt, (a_map, c_map) in zip(targets, adv, strict=True):
        sel = None
        if tgt is not None and not tgt.night and tgt.mask is not None:
            sel = (cur.mask != 255) & (tgt.mask != 255) & geom.sky
        if sel is None or not sel.any():
            curves.append(np.full(nk, np.nan))
            adv_only.append(np.nan)
            n_out.append(0)
            continue
        a_img = geom.projector.to_image(a_map)[sel]
        c_img = np.nan_to_num(geom.projector.to_image(c_map))[sel]
        if not rm.layers:
            c_img = np.zeros_like(c_img)  # no vector: persistence
        per = (cur.mask[sel] == 1).astype(np.float32)
        obs = tgt.mask[sel]
        curves.append(agreement_curve(per, a_img, c_img, obs))
        adv_only.append(float(curves[-1][-1]))
        n_out.append(int(sel.sum()))
    conf = rm.confidence[np.isfinite(cur.field_map)]
    return PairResult(float(rm.u_ms), float(rm.v_ms), int(rm.n_supporting), len(rm.layers),
                      float(conf.mean()) if conf.size else 0.0, float(dx), curves, adv_only,
                      n_out, [(float(la.u_ms), float(la.v_ms)) for la in rm.layers])


def score_sequence(results, issue_s: np.ndarray, target_s: np.ndarray,
                   cloud_fraction: list[float]) -> dict:
    """QC (table 4.1 level 2), causal weights and mean agreements of a folder's pairs.

    ``results``: :class:`skycast.motion.folder.PairResult` in time order; ``issue_s`` (n,),
    ``target_s`` (n, horizons) [s] (NaN: no target); ``cloud_fraction`` of each issue image.
    """
    from skycast.motion.blend import N_CANDIDATES, candidate_weights, causal_weights
    from skycast.motion.filter import CMVFilter

    n = len(results)
    nh = target_s.shape[1] if target_s.ndim == 2 else 0
    screened = np.zeros(n, bool)
    filt = CMVFilter()
    last = None
    for i, r in enumerate(results):
        u, v = r.u_ms, r.v_ms
        if last is not None and r.layers_ms:  # like with like: the layer nearest the state
            u, v = min(r.layers_ms, key=lambda x: np.hypot(x[0] - last[0], x[1] - last[1]))
        uf, vf, fl = filt.update(issue_s[i], u, v, n_raw=r.n_vectors,
                                 cloud_fraction=cloud_fraction[i])
        if np.isfinite(uf):
            last = (uf, vf)
        screened[i] = (fl & ~32) != 0
    out = {k: [] for k in ("advected", "persistence", "advection_only", "n_pairs",
                           "weight_mean", "share_advected")}
    prev_pick = np.zeros(n, dtype=int)
    for j in range(nh):
        cur = np.array([r.curves[j] for r in results], float).reshape(n, N_CANDIDATES)
        cur[screened] = cur[screened][:, :1]
        aonly = np.array([r.advection_only[j] for r in results], float)
        aonly[screened] = cur[screened, 0]
        pick = causal_weights(issue_s, target_s[:, j], cur, fallback=prev_pick)
        prev_pick = pick
        got = np.isfinite(cur[:, 0])
        k = int(got.sum())
        out["n_pairs"].append(k)
        if k == 0:
            for key in ("advected", "persistence", "advection_only", "weight_mean",
                        "share_advected"):
                out[key].append(float("nan"))
            continue
        blended = cur[np.arange(n), pick]
        out["advected"].append(float(blended[got].mean()))
        out["persistence"].append(float(cur[got, 0].mean()))
        out["advection_only"].append(float(aonly[got].mean()))
        out["weight_mean"].append(float(candidate_weights()[pick[got]].mean()))
        out["share_advected"].append(float((pick[got] > 0).mean()))
    out["n_screened"] = int(screened.sum())
    return out
