"""Report pieces of a characterisation: a section for the report builder, and a standalone page.

:func:`characterisation_section` returns ``(title, text, tables, figures)`` with ``tables`` a
list of ``(caption, header, rows)`` and ``figures`` a list of ``(file name, caption)``, for any
report builder to lay out; :func:`html_page` renders sections as one self-contained HTML page
(figures referenced by file name beside it). Both are pure: strings in, strings out.
"""

from __future__ import annotations

import html
import math
from typing import Any

__all__ = ["characterisation_section", "html_page", "FIGURE_CAPTIONS"]

FIGURE_CAPTIONS = {
    "dark": "Dark response: histograms per integration time (seed fig. 2.5a), single frames "
            "against the shortest level's mean (fig. 2.5b), bias fixed pattern (fig. 2.6a), "
            "dark current and hot pixels.",
    "ptc": "Photon transfer curve of one exposure (seed fig. 2.11a): temporal noise against "
           "mean signal, shot-noise limit for the fitted gain, read noise, saturation.",
    "prnu": "Flat reference and PRNU gains from the 5th-order surface (seed section 2.5.3).",
    "linearity": "Linearity (seed fig. 2.8): measured over modelled longer exposure per colour, "
                 "the fitted response deviation and the linear window.",
    "hdr_noise": "Noise of HDR composites against the shot-noise limit of eq. 2.7 (seed fig. "
                 "2.11b).",
    "stray_light": "Stray light from shaded/unshaded pairs (seed fig. 2.12): residual "
                   "fractional intensity, RBR shift, profile along the solar principal plane.",
    "colour": "Colour chart patches before and after the fitted colour-correction matrix "
              "(seed section 2.5.8).",
}

_ROWS = (
    ("gain_e_per_count", "gain", "e- per count", "{:.4g}"),
    ("read_noise_counts", "read noise", "counts", "{:.3g}"),
    ("full_well_e", "full well (saturation)", "e-", "{:.0f}"),
    ("dynamic_range_db", "dynamic range, one exposure", "dB", "{:.1f}"),
    ("bias_counts", "dark bias", "counts", "{:.2f}"),
    ("dark_current_counts_per_s", "dark current (median)", "counts s-1", "{:.3g}"),
    ("hot_pixels", "hot pixels", "pixels", "{:d}"),
    ("prnu_percent", "PRNU", "%", "{:.3f}"),
    ("linear_window_counts", "linear window", "counts", None),
    ("stray_light_mean_fraction", "stray light, mean (I2 - I1) / I1", "1", "{:.4f}"),
)


_TRUTH_KEY = {"full_well_e": "saturation_e"}
"""Planted figure to show beside a measured one where the names differ (the PTC measures the
well as recorded, through the response's compression)."""


def _fmt(v: Any, f: str | None) -> str:
    if v is None:
        return "-"
    if isinstance(v, list | tuple):
        return " - ".join(_fmt(x, "{:.0f}") for x in v)
    if isinstance(v, float) and not math.isfinite(v):
        return "-"
    try:
        return f.format(v) if f else str(v)
    except (ValueError, TypeError):
        return str(v)


def characterisation_section(results: dict, figures: dict[str, str] | None = None, *,
                             title: str = "Camera characterisation",
                             truth: dict | None = None) -> tuple[str, str, list, list]:
    """The report section of a characterisation run.

    Parameters
    ----------
    results : the run's JSON figures (``skycast characterise all --json``)
    figures : {figure name: file name} (names of :func:`skycast.characterise.figures.run_figures`)
    title : section title
    truth : optional planted figures (a twin camera's ``truth.json``) shown beside the measured

    Returns
    -------
    (title, text, tables, figures): ``tables`` is a list of ``(caption, header, rows)``,
    ``figures`` a list of ``(file name, caption)``.
    """
    text = ("Measured as in the seed's section 2.5: dark series (2.5.2), flat series (2.5.1, "
            "2.5.3), exposure pairs of a steady scene (2.5.4), repeated HDR brackets (2.5.6), "
            "shaded and unshaded pairs (2.5.7) and a colour chart (2.5.8), as far as the stacks "
            "given allow.")
    header = ["quantity", "measured", "unit"] + (["planted"] if truth else [])
    rows = []
    for key, name, unit, f in _ROWS:
        if key not in results:
            continue
        row = [name, _fmt(results[key], f), unit]
        if truth:
            row.append(_fmt(truth.get(_TRUTH_KEY.get(key, key)), f))
        rows.append(row)
    tables = [("Figures of the camera", header, rows)]
    if "color_correction_matrix" in results:
        m = results["color_correction_matrix"]
        tables.append(("Colour-correction matrix (rows = output R, G, B)",
                       ["", "R in", "G in", "B in"],
                       [[o] + [f"{v:.4f}" for v in r] for o, r in zip("RGB", m, strict=True)]))
    secs = results.get("seconds")
    if secs:
        tables.append(("Time per analysis", ["analysis", "seconds"],
                       [[k, f"{v:.1f}"] for k, v in secs.items()]))
    figs = [(fn, FIGURE_CAPTIONS.get(name, name)) for name, fn in (figures or {}).items()]
    return title, text, tables, figs


def html_page(title: str, sections: list[tuple[str, str, list, list]]) -> str:
    """A standalone HTML page of report sections (figures by relative file name)."""
    e = html.escape
    out = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>", f"<title>{e(title)}</title>",
           "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
           "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
           "padding:3px 8px;text-align:right}th{background:#eee}td:first-child{text-align:left}"
           "img{max-width:100%}figcaption{font-size:90%;color:#444}</style></head><body>",
           f"<h1>{e(title)}</h1>"]
    for sec_title, text, tables, figures in sections:
        out.append(f"<h2>{e(sec_title)}</h2><p>{e(text)}</p>")
        for caption, header, rows in tables:
            out.append(f"<table><caption>{e(caption)}</caption><tr>"
                       + "".join(f"<th>{e(str(h))}</th>" for h in header) + "</tr>")
            for r in rows:
                out.append("<tr>" + "".join(f"<td>{e(str(c))}</td>" for c in r) + "</tr>")
            out.append("</table>")
        for fn, caption in figures:
            out.append(f"<figure><img src='{e(fn)}' alt='{e(fn)}'><figcaption>{e(caption)}"
                       "</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"
