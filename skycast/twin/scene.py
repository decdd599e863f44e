"""Scene description of the synthetic sky twin (pydantic, ``extra="forbid"``).

A scene names one site, the cameras standing there with their *true* geometry (the truth a
calibration should recover, seed section 3.3), one or more cloud layers, the aerosol / haze
level, ground stations, PV plants and ceilometers. Every length is in metres in the site's
east-north-up (ENU) frame, whose origin is the site's reference camera; cloud heights are above
that origin. Angles are in degrees, azimuth clockwise from north.

This module does no file I/O: :func:`parse_scene` takes YAML text or a mapping (reading a file
is ``skycast.storage.configs.read_text``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, Literal

from pydantic import AliasChoices, BaseModel, ConfigDict, Field, field_validator, model_validator

from skycast.config import (
    InstrumentConfig,
    Projection,
    QuantisationConfig,
    SafeId,
    SiteConfig,
    parse_config,
)

__all__ = [
    "TwinCamera",
    "CloudLayer",
    "CloudFragments",
    "Aerosol",
    "TwinStation",
    "TwinPlant",
    "TwinCeilometer",
    "TwinScene",
    "parse_scene",
    "rescale_cameras",
    "instrument_config",
]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, str_strip_whitespace=True)


class TwinCamera(_Model):
    """A sky camera of the twin and its true geometry.

    ``kind="usi"``: a USI-like camera delivering three 12-bit raw Bayer exposures t, 4t, 16t
    (seed section 2.5). ``kind="tsi"``: a TSI-like camera, 8-bit JPEG of the sky in a dome
    mirror (mirrored image) with a shadowband following the sun's azimuth.
    """

    id: SafeId
    kind: Literal["usi", "tsi"] = "usi"
    position_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    image_size: tuple[int, int] = Field((1748, 1748), description="(width, height) [px]")
    projection: Projection = Field("equisolid", description="Lens projection, seed eq. 3.8a-e")
    center_xy_px: tuple[float, float] | None = Field(
        None, description="(x, y) principal point [px]; None: the image centre",
        validation_alias=AliasChoices("center_xy_px", "center_px"))
    radius_px: float | None = Field(
        None, gt=0, description="Radius of the 90 deg zenith circle [px]; None: 0.98 x half height"
    )
    rotation_deg: float = Field(0.0, description="Rotation of image north about the axis [deg]")
    tilt_deg: float = Field(0.0, ge=0, le=20, description="Tilt of the optical axis [deg]")
    tilt_azimuth_deg: float = Field(0.0, ge=0, lt=360)
    mirrored: bool | None = Field(None, description="Mirror image; None: True for kind 'tsi'")
    radial_k: tuple[float, ...] = Field(
        (), max_length=8, description="Residual radial polynomial k_2..k_9 of seed eq. 3.9"
    )
    decentering_p: tuple[float, ...] = Field(
        (), max_length=4, description="Decentering p_1..p_4 of seed eq. 3.12"
    )
    base_exposure_s: float = Field(0.003, gt=0, description="Shortest exposure t [s] (usi)")
    bayer_pattern: Literal["RGGB", "BGGR", "GRBG", "GBRG"] = "RGGB"
    jpeg_quality: int = Field(85, ge=30, le=100, description="JPEG quality (tsi)")
    shadowband_half_width_deg: float = Field(
        14.0, ge=0, le=40, description="Angular half width of the shadowband strip (tsi) [deg]"
    )
    quantisation: QuantisationConfig | None = Field(
        None, description="Noise-bounded storage of the HDR images (usi; "
        "skycast.imaging.quantise); None: lossless")

    _hash_omit_if_none: ClassVar[tuple[str, ...]] = ("quantisation",)

    @field_validator("image_size")
    @classmethod
    def _size(cls, v: tuple[int, int]) -> tuple[int, int]:
        if min(v) < 16 or max(v) > 8192:
            raise ValueError(f"image_size {v} out of range 16..8192 px")
        return v

    @property
    def is_mirrored(self) -> bool:
        return self.kind == "tsi" if self.mirrored is None else self.mirrored

    @property
    def principal_point(self) -> tuple[float, float]:
        if self.center_xy_px is not None:
            return self.center_xy_px
        w, h = self.image_size
        return ((w - 1) / 2.0, (h - 1) / 2.0)

    @property
    def horizon_radius_px(self) -> float:
        if self.radius_px is not None:
            return self.radius_px
        return 0.98 * min(self.image_size) / 2.0

    @property
    def exposure_times_s(self) -> tuple[float, ...]:
        """Exposure bracket t, 4t, 16t [s] (usi) or a single frame (tsi)."""
        t = self.base_exposure_s
        return (t, 4 * t, 16 * t) if self.kind == "usi" else (t,)


class CloudFragments(_Model):
    """Short-lived cells of a layer: cumulus that grow and decay on the minutes scale.

    A share of the layer's field variance is carried by a second k^-5/3 field of a smaller
    outer scale that moves with the layer but decorrelates over ``lifetime_s`` (a chain of
    independent fields, :class:`skycast.twin.clouds.LayerField`), so that cells appear,
    grow and vanish while the large scales drift. Fair-weather cumulus live 5-20 min
    (Zhao and Austin 2005, doi:10.1175/JAS3414.1); small turrets and fragments less.
    """

    share: float = Field(gt=0, lt=1, description="Variance share of the fragments [1]")
    lifetime_s: float = Field(600.0, gt=10, description="Decorrelation time of a fragment [s]")
    outer_scale_m: float = Field(800.0, gt=50, description="Outer scale of their spectrum [m]")


class CloudLayer(_Model):
    """A cloud layer: a k^-5/3 random field thresholded to a cover fraction (Cahalan 1989)."""

    id: SafeId
    base_height_m: float = Field(gt=50, le=15000, description="Cloud base above the origin [m]")
    cover_fraction: float = Field(ge=0, le=1)
    optical_depth: float = Field(12.0, gt=0, le=200, description="Optical depth of cloud cores")
    optical_depth_spread: float = Field(
        0.35, ge=0, le=2, description="Log-normal spread (sigma of ln tau) of the core depth"
    )
    edge_width: float = Field(
        0.25, gt=0, le=5, description="Field std-devs over which tau rises from 0 to 63 %"
    )
    texture_scale_m: float = Field(2000.0, gt=50, description="Outer scale of the spectrum [m]")
    spectral_slope: float = Field(-5.0 / 3.0, ge=-4.0, le=-1.0,
                                  description="Slope of the 1-D power spectrum (Cahalan 1989)")
    inner_scale_m: float = Field(0.0, ge=0, description="Gaussian roll-off scale of the "
                                 "spectrum [m] (smooth cumulus cells); 0: pure power law")
    small_scale_fraction: float = Field(0.0, ge=0, le=1, description="Share of the cell "
                                        "field's variance kept at the full power law (rough "
                                        "edges, fragments); used with inner_scale_m")
    velocity_ms: tuple[float, float] = Field((5.0, 0.0), description="(u east, v north) [m s-1]")
    evolution_timescale_s: float = Field(
        1200.0, gt=0, description="Time for the shape to become independent [s]"
    )
    grid_spacing_m: float = Field(25.0, gt=1, description="Spacing of the synthesised field [m]")
    grid_size: int = Field(1024, ge=64, le=8192, description="Periodic field is grid_size^2")
    seed: int = 0
    fragments: CloudFragments | None = Field(
        None, description="Short-lived cells (cumulus life cycles); None: the whole field "
        "evolves over evolution_timescale_s")

    _hash_omit_if_none: ClassVar[tuple[str, ...]] = ("fragments",)


class Aerosol(_Model):
    """Aerosol and haze: Linke turbidity for clear-sky irradiance, haze for sky colour."""

    linke_turbidity: float = Field(3.0, ge=1.0, le=10.0)
    haze: float = Field(0.2, ge=0, le=1, description="0 clean .. 1 very hazy (sky RBR, CIE type)")
    stray_light: float = Field(0.12, ge=0, le=0.5, description="Veiling stray light fraction")


class TwinStation(_Model):
    """A pyranometer measuring GHI [W m-2]."""

    id: SafeId
    position_enu_m: tuple[float, float, float]
    noise_rel: float = Field(0.01, ge=0, le=0.2, description="Relative noise (1 sigma)")
    noise_abs_w_m2: float = Field(2.0, ge=0, le=50, description="Absolute noise (1 sigma)")


class TwinPlant(_Model):
    """A PV plant: an ENU polygon of fixed-tilt panels."""

    id: SafeId
    vertices_enu_m: tuple[tuple[float, float], ...] = Field(min_length=3)
    altitude_m: float = 0.0
    capacity_w: float = Field(gt=0)
    tilt_deg: float = Field(20.0, ge=0, le=90)
    azimuth_deg: float = Field(180.0, ge=0, lt=360)
    derate: float = Field(0.86, gt=0, le=1, description="DC/AC and system losses")
    sample_spacing_m: float = Field(50.0, gt=1, description="Spacing of shadow samples [m]")


class TwinCeilometer(_Model):
    """A ceilometer reporting the lowest cloud base straight above it."""

    id: SafeId
    position_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_m: float = Field(15.0, ge=0, description="Height noise (1 sigma) [m]")


class TwinScene(_Model):
    """A whole synthetic scene (see ``docs/TWIN.md``)."""

    id: SafeId
    site: SiteConfig
    cameras: tuple[TwinCamera, ...] = Field(min_length=1)
    layers: tuple[CloudLayer, ...] = ()
    aerosol: Aerosol = Aerosol()
    stations: tuple[TwinStation, ...] = ()
    plants: tuple[TwinPlant, ...] = ()
    ceilometers: tuple[TwinCeilometer, ...] = ()
    cadence_s: float = Field(30.0, ge=1, le=3600, description="Image and sensor cadence [s]")
    start_hour_utc: float = Field(0.0, ge=0, lt=24, description="Daily window start [h UTC]")
    hours: float = Field(24.0, gt=0, le=24, description="Daily window length [h]")
    min_sun_elevation_deg: float = Field(5.0, ge=-5, le=60)
    thin_max_optical_depth: float = Field(
        3.6, gt=0, description="Truth: 0 < tau < this is thin cloud (class 1), above thick (2)"
    )
    seed: int = 0
    description: str | None = None

    @model_validator(mode="after")
    def _unique(self) -> TwinScene:
        for name in ("cameras", "layers", "stations", "plants", "ceilometers"):
            ids = [x.id for x in getattr(self, name)]
            dup = sorted({i for i in ids if ids.count(i) > 1})
            if dup:
                raise ValueError(f"duplicate {name} ids: {dup}")
        return self

    def camera(self, camera_id: str) -> TwinCamera:
        for c in self.cameras:
            if c.id == camera_id:
                return c
        raise KeyError(f"scene {self.id!r} has no camera {camera_id!r}")


def parse_scene(data: str | Mapping[str, Any], *, source: str = "<scene>") -> TwinScene:
    """Validate a scene given as YAML text or a mapping.

    Raises
    ------
    skycast.errors.ConfigError
        Naming ``source`` and every offending field.
    """
    return parse_config(data, TwinScene, source=source)


def rescale_cameras(data: dict[str, Any], longest_px: int, *, enlarge: bool = True
                    ) -> dict[str, Any]:
    """Scale every camera of a scene mapping (as read from its YAML) so that its image's
    longest side is ``longest_px``, in place; returns ``data``.

    The pixel geometry scales with the image: ``image_size`` (rounded), ``center_xy_px`` and
    ``radius_px`` where given (both otherwise derive from the image size). ``enlarge=False``
    only ever reduces (a camera already smaller keeps its size).
    """
    for cam in data.get("cameras", []):
        w, h = cam.get("image_size", TwinCamera.model_fields["image_size"].default)
        scale = longest_px / max(w, h)
        if not enlarge:
            scale = min(1.0, scale)
        cam["image_size"] = [round(w * scale), round(h * scale)]
        for key in ("center_xy_px", "center_px"):
            if cam.get(key) is not None:
                cam[key] = [c * scale for c in cam[key]]
        if cam.get("radius_px") is not None:
            cam["radius_px"] = cam["radius_px"] * scale
    return data


def instrument_config(scene: TwinScene, camera: TwinCamera) -> InstrumentConfig:
    """The :class:`~skycast.config.InstrumentConfig` a real deployment of ``camera`` would have.

    Stored beside twin images so later stages read twin and real archives the same way.
    """
    x0, y0 = camera.principal_point
    common = dict(
        id=camera.id,
        site=scene.site.id,
        image_size=camera.image_size,
        projection=camera.projection,
        circle_center_xy_px=(x0, y0),
        circle_radius_px=camera.horizon_radius_px,
        mirrored=camera.is_mirrored,
        position_enu_m=camera.position_enu_m,
        description=f"twin camera of scene {scene.id}",
    )
    if camera.kind == "usi":
        return InstrumentConfig(
            kind="usi", bit_depth=12, bayer_pattern=camera.bayer_pattern,
            exposure_times_s=camera.exposure_times_s, quantisation=camera.quantisation, **common,
        )
    return InstrumentConfig(kind="tsi", bit_depth=8, **common)
