"""Sensor models of the twin's cameras: the USI-like raw CCD and the TSI-like JPEG imager.

Seed section 2.5 describes what a sky camera's sensor does to the light; the twin reproduces it
with known truth so that every characterisation of section 2.5 can be checked against it:

- :class:`SensorSpec` holds the planted numbers (gain, full well, read noise, dark bias with a
  column pattern and two A/D halves, dark current doubling every 9 deg C, hot pixels, PRNU,
  the A/D halves' gain imbalance, a nonlinear response at low signal and near saturation,
  vertical smear, colour cross-talk). Its defaults are the plain model every twin scene used
  before characterisation existed (no dark current, no hot pixels, linear, balanced halves).
- :class:`SensorModel` draws the fixed patterns of one camera from a spec and exposes frames:
  ``counts = bias + N(g (e_signal + e_smear + e_dark + shot noise) (1 + d)) + read noise``,
  rounded and clipped to the ADC range, with the electrons clipped at the full well after the
  shot noise and ``d`` the response deviation of :meth:`SensorModel.deviation`.
- :func:`expose_usi` is the three-frame bracket (t, 4t, 16t) of a radiance image through the
  plain model (what the twin's archive scenes use); :func:`expose_tsi` the TSI-like 8-bit JPEG.

Sensor figures (seed chapter 2, TWIN-NOTES): gain 0.174 counts per electron, full well
23,600 e-, dark bias about 40 counts (32-47), read noise 3.6 counts (61 dB single-exposure
dynamic range), dark current of the KAI-04022 doubling every 9 deg C (sec. 2.5.1), TSI at most
48 dB.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from skycast.characterise.linearity import contiguous_run
from skycast.twin.scene import TwinCamera

__all__ = [
    "USI_GAIN_COUNTS_PER_E",
    "USI_FULL_WELL_E",
    "USI_READ_NOISE_COUNTS",
    "USI_SENSITIVITY",
    "USI_FULL_SCALE",
    "USI_SMEAR_S",
    "SMEAR_CHANNEL_WEIGHT",
    "TSI_WHITE_RADIANCE",
    "TSI_DYNAMIC_RANGE_DB",
    "Nonlinearity",
    "SensorSpec",
    "SensorModel",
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


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, str_strip_whitespace=True)


class Nonlinearity(_Model):
    """Relative deviation of the response from linear, as a function of the linear signal.

    ``d(s) = -low_amplitude exp(-s / low_scale_counts)
    - high_amplitude exp((s - high_knee_counts) / high_width_counts)`` for the net linear
    signal ``s`` [counts above the bias]; the recorded net signal is ``s (1 + d(s))``. The low
    term is a gain deficit at small signals (seed fig. 2.8: "below 100 counts there appear to be
    significant non-linearity effects"), the high term the compression of a filling well. Both
    amplitudes 0 (the default) is a linear sensor.
    """

    low_amplitude: float = Field(0.0, ge=0, lt=0.5)
    low_scale_counts: float = Field(120.0, gt=0)
    high_amplitude: float = Field(0.0, ge=0, lt=0.5)
    high_knee_counts: float = Field(4055.0, gt=0, description="s where the high term = amplitude")
    high_width_counts: float = Field(500.0, gt=0)

    @property
    def is_linear(self) -> bool:
        return self.low_amplitude == 0 and self.high_amplitude == 0


class SensorSpec(_Model):
    """Planted sensor numbers of a USI-like raw camera (seed section 2.5; TWIN-NOTES).

    The defaults are the plain sensor of the twin's archive scenes. A characterisation scene
    (``configs/twin/characterise.yaml``) sets the rest.
    """

    gain_counts_per_e: float = Field(USI_GAIN_COUNTS_PER_E, gt=0)
    full_well_e: float = Field(USI_FULL_WELL_E, gt=0)
    read_noise_counts: float = Field(USI_READ_NOISE_COUNTS, ge=0)
    bit_depth: int = Field(12, ge=8, le=16)
    sensitivity_e_per_radiance_s: float = Field(
        USI_SENSITIVITY, gt=0, description="Electrons per (W m-2 sr-1 s) at the image centre")
    bias_halves_counts: tuple[float, float] = Field(
        (38.0, 42.0), description="Dark bias of the left and right A/D halves [counts]")
    bias_column_sigma_counts: float = Field(1.5, ge=0)
    bias_pixel_sigma_counts: float = Field(0.5, ge=0)
    bias_range_counts: tuple[float, float] = (32.0, 47.0)
    prnu_sigma: float = Field(0.01, ge=0, le=0.2, description="PRNU (1 sigma) [1]")
    vignetting_strength: float = Field(0.3, ge=0, le=0.8, description="1 - s (r/R)^2 falloff")
    half_gain_ratio: float = Field(
        1.0, gt=0.5, lt=2.0, description="Gain of the right A/D half relative to the left")
    dark_current_e_per_s: float = Field(
        0.0, ge=0, description="Median dark current at reference_temperature_c [e- s-1]")
    dark_current_spread: float = Field(0.3, ge=0, le=2, description="Log-normal sigma")
    reference_temperature_c: float = 25.0
    temperature_c: float = Field(25.0, description="Sensor temperature of the exposures [deg C]")
    dark_doubling_c: float = Field(
        9.0, gt=0, description="Dark current doubles every this many deg C (KAI-04022, 2.5.1)")
    hot_pixel_fraction: float = Field(0.0, ge=0, le=0.05)
    hot_pixel_rate_e_per_s: float = Field(
        2000.0, gt=0, description="Median dark current of hot pixels at the reference temp.")
    hot_pixel_rate_spread: float = Field(0.5, ge=0, le=2, description="Log-normal sigma")
    hot_pixel_nonlinear_fraction: float = Field(
        0.5, ge=0, le=1, description="Share of hot pixels whose dark signal grows as t^p")
    hot_pixel_exponent: tuple[float, float] = Field(
        (1.4, 2.0), description="Range of p for the nonlinear hot pixels (t in s)")
    nonlinearity: Nonlinearity = Nonlinearity()
    smear_s: float = Field(USI_SMEAR_S, ge=0)
    colour_matrix: tuple[
        tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]
    ] | None = Field(None, description="Camera channel response to scene RGB (rows: R, G, B)")

    @model_validator(mode="after")
    def _check(self) -> SensorSpec:
        lo, hi = self.bias_range_counts
        if not 0 <= lo <= hi < (1 << self.bit_depth) - 1:
            raise ValueError(f"bias_range_counts {self.bias_range_counts} outside the ADC range")
        a, b = self.hot_pixel_exponent
        if not 1.0 <= a <= b <= 4.0:
            raise ValueError("hot_pixel_exponent must satisfy 1 <= low <= high <= 4")
        return self

    @property
    def full_scale(self) -> int:
        return (1 << self.bit_depth) - 1

    def dark_rate_factor(self, temperature_c: float | None = None) -> float:
        """Dark current at ``temperature_c`` relative to the reference temperature [1]."""
        t = self.temperature_c if temperature_c is None else temperature_c
        return float(2.0 ** ((t - self.reference_temperature_c) / self.dark_doubling_c))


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


def fixed_pattern(cam: TwinCamera, *, seed: int = 0, spec: SensorSpec | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Dark bias [counts] and flat-field (PRNU x vignetting) [1] maps of a USI-like sensor.

    With the default spec: bias 38 counts on the left A/D half and 42 on the right, column
    fixed pattern of 1.5 counts and pixel pattern of 0.5 counts (1 sigma), clipped to 32-47;
    PRNU 1 % (1 sigma) times the lens :func:`vignetting`. Deterministic per camera id and
    ``seed``; (h, w) float32 each. The half-gain imbalance of a spec is *not* in the flat
    returned here (see :class:`SensorModel`).
    """
    sp = spec or SensorSpec()
    w, h = cam.image_size
    rng = np.random.default_rng([seed, *cam.id.encode()])
    left, right = sp.bias_halves_counts
    dark = np.where(np.arange(w) < w // 2, left, right)[None, :].repeat(h, 0)
    dark = (dark + rng.normal(0.0, sp.bias_column_sigma_counts, (1, w))
            + rng.normal(0.0, sp.bias_pixel_sigma_counts, (h, w)))
    dark = np.clip(dark, *sp.bias_range_counts).astype(np.float32)
    prnu = vignetting(cam, strength=sp.vignetting_strength) * rng.normal(1.0, sp.prnu_sigma, (h, w))
    return dark, prnu.astype(np.float32)


def bayer_channels(shape: tuple[int, int], pattern: str) -> np.ndarray:
    """Channel index (0 R, 1 G, 2 B) of every pixel of a Bayer mosaic, (h, w) uint8."""
    idx = {"R": 0, "G": 1, "B": 2}
    p = np.array([[idx[pattern[0]], idx[pattern[1]]], [idx[pattern[2]], idx[pattern[3]]]],
                 dtype=np.uint8)
    h, w = shape
    return np.tile(p, ((h + 1) // 2, (w + 1) // 2))[:h, :w]


@dataclass
class SensorModel:
    """One camera's sensor: a spec and the fixed patterns drawn from it.

    Attributes
    ----------
    spec : SensorSpec
    channels : (h, w) uint8 Bayer channel index (0 R, 1 G, 2 B)
    bias : (h, w) float32 dark bias [counts]
    optical_flat : (h, w) float32 PRNU x vignetting [1] (what multiplies the photo-electrons)
    vignette : (h, w) float32 the lens vignetting alone [1] (:func:`vignetting`)
    half_gain : (h, w) float32 gain of the pixel's A/D half [1] (1 left, ``half_gain_ratio``
        right)
    dark_rate : (h, w) float32 dark current at the spec's temperature [e- s-1] (hot pixels
        included; for nonlinear hot pixels the rate of a 1 s exposure)
    dark_exponent : (h, w) float32 p of the dark signal ``rate t^p`` (1 except nonlinear hot
        pixels; t in s)
    hot : (h, w) bool planted hot pixels
    """

    spec: SensorSpec
    channels: np.ndarray
    bias: np.ndarray
    optical_flat: np.ndarray
    vignette: np.ndarray
    half_gain: np.ndarray
    dark_rate: np.ndarray
    dark_exponent: np.ndarray
    hot: np.ndarray

    @classmethod
    def build(cls, cam: TwinCamera, spec: SensorSpec | None = None, *, seed: int = 0,
              fixed: tuple[np.ndarray, np.ndarray] | None = None) -> SensorModel:
        """Draw the camera's fixed patterns (deterministic per camera id, spec and ``seed``).

        ``fixed`` = (bias, optical flat) overrides the bias and flat draws (the twin's archive
        scenes pass the pattern they store as truth).
        """
        sp = spec or SensorSpec()
        bias, flat = fixed if fixed is not None else fixed_pattern(cam, seed=seed, spec=sp)
        h, w = bias.shape
        half = np.where(np.arange(w) < w // 2, 1.0, sp.half_gain_ratio).astype(np.float32)
        half = np.broadcast_to(half[None, :], (h, w))
        rng = np.random.default_rng([seed, 2, *cam.id.encode()])
        factor = sp.dark_rate_factor()
        rate = np.zeros((h, w), np.float32)
        expo = np.ones((h, w), np.float32)
        if sp.dark_current_e_per_s > 0:
            rate = (sp.dark_current_e_per_s * factor
                    * rng.lognormal(0.0, sp.dark_current_spread, (h, w))).astype(np.float32)
        hot = np.zeros((h, w), bool)
        n_hot = int(round(sp.hot_pixel_fraction * h * w))
        if n_hot:
            idx = rng.choice(h * w, n_hot, replace=False)
            hot.flat[idx] = True
            hot_rate = sp.hot_pixel_rate_e_per_s * factor * rng.lognormal(
                0.0, sp.hot_pixel_rate_spread, n_hot)
            rate.flat[idx] = hot_rate.astype(np.float32)
            nonlin = rng.random(n_hot) < sp.hot_pixel_nonlinear_fraction
            p = rng.uniform(*sp.hot_pixel_exponent, n_hot)
            expo.flat[idx[nonlin]] = p[nonlin].astype(np.float32)
        ch = bayer_channels((h, w), cam.bayer_pattern)
        vig = vignetting(cam, strength=sp.vignetting_strength)
        return cls(sp, ch, bias.astype(np.float32), flat.astype(np.float32), vig, half, rate,
                   expo, hot)

    # -- truth ---------------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        return self.bias.shape

    @property
    def prnu(self) -> np.ndarray:
        """Planted PRNU map [1]: the optical flat without the lens vignetting (mean about 1)."""
        return (self.optical_flat / self.vignette).astype(np.float32)

    @property
    def flat(self) -> np.ndarray:
        """What a uniformly lit flat field measures: PRNU x vignetting x A/D half gain [1]."""
        return (self.optical_flat * self.half_gain).astype(np.float32)

    def deviation(self, s) -> np.ndarray:
        """Relative response deviation ``d(s)`` at net linear signal ``s`` [counts]
        (:class:`Nonlinearity`)."""
        nl = self.spec.nonlinearity
        s = np.asarray(s, dtype=np.float64)
        d = np.zeros_like(s)
        if nl.low_amplitude:
            d -= nl.low_amplitude * np.exp(-np.clip(s, 0, None) / nl.low_scale_counts)
        if nl.high_amplitude:
            d -= nl.high_amplitude * np.exp((s - nl.high_knee_counts) / nl.high_width_counts)
        return d

    def dark_signal_e(self, t_s: float) -> np.ndarray:
        """Expected dark electrons of an exposure of ``t_s`` seconds, (h, w) float32."""
        if not self.dark_rate.any():
            return np.zeros(self.shape, np.float32)
        t = np.float32(t_s)
        return (self.dark_rate * np.power(t, self.dark_exponent)).astype(np.float32)

    def dark_counts(self, t_s: float) -> np.ndarray:
        """The true dark reference a_ij(t) (seed eq. 2.3): expected dark frame [counts]."""
        e = np.minimum(self.dark_signal_e(t_s), self.spec.full_well_e)
        s = e * self.spec.gain_counts_per_e * self.half_gain
        return (self.bias + s * (1.0 + self.deviation(s))).astype(np.float32)

    def linear_window_counts(self, tolerance: float = 0.01,
                             gauge: tuple[float, float] = (0.25, 0.6)) -> tuple[float, float]:
        """Planted linear window: raw counts (at the median bias) where the response is linear
        to ``tolerance``.

        "Linear" is the mean gain of the recorded net signals between ``gauge`` fractions of
        full scale (the mean of ``ln(1 + d)`` over log-spaced signals there, the convention of
        :func:`skycast.characterise.linearity.fit_response`); the window is the interval
        around the middle where ``|(1 + d) / (1 + d_ref) - 1| <= tolerance``.
        """
        s = np.geomspace(1.0, self.spec.full_well_e * self.spec.gain_counts_per_e, 200_001)
        d = self.deviation(s)
        m = s * (1.0 + d)
        fs = self.spec.full_scale
        g = (m >= gauge[0] * fs) & (m <= gauge[1] * fs)
        ref = float(np.mean(np.log1p(d[g])))
        rel = np.abs(np.expm1(np.log1p(d) - ref))
        ok = rel <= tolerance
        mid = int(np.argmin(np.abs(m - 0.5 * (gauge[0] + gauge[1]) * fs)))
        run = contiguous_run(ok, mid)
        if run is None:
            raise ValueError("the response is not linear to the tolerance at mid-scale")
        lo, hi = run
        b = float(np.median(self.bias))
        top = min(m[hi] + b, float(fs))
        return float(m[lo] + b), float(top)

    def saturation_counts(self) -> float:
        """Largest mean net signal the sensor records [counts above the median bias]."""
        s = self.spec.full_well_e * self.spec.gain_counts_per_e
        m = float(s * (1.0 + self.deviation(s)))
        return min(m, self.spec.full_scale - float(np.median(self.bias)))

    # -- exposure ------------------------------------------------------------------------------

    def photo_rate(self, rgb_img: np.ndarray | None, *, sensitivity: float | None = None
                   ) -> np.ndarray:
        """Photo-electron rate of every pixel [e- s-1] from an (h, w, 3) radiance image."""
        if rgb_img is None:
            return np.zeros(self.shape, np.float32)
        rgb = np.nan_to_num(rgb_img, nan=0.0)
        if self.spec.colour_matrix is not None:
            a = np.asarray(self.spec.colour_matrix, np.float32)
            rgb = rgb.astype(np.float32) @ a.T
        lum = np.take_along_axis(rgb, self.channels[..., None], axis=2)[..., 0]
        sens = self.spec.sensitivity_e_per_radiance_s if sensitivity is None else sensitivity
        return lum.astype(np.float32) * np.float32(sens) * self.optical_flat

    def smear_e(self, rate: np.ndarray) -> np.ndarray:
        """Smear electrons: the column sum of the photo-electron rate x ``smear_s``, (1, w)."""
        if self.spec.smear_s == 0:
            return np.zeros((1, rate.shape[1]), np.float32)
        return ((rate * SMEAR_CHANNEL_WEIGHT[self.channels]).sum(axis=0, keepdims=True)
                * np.float32(self.spec.smear_s))

    def expose(self, rate: np.ndarray, t_s: float, *, rng: np.random.Generator | None,
               smear: np.ndarray | None = None) -> np.ndarray:
        """One raw frame of integration time ``t_s`` from a photo-electron rate image.

        ``rng`` None gives the expected (noise-free, unrounded) counts as float32 instead of a
        uint16 frame (for truth).
        """
        sp = self.spec
        h, w = rate.shape
        e = rate * np.float32(t_s)
        if smear is not None:
            e = e + smear
        if self.dark_rate.any():
            e = e + self.dark_signal_e(t_s)
        e = np.minimum(e, np.float32(sp.full_well_e))
        if rng is not None:
            e = e + np.sqrt(e) * rng.standard_normal((h, w), dtype=np.float32)
            e = np.minimum(e, np.float32(sp.full_well_e))
        s = e * np.float32(sp.gain_counts_per_e)
        if sp.half_gain_ratio != 1.0:
            s = s * self.half_gain
        if not sp.nonlinearity.is_linear:
            s = (s * (1.0 + self.deviation(s))).astype(np.float32)
        counts = s + self.bias
        if rng is None:
            return np.minimum(counts, np.float32(sp.full_scale)).astype(np.float32)
        counts += rng.standard_normal((h, w), dtype=np.float32) * np.float32(sp.read_noise_counts)
        return np.clip(np.rint(counts), 0, sp.full_scale).astype(np.uint16)

    def expose_bracket(self, rgb_img: np.ndarray | None, exposure_times_s, *,
                       rng: np.random.Generator | None) -> list[np.ndarray]:
        """Frames of an (h, w, 3) radiance image at each exposure time (shortest first)."""
        rate = self.photo_rate(rgb_img)
        smear = self.smear_e(rate) if rgb_img is not None else None
        return [self.expose(rate, t, rng=rng, smear=smear) for t in exposure_times_s]


def expose_usi(rgb_img: np.ndarray, cam: TwinCamera, *, rng: np.random.Generator,
               dark: np.ndarray, prnu: np.ndarray) -> list[np.ndarray]:
    """The bracket of 12-bit raw Bayer frames t, 4t, 16t of an (h, w, 3) radiance image.

    ``counts = gain (e_signal + e_smear + shot noise) + dark + read noise``, rounded and
    clipped to 0..4095, with ``e_signal = L_c S t PRNU`` (S = :data:`USI_SENSITIVITY`),
    ``e_smear`` = column sum of the photo-electron rate x :data:`USI_SMEAR_S` (the same in every
    exposure, so relatively strongest in the shortest), full well 23,600 e- (the plain
    :class:`SensorSpec`).

    Returns
    -------
    list of ndarray (h, w) uint16, shortest exposure first
    """
    model = SensorModel.build(cam, fixed=(dark, prnu))
    return model.expose_bracket(rgb_img, cam.exposure_times_s, rng=rng)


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
