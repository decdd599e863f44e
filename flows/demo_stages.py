"""The demo's science stages after the twin and the calibration: detection, motion, height,
characterisation, and forecasts with their verification against persistence.

:func:`science_stages` runs each stage through its own flow or task on the demo's Dask cluster
and returns ``(stages, sections)``: ``stages`` maps a stage name to its JSON-safe result (with
``seconds``, or ``skipped`` and the reason), ``sections`` maps a stage name to the report content
its stage module builds (``{"title", "text", "tables", "figures"}``), which
:mod:`skycast.tasks.demo_report` places on the page. A stage whose inputs are missing (no twin
archive, no real data) is skipped with the reason; nothing here holds science.
"""

from __future__ import annotations

import time
from pathlib import Path

from skycast.errors import SkycastError

__all__ = ["science_stages", "DETECT_INSTRUMENTS", "MOTION_INSTRUMENT"]

DETECT_INSTRUMENTS = ("usi1", "usi2", "tsi1")
"""The demo twin's cameras whose images are classified (configs/twin/demo.yaml)."""

MOTION_INSTRUMENT = "usi1"


def _timed(stages: dict, name: str, fn, *args, **kwargs):
    """Run one stage: its result (with ``seconds``) into ``stages``; a user-facing error
    (missing inputs, bad data) becomes ``skipped`` with the message."""
    t0 = time.perf_counter()
    try:
        out = fn(*args, **kwargs)
    except SkycastError as exc:
        stages[name] = {"skipped": str(exc), "seconds": round(time.perf_counter() - t0, 1)}
        return None
    if isinstance(out, dict):
        stages[name] = {**out, "seconds": round(time.perf_counter() - t0, 1)}
    return out


def _has_images(archive: str, site: str, instrument: str) -> bool:
    from skycast.storage.archive import Archive

    arc = Archive(archive, "r")
    return site in arc.sites() and instrument in arc.instruments(site)


def science_stages(archive: str, work_dir: str, data_dir: str | None, dask_address: str, *,
                   site: str, day: str | None = None, twin: bool = True,
                   characterise: bool = True) -> tuple[dict, dict]:
    """Detection, motion, height, characterisation and forecast of the demo.

    Parameters
    ----------
    archive : str
        The demo archive (path or fsspec URL) holding the twin day and its calibrations.
    work_dir : str
        Folder for files a stage writes beside the archive (the characterisation lab).
    data_dir : str or None
        Real data folder (the WAHRSIS stereo pair for the height stage).
    dask_address : str
        The demo's Dask scheduler.
    site : str
        The twin's site id.
    day : str, optional
        The twin's day (UTC, ``YYYY-MM-DD``) for the height stage's pairs.
    twin, characterise : bool
        Whether the twin stages and the lab characterisation run.
    """
    stages: dict[str, dict] = {}
    sections: dict[str, dict] = {}
    if twin:
        from skycast.flows.detect import demo_detect, report_section

        done = []
        for inst in DETECT_INSTRUMENTS:
            if not _has_images(archive, site, inst):
                stages[f"detect/{inst}"] = {"skipped": f"no images of {inst} in the archive"}
                continue
            if _timed(stages, f"detect/{inst}", demo_detect, archive, site, inst, day, day,
                      dask_address=dask_address) is not None:
                done.append(inst)
        if done:
            sections["detect"] = report_section(archive, site, done)

        from skycast.flows.motion import demo_motion_stage
        from skycast.tasks.motion_report import motion_report_section

        window = (f"{day}T00:00:00Z", f"{day}T23:59:59Z") if day else (None, None)
        mo = _timed(stages, f"motion/{MOTION_INSTRUMENT}", demo_motion_stage, archive,
                    dask_address, site=site, instrument=MOTION_INSTRUMENT, start=window[0],
                    end=window[1])
        if mo is not None:
            sections["motion"] = motion_report_section(archive, site, MOTION_INSTRUMENT,
                                                       camera=mo.get("camera", "auto"))

    from skycast.tasks.height_report import demo_heights, height_report_section

    t0 = time.perf_counter()
    heights = demo_heights(archive if twin else None, data_dir, day=day)
    stages["height"] = {**heights.summary, "seconds": round(time.perf_counter() - t0, 1)}
    if heights.twin or heights.wahrsis:
        sections["height"] = height_report_section(heights)

    if characterise:
        from skycast.tasks.characterise_demo import demo_characterisation

        ch = _timed(stages, "characterise/twin-lab", demo_characterisation,
                    str(Path(work_dir) / "characterisation"), archive)
        if ch is not None:
            sections["characterise"] = _characterisation_content(ch)
            stages["characterise/twin-lab"] = {
                "results": {k: v for k, v in ch["results"].items()
                            if not isinstance(v, (dict, list))},
                "ingest": ch["ingest"], "seconds": ch["seconds"].get("total"),
                "seconds_by_step": ch["seconds"]}

    if twin:
        from skycast.flows.forecast import demo_forecast, demo_forecast_section

        window = (f"{day}T00:00:00Z", f"{day}T23:59:59Z") if day else (None, None)
        out = _timed(stages, "forecast", demo_forecast, archive, dask_address=dask_address,
                     start=window[0], end=window[1])
        if out is not None:
            sections["forecast"] = demo_forecast_section(archive, out)
            ev = out.get("evaluation") or {}
            if ev.get("horizons"):
                from skycast.tasks.forecast_report import forecast_summary

                sections["headline/forecast"] = forecast_summary(ev, site=site,
                                                                 instrument="usi1")
            stages["forecast"] = {
                **{k: v for k, v in stages["forecast"].items() if k != "evaluation"},
                "skill_rmse": {f"{r['horizon_s'] // 60} min": r.get("skill")
                               for r in ev.get("horizons", [])
                               if r.get("horizon_s") in (300, 600, 900)}}
    return stages, sections


def _characterisation_content(res: dict) -> dict:
    """The characterisation section (tuples of captions, headers, rows and figure files) as
    report content: DataFrames and PNG bytes."""
    import pandas as pd

    title, text, tables, figures = res["section"]
    files = {Path(p).name: Path(p) for p in res["report"]["figures"].values()}
    tabs = {cap: pd.DataFrame(rows, columns=header) for cap, header, rows in tables}
    figs = {cap: files[fn].read_bytes() for fn, cap in figures if fn in files}
    return {"title": title, "text": text, "tables": tabs, "figures": figs}
