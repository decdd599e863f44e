"""The configuration of an instrument comparison (``skycast compare EXPERIMENT.yaml``).

An experiment names two (or more) instruments, each in an archive at a site, the forecast
domain they forecast for, the window of days, the horizons, what is compared (the clear-sky
index of chosen targets, as the seed's chapter 7) and how the forecasts are made. Example
(``configs/experiments/usi-vs-tsi-twin.yaml``)::

    id: usi-vs-tsi-twin
    archive: archive/compare.zarr
    site: twin-plant
    domain: twin-plant
    start: 2014-11-03
    end: 2014-11-09
    targets: [plant]
    instruments:
      - {label: USI, instrument: usi, camera: calibration}
      - {label: TSI, instrument: tsi, camera: nominal}

Relative paths (archive, domain) are taken relative to the working directory; a domain given
without a suffix is a shipped ``configs/domains/<id>.yaml``.
"""

from __future__ import annotations

import datetime as dt
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from skycast.config import SafeId

__all__ = ["InstrumentRun", "CompareExperiment"]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, str_strip_whitespace=True)


class InstrumentRun(_Model):
    """One instrument of a comparison and how its forecasts are made."""

    label: str = Field(min_length=1, max_length=40)
    instrument: SafeId
    archive: str | None = Field(None, description="Archive URL (default: the experiment's)")
    site: SafeId | None = Field(None, description="Site id (default: the experiment's)")
    camera: Literal["calibration", "truth", "nominal"] = "calibration"
    classes: Literal["product", "detect", "truth"] = "product"
    detect_method: str = Field("auto", description="Detection method of the prepare stage "
                               "where the cloud-class product is missing (auto, csl, "
                               "learned_hdr, rbr, hyta, ...: skycast.detect.interface)")
    height: str | float = Field("auto", description="auto, product, ceilometer or metres")
    method: str = "raytrace"
    method_options: dict[str, bool | str | float] = Field(
        default_factory=dict, description="Options of the ray-trace method (unknown_fill, "
        "nowcast_anchor, step_s, ...: skycast.forecast.interface.forecast_raytrace)")

    @field_validator("detect_method")
    @classmethod
    def _known_detect_method(cls, v: str) -> str:
        from skycast.detect.interface import METHODS

        name = v.strip().lower()
        if name != "auto" and name not in METHODS:
            raise ValueError(f"unknown detection method {v!r}; valid: auto, "
                             f"{', '.join(METHODS.names())}")
        return name


class CompareExperiment(_Model):
    """A multi-day comparison of instruments (seed chapter 7)."""

    id: SafeId
    description: str | None = None
    archive: str | None = None
    site: SafeId | None = None
    domain: str
    start: dt.date
    end: dt.date
    instruments: tuple[InstrumentRun, ...] = Field(min_length=2)
    targets: tuple[SafeId, ...] | None = Field(
        None, description="Targets compared (default: every measured target)")
    variable: Literal["kt", "ghi", "power"] = "kt"
    reference: Literal["persistence", "smart_persistence", "window_mean_kt"] = "persistence"
    max_horizon_s: float = Field(900.0, gt=0, le=7200)
    step_s: float = Field(30.0, gt=0)
    issue_every_s: float | None = Field(
        None, gt=0, description="At most one issue per this many seconds (default: every "
        "image, 30 s in the seed)")
    table_horizons_s: tuple[int, ...] = (300, 600, 900)
    scatter_horizons_s: tuple[int, ...] = (0, 600)
    observed_average_s: float | None = Field(30.0, gt=0)
    clear_days: tuple[dt.date, ...] = ()
    run_forecast: bool = Field(True, description="Make the forecasts (False: use the stored "
                               "forecast products)")
    prepare: tuple[Literal["detect", "motion"], ...] = Field(
        (), description="Stages run first where their product is missing")
    block_s: float = Field(3600.0, gt=0, description="Block length [s] of issue time of the "
                           "bootstrap intervals (skycast.verify.blocks)")
    bootstrap_resamples: int = Field(2000, ge=100, le=100000)
    confidence: float = Field(0.9, gt=0, lt=1, description="Central coverage of the intervals")
    bootstrap_seed: int = Field(20141103, ge=0)

    @property
    def truth_assisted(self) -> list[str]:
        """What of the twin's truth the instruments read (``<label> camera``, ``<label>
        classes``); empty for a blind experiment."""
        return [f"{i.label} {what}" for i in self.instruments
                for what, v in (("camera", i.camera), ("classes", i.classes)) if v == "truth"]

    @model_validator(mode="after")
    def _check(self) -> CompareExperiment:
        if self.end < self.start:
            raise ValueError(f"end {self.end} is before start {self.start}")
        labels = [i.label for i in self.instruments]
        if len(set(labels)) != len(labels):
            raise ValueError(f"instrument labels must differ, got {labels}")
        for inst in self.instruments:
            if (inst.archive or self.archive) is None:
                raise ValueError(f"instrument {inst.label}: no archive (set archive on the "
                                 "instrument or the experiment)")
            if (inst.site or self.site) is None:
                raise ValueError(f"instrument {inst.label}: no site")
        for h in (*self.table_horizons_s, *self.scatter_horizons_s):
            if h < 0 or h > self.max_horizon_s or (h % self.step_s) > 1e-9:
                raise ValueError(f"horizon {h} s is not one of the forecast's horizons "
                                 f"(0..{self.max_horizon_s:g} s every {self.step_s:g} s)")
        return self

    @field_validator("instruments")
    @classmethod
    def _heights(cls, v):
        for inst in v:
            h = inst.height
            if isinstance(h, str) and h not in ("auto", "product", "ceilometer"):
                try:
                    float(h)
                except ValueError:
                    raise ValueError(f"instrument {inst.label}: height {h!r} is not auto, "
                                     "product, ceilometer or metres") from None
        return v

    def archive_of(self, inst: InstrumentRun) -> str:
        return inst.archive or self.archive  # type: ignore[return-value]

    def site_of(self, inst: InstrumentRun) -> str:
        return inst.site or self.site  # type: ignore[return-value]

    @property
    def days(self) -> list[str]:
        n = (self.end - self.start).days + 1
        return [(self.start + dt.timedelta(days=i)).isoformat() for i in range(n)]
