"""Rendering the twin's sky through the camera model, and the two sensor models.

1. :func:`prepare_camera` builds the true :class:`skycast.camera.model.CameraModel` of a
   :class:`~skycast.twin.scene.TwinCamera` (projection of eq. 3.8, residual radial polynomial of
   eq. 3.9, decentering of eq. 3.12, tilt, rotation, principal point) and back-projects every
   pixel once.
2. :func:`trace_radiance` follows each pixel's ray up through the cloud layers (top layer
   composited last-in-front), on a clear sky of :mod:`skycast.twin.sky` with the solar aureole
   and the sun disc, and returns (R, G, B) radiance [W m-2 sr-1] and the optical depth met.
3. Stray light (:mod:`skycast.twin.stray_light`, re-exported here): :func:`add_stray_light`
   adds the veiling glare and the ghost reflections of the sun (seed section 2.5.7).
4. Sensors (:mod:`skycast.twin.sensor`, re-exported here): :func:`expose_usi` makes the
   USI-like bracket of three 12-bit raw Bayer frames (t, 4t, 16t; seed section 2.5);
   :func:`expose_tsi` makes the TSI-like 8-bit JPEG with lower dynamic range and a shadowband.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skycast.camera.model import CameraModel
from skycast.geometry.projections import g_forward
from skycast.geometry.rays import layer_intersection
from skycast.twin import sensor as _sensor
from skycast.twin import stray_light as _stray
from skycast.twin.clouds import cloud_transmissivity
from skycast.twin.scene import TwinCamera
from skycast.twin.sky import (
    SUN_RADIUS_DEG,
    aureole_radiance,
    clear_sky_radiance,
    cloud_radiance,
    path_to_height,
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

# The sensor models and stray light live in skycast.twin.sensor and skycast.twin.stray_light;
# their names stay importable from here.
USI_GAIN_COUNTS_PER_E = _sensor.USI_GAIN_COUNTS_PER_E
USI_FULL_WELL_E = _sensor.USI_FULL_WELL_E
USI_READ_NOISE_COUNTS = _sensor.USI_READ_NOISE_COUNTS
USI_FULL_SCALE = _sensor.USI_FULL_SCALE
USI_SENSITIVITY = _sensor.USI_SENSITIVITY
USI_SMEAR_S = _sensor.USI_SMEAR_S
SMEAR_CHANNEL_WEIGHT = _sensor.SMEAR_CHANNEL_WEIGHT
TSI_WHITE_RADIANCE = _sensor.TSI_WHITE_RADIANCE
TSI_DYNAMIC_RANGE_DB = _sensor.TSI_DYNAMIC_RANGE_DB
fixed_pattern = _sensor.fixed_pattern
vignetting = _sensor.vignetting
bayer_channels = _sensor.bayer_channels
expose_usi = _sensor.expose_usi
expose_tsi = _sensor.expose_tsi
add_stray_light = _stray.add_stray_light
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
    _path_cache: dict = field(default_factory=dict, compare=False, repr=False)

    def path_to_height(self, height_m: float, haze: float) -> tuple[np.ndarray, np.ndarray]:
        """:func:`skycast.twin.sky.path_to_height` of every valid pixel's ray to ``height_m``
        [m above the camera], computed once per (height, haze): it does not change in time."""
        key = (float(height_m), float(haze))
        hit = self._path_cache.get(key)
        if hit is None:
            if len(self._path_cache) >= 8:
                self._path_cache.clear()
            zen = self.zenith_deg[self.valid]
            hit = path_to_height(np.full(zen.size, height_m, np.float32), zen, haze=haze)
            self._path_cache[key] = hit
        return hit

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
        :data:`CLOUD_MIN_OPTICAL_DEPTH`; on rays with only fainter cloud, of the layer with the
        largest optical depth (NaN: no cloud)
    chi_deg : (n,) float32 scattering angle to the sun
    sun_disc : (n,) bool pixels on the (rendered) solar disc
    clear_rgb : (n, 3) float32 radiance of the same rays without the clouds (clear sky,
        aureole and sun disc) [W m-2 sr-1]: the reference of the truth's visibility rule
        (:func:`skycast.twin.truth.cloud_contrast`)
    """

    rgb: np.ndarray
    tau: np.ndarray
    lowest_height_m: np.ndarray
    chi_deg: np.ndarray
    sun_disc: np.ndarray
    clear_rgb: np.ndarray | None = None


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
    clear_rgb = rgb.copy()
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
    if layers:  # rays with only fainter cloud: the layer of the largest optical depth
        k = np.argmax(np.stack(taus), axis=0)
        faint = np.isnan(lowest) & (tau_total > 0)
        heights = np.array([s.layer.base_height_m for s in layers], dtype=np.float32)
        lowest[faint] = heights[k[faint]]
    mu0 = max(np.cos(np.radians(state.sun_zenith_deg)), 0.02)
    # composite from the top layer down: each lower layer is in front of the ones above it.
    # The air between the camera and a layer (aerial perspective, sky.path_to_height) keeps
    # its share f of the clear sky's path radiance in front of the cloud and dims the cloud's
    # own light by T:  L <- f L_sky + (L - f L_sky) e^(-tau/mu) + (1 - e^(-tau/mu)) T S
    sky_rgb = rgb.copy()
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
        h_rel = layers[i].layer.base_height_m - view.camera.position_enu_m[2]
        t_path, f_path = view.path_to_height(h_rel, haze)
        front = f_path * sky_rgb
        rgb = front + (rgb - front) * att + (1.0 - att) * t_path * lc
    return Trace(rgb.astype(np.float32), tau_total, lowest, chi, disc, clear_rgb)


def to_image(view: CameraView, values: np.ndarray, fill=np.nan) -> np.ndarray:
    """Scatter per-valid-pixel values (n, ...) into an image (h, w, ...)."""
    h, w = view.shape
    out = np.full((h, w) + values.shape[1:], fill, dtype=values.dtype)
    out[view.valid] = values
    return out


def shadowband_mask(view: CameraView, sun_azimuth_deg: float, *,
                    half_width_deg: float | None = None) -> np.ndarray:
    """Pixels hidden by a TSI shadowband at the sun's azimuth, (h, w) bool.

    The band is the strip within ``half_width_deg`` of the vertical half-plane through the sun's
    azimuth (from the zenith to the horizon on the sun's side), the detection stage's band
    (:func:`skycast.detect.sky_region.shadowband_mask`) on the camera's view. With 14.4 deg it hides about 0.7 sr, 14 % of the sky
    below 80 deg zenith (TWIN-NOTES), and always covers the circumsolar region.
    """
    from skycast.detect.sky_region import shadowband_mask as band_of

    hw = view.camera.shadowband_half_width_deg if half_width_deg is None else half_width_deg
    return view.valid & band_of(view.zenith_deg, view.azimuth_deg, sun_azimuth_deg,
                                half_width_deg=hw)
