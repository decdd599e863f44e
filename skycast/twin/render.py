"""Rendering the twin's sky through the camera model, and the two sensor models.

1. :func:`prepare_camera` builds the true :class:`skycast.camera.model.CameraModel` of a
   :class:`~skycast.twin.scene.TwinCamera` (projection of eq. 3.8, residual radial polynomial of
   eq. 3.9, decentering of eq. 3.12, tilt, rotation, principal point) and back-projects every
   pixel once.
2. :func:`trace_radiance` follows each pixel's ray up through the cloud layers (top layer
   composited last-in-front), on a clear sky of :mod:`skycast.twin.sky` with the solar aureole
   and the sun disc, and returns (R, G, B) radiance [W m-2 sr-1] and the optical depth met.
3. :func:`add_stray_light` adds the veiling glare and the ghost reflections of the sun that lie
   on the line through the sun and the image centre (seed section 2.5.7: about +12 %).
4. Sensors: :func:`expose_usi` makes the USI-like bracket of three 12-bit raw Bayer frames
   (t, 4t, 16t; seed section 2.5) with shot noise, read noise, dark bias with column fixed
   pattern and two A/D halves, PRNU and vertical smear in the sun's columns (worse in red);
   :func:`expose_tsi` makes the TSI-like 8-bit JPEG with lower dynamic range and a shadowband.

Sensor figures (seed chapter 2, TWIN-NOTES): gain 0.174 counts per electron, full well
23,600 e-, dark bias about 40 counts (32-47), read noise 3.6 counts (61 dB single-exposure
dynamic range), TSI at most 48 dB.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skycast.camera.model import CameraModel
from skycast.geometry.projections import g_forward
from skycast.geometry.rays import layer_intersection
from skycast.twin.clouds import cloud_transmissivity
from skycast.twin.scene import TwinCamera
from skycast.twin.sky import (
    SUN_RADIUS_DEG,
    aureole_radiance,
    clear_sky_radiance,
    cloud_radiance,
    rgb_from_rbr,
)
from skycast.twin.world import SkyState

__all__ = [
    "USI_GAIN_COUNTS_PER_E",
    "USI_FULL_WELL_E",
    "USI_READ_NOISE_COUNTS",
    "USI_SENSITIVITY",
    "camera_model",
    "CameraView",
    "prepare_camera",
    "Trace",
    "trace_radiance",
    "add_stray_light",
    "shadowband_mask",
    "fixed_pattern",
    "vignetting",
    "bayer_channels",
    "expose_usi",
    "expose_tsi",
]

USI_GAIN_COUNTS_PER_E = 0.174
USI_FULL_WELL_E = 23_600.0
USI_READ_NOISE_COUNTS = 3.6
USI_FULL_SCALE = 4095
USI_SENSITIVITY = 1.6e4
"""Electrons per (W m-2 sr-1 s): a white Lambertian surface under 1000 W m-2 reaches about
65 % of full scale in the 3 ms exposure, so bright cloud fits the shortest exposure."""
USI_SMEAR_S = 2.0e-9
"""Effective vertical-transfer time per row of the interline CCD [s] (smear = column sum x it)."""
SMEAR_CHANNEL_WEIGHT = np.array([1.6, 1.0, 0.7], dtype=np.float32)
"""Smear relative weight of R, G, B (longer wavelengths reach the vertical register more)."""
TSI_WHITE_RADIANCE = 260.0
"""Radiance that maps to 255 in the TSI-like JPEG [W m-2 sr-1]."""
TSI_DYNAMIC_RANGE_DB = 48.0
CLOUD_MIN_OPTICAL_DEPTH = 0.1
"""Truth: a pixel (or layer) is cloudy where its footprint-averaged optical depth reaches this."""


def camera_model(cam: TwinCamera) -> CameraModel:
    """The true camera model of a twin camera (with its backward model fitted if distorted)."""
    x0, y0 = cam.principal_point
    alpha = cam.horizon_radius_px / float(g_forward(np.pi / 2, cam.projection))
    k = tuple(cam.radial_k) + (0.0,) * (8 - len(cam.radial_k))
    p = tuple(cam.decentering_p) + (0.0,) * (4 - len(cam.decentering_p))
    model = CameraModel(
        projection=cam.projection, image_size=cam.image_size, alpha_x_px=alpha,
        alpha_y_px=alpha, skew=0.0, x0_px=x0, y0_px=y0, rotation_deg=cam.rotation_deg,
        tilt_deg=cam.tilt_deg, tilt_azimuth_deg=cam.tilt_azimuth_deg, mirrored=cam.is_mirrored,
        k=k if any(k) else (), p=p if any(p) else (),
    )
    if any(k) or any(p):
        model = model.with_backward_fit()
    return model


@dataclass(frozen=True)
class CameraView:
    """A camera with every pixel's world direction (computed once).

    Attributes
    ----------
    camera : TwinCamera
    model : CameraModel
    zenith_deg, azimuth_deg : ndarray (h, w) float32, NaN outside the sky (zenith >= 90)
    valid : ndarray (h, w) bool, pixels that see the sky
    deg_per_px : float, angular size of a pixel at the principal point [deg]
    """

    camera: TwinCamera
    model: CameraModel
    zenith_deg: np.ndarray
    azimuth_deg: np.ndarray
    valid: np.ndarray
    deg_per_px: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape

    def sun_pixel(self, state: SkyState) -> tuple[float, float]:
        """(x, y) of the sun centre [px]; NaN when outside the field of view."""
        x, y = self.model.project(np.array(state.sun_zenith_deg), np.array(state.sun_azimuth_deg))
        return float(x), float(y)


def prepare_camera(cam: TwinCamera) -> CameraView:
    """Back-project every pixel of ``cam`` (eq. 3.13-3.18 via the camera model)."""
    model = camera_model(cam)
    w, h = cam.image_size
    zen, az = model.view_directions(h, w)
    valid = np.isfinite(zen) & (zen < 90.0)
    zen = np.where(valid, zen, np.nan).astype(np.float32)
    az = np.where(valid, az, np.nan).astype(np.float32)
    deg_per_px = float(np.degrees(1.0 / (model.alpha_x_px * 1.0)))
    return CameraView(cam, model, zen, az, valid, deg_per_px)


@dataclass(frozen=True)
class Trace:
    """Result of :func:`trace_radiance` on the valid pixels (flattened, in ``view.valid`` order).

    Attributes
    ----------
    rgb : (n, 3) float32 radiance [W m-2 sr-1]
    tau : (n,) float32 vertical optical depth summed over the layers the ray crosses, each
        averaged over the pixel's footprint on the layer
    lowest_height_m : (n,) float32 base height of the lowest layer on the ray with at least
        :data:`CLOUD_MIN_OPTICAL_DEPTH` (NaN: none)
    chi_deg : (n,) float32 scattering angle to the sun
    sun_disc : (n,) bool pixels on the (rendered) solar disc
    """

    rgb: np.ndarray
    tau: np.ndarray
    lowest_height_m: np.ndarray
    chi_deg: np.ndarray
    sun_disc: np.ndarray


def layer_intersections(view: CameraView, height_m: float, zen=None, az=None):
    """(east, north) [m] where the valid pixels' rays meet a horizontal plane at ``height_m``."""
    zen = view.zenith_deg[view.valid] if zen is None else zen
    az = view.azimuth_deg[view.valid] if az is None else az
    return layer_intersection(view.camera.position_enu_m, np.minimum(zen, 89.5), az, height_m)


def trace_radiance(view: CameraView, state: SkyState, *, haze: float = 0.2) -> Trace:
    """Radiance and optical depth along every valid pixel's ray (module docstring, step 2)."""
    zen = view.zenith_deg[view.valid]
    az = view.azimuth_deg[view.valid]
    rgb, chi = clear_sky_radiance(zen, az, state.sun_zenith_deg, state.sun_azimuth_deg,
                                  state.dhi, haze=haze)
    aur = aureole_radiance(chi, state.dni, haze=haze)
    rgb += rgb_from_rbr(aur, np.float32(0.9))
    r_disc = max(SUN_RADIUS_DEG, 0.75 * view.deg_per_px)
    disc = chi < r_disc
    if disc.any():
        omega = 2.0 * np.pi * (1.0 - np.cos(np.radians(r_disc)))
        rgb[disc] += np.float32(state.dni / omega)
    mu = np.maximum(np.cos(np.radians(zen)), 0.03).astype(np.float32)
    n = zen.size
    taus = []
    layers = sorted(state.layers, key=lambda s: s.layer.base_height_m)
    cz = np.maximum(np.cos(np.radians(np.minimum(zen, 89.5))), 1e-3)
    for snap in layers:
        e, nn = layer_intersections(view, snap.layer.base_height_m, zen, az)
        # footprint of a pixel on the layer: slant range x pixel angle, stretched radially;
        # the optical depth is averaged over it (no aliasing toward the horizon), and the
        # truth uses the same value the image shows
        h = snap.layer.base_height_m - view.camera.position_enu_m[2]
        fp = h * np.radians(view.deg_per_px) / cz**1.5
        taus.append(snap.sample(e, nn, footprint_m=fp))
    tau_total = np.zeros(n, dtype=np.float32)
    lowest = np.full(n, np.nan, dtype=np.float32)
    for snap, t in zip(layers[::-1], taus[::-1], strict=True):  # lowest overrides
        tau_total += t
        lowest = np.where(t >= CLOUD_MIN_OPTICAL_DEPTH, np.float32(snap.layer.base_height_m),
                          lowest)
    mu0 = max(np.cos(np.radians(state.sun_zenith_deg)), 0.02)
    # composite from the top layer down: each lower layer is in front of the ones above it
    for i in range(len(layers) - 1, -1, -1):
        t = taus[i]
        above = np.zeros(n, dtype=np.float32)
        for j in range(i + 1, len(layers)):
            above += taus[j]
        ghi_in = state.ghi * cloud_transmissivity(above)
        dni_in = state.dni * np.exp(-above / mu0)
        dhi_in = np.maximum(ghi_in - dni_in * mu0, 0.0)
        lc = cloud_radiance(t, chi, ghi_in, dni_in, dhi_w_m2=dhi_in)
        att = np.exp(-t / mu)[:, None]
        rgb = rgb * att + (1.0 - att) * lc
    return Trace(rgb.astype(np.float32), tau_total, lowest, chi, disc)


def to_image(view: CameraView, values: np.ndarray, fill=np.nan) -> np.ndarray:
    """Scatter per-valid-pixel values (n, ...) into an image (h, w, ...)."""
    h, w = view.shape
    out = np.full((h, w) + values.shape[1:], fill, dtype=values.dtype)
    out[view.valid] = values
    return out


def add_stray_light(rgb_img: np.ndarray, view: CameraView, state: SkyState, *,
                    level: float = 0.12, sun_transmission: float = 1.0) -> np.ndarray:
    """Veiling glare and sun ghosts (seed section 2.5.7), in place on an (h, w, 3) radiance image.

    A veil of ``level / 4`` of the median radiance of the field of view everywhere in it, and two
    Gaussian ghosts on the line through the sun and the principal point (at -0.5 and -1.0 times
    the sun's offset), each peaking at ``2 level`` of the median radiance, scaled by the sun's
    direct transmission.
    """
    if level <= 0:
        return rgb_img
    valid = view.valid
    sub = rgb_img[::4, ::4][valid[::4, ::4]]  # a 1-in-16 subsample is plenty for the median
    mean = np.nan_to_num(np.nanmedian(sub, axis=0))
    rgb_img[valid] += (0.25 * level * mean).astype(np.float32)
    sx, sy = view.sun_pixel(state)
    if not (np.isfinite(sx) and sun_transmission > 0.01):
        return rgb_img
    x0, y0 = view.model.x0_px, view.model.y0_px
    h, w = view.shape
    sig = 0.04 * view.camera.horizon_radius_px
    amp = (2.0 * level * sun_transmission * mean).astype(np.float32)
    for k in (0.5, 1.0):
        gx, gy = x0 - k * (sx - x0), y0 - k * (sy - y0)
        r0, r1 = max(int(gy - 4 * sig), 0), min(int(gy + 4 * sig) + 2, h)
        c0, c1 = max(int(gx - 4 * sig), 0), min(int(gx + 4 * sig) + 2, w)
        if r0 >= r1 or c0 >= c1:
            continue
        yy, xx = np.ogrid[r0:r1, c0:c1]
        g = np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * sig * sig)).astype(np.float32)
        g *= valid[r0:r1, c0:c1]
        rgb_img[r0:r1, c0:c1] += g[..., None] * amp
    return rgb_img


def shadowband_mask(view: CameraView, sun_azimuth_deg: float, *,
                    half_width_deg: float | None = None) -> np.ndarray:
    """Pixels hidden by a TSI shadowband at the sun's azimuth, (h, w) bool.

    The band is the strip within ``half_width_deg`` of the vertical half-plane through the sun's
    azimuth (from the zenith to the horizon on the sun's side): angular distance ``d`` with
    ``sin d = sin Z |sin(phi - phi_s)|``. With 14.4 deg it hides about 0.7 sr, 14 % of the sky
    below 80 deg zenith (TWIN-NOTES), and always covers the circumsolar region.
    """
    hw = view.camera.shadowband_half_width_deg if half_width_deg is None else half_width_deg
    z = np.radians(view.zenith_deg)
    da = np.radians(view.azimuth_deg - sun_azimuth_deg)
    with np.errstate(invalid="ignore"):
        near = np.sin(z) * np.abs(np.sin(da)) < np.sin(np.radians(hw))
        side = (np.cos(da) > 0) | (z < np.radians(hw))
    return view.valid & near & side


def vignetting(cam: TwinCamera, *, strength: float = 0.3) -> np.ndarray:
    """Relative illumination of the lens, ``1 - strength (r / R)^2``, (h, w) float32.

    r is the distance from the principal point and R the radius of the 90 deg circle. The USI's
    flat field (seed eq. 2.4) measures it with the PRNU and the ingest divides it out; the
    TSI-like image keeps it (no flat correction), as real JPEG imagers do.
    """
    w, h = cam.image_size
    x0, y0 = cam.principal_point
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = ((xx - x0) ** 2 + (yy - y0) ** 2) / cam.horizon_radius_px**2
    return np.maximum(1.0 - strength * r2, 0.2).astype(np.float32)


def fixed_pattern(cam: TwinCamera, *, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Dark bias [counts] and flat-field (PRNU x vignetting) [1] maps of a USI-like sensor.

    Bias 38 counts on the left A/D half and 42 on the right, column fixed pattern of 1.5 counts
    and pixel pattern of 0.5 counts (1 sigma), clipped to 32-47; PRNU 1 % (1 sigma) times the
    lens :func:`vignetting`. Deterministic per camera id and ``seed``; (h, w) float32 each.
    """
    w, h = cam.image_size
    rng = np.random.default_rng([seed, *cam.id.encode()])
    dark = np.where(np.arange(w) < w // 2, 38.0, 42.0)[None, :].repeat(h, 0)
    dark = dark + rng.normal(0.0, 1.5, (1, w)) + rng.normal(0.0, 0.5, (h, w))
    dark = np.clip(dark, 32.0, 47.0).astype(np.float32)
    prnu = vignetting(cam) * rng.normal(1.0, 0.01, (h, w))
    return dark, prnu.astype(np.float32)


def bayer_channels(shape: tuple[int, int], pattern: str) -> np.ndarray:
    """Channel index (0 R, 1 G, 2 B) of every pixel of a Bayer mosaic, (h, w) uint8."""
    idx = {"R": 0, "G": 1, "B": 2}
    p = np.array([[idx[pattern[0]], idx[pattern[1]]], [idx[pattern[2]], idx[pattern[3]]]],
                 dtype=np.uint8)
    h, w = shape
    return np.tile(p, ((h + 1) // 2, (w + 1) // 2))[:h, :w]


def expose_usi(rgb_img: np.ndarray, cam: TwinCamera, *, rng: np.random.Generator,
               dark: np.ndarray, prnu: np.ndarray) -> list[np.ndarray]:
    """The bracket of 12-bit raw Bayer frames t, 4t, 16t of an (h, w, 3) radiance image.

    ``counts = gain (e_signal + e_smear + shot noise) + dark + read noise``, rounded and
    clipped to 0..4095, with ``e_signal = L_c S t PRNU`` (S = :data:`USI_SENSITIVITY`),
    ``e_smear`` = column sum of the photo-electron rate x :data:`USI_SMEAR_S` (the same in every
    exposure, so relatively strongest in the shortest), full well 23,600 e-.

    Returns
    -------
    list of ndarray (h, w) uint16, shortest exposure first
    """
    h, w = rgb_img.shape[:2]
    ch = bayer_channels((h, w), cam.bayer_pattern)
    lum = np.take_along_axis(np.nan_to_num(rgb_img, nan=0.0), ch[..., None], axis=2)[..., 0]
    rate = lum.astype(np.float32) * np.float32(USI_SENSITIVITY) * prnu
    smear = (rate * SMEAR_CHANNEL_WEIGHT[ch]).sum(axis=0, keepdims=True) * np.float32(USI_SMEAR_S)
    frames = []
    for t in cam.exposure_times_s:
        e = np.minimum(rate * np.float32(t) + smear, USI_FULL_WELL_E)
        e = e + np.sqrt(e) * rng.standard_normal((h, w), dtype=np.float32)
        counts = e * np.float32(USI_GAIN_COUNTS_PER_E) + dark
        counts += rng.standard_normal((h, w), dtype=np.float32) * np.float32(USI_READ_NOISE_COUNTS)
        frames.append(np.clip(np.rint(counts), 0, USI_FULL_SCALE).astype(np.uint16))
    return frames


def expose_tsi(rgb_img: np.ndarray, cam: TwinCamera, *, rng: np.random.Generator,
               band: np.ndarray | None = None, valid: np.ndarray | None = None,
               vignette: np.ndarray | None = None) -> np.ndarray:
    """The TSI-like 8-bit RGB image (JPEG-compressed in memory), (h, w, 3) uint8.

    Linear radiance is scaled so that :data:`TSI_WHITE_RADIANCE` maps to full scale, limited to
    a 48 dB range (radiance below 1/251 of white is black), times the lens vignetting, encoded with
    the JPEG camera response :data:`skycast.twin.tone.TSI_TONE` (auto exposure on the sky,
    saturating colour matrix, sRGB curve; :mod:`skycast.twin.tone`), with
    1 % multiplicative and 0.5 count additive noise; the shadowband is painted dark grey and the
    area outside the mirror black; then JPEG at ``cam.jpeg_quality`` (OpenCV, in memory).
    """
    import cv2

    lin = np.nan_to_num(rgb_img, nan=0.0) / np.float32(TSI_WHITE_RADIANCE)
    if vignette is not None:
        lin *= vignette[..., None]
    lin *= 1.0 + 0.01 * rng.standard_normal(lin.shape, dtype=np.float32)
    floor = 10 ** (-TSI_DYNAMIC_RANGE_DB / 20.0)
    lin = np.where(lin < floor, 0.0, np.clip(lin, 0.0, 1.0))
    if band is not None:
        lin[band] = 0.003
    if valid is not None:
        lin[~valid] = 0.0
    from skycast.twin.tone import TSI_TONE, camera_tone, srgb_oetf

    expo = None if valid is None else (valid if band is None else valid & ~band)
    v = 255.0 * camera_tone(lin, TSI_TONE, valid=expo)
    if band is not None:  # the band's own dark grey, not raised by the auto exposure
        v[band] = 255.0 * float(srgb_oetf(np.float32(0.003)))
    v += 0.5 * rng.standard_normal(lin.shape, dtype=np.float32)
    img = np.clip(np.rint(v), 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, cam.jpeg_quality])
    if not ok:  # pragma: no cover - OpenCV failure
        raise RuntimeError(f"camera {cam.id}: JPEG encoding failed")
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].copy()
