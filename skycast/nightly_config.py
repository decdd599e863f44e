"""The nightly run's configuration (pydantic, ``extra="forbid"``) and the solar-day window.

A nightly config (``configs/nightly/*.yaml``) names the sites, the data sources of each site
and the options of each stage. It holds no file I/O: read it with
``skycast.storage.configs.load_config(path, NightlyConfig)``.

Days are the site's local *solar* days, the way the calibration counts them
(:func:`skycast.camera.solar.solar_day_labels`: the date of UTC + longitude / 15 h), so one
day's sun track is one unit of work even where it spans two UTC dates.
"""

from __future__ import annotations

from typing import Annotated, Literal

import pandas as pd
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator, model_validator

from skycast.config import check_id
from skycast.times import to_utc_timestamp

__all__ = ["STAGES", "NightlyConfig", "NightlySite", "TwinSource", "ImageFolderSource",
           "SensorFileSource", "StageOptions", "solar_day_window", "solar_days"]

STAGES = ("ingest", "calibrate", "detect", "motion", "height", "forecast", "verify", "report")
"""The nightly stages in the order they run (the names of the stage packages)."""

SafeId = Annotated[str, AfterValidator(lambda v: check_id(v, "id"))]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TwinSource(_Strict):
    """Images and sensors rendered by the synthetic twin for the day (``skycast twin``)."""

    kind: Literal["twin"]
    scene: str = Field(description="twin scene YAML (absolute, or relative to the configs "
                                   "folder, e.g. twin/demo.yaml)")


class ImageFolderSource(_Strict):
    """A folder of images (or exposure brackets) of one instrument.

    ``path`` may hold ``{day}`` (the solar day, ``YYYY-MM-DD``): one folder per day.
    """

    kind: Literal["images"]
    instrument: str = Field(description="instrument config YAML (absolute, or relative to "
                                        "the configs folder)")
    path: str
    reduce: int = Field(1, ge=1)


class SensorFileSource(_Strict):
    """Sensor files of one network (``path`` may hold ``{day}``; a glob is allowed)."""

    kind: Literal["sensors"]
    network: SafeId
    path: str
    format: str = "auto"
    network_config: str | None = None


Source = Annotated[TwinSource | ImageFolderSource | SensorFileSource,
                   Field(discriminator="kind")]


class IngestOptions(_Strict):
    skip_bad: bool = Field(True, description="quarantine bad inputs and go on (False: a bad "
                                             "input stops the site-day)")


class CalibrateOptions(_Strict):
    refresh_days: int = Field(30, ge=1, description="refit when the newest calibration's "
                                                    "validity start is this many days old")
    drift_check: bool = Field(True, description="check the stored calibration against the "
                                                "day's sun detections; refit on drift")
    kind: Literal["hdr", "jpeg", "tsi"] | None = Field(
        None, description="sun detector (default: from the instrument kind)")


class DetectOptions(_Strict):
    method: str = "auto"
    csl_refresh: bool = Field(True, description="add the day's clear images to the clear-sky "
                                                "library before detecting (seed 4.2.2)")
    block_size: int = Field(60, ge=1, description="images per commit (a rerun after a crash "
                            "redoes at most one block)")


CameraChoice = Literal["auto", "calibration", "nominal", "truth"]


class MotionOptions(_Strict):
    method: str | None = None
    height_m: float | None = Field(None, gt=0)
    block_size: int = Field(30, ge=1)
    camera: CameraChoice = Field("auto", description="auto: the stored calibration, else the "
                                 "instrument config's nominal camera; truth (twin): "
                                 "truth-assisted, written as motion/<instrument>_truth")


class HeightOptions(_Strict):
    pairs: list[str] = Field(default_factory=list, description="stereo pair configs "
                             "(configs/pairs/*.yaml, absolute or relative to the configs folder)")
    method: str | None = None
    every_s: float | None = Field(300.0, gt=0, description="at most one height per this many "
                                  "seconds (None: every simultaneous pair)")
    working_size_px: int | None = Field(
        384, ge=32, le=4096, description="longest side [px] of the rectified pseudo-images the "
        "dp method matches (seed chapter 5: section 5.3.5, Algorithm 4; its own default, 512, "
        "when None; other methods keep theirs); a pair file's options.dp.max_size_px wins")
    """The stereo working resolution of the nightly run (seed chapter 5, section 5.3.5:
    the pseudo-images' size N x M of eq. 5.8, here their longest side). The seed samples the
    pseudo-images at about the fisheye's resolution at the window centre, capped at 512 px;
    the nightly run matches at 384 px with the seed's 41 x 41 NCC window (section 5.4.1), a
    little over half the pixels and three quarters of the disparity band. Measured on the 25
    pairs of the nightly bench's 2-hour 1000 px twin window (``python bench/stereo_nightly.py
    --sizes 256 384 512``, BENCHMARKS.md "Stereo cloud height"): median absolute height error
    against the twin's truth 0.161 % (3.7 m) at 384 px, 0.248 % (3.8 m) at 256 px, 0.146 %
    (3.7 m) at 512 px, all within the 2 % of the full-scale issue; 0.28 / 0.17 / 0.59 s of CPU
    per pair. 384 px rather than 256 px because of the forecasts: through the whole nightly run
    (``bench/nightly.py --hours 2 ... --height-working-size``) the RMSE skill at 5 / 10 / 15 min
    moved by at most 0.003 at 384 px from 512 px, by up to 0.011 at 256 px (the full-scale
    issue allows 0.01)."""


class ForecastOptions(_Strict):
    domain: str | None = Field(None, description="forecast domain (configs/domains/*.yaml id or "
                               "path); None: the forecast stage is skipped, saying so")
    instruments: list[SafeId] | None = Field(None, description="cameras to forecast from "
                                             "(default: the site's HDR cameras)")
    issue_every_s: float | None = Field(None, gt=0, description="at most one issue time per "
                                        "this many seconds (None: every image)")
    method: str | None = None
    camera: CameraChoice = Field("auto", description="as motion.camera; truth is "
                                 "truth-assisted (forecast/<instrument>_truth)")
    classes: Literal["product", "detect", "truth"] = Field(
        "product", description="cloud classes: the detection product, the default detector "
        "on each image, or truth (twin: truth-assisted)")
    height: Literal["auto", "product", "ceilometer", "truth"] = Field(
        "auto", description="cloud height ladder (skycast.height.ladder); truth (twin) takes "
        "truth_ceilometer: truth-assisted")


class VerifyOptions(_Strict):
    product: str = "forecast"
    variable: str = "ghi"
    reference: str | None = "ghi_persistence"
    network: str | None = None


class StageOptions(_Strict):
    ingest: IngestOptions = IngestOptions()
    calibrate: CalibrateOptions = CalibrateOptions()
    detect: DetectOptions = DetectOptions()
    motion: MotionOptions = MotionOptions()
    height: HeightOptions = HeightOptions()
    forecast: ForecastOptions = ForecastOptions()
    verify: VerifyOptions = VerifyOptions()


class NightlySite(_Strict):
    """One site of the nightly run: its id, where its data come from, which instruments."""

    id: SafeId
    site_config: str | None = Field(None, description="site config YAML (default: the one "
                                                      "stored in the archive or the twin's)")
    sources: list[Source] = Field(default_factory=list)
    instruments: list[SafeId] | None = Field(None, description="instruments to process "
                                                               "(default: all in the archive)")
    options: StageOptions = StageOptions()


_CRON_FIELDS = (("minute", 0, 59), ("hour", 0, 23), ("day of month", 1, 31), ("month", 1, 12),
                ("day of week", 0, 7))
_CRON_NAMES = {"jan", "feb", "mar", "apr", "may", "jun", "jul", "aug", "sep", "oct", "nov",
               "dec", "sun", "mon", "tue", "wed", "thu", "fri", "sat"}


def check_cron(expr: str) -> str:
    """A five-field cron expression (``m h dom mon dow``: numbers, ``*``, ranges ``a-b``,
    steps ``/n``, lists ``a,b``, month and day names), else ValueError naming the field."""
    parts = expr.split()
    if len(parts) != 5:
        raise ValueError(f"cron {expr!r} has {len(parts)} field(s); give 5: minute hour "
                         "day-of-month month day-of-week (e.g. '30 3 * * *')")
    for text, (name, lo, hi) in zip(parts, _CRON_FIELDS, strict=True):
        for item in text.split(","):
            rng, _, step = item.partition("/")
            if step and not (step.isdigit() and int(step) > 0):
                raise ValueError(f"cron {expr!r}: bad step {step!r} in the {name} field")
            if rng == "*":
                continue
            for v in rng.split("-", 1):
                if v.lower() in _CRON_NAMES and name in ("month", "day of week"):
                    continue
                if not v.isdigit() or not lo <= int(v) <= hi:
                    raise ValueError(f"cron {expr!r}: {v!r} is not a valid {name} "
                                     f"({lo}-{hi})")
    return expr


class Schedule(_Strict):
    cron: str = Field("30 3 * * *", description="cron expression of the deployment")
    timezone: str = "UTC"
    lag_days: int = Field(1, ge=0, description="a scheduled run processes the solar day this "
                                               "many days before today (UTC)")

    @field_validator("cron")
    @classmethod
    def _cron(cls, v: str) -> str:
        return check_cron(v)

    @field_validator("timezone")
    @classmethod
    def _zone(cls, v: str) -> str:
        import zoneinfo

        try:
            zoneinfo.ZoneInfo(v)
        except (zoneinfo.ZoneInfoNotFoundError, ValueError):
            raise ValueError(f"unknown time zone {v!r} (an IANA name such as UTC or "
                             "America/Los_Angeles)") from None
        return v


class NightlyConfig(_Strict):
    """A nightly run: sites, their sources, the stages to run, the schedule."""

    sites: list[NightlySite] = Field(min_length=1)
    stages: list[Literal[STAGES]] = Field(default_factory=lambda: list(STAGES))  # type: ignore[valid-type]
    schedule: Schedule = Schedule()
    lock_stale_s: float = Field(3600.0, gt=0, description="a site-day lock whose heartbeat "
                                                          "is older than this is taken over")
    threads: int = Field(1, ge=1, le=64, description="instruments of a site-day processed at "
                         "once within a stage (calibrate, detect, motion, forecast); the "
                         "products do not depend on it")
    parts_per_thread: int = Field(
        4, ge=1, le=64, description="with threads > 1, the contiguous parts each instrument's "
        "images (detect, motion) and each stereo pair's times (height) are cut into, per "
        "thread: the workers take the next part as they finish one, so that few wait at the "
        "end of a stage; the products do not depend on it")
    parallel: Literal["processes", "threads"] = Field(
        "processes", description="how the instruments of a stage run at once when threads > 1: "
        "a worker process each (the site-day's own pool, or the tasks of the Dask cluster "
        "when the site-day runs on a Dask worker), or threads of the site-day's process "
        "(which share Python's interpreter lock)")

    @model_validator(mode="after")
    def _unique(self) -> NightlyConfig:
        ids = [s.id for s in self.sites]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"site ids repeated: {dup}")
        if len(set(self.stages)) != len(self.stages):
            raise ValueError("stages repeated")
        return self

    def site(self, site_id: str) -> NightlySite:
        for s in self.sites:
            if s.id == site_id:
                return s
        raise KeyError(f"no site {site_id!r} in the nightly config (sites: "
                       f"{[s.id for s in self.sites]})")


def solar_day_window(day: str, longitude: float) -> tuple[pd.Timestamp, pd.Timestamp]:
    """UTC window [start, end) of the local solar day ``day`` at ``longitude`` [deg east].

    The inverse of :func:`skycast.camera.solar.solar_day_labels`: a time belongs to solar day
    ``D`` when ``UTC + longitude / 15 h`` falls on date ``D``.

    Returns
    -------
    start, end : pandas.Timestamp
        UTC, tz-aware; ``end`` is exclusive (24 h after ``start``).
    """
    d = pd.Timestamp(day)
    if d.tzinfo is not None or d != d.normalize():
        raise ValueError(f"{day!r}: a solar day is a date YYYY-MM-DD")
    start = to_utc_timestamp(d - pd.to_timedelta(float(longitude) / 15.0, unit="h"),
                             source="solar day start", timezone="UTC")
    return start, start + pd.Timedelta(days=1)


def solar_days(start: str, end: str) -> list[str]:
    """The days ``start`` .. ``end`` inclusive, as ``YYYY-MM-DD``."""
    days = pd.date_range(pd.Timestamp(start), pd.Timestamp(end), freq="D")
    if len(days) == 0:
        raise ValueError(f"empty day range {start} .. {end} (end before start)")
    return [d.strftime("%Y-%m-%d") for d in days]
