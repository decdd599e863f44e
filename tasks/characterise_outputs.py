"""What a characterisation run writes: archive references, reference files, config, report.

:func:`store_references` stores each measured reference in the archive
(:mod:`skycast.storage.references`), :func:`export_references` writes ``dark.npy`` and
``flat.npy`` for instrument configs that name files, :func:`updated_instrument` is the
instrument config with what was measured, and :func:`write_outputs` the figures and the HTML
report. :func:`skycast.tasks.characterise.finish_run` calls them; that module re-exports them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from skycast.config import InstrumentConfig

if TYPE_CHECKING:
    from skycast.characterise.dark import DarkResult
    from skycast.characterise.flats import FlatResult
    from skycast.tasks.characterise import CharacterisationRun

__all__ = ["store_references", "export_references", "updated_instrument", "write_outputs"]


def _reference_data(run: CharacterisationRun) -> dict[str, tuple[dict, dict]]:
    """{kind: (data variables, metrics)} of what a run measured."""
    out: dict[str, tuple[dict, dict]] = {}
    o = run.objects
    if "dark" in o:
        d: DarkResult = o["dark"]
        out["dark"] = ({
            "coef": (("term", "y", "x"), d.coef, {
                "long_name": "dark model a(t) = coef[0] + coef[1] t + coef[2] t^2 (seed eq. 2.3)",
                "units": "counts, counts s-1, counts s-2"}),
            "hot": (("y", "x"), d.hot.astype(np.uint8), {"long_name": "hot pixel", "units": "1"}),
        }, run.results["dark"])
    if "flat" in o:
        f: FlatResult = o["flat"]
        out["flat"] = ({
            "flat": (("y", "x"), f.flat, {"long_name": f"flat reference ({f.flat_method}), mean "
                                          "1 per channel", "units": "1"}),
            "prnu": (("y", "x"), f.prnu_map, {"long_name": "PRNU gains b_ij", "units": "1"}),
        }, run.results["flat"])
        mu, var, n = f.bins.curve(None, min_pixels=20)
        out["ptc"] = ({"mean_counts": (("bin",), mu, {"units": "counts"}),
                       "variance_counts2": (("bin",), var, {"units": "counts2"}),
                       "pixels": (("bin",), n, {"units": "1"})},
                      {k: run.results["flat"][k] for k in (
                          "gain_e_per_count", "read_noise_counts", "full_well_e",
                          "dynamic_range_db") if k in run.results["flat"]})
    if "linearity" in o:
        lr = o["linearity"]
        out["linearity"] = ({
            "nodes_counts": (("node",), lr.nodes_counts, {"units": "counts above the dark level"}),
            "h": (("channel", "node"), lr.h, {"long_name": "ln(1 + deviation)", "units": "1"}),
            "h_pooled": (("node",), lr.h_pooled, {"units": "1"}),
            "window_counts": (("end",), np.asarray(lr.window_counts), {"units": "counts"}),
        }, run.results["linearity"])
    if "hdr_noise" in o:
        h = o["hdr_noise"]
        out["hdr_noise"] = ({"mean_counts": (("bin",), h.mean_counts, {"units": "counts"}),
                             "std_counts": (("bin",), h.std_counts, {"units": "counts"}),
                             "limit_counts": (("bin",), h.limit_counts, {"units": "counts"})},
                            run.results["hdr_noise"])
    if "stray_light" in o:
        s = o["stray_light"]
        out["stray_light"] = ({
            "fraction": (("y", "x"), s.fraction, {"long_name": "(I2 - I1) / I1", "units": "1"}),
            "rbr_shift": (("y", "x"), s.rbr_shift, {"long_name": "RBR2 - RBR1", "units": "1"}),
        }, run.results["stray_light"])
    if "colour" in o:
        c = o["colour"]
        out["colour"] = ({"ccm": (("out", "in"), c.ccm, {
            "long_name": "colour-correction matrix, rows = output R, G, B", "units": "1"})},
            run.results["colour"])
    return out


def store_references(run: CharacterisationRun, archive_url: str, site: str, instrument: str,
                     valid_from) -> dict[str, str]:
    """Store every reference of a run in the archive, valid from ``valid_from``; returns the
    ids by kind (:mod:`skycast.storage.references`)."""
    from skycast.storage.archive import Archive
    from skycast.storage.references import store_reference
    from skycast.times import to_utc_timestamp

    vf = to_utc_timestamp(valid_from, source="--valid-from")
    arc = Archive(archive_url, "a")
    arc.ensure_site(site)
    ids = {}
    for kind, (data, metrics) in _reference_data(run).items():
        ids[kind] = store_reference(arc, site, instrument, kind, data, valid_from=vf,
                                    metrics=metrics, source=run.sources.get(kind, ""))
    return ids


def updated_instrument(inst: InstrumentConfig, run: CharacterisationRun, *,
                       dark_reference: str | None = None,
                       flat_reference: str | None = None) -> InstrumentConfig:
    """The instrument config with what the run measured: linear window, colour matrix and the
    dark and flat references (a path, or ``archive:dark`` / ``archive:flat``)."""
    upd: dict[str, Any] = {}
    win = run.window_fraction(inst.full_scale)
    if win is not None:
        upd["linear_window"] = (round(win[0], 5), round(win[1], 5))
    if "colour" in run.objects:
        upd["color_correction_matrix"] = tuple(tuple(round(float(v), 6) for v in row)
                                               for row in run.objects["colour"].ccm)
    if dark_reference is not None and "dark" in run.objects:
        upd["dark_reference"] = dark_reference
    if flat_reference is not None and "flat" in run.objects:
        upd["flat_reference"] = flat_reference
    return InstrumentConfig.model_validate({**inst.model_dump(), **upd})


def export_references(run: CharacterisationRun, out_dir: str | Path, *,
                      exposure_times_s) -> dict[str, str]:
    """Write ``dark.npy`` ((n, H, W) a_ij(t) at the bracket's times) and ``flat.npy`` ((H, W))
    into ``out_dir`` for instrument configs that name reference files; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    if "dark" in run.objects:
        p = out / "dark.npy"
        np.save(p, run.objects["dark"].reference(exposure_times_s))
        paths["dark"] = str(p)
    if "flat" in run.objects:
        p = out / "flat.npy"
        np.save(p, run.objects["flat"].flat)
        paths["flat"] = str(p)
    return paths


def write_outputs(run: CharacterisationRun, report_dir: str | Path, *, title: str) -> dict:
    """Figures (PNG) and the standalone HTML report of a run; returns their paths."""
    from skycast.characterise.figures import run_figures
    from skycast.characterise.report import characterisation_section, html_page

    out = Path(report_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = run_figures(run.objects)
    paths = {}
    for name, fig in figs.items():
        p = out / f"{name}.png"
        fig.savefig(p, dpi=90)
        paths[name] = str(p)
    sec = characterisation_section(run.results, {k: Path(v).name for k, v in paths.items()},
                                   title=title)
    html = out / "characterisation.html"
    html.write_text(html_page(title, [sec]))
    return {"html": str(html), "figures": paths}
