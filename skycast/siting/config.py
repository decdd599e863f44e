"""Configuration of a PV siting study (seed appendix A), validated like ``skycast.config``.

A study names where the sensor time series come from (a sensor file read by ``storage`` or the
sensor table of an archive, or the documented synthetic generator), the candidate sites (each one
or more stations, averaged), the PV model, the ramp interval and the searches to run.

Example (``configs/siting/hope-melpitz.yaml``)::

    id: hope-melpitz-4
    source: {kind: sensor_file, path: ../shared/data/irradiance/hope-melpitz/hope_melpitz_1s.h5,
             format: hope-melpitz}
    sites:
      - {id: s02, stations: ["2"]}
      ...
    power: {capacity_kw: 2000}
    ramps: {dt_s: 1}
    study: {percentiles: [99, 99.9], two_percentile: [[99, 99.9]]}
"""

from __future__ import annotations

from typing import Literal

from pydantic import AliasChoices, Field, model_validator

from skycast.config import _ID, _Model

__all__ = [
    "SensorFileSource",
    "ArchiveSource",
    "SyntheticSource",
    "CandidateSite",
    "TranspositionConfig",
    "PowerModelConfig",
    "RampConfig",
    "StudyConfig",
    "SitingConfig",
]


class SensorFileSource(_Model):
    """Sensor time series read from a file (``skycast.storage.siting_io.read_sensors``)."""

    kind: Literal["sensor_file"] = "sensor_file"
    path: str = Field(description="Path or fsspec URL; relative paths are taken from the config "
                      "file's folder")
    format: Literal["hope-melpitz", "pv-plant"] = Field(
        description="hope-melpitz: pandas HDFStore with key 'data' (time x sensor GHI, W m-2); "
        "pv-plant: HDFStore with keys data_a.. (normalised combiner-box output, windows "
        "concatenated with gaps between them)")
    variable: Literal["ghi", "poa", "normalised_power"] = Field(
        "ghi", description="What the values are: irradiance to run through the PV model, or "
        "power already normalised to a reference value")
    windows: tuple[str, ...] | None = Field(
        None, description="pv-plant windows to keep, by letter ('a'..'e') or key ('data_a'); "
        "default all")
    variable_name: str | None = Field(
        None, description="Data variable of the file's (time, station) table (hope-melpitz: "
        "'ghi', pv-plant: 'current'); default: the only one")


class ArchiveSource(_Model):
    """A sensor table ``/<site>/sensors/<network>`` of a skycast archive (time, station)."""

    kind: Literal["archive"] = "archive"
    uri: str = Field(description="Archive path or fsspec URL")
    site: str = Field(pattern=_ID)
    network: str = Field(pattern=_ID, description="Sensor network id within the site")
    variable_name: str = Field("ghi", description="Data variable of the sensor table to use")
    variable: Literal["ghi", "poa", "normalised_power"] = "ghi"
    start: str | None = Field(None, description="ISO UTC start of the time window")
    end: str | None = Field(None, description="ISO UTC end of the time window")


class SyntheticSource(_Model):
    """The documented stochastic generator of ``skycast.siting.synthetic``."""

    kind: Literal["synthetic"] = "synthetic"
    days: int = Field(365, ge=1, le=731)
    step_s: float = Field(3.0, gt=0)
    start: str = "2010-06-01"
    latitude: float = Field(20.8, ge=-90, le=90)
    longitude: float = Field(-156.9, ge=-180, le=180)
    seed: int = 0


class CandidateSite(_Model):
    """One candidate site: the mean of one or more station columns."""

    id: str = Field(pattern=_ID)
    stations: tuple[str, ...] = Field(min_length=1)


class TranspositionConfig(_Model):
    """Optional GHI to plane-of-array transposition (Erbs + pvlib sky-diffuse model)."""

    latitude: float = Field(ge=-90, le=90)
    longitude: float = Field(ge=-180, le=180)
    altitude_m: float = Field(0.0, description="Altitude above sea level [m]",
                              validation_alias=AliasChoices("altitude_m", "altitude"))
    tilt_deg: float = Field(ge=0, le=90)
    azimuth_deg: float = Field(180.0, ge=0, lt=360)
    model: Literal["isotropic", "haydavies", "perez"] = "haydavies"
    albedo: float = Field(0.2, ge=0, le=1)


class PowerModelConfig(_Model):
    """PVForm-like model parameters (section A.3.2); each site is simulated at full capacity."""

    capacity_kw: float = Field(2000.0, gt=0, description="Capacity to allocate [kW AC]")
    dc_ac_ratio: float = Field(1.0, gt=0)
    gamma_pdc_per_c: float = Field(-0.005, ge=-0.02, le=0)
    low_irradiance_threshold_w_m2: float = Field(125.0, gt=0)
    temp_air_c: float = Field(20.0, ge=-60, le=60)
    wind_speed_m_s: float = Field(1.0, ge=0, le=60)
    eta_inv_nom: float = Field(0.96, gt=0, le=1)
    transposition: TranspositionConfig | None = None
    normalisation: float | None = Field(
        None, gt=0, description="For normalised_power sources: the value meaning full capacity; "
        "None: the largest value of all selected stations")


class RampConfig(_Model):
    """Ramp interval of eq. A.1."""

    dt_s: float = Field(gt=0, description="Ramp interval [s], a multiple of the sampling step")


class StudyConfig(_Model):
    """The searches of sections A.3.3-A.4."""

    percentiles: tuple[float, ...] = Field((99.0, 99.9, 99.99), min_length=1)
    two_percentile: tuple[tuple[float, float], ...] = Field(
        (), description="Pairs of percentiles minimised together with energy (section A.4)")
    min_percentiles: tuple[float, float] | None = Field(
        None, description="Pair minimised without energy for the MIN scenario; default: the "
        "lowest and highest of percentiles")
    population: int = Field(100, ge=8, le=2000)
    generations: int = Field(200, ge=1, le=5000)
    seed: int = 1
    opt_energy_fraction: float = Field(
        0.97, gt=0, le=1, description="OPT scenario: front member with this fraction of the "
        "largest single-site energy (seed: 8.00 of 8.26 MWh)")
    opt_percentile: float | None = Field(None, description="Front used for OPT; default: highest")
    scenarios: dict[str, dict[str, float]] = Field(
        default_factory=dict, description="Extra named allocations, site id -> weight")
    grid_check: bool = Field(False, description="Also run the exhaustive 1 % grid (slow for "
                             "many sites)")
    grid_steps: int = Field(100, ge=2, le=1000)

    @model_validator(mode="after")
    def _ranges(self) -> StudyConfig:
        qs = list(self.percentiles) + [q for pair in self.two_percentile for q in pair]
        if self.min_percentiles:
            qs += list(self.min_percentiles)
        bad = [q for q in qs if not 0 < q < 100]
        if bad:
            raise ValueError(f"percentiles must lie in (0, 100): {bad}")
        if len(set(self.percentiles)) != len(self.percentiles):
            raise ValueError("percentiles must be distinct")
        return self


class SitingConfig(_Model):
    """A PV siting Pareto study (seed appendix A)."""

    id: str = Field(pattern=_ID)
    source: SensorFileSource | ArchiveSource | SyntheticSource = Field(discriminator="kind")
    sites: tuple[CandidateSite, ...] = Field(min_length=2)
    power: PowerModelConfig = PowerModelConfig()
    ramps: RampConfig
    study: StudyConfig = StudyConfig()
    description: str | None = None

    @model_validator(mode="after")
    def _sites(self) -> SitingConfig:
        ids = [s.id for s in self.sites]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"duplicate site ids: {dup}")
        for name, mix in self.study.scenarios.items():
            unknown = sorted(set(mix) - set(ids))
            if unknown:
                raise ValueError(f"scenario {name!r} names unknown sites {unknown}")
            total = sum(mix.values())
            if any(v < 0 for v in mix.values()) or abs(total - 1) > 1e-6:
                raise ValueError(f"scenario {name!r}: weights must be >= 0 and sum to 1 "
                                 f"(sum {total:g})")
        return self
