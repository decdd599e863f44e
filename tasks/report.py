"""Report tasks: calibration against the twin's truth, and writing a report's files.

Functions take an archive URI, ids and an output folder, read through ``storage`` and return
small JSON-safe summaries (no arrays cross a task boundary). The report itself is built in
memory with :mod:`skycast.report`; :func:`write_report` writes it (the demo's sections are in
``skycast.tasks.demo_report``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from skycast.report import Report

__all__ = ["calibration_vs_truth", "write_report"]


def calibration_vs_truth(archive: str, site: str, instrument: str, *,
                         max_zenith_deg: float = 75.0) -> dict:
    """Pixel error of the stored calibration against the twin's true camera model.

    The sky up to ``max_zenith_deg`` is projected through both models (the seed's "true" error,
    section 3.6.3, :func:`skycast.camera.compare.model_difference_px`); the fitted and true
    principal point and rotation are returned beside it.
    """
    from skycast.camera.compare import model_difference_px
    from skycast.camera.model import CameraModel
    from skycast.storage.archive import Archive
    from skycast.storage.calibrations import load_calibration

    arc = Archive(archive, "r")
    fitted, entry = load_calibration(arc, site, instrument)
    truth_attrs = arc.product(site, f"truth_camera/{instrument}").attrs
    truth = CameraModel.from_dict(json.loads(truth_attrs["camera_model"]))
    diff = model_difference_px(fitted, truth, max_zenith_deg=max_zenith_deg)
    fd, td = fitted.to_dict(), truth.to_dict()
    for d in (fd, td):  # azimuth-like angles on [0, 360)
        d["rotation_deg"] = float(d["rotation_deg"]) % 360.0
    keys = ("x0_px", "y0_px", "alpha_x_px", "rotation_deg", "tilt_deg")
    return {
        "calibration_id": entry.get("id"),
        "fit_rmse_px": entry["metrics"].get("rmse_px"),
        "n_points": entry["metrics"].get("n_points"),
        "n_off_track": entry["metrics"].get("n_off_track"),
        "true_rmse_px": diff["rmse_px"],
        "true_max_px": diff["max_px"],
        "fitted": {k: fd.get(k) for k in keys if k in fd},
        "truth": {k: td.get(k) for k in keys if k in td},
    }


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename (no half-written file)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_report(report: Report, out_dir: str, *, name: str = "report") -> dict[str, str]:
    """Write a :class:`skycast.report.Report` as ``<name>.html``, ``<name>.md`` and its PNGs.

    The HTML page is self-contained (figures inline); the Markdown links the same figures as
    PNG files written beside it. Each file is replaced atomically.

    Returns
    -------
    dict
        ``{"html": path, "markdown": path, "figures": [path, ...]}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = []
    for fname, png in report.figure_files().items():
        _write_atomic(out / fname, png)
        figures.append(str(out / fname))
    for fname, data in report.files.items():  # data files the text links (CSV)
        _write_atomic(out / fname, data)
    _write_atomic(out / f"{name}.md", report.to_markdown().encode("utf-8"))
    _write_atomic(out / f"{name}.html", report.to_html().encode("utf-8"))
    return {"html": str(out / f"{name}.html"), "markdown": str(out / f"{name}.md"),
            "figures": figures, "data_files": [str(out / f) for f in report.files]}
