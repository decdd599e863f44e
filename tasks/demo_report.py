"""The demo's report: built from the archive and the stages' results, and written to a folder.

:func:`build_demo_report` reads the archive through ``Archive``'s public methods only (summary,
previews, sensors, quarantined) and returns a :class:`skycast.report.Report` of the section
functions in :data:`DEMO_SECTIONS` (:mod:`skycast.tasks.demo_sections`, which says how a stage
adds its own); :func:`write_demo_report` writes ``report.html`` (self-contained), ``report.md``
and the PNG figures beside it. This module re-exports the sections' names and
:class:`DemoContext` (:mod:`skycast.tasks.demo_context`).

Figures are capped in size and count (previews at most 512 px, time series decimated to at most
3000 samples and 24 stations per network), so the report takes seconds, not minutes.
"""

from __future__ import annotations

from skycast.report import Report
from skycast.tasks import demo_sections
from skycast.tasks.demo_context import DemoContext, _real_and_twin
from skycast.tasks.demo_sections import (  # noqa: F401 - re-exported (demo_sections.__all__)
    DEMO_SECTIONS,
    SERIES_VARIABLES,
    archive_section,
    calibration_section,
    detect_section,
    headline_section,
    previews_section,
    quarantine_section,
    series_section,
    stages_section,
)
from skycast.tasks.demo_tables import LONG_TABLE_ROWS
from skycast.tasks.report import write_report

__all__ = ["DemoContext", "build_demo_report", "write_demo_report", "LONG_TABLE_ROWS",
           *demo_sections.__all__]


def build_demo_report(archive: str, stages: dict, seconds: float, *,
                      series_windows: dict[tuple[str, str], tuple[str, str]] | None = None,
                      sections: dict[str, dict] | None = None) -> Report:
    """The demo report of ``archive`` after a run whose stages returned ``stages``.

    Parameters
    ----------
    archive : str
        Archive path or fsspec URL.
    stages : dict
        Stage name to its result dict (``seconds`` is its time [s], ``skipped`` a reason).
    seconds : float
        Wall time of the whole run [s].
    series_windows : dict, optional
        ``{(site, network): (start, end)}`` UTC windows of time-series figures (default: all).
    sections : dict, optional
        Report content of the science stages (:func:`skycast.flows.demo_stages.science_stages`).
    """
    ctx = DemoContext(archive, stages, seconds, dict(series_windows or {}), dict(sections or {}))
    real, _ = _real_and_twin(ctx)
    rep = Report("skycast demo report", intro=(
        f"Archive `{archive}`. Every stage that exists, on the embedded defaults: "
        + ("the synthetic twin (its ground truth used only to score the stages that say so; "
           "the cameras calibrated blind from their own images)"
           if "twin" in stages else "no twin")
        + (", and the real recorded data found." if real else
           "; no real recorded data was found.")))
    for section in DEMO_SECTIONS:
        section(rep, ctx)
    return rep


def write_demo_report(archive: str, out_dir: str, stages: dict, seconds: float, *,
                      series_windows: dict[tuple[str, str], tuple[str, str]] | None = None,
                      sections: dict[str, dict] | None = None) -> dict[str, str]:
    """Build the demo report and write ``report.html``, ``report.md`` and the figures.

    Returns
    -------
    dict
        ``{"html": path, "markdown": path, "figures": [path, ...]}``.
    """
    rep = build_demo_report(archive, stages, seconds, series_windows=series_windows,
                            sections=sections)
    return write_report(rep, out_dir)
