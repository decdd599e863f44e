"""The cloud-detection method registry and its call contract (seed section 4.2).

Every method registered in :data:`METHODS` is called as::

    classes = method(image, *, sky=None, encoding="display", geometry=None, **options)

Inputs
------
image : ndarray, shape (h, w, 3)
    RGB, band order R, G, B. ``encoding="display"``: 8-bit camera codes 0-255 (JPEG/PNG, any
    integer or float dtype); ``encoding="linear"``: HDR radiance in any positive unit (the
    archive's ``image * scale_factor``), NaN for missing pixels.
sky : ndarray (h, w) bool, optional
    Pixels to classify; the rest are 255. Default: every finite pixel.
geometry : :class:`SolarGeometry`, optional
    Pixel zenith and azimuth [deg] from a calibration (``CameraModel.view_directions``) and the
    sun's zenith and azimuth [deg]. Methods with ``needs_geometry`` raise
    :class:`GeometryRequiredError` without it; the others ignore it.
options
    Method tuning keywords (keyword-only; see each method).

Output
------
ndarray (h, w) uint8 of class codes: 0 clear, 1 thin cloud, 2 thick cloud, 255 not sky
(outside ``sky``, missing, or the sun disc). Compared with binary labels, thin and thick both
count as cloud (:func:`binary_cloud`).

Methods
-------
``rbr``, ``nrbr``, ``saturation``: fixed thresholds (:mod:`skycast.detect.thresholds`);
``hyta``: hybrid fixed / minimum-cross-entropy threshold (Li et al. 2011); ``csl``: the
clear-sky library of sections 4.2.2-4.2.4 (needs geometry and a library, option
``library=``); ``learned``: the gradient-boosted classifier shipped with the package
(:mod:`skycast.detect.learned`; colour features only); ``learned_hdr``: the gradient-boosted
classifier of HDR radiance with the pixel and solar geometry (linear encoding only, needs
geometry, option ``model=``; :func:`encodings` names the encodings a method accepts);
``adaptive``: per-camera and per-image thresholds (:mod:`skycast.detect.adaptive`; options
``reference=`` from :func:`folder_options`, ``sun_mask=``); ``auto``: the method
:func:`auto_method` picks for the input (``adaptive`` for 8-bit images and wherever geometry
or a library is missing, ``csl`` for HDR with both), the default of ``skycast detect-folder``.
:data:`DEFAULT_METHOD` (``hyta``) is what the other folder stages (motion, forecast) call
when none is named; it needs neither calibration nor solar geometry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from skycast.detect import CLEAR, NOT_SKY, THICK, THIN
from skycast.detect import thresholds as _thr
from skycast.errors import BadInputError
from skycast.registry import Registry

__all__ = ["METHODS", "DEFAULT_METHOD", "SolarGeometry", "GeometryRequiredError",
           "get_method", "detect", "cloud_fraction", "binary_cloud", "needs_geometry",
           "encodings", "auto_method", "folder_options"]

METHODS: Registry[Callable[..., np.ndarray]] = Registry("detect", "cloud detection method")

DEFAULT_METHOD = "hyta"
"""The detection method of the folder stages that do not name one (motion-folder,
forecast-folder): no calibration, no geometry, published parameters (Li et al. 2011).
``skycast detect-folder`` defaults to ``auto`` (docs/DETECT.md)."""


class GeometryRequiredError(BadInputError):
    """A method that needs calibration and solar geometry was called without them."""


@dataclass(frozen=True)
class SolarGeometry:
    """Per-pixel view directions and the sun position of one image.

    Attributes
    ----------
    zenith_deg, azimuth_deg : ndarray (h, w) float
        View direction of each pixel [deg], NaN outside the sky.
    sun_zenith_deg, sun_azimuth_deg : float
        Sun position [deg].
    calibration_id : str, optional
        Id of the calibration the directions came from (provenance).
    view : skycast.geometry.rays.ViewVectors, optional
        The same directions as unit vectors, computed once per camera and shared by its
        images (the scattering angle then takes the chord form).
    """

    zenith_deg: np.ndarray
    azimuth_deg: np.ndarray
    sun_zenith_deg: float
    sun_azimuth_deg: float
    calibration_id: str | None = None
    view: Any = None

    def scattering_deg(self) -> np.ndarray:
        """Sun-pixel (scattering) angle of every pixel [deg], (h, w) float32."""
        if self.view is not None:
            return self.view.scattering_deg(self.sun_zenith_deg,
                                            self.sun_azimuth_deg).astype(np.float32)
        from skycast.geometry.rays import scattering_angle_deg

        return scattering_angle_deg(self.zenith_deg, self.azimuth_deg, self.sun_zenith_deg,
                                    self.sun_azimuth_deg).astype(np.float32)

    def _near_sun_by_zenith(self, max_deg: float) -> np.ndarray:
        """:meth:`near_sun` without view vectors (its docstring)."""
        from skycast.geometry.rays import scattering_angle_deg

        zen = np.asarray(self.zenith_deg)
        az = np.asarray(self.azimuth_deg)
        if zen.shape != az.shape or zen.size < 4096:
            with np.errstate(invalid="ignore"):
                return self.scattering_deg() < max_deg
        sz = float(self.sun_zenith_deg)
        with np.errstate(invalid="ignore"):
            cand = np.flatnonzero(np.abs(zen.ravel() - sz) <= max_deg + 1e-3)
        out = np.zeros(zen.shape, bool)
        if cand.size:
            chi = scattering_angle_deg(zen.ravel()[cand], az.ravel()[cand], sz,
                                       self.sun_azimuth_deg).astype(np.float32)
            with np.errstate(invalid="ignore"):
                out.ravel()[cand[chi < max_deg]] = True
        return out

    def near_sun(self, max_deg: float) -> np.ndarray:
        """(h, w) bool: ``scattering_deg() < max_deg``. With :attr:`view` the angle is computed
        only for the pixels whose vertical component is close enough to the sun's to be
        within ``max_deg`` (the chord ``|v - s|`` is at least ``|v_z - s_z|``), so the same
        pixels at a fraction of the cost. Without :attr:`view` the angle takes the haversine
        form of :meth:`scattering_deg` only on the pixels whose zenith angle is within
        ``max_deg`` (and a margin) of the sun's (the angle between two directions is at least
        the difference of their zenith angles): the same formula on the same values, so the
        same pixels as the whole image's angles."""
        if self.view is None:
            return self._near_sun_by_zenith(float(max_deg))
        from skycast.geometry.rays import directions

        vz = self.view.components[2]
        sz = float(directions(float(self.sun_zenith_deg), float(self.sun_azimuth_deg))[2])
        chord = 2.0 * np.sin(np.radians(min(float(max_deg), 180.0)) / 2.0) * 1.01 + 1e-6
        with np.errstate(invalid="ignore"):
            cand = np.flatnonzero(np.abs(vz.ravel() - sz) <= chord)
        out = np.zeros(self.view.shape, bool)
        if cand.size:
            chi = self.view.scattering_deg(self.sun_zenith_deg, self.sun_azimuth_deg,
                                           index=cand)
            with np.errstate(invalid="ignore"):
                out.ravel()[cand[chi.astype(np.float32) < max_deg]] = True
        return out


_BOTH = ("display", "linear")


def _needs(flag: bool, *, encodings: tuple[str, ...] = _BOTH):
    def deco(fn):
        fn.needs_geometry = flag
        fn.encodings = encodings
        return fn
    return deco


def needs_geometry(name: str) -> bool:
    """Whether the method ``name`` needs calibration and solar geometry."""
    return bool(getattr(get_method(name), "needs_geometry", False))


@METHODS.register("rbr")
@_needs(False)
def _rbr(image, *, sky=None, encoding="display", geometry=None, **options):
    """Fixed red-blue-ratio thresholds (seed 4.2.1; R / B = 0.6 for 8-bit images)."""
    return _thr.detect_rbr(image, sky=sky, encoding=encoding, **options)


@METHODS.register("nrbr")
@_needs(False)
def _nrbr(image, *, sky=None, encoding="display", geometry=None, **options):
    """Fixed thresholds on (B - R) / (B + R) (Li et al. 2011)."""
    return _thr.detect_nrbr(image, sky=sky, encoding=encoding, **options)


@METHODS.register("saturation")
@_needs(False)
def _saturation(image, *, sky=None, encoding="display", geometry=None, **options):
    """Fixed thresholds on the saturation of eq. 4.1."""
    return _thr.detect_saturation(image, sky=sky, encoding=encoding, **options)


@METHODS.register("hyta")
@_needs(False)
def _hyta(image, *, sky=None, encoding="display", geometry=None, **options):
    """Hybrid fixed / minimum-cross-entropy threshold (Li et al. 2011); no calibration."""
    return _thr.detect_hyta(image, sky=sky, encoding=encoding, **options)


@METHODS.register("csl")
@_needs(True)
def _csl(image, *, sky=None, encoding="display", geometry=None, library=None, **options):
    """Clear-sky library with haze correction, thin and thick thresholds (seed 4.2.2-4.2.4)."""
    if geometry is None:
        raise GeometryRequiredError(
            "method csl", "needs solar geometry: pixel zenith/azimuth from a calibration and "
            "the sun position (use a method without geometry, e.g. 'learned' or 'hyta', for "
            "images without calibration and time)")
    if library is None:
        raise GeometryRequiredError("method csl", "needs a clear-sky library (library=...)")
    from skycast.detect.csl import detect_csl

    return detect_csl(image, library, geometry, sky=sky, encoding=encoding, **options)


@METHODS.register("learned")
@_needs(False)
def _learned(image, *, sky=None, encoding="display", geometry=None, model=None, **options):
    """Gradient-boosted per-pixel classifier trained on twin truth (colour and texture)."""
    from skycast.detect.learned import detect_learned

    return detect_learned(image, sky=sky, encoding=encoding, model=model, **options)


@METHODS.register("learned_hdr")
@_needs(True, encodings=("linear",))
def _learned_hdr(image, *, sky=None, encoding="linear", geometry=None, model=None, **options):
    """Gradient-boosted classifier of HDR radiance with geometry, trained on twin truth."""
    if geometry is None:
        raise GeometryRequiredError(
            "method learned_hdr", "needs solar geometry: pixel zenith/azimuth from a "
            "calibration and the sun position (use 'learned' or 'hyta' for images without "
            "calibration and time)")
    from skycast.detect.learned import detect_learned_hdr

    return detect_learned_hdr(image, sky=sky, encoding=encoding, model=model,
                              zenith_deg=geometry.zenith_deg, azimuth_deg=geometry.azimuth_deg,
                              sun_zenith_deg=geometry.sun_zenith_deg,
                              sun_azimuth_deg=geometry.sun_azimuth_deg, **options)


ADAPTIVE_LINEAR_DEFAULT = 0.176
"""The adaptive method's fixed threshold on (B - R) / (B + R) for linear radiance (R / B =
0.70 of :data:`skycast.detect.thresholds.DEFAULT_THRESHOLDS`)."""


@METHODS.register("adaptive")
@_needs(False)
def _adaptive(image, *, sky=None, encoding="display", geometry=None, reference=None,
              **options):
    """Per-camera and per-image thresholds on (B - R) / (B + R), thin / thick by the ratio's
    depth below the threshold (:mod:`skycast.detect.adaptive`); no calibration."""
    from skycast.detect.adaptive import detect_adaptive

    if encoding == "linear":
        options.setdefault("default", ADAPTIVE_LINEAR_DEFAULT)
    for k in _FOLDER_KEYS:  # the camera reference's options (folder_options), not per image
        options.pop(k, None)
    return detect_adaptive(image, sky=sky, encoding=encoding, reference=reference, **options)


_FOLDER_KEYS = ("max_camera_shift", "min_images", "clear_fraction")
"""Options of ``adaptive`` that shape the camera reference (:func:`folder_options`)."""


def auto_method(*, encoding: str = "display", geometry: SolarGeometry | None = None,
                library=None) -> str:
    """The method ``auto`` runs for an input: ``csl`` for linear (HDR) images with a
    calibration, the sun position and a clear-sky library; ``adaptive`` otherwise (8-bit
    JPEG / PNG from any camera, or no geometry). Chosen on the held-out sources of
    docs/DETECT.md: ``adaptive`` is the most accurate on every real source and stays within
    reach of the best on the twin; ``csl`` is kept where the seed's library exists (the twin
    acceptance days) and ``learned_hdr`` (best on the twin) has no real HDR check."""
    if encoding == "linear" and geometry is not None and library is not None:
        return "csl"
    return "adaptive"


@METHODS.register("auto")
@_needs(False)
def _auto(image, *, sky=None, encoding="display", geometry=None, library=None, **options):
    """The best method for the input it has (:func:`auto_method`)."""
    name = auto_method(encoding=encoding, geometry=geometry, library=library)
    if name == "csl":
        options.pop("reference", None)
        options.pop("sun_mask", None)
        return _csl(image, sky=sky, encoding=encoding, geometry=geometry, library=library,
                    **options)
    return _adaptive(image, sky=sky, encoding=encoding, geometry=geometry, **options)


def folder_options(method: str, images, skies, *, encoding: str = "display",
                   **options) -> list[dict]:
    """Per-image options a method needs from the rest of its folder: for ``adaptive`` and
    ``auto`` the camera reference (:func:`skycast.detect.adaptive.camera_reference`) of the
    images of the same size (one camera), unless ``reference`` is given; ``{}`` for the
    others. ``skies``: the pixels of each image to sample (sun left out)."""
    images = list(images)
    if method not in ("adaptive", "auto") or "reference" in options:
        return [{} for _ in images]
    from skycast.detect.adaptive import ADAPTIVE_DEFAULTS, camera_reference, reference_sample

    kw = {k: options[k] for k in ("default", "max_camera_shift", "min_images", "clear_fraction")
          if k in options}
    if encoding == "linear":
        kw.setdefault("default", ADAPTIVE_LINEAR_DEFAULT)
    kw.setdefault("default", ADAPTIVE_DEFAULTS["default"])
    samples = [reference_sample(im, sk, encoding=encoding, n=5000, with_brightness=True)
               for im, sk in zip(images, skies, strict=True)]
    by_size: dict[tuple[int, int], list[int]] = {}
    for k, im in enumerate(images):
        by_size.setdefault(tuple(np.asarray(im).shape[:2]), []).append(k)
    out: list[dict] = [{} for _ in images]
    for idx in by_size.values():
        ref = camera_reference([samples[k] for k in idx], **kw)
        for k in idx:
            out[k] = {"reference": ref}
    return out



def encodings(name: str) -> tuple[str, ...]:
    """The image encodings the method ``name`` accepts (``display``, ``linear``)."""
    return tuple(getattr(get_method(name), "encodings", _BOTH))


def get_method(name: str) -> Callable[..., np.ndarray]:
    """The detection method registered as ``name`` (unknown names list the valid ones)."""
    return METHODS.get(name)


def detect(image: np.ndarray, method: str = DEFAULT_METHOD, *, sky: np.ndarray | None = None,
           encoding: str = "display", geometry: SolarGeometry | None = None,
           sun_mask_deg: float | None = 2.5, **options: Any) -> np.ndarray:
    """Run a registered method, then mark the sun disc (within ``sun_mask_deg`` of the sun,
    when ``geometry`` is given) as 255. Same contract as the methods (module docstring)."""
    fn = get_method(method)
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] < 3:
        raise BadInputError("image", f"expected an RGB image (h, w, 3), got shape {img.shape}")
    if sky is not None and np.asarray(sky).shape != img.shape[:2]:
        raise BadInputError("sky mask", f"shape {np.asarray(sky).shape} does not match the "
                            f"image {img.shape[:2]}")
    out = fn(img, sky=sky, encoding=encoding, geometry=geometry, **options)
    if geometry is not None and sun_mask_deg:
        out[geometry.near_sun(sun_mask_deg)] = NOT_SKY
    return out


def binary_cloud(classes: np.ndarray) -> np.ndarray:
    """(h, w) uint8: 1 where thin or thick cloud, 0 clear, 255 not sky (for binary labels)."""
    c = np.asarray(classes)
    out = np.where((c == THIN) | (c == THICK), 1, 0).astype(np.uint8)
    out[c == NOT_SKY] = NOT_SKY
    return out


def cloud_fraction(classes: np.ndarray) -> dict[str, float]:
    """Cloud fraction of the sky pixels: ``total``, ``thin``, ``thick`` [1] (NaN: no sky)."""
    c = np.asarray(classes)
    n = int(np.count_nonzero(c != NOT_SKY))
    if n == 0:
        return {"total": float("nan"), "thin": float("nan"), "thick": float("nan"),
                "clear": float("nan")}
    thin = np.count_nonzero(c == THIN) / n
    thick = np.count_nonzero(c == THICK) / n
    return {"total": float(thin + thick), "thin": float(thin), "thick": float(thick),
            "clear": float(np.count_nonzero(c == CLEAR) / n)}
