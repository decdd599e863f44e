"""A learned per-pixel cloud classifier (gradient-boosted trees, beyond the seed).

The model is a LightGBM multiclass booster (classes 0 clear, 1 thin, 2 thick) over a subset
(named in the model's sidecar) of the geometry-free features of
:func:`skycast.detect.features.colour_features`. The shipped model uses the colour features
only (red-blue ratio, normalised ratio, saturation of eq. 4.1, B / G and the RBR averaged
over 15 px): texture and brightness features scored higher on twin frames and lower on real
labelled patches. It needs neither a calibration nor solar geometry.

**Resolution.** Features are computed and classified on a copy whose longest side is at most
``run_px`` (the model's sidecar; 200 px for the shipped model, area-averaged); the classes are
brought back to the input size by nearest-neighbour upsampling (a 1748 x 1748 image runs at
200 x 200).

**The shipped model** (``skycast/detect/models/learned_twin.txt``, LightGBM's text format, no
pickle; read by :func:`skycast.storage.models.load_learned_model`, since this package does no
file I/O) is trained on synthetic-twin truth only (:mod:`skycast.detect.training`), rendered
through randomised 8-bit camera responses (:func:`skycast.twin.tone.random_tone`) so that it
does not depend on one camera. Its sidecar JSON (``learned_twin.json``) records the features,
the run resolution, the LightGBM version, the training set and the command that retrains it
(``skycast detect-train``). Real labelled images with non-commercial licences (SWIMSEG /
SWIMCAT) are used only to evaluate it.

Linear (HDR) input is first given the standard display response of
:func:`skycast.twin.tone.camera_tone` (saturation 1, auto exposure), so the same model serves
both encodings.

References
----------
Ke, G., Meng, Q., Finley, T., et al. (2017). LightGBM: a highly efficient gradient boosting
decision tree. Advances in Neural Information Processing Systems 30, 3146-3154.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from skycast.detect import NOT_SKY
from skycast.detect.features import (
    FEATURE_NAMES,
    HDR_FEATURE_NAMES,
    colour_features,
    hdr_features,
)
from skycast.errors import BadInputError, ConfigError

__all__ = ["RUN_PX", "HDR_RUN_PX", "LearnedModel", "detect_learned", "detect_learned_hdr",
           "features_at_run_resolution", "hdr_features_at_run_resolution", "to_display"]

RUN_PX = 400
"""Longest side of the image the learned classifier runs on [px]."""

HDR_RUN_PX = 320
"""Default longest side of the image the HDR classifier runs on [px]."""

KINDS = {"colour": FEATURE_NAMES, "hdr": HDR_FEATURE_NAMES}
"""Model kinds (sidecar ``kind``) and the feature names their models may use: ``colour``
(:func:`detect_learned`, geometry-free, either encoding) and ``hdr``
(:func:`detect_learned_hdr`, linear radiance with geometry)."""


@dataclass
class LearnedModel:
    """A loaded booster with its metadata.

    Attributes
    ----------
    booster : lightgbm.Booster
    meta : dict
        Sidecar metadata: ``features``, ``run_px``, ``lightgbm_version``, ``training``.
    path : str
    """

    booster: Any
    meta: dict
    path: str

    @property
    def run_px(self) -> int:
        """Run resolution [px]: the sidecar's, else :data:`RUN_PX` (colour) or
        :data:`HDR_RUN_PX` (hdr)."""
        return int(self.meta.get("run_px", HDR_RUN_PX if self.kind == "hdr" else RUN_PX))

    @property
    def kind(self) -> str:
        """``colour`` or ``hdr`` (:data:`KINDS`; sidecars without ``kind`` are ``colour``)."""
        return str(self.meta.get("kind", "colour"))

    @property
    def columns(self) -> list[int]:
        """Indices of the model's features in its kind's feature names (all when
        unspecified)."""
        all_names = KINDS[self.kind]
        names = self.meta.get("features") or list(all_names)
        return [all_names.index(n) for n in names]

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        """Class probabilities (n, 3) of feature rows (n, n_features), one thread."""
        return self.booster.predict(x, num_threads=1)

    @classmethod
    def from_text(cls, text: str, meta: dict | None = None, *,
                  source: str = "<memory>") -> LearnedModel:
        """A model from LightGBM's model text and its sidecar metadata.

        Without ``meta`` the features are the booster's own feature names and the run
        resolution :data:`RUN_PX`.

        Raises
        ------
        ConfigError
            Features not among :data:`~skycast.detect.features.FEATURE_NAMES`, or a
            LightGBM major version other than the one that wrote the model.
        """
        import lightgbm

        booster = lightgbm.Booster(model_str=text)
        meta = dict(meta) if meta else {"features": booster.feature_name(),
                                        "lightgbm_version": lightgbm.__version__}
        _check_version(meta, source)
        kind = str(meta.get("kind", "colour"))
        if kind not in KINDS:
            raise ConfigError(f"{source}: model kind {kind!r} is not one of {sorted(KINDS)}")
        names = KINDS[kind]
        unknown = [f for f in meta.get("features", ()) if f not in names]
        if unknown or not meta.get("features"):
            raise ConfigError(f"{source}: model features {meta.get('features')} are not among "
                              f"this version's {list(names)}; retrain with "
                              "`skycast detect-train`")
        return cls(booster, meta, source)


def _check_version(meta: dict, path: str) -> None:
    import lightgbm

    want = str(meta.get("lightgbm_version", ""))
    have = lightgbm.__version__
    if want.split(".")[:1] != have.split(".")[:1]:
        raise ConfigError(f"{path}: model written by LightGBM {want}, this is {have} (major "
                          "versions differ); retrain with `skycast detect-train`")


def to_display(image: np.ndarray, *, encoding: str, sky: np.ndarray | None = None
               ) -> np.ndarray:
    """0-255 float32 display values of an image of either encoding (module docstring)."""
    if encoding == "display":
        return np.asarray(image, dtype=np.float32)[..., :3]
    from skycast.twin.tone import CameraTone, camera_tone

    x = np.asarray(image, dtype=np.float32)[..., :3]
    return 255.0 * camera_tone(x, CameraTone(saturation=1.0, key=0.25, contrast=0.1),
                               valid=sky)


def _resize(a: np.ndarray, size: tuple[int, int], *, nearest: bool = False) -> np.ndarray:
    import cv2

    w, h = size
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_AREA
    return cv2.resize(np.ascontiguousarray(a), (w, h), interpolation=interp)


def features_at_run_resolution(image: np.ndarray, sky: np.ndarray | None, *,
                               encoding: str = "display", run_px: int = RUN_PX
                               ) -> tuple[np.ndarray, np.ndarray]:
    """Features (h', w', n) and the sky mask (h', w') on the run-resolution copy."""
    img = to_display(image, encoding=encoding, sky=sky)
    h, w = img.shape[:2]
    sky = np.isfinite(img).all(axis=2) if sky is None else (np.asarray(sky, bool)
                                                            & np.isfinite(img).all(axis=2))
    s = max(h, w) / run_px
    if s > 1:
        size = (max(1, round(w / s)), max(1, round(h / s)))
        img_s = _resize(np.nan_to_num(img), size)
        sky_s = _resize(sky.astype(np.uint8), size, nearest=True).astype(bool)
    else:
        img_s, sky_s = np.nan_to_num(img), sky
    return colour_features(img_s, sky_s, encoding="display"), sky_s


def _classify(m: LearnedModel, feats: np.ndarray, sky_s: np.ndarray,
              shape: tuple[int, int]) -> np.ndarray:
    """Classes of the run-resolution sky pixels (the most probable class), 255 elsewhere,
    upsampled by nearest neighbour to ``shape`` (h, w)."""
    out_s = np.full(sky_s.shape, NOT_SKY, np.uint8)
    rows = feats[sky_s][:, m.columns]
    if rows.size:
        p = m.predict_proba(rows.astype(np.float32))
        out_s[sky_s] = np.argmax(p, axis=1).astype(np.uint8)
    h, w = shape
    return out_s if out_s.shape == (h, w) else _resize(out_s, (w, h), nearest=True)


def detect_learned(image: np.ndarray, *, model: LearnedModel | str | None,
                   sky: np.ndarray | None = None, encoding: str = "display",
                   run_px: int | None = None) -> np.ndarray:
    """Classes (h, w) uint8 of one image with the learned model (module docstring).

    Parameters
    ----------
    image : ndarray (h, w, 3)
    sky : ndarray (h, w) bool, optional
    encoding : {"display", "linear"}
    model : LearnedModel or str
        The model, or LightGBM model text (:meth:`LearnedModel.from_text`); the shipped one is
        :func:`skycast.storage.models.load_learned_model`.
    run_px : int, optional
        Run resolution (default: the model's).

    Raises
    ------
    ConfigError
        Without a model.
    """
    if model is None:
        raise ConfigError("method learned: needs model= (a LearnedModel, e.g. the shipped "
                          "skycast.storage.models.load_learned_model())")
    m = model if isinstance(model, LearnedModel) else LearnedModel.from_text(model)
    img = np.asarray(image)
    h, w = img.shape[:2]
    feats, sky_s = features_at_run_resolution(img, sky, encoding=encoding,
                                              run_px=run_px or m.run_px)
    out = _classify(m, feats, sky_s, (h, w))
    if sky is not None:
        out[~np.asarray(sky, bool)] = NOT_SKY
    return out


def _hdr_model(model) -> LearnedModel:
    if model is None:
        raise ConfigError("method learned_hdr: needs model= (a LearnedModel, e.g. the shipped "
                          "skycast.storage.models.load_learned_model(name='learned_hdr_twin'))")
    m = model if isinstance(model, LearnedModel) else LearnedModel.from_text(model)
    if m.kind != "hdr":
        raise ConfigError(f"method learned_hdr: {m.path} is a {m.kind!r} model, not an 'hdr' "
                          "one (use method 'learned' with it)")
    return m


def hdr_features_at_run_resolution(image: np.ndarray, sky: np.ndarray | None,
                                   zenith_deg: np.ndarray, azimuth_deg: np.ndarray,
                                   sun_zenith_deg: float, sun_azimuth_deg: float, *,
                                   run_px: int = HDR_RUN_PX
                                   ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~skycast.detect.features.hdr_features` (h', w', 19) and the sky mask (h', w')
    on a copy whose longest side is at most ``run_px``: radiance area-averaged (missing
    pixels left out of the average), view directions and sky mask by nearest neighbour (a
    direction is never averaged across the 0/360 deg azimuth seam)."""
    img = np.asarray(image, dtype=np.float32)[..., :3]
    h, w = img.shape[:2]
    fin = np.isfinite(img).all(axis=2)
    sky = fin if sky is None else (np.asarray(sky, bool) & fin)
    zen = np.asarray(zenith_deg, np.float32)
    az = np.asarray(azimuth_deg, np.float32)
    s = max(h, w) / run_px
    if s > 1:
        size = (max(1, round(w / s)), max(1, round(h / s)))
        wgt = sky.astype(np.float32)
        num = _resize(np.where(sky[..., None], img, 0.0).astype(np.float32), size)
        den = _resize(wgt, size)
        with np.errstate(invalid="ignore", divide="ignore"):
            img_s = np.where(den[..., None] > 1e-6, num / den[..., None], np.nan)
        sky_s = _resize(sky.astype(np.uint8), size, nearest=True).astype(bool)
        sky_s &= np.isfinite(img_s).all(axis=2)
        zen = _resize(zen, size, nearest=True)
        az = _resize(az, size, nearest=True)
    else:
        img_s, sky_s = img, sky
    sky_s = sky_s & np.isfinite(zen)
    return hdr_features(img_s, sky_s, zen, az, sun_zenith_deg, sun_azimuth_deg), sky_s


def detect_learned_hdr(image: np.ndarray, *, model: LearnedModel | str | None,
                       zenith_deg: np.ndarray, azimuth_deg: np.ndarray,
                       sun_zenith_deg: float, sun_azimuth_deg: float,
                       sky: np.ndarray | None = None, encoding: str = "linear",
                       run_px: int | None = None) -> np.ndarray:
    """Classes (h, w) uint8 of one HDR image with an ``hdr`` learned model.

    The features (:func:`~skycast.detect.features.hdr_features`) combine colour ratios of the
    linear radiance with the pixel zenith and scattering angles and the solar zenith angle
    (the variables of the clear-sky library, seed sections 4.2.2-4.2.3) and with clear-sky
    references taken from the image itself, per ring of scattering angle; the shipped model
    is trained on synthetic-twin HDR frames only (:mod:`skycast.detect.training_hdr`). It
    runs on a copy at most ``run_px`` on its longest side (default: the model's; 320 px for
    the shipped one) and the classes are upsampled back by nearest neighbour.

    Parameters
    ----------
    image : ndarray (h, w, 3)
        Linear radiance in any unit (the archive's ``image * scale_factor``), NaN missing.
    model : LearnedModel or str
        An ``hdr`` model, or its LightGBM text with the booster's feature names.
    zenith_deg, azimuth_deg : ndarray (h, w)
        Pixel view directions [deg] from a calibration, NaN outside the sky.
    sun_zenith_deg, sun_azimuth_deg : float
        Sun position [deg].
    sky : ndarray (h, w) bool, optional
    encoding : {"linear"}
        8-bit display codes are refused (their tone curve is not linear in radiance).

    Raises
    ------
    BadInputError
        ``encoding`` other than ``linear``; view directions of another shape than the image.
    ConfigError
        No model, or a model that is not of kind ``hdr``.
    """
    if encoding != "linear":
        raise BadInputError("method learned_hdr", f"needs linear HDR radiance (encoding "
                            f"'linear'), got {encoding!r}; for 8-bit images use 'learned', "
                            "'hyta' or 'csl'")
    m = _hdr_model(model)
    img = np.asarray(image)
    h, w = img.shape[:2]
    if np.shape(zenith_deg) != (h, w) or np.shape(azimuth_deg) != (h, w):
        raise BadInputError("method learned_hdr", f"view directions of shape "
                            f"{np.shape(zenith_deg)} do not match the image {(h, w)}")
    feats, sky_s = hdr_features_at_run_resolution(
        img, sky, zenith_deg, azimuth_deg, sun_zenith_deg, sun_azimuth_deg,
        run_px=run_px or m.run_px)
    out = _classify(m, feats, sky_s, (h, w))
    valid = np.isfinite(np.asarray(zenith_deg))
    if sky is not None:
        valid &= np.asarray(sky, bool)
    out[~valid] = NOT_SKY
    return out
