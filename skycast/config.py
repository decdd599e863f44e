"""Validated configuration models (pydantic, ``extra="forbid"``).

Every configuration a user writes (site, instrument, sensor network, forecast domain) is one of
the models below. Unknown keys, wrong types and out-of-range values raise
:class:`skycast.errors.ConfigError` naming the source and the field.

Conventions (``CONVENTIONS.md``): angles in degrees, distances in metres, azimuth clockwise from
true north, local frame east-north-up (ENU) metres with its origin at the site's reference camera.

This module does no file I/O: :func:`parse_config` takes YAML *text* (or a mapping); reading the
file is ``skycast.storage.configs.load_config``.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from typing import Annotated, Any, ClassVar, Literal, TypeVar

import yaml
from pydantic import (
    AfterValidator,
    AliasChoices,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from skycast.errors import ConfigError
from skycast.geometry.projections import projection_names
from skycast.times import resolve_timezone

__all__ = [
    "SiteConfig",
    "InstrumentConfig",
    "QuantisationConfig",
    "StationConfig",
    "SensorNetworkConfig",
    "TargetPolygon",
    "TargetPoint",
    "ForecastDomainConfig",
    "CONFIG_KINDS",
    "parse_config",
    "config_hash",
    "check_id",
    "SAFE_ID",
]

SAFE_ID = r"^[A-Za-z0-9][A-Za-z0-9_\-]*(\.[A-Za-z0-9_\-]+)*$"
"""A safe id (site, instrument, network, station): letters, digits, ``_`` and ``-``, with single
dots inside (``wahrsis-3``, ``sgp.E13``). Ids name archive groups and files, so no ``/``, no
``..``, no leading or trailing dot."""
SAFE_ID_MAX = 100
_ID = SAFE_ID


def check_id(value: str, what: str = "id") -> str:
    """Return ``value`` if it is a safe id (:data:`SAFE_ID`, at most 100 characters).

    Raises
    ------
    ValueError
        Naming ``what`` (``"site id"``, ``"--network"``) and the rule; callers turn it into
        their own error type (a command-line usage error, a :class:`ConfigError`).
    """
    if not isinstance(value, str) or len(value) > SAFE_ID_MAX or not re.fullmatch(SAFE_ID, value):
        raise ValueError(f"{what} {value!r} is not a safe name: use letters, digits, '_' and '-', "
                         f"with single dots inside, at most {SAFE_ID_MAX} characters")
    return value


SafeId = Annotated[str, AfterValidator(lambda v: check_id(v, "id"))]
"""A pydantic string field holding a safe id (:func:`check_id`)."""

Projection = Literal[projection_names()]  # type: ignore[valid-type]
"""The lens projections of the seed's eq. 3.8a-e (the registry in skycast.geometry.projections)."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, str_strip_whitespace=True)


class SiteConfig(_Model):
    """A measurement site.

    A file holding only ``id``, ``latitude``, ``longitude`` and ``altitude_m`` is valid
    (``altitude``, the spelling of archives before the unit-suffix rule, is read as
    ``altitude_m``).
    """

    id: SafeId = Field(description="Site identifier, used as the archive group name")
    latitude: float = Field(ge=-90, le=90, description="Latitude [deg north]")
    longitude: float = Field(ge=-180, le=180, description="Longitude [deg east]")
    altitude_m: float = Field(ge=-500, le=9000, description="Altitude above sea level [m]",
                              validation_alias=AliasChoices("altitude_m", "altitude"))
    camera_timezone: str = Field(
        "UTC", description="IANA time zone (or 'UTC+08:00') of the camera clocks at this site"
    )
    name: str | None = None
    description: str | None = None

    @field_validator("camera_timezone")
    @classmethod
    def _tz(cls, v: str) -> str:
        resolve_timezone(v)
        return v


class QuantisationConfig(_Model):
    """Noise-bounded storage of a USI's HDR images (:mod:`skycast.imaging.quantise`).

    Every stored code is rounded to a power-of-two step of at most ``noise_fraction`` times the
    pixel's predicted noise (seed eq. 2.7, from the sensor figures below), so the stored error
    is at most ``noise_fraction / 2`` of the noise in every pixel. Absent (the default): images
    are stored losslessly.
    """

    noise_fraction: float = Field(1.0, gt=0, le=2, description="Step bound / pixel noise")
    gain_counts_per_e: float = Field(0.174, gt=0, description="Sensor gain [counts per e-]")
    read_noise_counts: float = Field(3.6, ge=0, description="Read noise [counts]")
    bias_counts: float = Field(40.0, ge=0, description="Dark bias of the raw frames [counts]")


class InstrumentConfig(_Model):
    """A sky camera (seed chapter 2).

    ``kind`` is ``usi`` (a USI-like high-dynamic-range fisheye camera taking exposure brackets of
    linear raw Bayer frames), ``tsi`` (a Total-Sky-Imager-like camera photographing a dome mirror,
    with a shadowband; its image is mirrored) or ``generic`` (any camera delivering 8-bit
    JPEG/PNG images or 8-bit JPEG exposure brackets).
    """

    id: SafeId
    site: SafeId = Field(description="Id of the site the instrument stands at")
    kind: Literal["usi", "tsi", "generic"] = "generic"
    image_size: tuple[int, int] = Field(description="(width, height) of the stored image [px]")
    projection: Projection = "equisolid"
    bit_depth: Literal[8, 10, 12, 14, 16] = 8
    bayer_pattern: Literal["RGGB", "BGGR", "GRBG", "GBRG"] | None = Field(
        None, description="Colour filter array of raw frames; None for already-demosaiced images"
    )
    exposure_times_s: tuple[float, ...] = Field(
        (), description="Exposure times of one bracket [s], shortest first; empty: single frames"
    )
    linear_window: tuple[float, float] = Field(
        (0.10, 0.90), description="Valid fraction of full scale for the HDR composite (sec. 2.5.5)"
    )
    dark_reference: str | None = Field(
        None, description="Path/URI of the dark frame(s) (eq. 2.3), or 'archive:dark' for the "
        "archive's versioned dark reference valid at each capture (skycast characterise)")
    flat_reference: str | None = Field(
        None, description="Path/URI of the flat/PRNU map (eq. 2.4), or 'archive:flat'")
    color_correction_matrix: tuple[
        tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]
    ] | None = Field(None, description="3x3 colour-correction matrix (sec. 2.5.8), rows = output")
    obstruction_mask: str | None = Field(None, description="Path/URI of the static mask image")
    circle_center_xy_px: tuple[float, float] | None = Field(
        None, description="(x, y) = (column, row) of the image circle centre [px]"
    )
    circle_radius_px: float | None = Field(None, gt=0, description="Radius of the 180 deg circle")
    mirrored: bool = Field(False, description="The image is a mirror image (TSI dome mirror)")
    position_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time_source: Literal["filename", "exif"] = "filename"
    filename_time_regex: str = Field(
        r"(?P<ts>\d{4}-\d{2}-\d{2}[-_T]\d{2}[-_:]?\d{2}[-_:]?\d{2})",
        description="Regex with a named group 'ts' that finds the timestamp in a file name",
    )
    filename_time_format: str | None = Field(
        None, description="strptime format of group 'ts'; None: try common formats"
    )
    exposure_regex: str | None = Field(
        None,
        description="Regex with a named group 'exp' naming the bracket member in a file name "
        "(e.g. low/med/high or an exposure in ms)",
    )
    exposure_labels: tuple[str, ...] = Field(
        (), description="Bracket member labels matched by exposure_regex, in exposure_times_s order"
    )
    quantisation: QuantisationConfig | None = Field(
        None, description="Noise-bounded storage of HDR images (usi); None: lossless")
    description: str | None = None

    _hash_omit_if_none: ClassVar[tuple[str, ...]] = ("quantisation",)

    @model_validator(mode="before")
    @classmethod
    def _legacy_circle(cls, data: Any) -> Any:
        """``circle_center_px`` as (row, col), the spelling of configs and archives before the
        (x, y) rule (docs/CONVENTIONS.md), is read as ``circle_center_xy_px``."""
        if isinstance(data, Mapping) and "circle_center_px" in data:
            data = dict(data)
            legacy = data.pop("circle_center_px")
            if data.get("circle_center_xy_px") is not None:
                raise ValueError("give circle_center_xy_px (x, y) only, not also the legacy "
                                 "circle_center_px (row, col)")
            if legacy is not None:
                row, col = legacy
                data["circle_center_xy_px"] = (col, row)
        return data

    @field_validator("image_size")
    @classmethod
    def _size(cls, v: tuple[int, int]) -> tuple[int, int]:
        if min(v) < 8 or max(v) > 20000:
            raise ValueError(f"image_size {v} out of range 8..20000 px")
        return v

    @field_validator("exposure_times_s")
    @classmethod
    def _exposures(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(t <= 0 for t in v):
            raise ValueError("exposure times must be positive")
        if list(v) != sorted(v):
            raise ValueError("exposure times must be listed shortest first")
        return v

    @field_validator("linear_window")
    @classmethod
    def _window(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0.0 <= v[0] < v[1] <= 1.0:
            raise ValueError(f"linear_window {v} must satisfy 0 <= low < high <= 1")
        return v

    @field_validator("filename_time_regex", "exposure_regex")
    @classmethod
    def _regex(cls, v: str | None) -> str | None:
        if v is not None:
            try:
                re.compile(v)
            except re.error as exc:
                raise ValueError(f"invalid regular expression: {exc}") from exc
        return v

    @model_validator(mode="after")
    def _labels(self) -> InstrumentConfig:
        if self.exposure_labels and len(self.exposure_labels) != len(self.exposure_times_s):
            raise ValueError(
                f"exposure_labels has {len(self.exposure_labels)} entries but exposure_times_s "
                f"has {len(self.exposure_times_s)}"
            )
        if self.kind == "usi" and self.bayer_pattern is None:
            raise ValueError("a 'usi' instrument delivers raw Bayer frames: set bayer_pattern")
        return self

    @property
    def width(self) -> int:
        return self.image_size[0]

    @property
    def height(self) -> int:
        return self.image_size[1]

    @property
    def full_scale(self) -> int:
        """Largest raw count, 2**bit_depth - 1."""
        return (1 << self.bit_depth) - 1


class StationConfig(_Model):
    """One ground sensor (pyranometer, PV inverter, combiner box, ceilometer)."""

    id: SafeId
    variable: str = Field(description="e.g. ghi, dni, dhi, poa, power, current, cloud_base_height")
    units: str = Field(description="UDUNITS string, e.g. 'W m-2', 'W', 'A', 'm'")
    latitude: float | None = Field(None, ge=-90, le=90)
    longitude: float | None = Field(None, ge=-180, le=180)
    altitude_m: float | None = Field(None, description="Altitude above sea level [m]",
                                     validation_alias=AliasChoices("altitude_m", "altitude"))
    position_enu_m: tuple[float, float, float] | None = None
    source_column: str | None = Field(None, description="Column name in the source file")


class SensorNetworkConfig(_Model):
    """A network of ground sensors at one site."""

    id: SafeId
    site: SafeId
    stations: tuple[StationConfig, ...] = Field(min_length=1)
    timezone: str | None = Field(
        None, description="IANA time zone (or 'UTC+08:00') of timestamps without an offset in "
        "this network's CSV files; None: such timestamps are refused unless --timezone is given"
    )
    description: str | None = None

    @field_validator("timezone")
    @classmethod
    def _tz(cls, v: str | None) -> str | None:
        if v is not None:
            resolve_timezone(v)
        return v

    @model_validator(mode="after")
    def _unique(self) -> SensorNetworkConfig:
        ids = [s.id for s in self.stations]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"duplicate station ids: {dup}")
        return self


class TargetPolygon(_Model):
    """A forecast target area (a PV plant, a block of panels) as an ENU polygon [m]."""

    id: SafeId
    vertices_enu_m: tuple[tuple[float, float], ...] = Field(min_length=3)
    altitude_m: float = Field(0.0, description="Ground height above the reference camera [m]")
    capacity_w: float | None = Field(None, gt=0)
    tilt_deg: float = Field(0.0, ge=0, le=90)
    azimuth_deg: float = Field(180.0, ge=0, lt=360)


class TargetPoint(_Model):
    """A point forecast target (a pyranometer, a reference cell) in the site's ENU frame [m]."""

    id: SafeId
    position_enu_m: tuple[float, float, float] = Field(
        description="(east, north, up) [m]; up above the reference camera")
    capacity_w: float | None = Field(None, gt=0)
    tilt_deg: float = Field(0.0, ge=0, le=90)
    azimuth_deg: float = Field(180.0, ge=0, lt=360)


class ForecastDomainConfig(_Model):
    """Where forecasts are made: a regular ENU grid and/or target polygons and points (seed ch. 6).

    The grid's ``origin_enu_m`` is its south-west corner; cell centres lie at
    ``origin + (i + 0.5) spacing``. Polygon targets are the grid cells whose centres they hold
    (the seed's "forecast grid points ... with solar collectors", section 7.3.3), so a polygon
    must lie on the grid.
    """

    id: SafeId
    site: SafeId
    kind: Literal["grid", "targets"] = "grid"
    origin_enu_m: tuple[float, float] = (-2000.0, -2000.0)
    spacing_m: float = Field(25.0, gt=0)
    shape: tuple[int, int] = Field((160, 160), description="(n_north, n_east) grid cells")
    altitude_m: float = Field(0.0, description="Ground height of the grid above the reference "
                              "camera [m] (one value; per-cell heights are an argument of "
                              "skycast.forecast.targets.ShadowGrid)")
    targets: tuple[TargetPolygon, ...] = ()
    points: tuple[TargetPoint, ...] = ()
    targets_geojson: str | None = Field(None, description=(
        "GeoJSON file of target outlines (Polygon, MultiPolygon) and points (Point) in WGS 84 "
        "longitude/latitude (RFC 7946), relative to this file; converted once to the site's "
        "ENU frame (origin: the site's latitude, longitude and altitude_m)"))
    dem: str | None = Field(None, description=(
        "GeoTIFF digital elevation model [m, the site altitude's vertical datum], relative to "
        "this file: the ground height of every grid cell and of GeoJSON targets without a "
        "height (needs the optional extra 'geo': pip install 'skycast[geo]')"))

    @model_validator(mode="after")
    def _targets(self) -> ForecastDomainConfig:
        if self.kind == "targets" and not (self.targets or self.points
                                           or self.targets_geojson):
            raise ValueError("kind 'targets' needs at least one entry in targets or points, "
                             "or a targets_geojson file")
        ids = [t.id for t in self.targets] + [p.id for p in self.points]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"duplicate target ids: {dup}")
        if min(self.shape) < 1:
            raise ValueError(f"shape {self.shape}: at least one cell each way")
        return self


CONFIG_KINDS: dict[str, type[_Model]] = {
    "site": SiteConfig,
    "instrument": InstrumentConfig,
    "sensors": SensorNetworkConfig,
    "domain": ForecastDomainConfig,
}

M = TypeVar("M", bound=BaseModel)


def _format_validation(exc: ValidationError, source: str) -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "<root>"
        if err["type"] == "extra_forbidden":
            lines.append(f"unknown key '{loc}'")
        else:
            lines.append(f"field '{loc}': {str(err['msg']).removeprefix('Value error, ')}")
    return f"{source}: invalid configuration: " + "; ".join(lines)


def parse_config(data: str | Mapping[str, Any], model: type[M], *, source: str = "<config>") -> M:
    """Validate YAML text or a mapping against ``model``.

    Parameters
    ----------
    data : str or mapping
        YAML text or an already-parsed mapping.
    model : type
        One of the config models of this module (or any pydantic model).
    source : str
        Name of the file or origin, used in error messages.

    Raises
    ------
    ConfigError
        With the source and every offending field named (unknown keys included).
    """
    if isinstance(data, str):
        try:
            data = yaml.safe_load(data)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{source}: not valid YAML: {exc}") from exc
    if data is None:
        raise ConfigError(f"{source}: empty configuration file")
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(_format_validation(exc, source)) from None


def _hash_dump(cfg: BaseModel) -> dict:
    """``model_dump(mode="json")`` without the unset ``_hash_omit_if_none`` fields, in nested
    models too."""
    d = cfg.model_dump(mode="json")
    for name in type(cfg).model_fields:
        v = getattr(cfg, name)
        if isinstance(v, BaseModel):
            d[name] = _hash_dump(v)
        elif isinstance(v, list | tuple) and v and all(isinstance(x, BaseModel) for x in v):
            d[name] = [_hash_dump(x) for x in v]
    for k in getattr(cfg, "_hash_omit_if_none", ()):
        if d.get(k) is None:
            d.pop(k, None)
    return d


def config_hash(cfg: BaseModel) -> str:
    """A stable short hash (sha256, 16 hex digits) of a config, for provenance attributes.

    Optional fields added after configs were first hashed (a model's ``_hash_omit_if_none``)
    are left out while unset, so that existing configs keep their hash."""
    blob = json.dumps(_hash_dump(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
