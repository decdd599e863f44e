"""The stages of the nightly run for one site and solar day (``skycast.tasks.nightly``).

Each stage function takes the site-day's :class:`~skycast.tasks.nightly_context.StageContext`,
runs the stage through its own task functions (URIs, ids and time windows in, a JSON-able summary
out) and decides nothing scientific itself: it picks the window (the site's solar day), the
instruments, and whether a stage is due (the calibration's refresh rule). They live by kind:
:mod:`~skycast.tasks.nightly_ingest`, :mod:`~skycast.tasks.nightly_image_stages` (calibrate,
detect, motion), :mod:`~skycast.tasks.nightly_product_stages` (height, forecast, verify) and
:mod:`~skycast.tasks.nightly_report`; :data:`STAGE_FUNCS` maps stage names to them. A stage
missing there or whose package is not installed is reported as not available.
"""

from __future__ import annotations

from collections.abc import Callable

from skycast.tasks.nightly_context import StageContext
from skycast.tasks.nightly_image_stages import stage_calibrate, stage_detect, stage_motion
from skycast.tasks.nightly_ingest import stage_ingest
from skycast.tasks.nightly_product_stages import stage_forecast, stage_height, stage_verify
from skycast.tasks.nightly_report import stage_report

__all__ = ["STAGE_FUNCS"]

STAGE_FUNCS: dict[str, Callable[[StageContext], dict]] = {
    "ingest": stage_ingest, "calibrate": stage_calibrate, "detect": stage_detect,
    "motion": stage_motion, "height": stage_height, "forecast": stage_forecast,
    "verify": stage_verify,
    "report": stage_report,
}
