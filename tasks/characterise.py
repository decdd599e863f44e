"""Characterisation tasks: lab folders in, figures, references and reports out (seed 2.5).

The plain functions take folder paths, archive URLs and ids (never arrays across a task
boundary) and call one ``skycast.characterise`` function each; the command line
(``skycast characterise ...``) and the Prefect task below call them.

A *lab root* holds one sub-folder per stack (any subset): ``dark/``, ``flat/``, ``linearity/``,
``hdr/``, ``stray/shaded`` + ``stray/unshaded``, ``colour/`` (with ``patches.csv``), each in
the lab-folder contract of :mod:`skycast.storage.lab_frames`; ``skycast twin generate`` on a
characterisation scene writes exactly that. :func:`characterise_lab` runs every analysis the
stacks allow, each using what the earlier ones measured (the dark model corrects the flats,
the flat and the linear window correct the HDR composites, ...).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skycast.characterise.colour import fit_colour_matrix, patch_means
from skycast.characterise.dark import DarkResult, characterise_dark
from skycast.characterise.flats import FlatResult, characterise_flats
from skycast.characterise.hdr_noise import hdr_noise
from skycast.characterise.linearity import fit_response, ratio_curve, series_samples
from skycast.characterise.stray_light import stray_light
from skycast.config import InstrumentConfig
from skycast.errors import BadInputError
from skycast.storage.lab_frames import LabSeries, open_lab_series, read_patch_table
from skycast.tasks.lazy_tasks import lazy_tasks

__all__ = ["LabOptions", "CharacterisationRun", "open_series", "dark_from_dir",
           "flats_from_dir", "linearity_from_dir", "bracket_rgb", "hdr_noise_from_dir",
           "stray_from_dirs", "colour_from_dir", "characterise_lab", "lab_folders",
           "LAB_FOLDERS", "finish_run", "store_references",
           "export_references", "updated_instrument", "write_outputs",
           "TOP_KEYS"]

TOP_KEYS = ("gain_e_per_count", "read_noise_counts", "dark_current_counts_per_s", "hot_pixels",
            "bias_counts", "prnu_percent", "linear_window_counts", "full_well_e",
            "dynamic_range_db", "stray_light_mean_fraction", "color_correction_matrix",
            "warnings")
"""The figures ``--json`` prints at the top level, as far as the stacks allow."""


@dataclass
class LabOptions:
    """How lab frames are read and analysed.

    Attributes
    ----------
    shift : right shift of MSB-aligned data [bits]
    bit_depth : bits of the counts after the shift
    bayer : Bayer pattern of raw frames (per-channel results) or None (greyscale)
    ad_halves : the sensor has two A/D halves to balance before the PRNU surface fit
    flat_method : 'uniform' (a uniformly lit flat) or 'surface' (a smooth source)
    tolerance : |deviation| bound of the linear window [1]
    """

    shift: int = 0
    bit_depth: int = 12
    bayer: str | None = None
    ad_halves: bool = False
    flat_method: str = "uniform"
    tolerance: float = 0.01

    @property
    def full_scale(self) -> int:
        return (1 << self.bit_depth) - 1


@dataclass
class CharacterisationRun:
    """Everything one characterisation measured.

    Attributes
    ----------
    results : JSON-safe figures: the top-level :data:`TOP_KEYS` and one section per analysis
    objects : the science results (``dark``, ``flat``, ``linearity``, ``ratio``, ``hdr_noise``,
        ``stray_light``, ``colour``) for references, figures and reports
    sources : the folder of each analysis
    seconds : wall time per analysis [s]
    """

    results: dict[str, Any] = field(default_factory=dict)
    objects: dict[str, Any] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)

    def window_fraction(self, full_scale: int) -> tuple[float, float] | None:
        """The measured linear window as fractions of full scale (for ``linear_window``)."""
        lo, hi = self.results.get("linear_window_counts") or (None, None)
        if lo is None or hi is None or not (np.isfinite(lo) and np.isfinite(hi)):
            return None
        return (max(0.0, float(lo) / full_scale), min(1.0, float(hi) / full_scale))


def open_series(folder: str | Path, opts: LabOptions) -> LabSeries:
    """The validated lab folder (names, sizes, bit depth checked from the headers)."""
    return open_lab_series(folder, shift=opts.shift, bit_depth=opts.bit_depth)


def dark_from_dir(folder: str | Path, opts: LabOptions) -> DarkResult:
    """Dark response of a dark series folder (seed 2.5.2)."""
    s = open_series(folder, opts)
    return characterise_dark(s.levels(), full_scale=opts.full_scale, shape=s.shape)


def flats_from_dir(folder: str | Path, opts: LabOptions, dark=None) -> FlatResult:
    """Photon transfer, PRNU, flat reference and the flats' linearity (seed 2.5.1-2.5.4)."""
    s = open_series(folder, opts)
    return characterise_flats(s.levels(), full_scale=opts.full_scale, shape=s.shape,
                              pattern=opts.bayer, dark=dark, flat_method=opts.flat_method,
                              ad_halves=opts.ad_halves, tolerance=opts.tolerance)


def linearity_from_dir(folder: str | Path, opts: LabOptions, dark=None):
    """Response fit, linear window and the fig. 2.8 curve of a steady-scene series (2.5.4).

    Returns (ResponseFit, ratio-curve dict, SeriesSamples).
    """
    from skycast.characterise.stack import channel_names

    s = open_series(folder, opts)
    smp = series_samples(s.levels(), full_scale=opts.full_scale, pattern=opts.bayer, dark=dark,
                         shape=s.shape)
    if len(smp.times_s) < 3:
        raise BadInputError(str(folder), "the linearity needs a steady scene at three or more "
                            "integration times")
    single = bool(np.any(smp.n_repeats < 2))
    # saturated: within 2 % of the largest mean signal of the series
    ceiling = 0.98 * float(np.nanmax(smp.samples))
    resp = fit_response(smp.times_s, smp.samples, channels=smp.channels,
                        channel_names=channel_names(opts.bayer),
                        variances=None if single else smp.variances, n_repeats=smp.n_repeats,
                        ceiling_counts=ceiling, offset_counts=smp.offset_counts,
                        tolerance=opts.tolerance,
                        gauge_counts=(0.25 * opts.full_scale, 0.6 * opts.full_scale))
    ratio = ratio_curve(smp.times_s, smp.samples, channels=smp.channels,
                        offset_counts=smp.offset_counts, ceiling_counts=ceiling)
    return resp, ratio, smp


def _dark_at(dark, times) -> np.ndarray | float | None:
    if isinstance(dark, DarkResult):
        return dark.reference(times)
    return dark


def bracket_rgb(folder: str | Path, opts: LabOptions, *, dark=None, flat=None,
                window=(0.1, 0.9), exposure_times_s=None) -> tuple[np.ndarray, int]:
    """Mean HDR RGB of the repeated brackets of a folder (the ingest's raw chain), and the
    number of brackets. Needs ``opts.bayer``."""
    from skycast.imaging.pipeline import process_raw_bracket

    if opts.bayer is None:
        raise BadInputError(str(folder), "colour analyses need the Bayer pattern (--bayer)")
    s = open_series(folder, opts)
    times = list(exposure_times_s) if exposure_times_s is not None else s.exposures_s
    d = _dark_at(dark, times)
    acc = None
    n = 0
    for _src, frames in s.brackets(times):
        rgb = process_raw_bracket(frames, times, bayer_pattern=opts.bayer,
                                  full_scale=opts.full_scale, window=window, dark=d, flat=flat)
        acc = rgb.astype(np.float64) if acc is None else acc + rgb
        n += 1
    return (acc / n).astype(np.float32), n


def hdr_noise_from_dir(folder: str | Path, opts: LabOptions, *, gain_counts_per_e: float,
                       read_noise_counts: float, dark=None, flat=None, window=(0.1, 0.9)):
    """Noise of the repeated HDR composites of a folder against eq. 2.7 (2.5.6)."""
    s = open_series(folder, opts)
    times = s.exposures_s
    d = _dark_at(dark, times)
    bias = float(np.mean(dark.bias)) if isinstance(dark, DarkResult) else None
    return hdr_noise(s.brackets(times), times, full_scale=opts.full_scale,
                     gain_counts_per_e=gain_counts_per_e, read_noise_counts=read_noise_counts,
                     window=window, dark=d, flat=flat, bias_counts=bias)


def stray_from_dirs(shaded: str | Path, unshaded: str | Path, opts: LabOptions, *, dark=None,
                    flat=None, window=(0.1, 0.9), sun_xy_px=None, center_xy_px=None):
    """Stray light of a shaded/unshaded pair of bracket folders (2.5.7)."""
    i1, _ = bracket_rgb(shaded, opts, dark=dark, flat=flat, window=window)
    i2, _ = bracket_rgb(unshaded, opts, dark=dark, flat=flat, window=window)
    return stray_light(i1, i2, sun_xy_px=sun_xy_px, center_xy_px=center_xy_px)


def colour_from_dir(folder: str | Path, opts: LabOptions, *, patches=None, dark=None, flat=None,
                    window=(0.1, 0.9), preserve_white: bool = True):
    """Colour-correction matrix from a chart's brackets and its patch table (2.5.8)."""
    table = Path(patches) if patches else Path(folder) / "patches.csv"
    boxes, ref, names = read_patch_table(table)
    rgb, _ = bracket_rgb(folder, opts, dark=dark, flat=flat, window=window)
    meas = patch_means(rgb, boxes)
    white = next((i for i, n in enumerate(names) if n.strip().lower() == "white"), None)
    if white is None:
        white = int(np.argmax(ref.sum(axis=1)))
    return fit_colour_matrix(meas, ref, white_index=white, preserve_white=preserve_white)


def _timed(run: CharacterisationRun, name: str, fn, *args, **kw):
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    run.seconds[name] = round(time.perf_counter() - t0, 2)
    return out


LAB_FOLDERS = {"dark": "dark", "flat": "flat", "linearity": "linearity", "hdr": "hdr",
               "stray_shaded": "stray/shaded", "stray_unshaded": "stray/unshaded",
               "colour": "colour"}
"""Sub-folders of a lab root, by stack."""


def lab_folders(lab_dir: str | Path) -> dict[str, Path]:
    """The stack folders present in a lab root (:data:`LAB_FOLDERS`)."""
    root = Path(lab_dir)
    if not root.is_dir():
        raise BadInputError(str(root), "no such folder")
    found = {k: root / v for k, v in LAB_FOLDERS.items() if (root / v).is_dir()}
    if not found:
        raise BadInputError(str(root), "no stack folders (dark/, flat/, linearity/, hdr/, "
                            "stray/shaded + stray/unshaded, colour/)")
    return found


def characterise_lab(lab_dir: str | Path | None, opts: LabOptions, *,
                     folders: dict[str, str | Path] | None = None, sun_xy_px=None,
                     center_xy_px=None, patches=None, gain_e_per_count: float | None = None,
                     read_noise_counts: float | None = None, bias_counts: float | None = None,
                     window: tuple[float, float] | None = None) -> CharacterisationRun:
    """Run every analysis the stacks allow, each using what the earlier ones measured.

    Parameters
    ----------
    lab_dir : a lab root (module docstring), or None with ``folders``
    opts : reading and analysis options
    folders : stack folders by key of :data:`LAB_FOLDERS` (override or replace the root's)
    sun_xy_px, center_xy_px : (x, y) of the sun and the image centre in the stray-light pair
    patches : the colour chart's patch table (default ``colour/patches.csv``)
    gain_e_per_count, read_noise_counts : for the HDR noise without a flat series
    bias_counts : dark level when there is no dark series (default: estimated)
    window : linear window [fractions of full scale] when none is measured (default 0.1-0.9)

    Raises
    ------
    BadInputError
        From any stack, naming the file; or no stack at all.
    """
    f = dict(lab_folders(lab_dir)) if lab_dir is not None else {}
    f.update({k: Path(v) for k, v in (folders or {}).items() if v is not None})
    if not f:
        raise BadInputError(str(lab_dir), "no stack folders given")
    run = CharacterisationRun()
    r = run.results
    dark = bias_counts
    if "dark" in f:
        dark = _timed(run, "dark", dark_from_dir, f["dark"], opts)
        run.objects["dark"] = dark
        run.sources["dark"] = str(f["dark"])
        r["dark"] = dark.summary()
        for k in ("bias_counts", "dark_current_counts_per_s", "hot_pixels", "read_noise_counts"):
            r[k] = r["dark"][k]
    flat_map = None
    gain = 1.0 / gain_e_per_count if gain_e_per_count else None
    rn = read_noise_counts if read_noise_counts is not None else r.get("read_noise_counts")
    if "flat" in f:
        fl = _timed(run, "flat", flats_from_dir, f["flat"], opts, dark)
        run.objects["flat"] = fl
        run.sources["flat"] = str(f["flat"])
        r["flat"] = fl.summary()
        flat_map = fl.flat
        gain = fl.ptc["pooled"].gain_counts_per_e
        rn = fl.read_noise_counts
        for k in ("gain_e_per_count", "prnu_percent", "full_well_e", "dynamic_range_db"):
            r[k] = r["flat"][k]
        r.setdefault("read_noise_counts", r["flat"]["read_noise_counts"])
        if fl.bias_frames is not None and "dark" not in f and bias_counts is None:
            r["bias_counts"] = r["flat"]["bias_counts"]
        r["warnings"] = [*r.get("warnings", []), *(f"flat: {w}" for w in fl.warnings)]
        if "linear_window_counts" in r["flat"]:
            r["linear_window_counts"] = r["flat"]["linear_window_counts"]
            r["linear_window_source"] = "flat"
    if "linearity" in f:
        resp, ratio, _ = _timed(run, "linearity", linearity_from_dir, f["linearity"], opts,
                                dark)
        run.objects["linearity"] = resp
        run.objects["ratio"] = ratio
        run.sources["linearity"] = str(f["linearity"])
        r["linearity"] = {**resp.summary(), "ratio_pairs_s": ratio["pairs"],
                          "ratio": ratio["ratio"]}
        r["linear_window_counts"] = r["linearity"]["linear_window_counts"]
        r["linear_window_source"] = "linearity"
    win = run.window_fraction(opts.full_scale) or tuple(window or (0.1, 0.9))
    r["linear_window"] = [float(win[0]), float(win[1])]
    if "hdr" in f:
        if gain is None or rn is None:
            raise BadInputError(str(f["hdr"]), "the HDR noise needs the gain and read noise: "
                                "give a flat series (or --gain-e-per-count and "
                                "--read-noise-counts)")
        hn = _timed(run, "hdr", hdr_noise_from_dir, f["hdr"], opts, gain_counts_per_e=gain,
                    read_noise_counts=rn, dark=dark, flat=flat_map, window=win)
        run.objects["hdr_noise"] = hn
        run.sources["hdr_noise"] = str(f["hdr"])
        r["hdr_noise"] = hn.summary()
    if "stray_shaded" in f or "stray_unshaded" in f:
        if not ("stray_shaded" in f and "stray_unshaded" in f):
            raise BadInputError(str(f.get("stray_shaded") or f.get("stray_unshaded")),
                                "stray light needs both a shaded and an unshaded folder")
        sl = _timed(run, "stray_light", stray_from_dirs, f["stray_shaded"], f["stray_unshaded"],
                    opts, dark=dark, flat=flat_map, window=win, sun_xy_px=sun_xy_px,
                    center_xy_px=center_xy_px)
        run.objects["stray_light"] = sl
        run.sources["stray_light"] = f"{f['stray_shaded']} / {f['stray_unshaded']}"
        r["stray_light"] = sl.summary()
        r["stray_light_mean_fraction"] = sl.mean_fraction
    if "colour" in f:
        co = _timed(run, "colour", colour_from_dir, f["colour"], opts, patches=patches,
                    dark=dark, flat=flat_map, window=win)
        run.objects["colour"] = co
        run.sources["colour"] = str(f["colour"])
        r["colour"] = co.summary()
        r["color_correction_matrix"] = co.ccm.tolist()
    r["seconds"] = dict(run.seconds)
    return run


def finish_run(run: CharacterisationRun, opts: LabOptions, *, archive: str | None = None,
               site: str | None = None, instrument: str | None = None, valid_from=None,
               report_dir: str | None = None, export_dir: str | None = None,
               instrument_config: str | None = None, write_config: str | None = None,
               title: str = "Camera characterisation") -> dict:
    """Store references, export files, write the updated instrument config and the report;
    return the run's JSON figures with what was written.

    ``archive`` needs ``site``, ``instrument`` (default: the instrument config's id) and
    ``valid_from`` (default: now). ``write_config`` needs ``instrument_config``; the dark and
    flat references it names are the exported files, else ``archive:dark`` / ``archive:flat``.
    """
    import datetime as dt

    from skycast.storage.configs import load_config, write_config_file

    out = dict(run.results)
    inst = load_config(instrument_config, "instrument") if instrument_config else None
    if archive is not None:
        iid = instrument or (inst.id if inst else None)
        sid = site or (inst.site if inst else None)
        if not iid or not sid:
            raise BadInputError(str(archive), "storing references needs --site and "
                                "--instrument (or --instrument-config)")
        vf = valid_from or dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        out["references"] = store_references(run, archive, sid, iid, vf)
        out["valid_from"] = str(vf)
    paths = {}
    if export_dir is not None:
        if "dark" in run.objects and (inst is None or not inst.exposure_times_s):
            raise BadInputError(str(export_dir), "exporting the dark reference needs the "
                                "bracket's exposure times (--instrument-config)")
        paths = export_references(run, export_dir, exposure_times_s=inst.exposure_times_s
                                  if inst else ())
        out["exported"] = paths
    if write_config is not None:
        if inst is None:
            raise BadInputError(str(write_config), "--write-config needs --instrument-config")
        via_archive = archive is not None
        new = updated_instrument(
            inst, run,
            dark_reference=paths.get("dark") or ("archive:dark" if via_archive else None),
            flat_reference=paths.get("flat") or ("archive:flat" if via_archive else None))
        write_config_file(write_config, new, header=f"{inst.id}: characterised "
                          f"{dt.datetime.now(dt.UTC).strftime('%Y-%m-%d')} by skycast "
                          "characterise")
        out["instrument_config_written"] = str(write_config)
    if report_dir is not None:
        out["report"] = write_outputs(run, report_dir, title=title)
    return out


# -- references in the archive, exported files, instrument config ------------------------------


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


__getattr__ = lazy_tasks(  # the Prefect task, made on first use (skycast.tasks.lazy_tasks)
    globals(), characterise_lab_task=(characterise_lab, {"name": "characterise-lab"}))


def jpeg_response_from_source(source: str, instrument_config: str,
                              site_config: str | None = None, *, reduce: int = 4) -> dict:
    """:func:`skycast.characterise.jpeg.compare_jpeg_response` on every bracket of a source
    (discovered and read as ``skycast ingest images`` would), inside the image circle."""
    from skycast.characterise.jpeg import compare_jpeg_response
    from skycast.storage.configs import load_config
    from skycast.storage.images import discover, read_capture

    inst = load_config(instrument_config, "instrument")
    site = load_config(site_config, "site") if site_config else None
    disc = discover(source, inst, site)
    if not disc.captures:
        raise BadInputError(str(source), "no exposure brackets found")
    out: dict = {"captures": []}
    for cap in disc.captures:
        if not cap.is_bracket:
            raise BadInputError(", ".join(map(str, cap.files)), "not an exposure bracket")
        frames = np.stack(read_capture(cap, inst, reduce=reduce))
        mask = None
        if inst.circle_center_xy_px is not None and inst.circle_radius_px is not None:
            h, w = frames.shape[1:3]
            c0, r0 = (v / reduce for v in inst.circle_center_xy_px)
            yy, xx = np.mgrid[0:h, 0:w]
            mask = (yy - r0) ** 2 + (xx - c0) ** 2 < (0.95 * inst.circle_radius_px / reduce) ** 2
        res = compare_jpeg_response(frames, cap.exposure_times_s, mask=mask)
        res = {k: v for k, v in res.items() if k not in ("codes", "g_linearity",
                                                         "g_debevec_malik", "ratio_curve")}
        out["captures"].append({"time": cap.time.isoformat(), "files": [str(f) for f in
                                                                          cap.files], **res})
    first = out["captures"][0]
    for k in ("response_rms_ln", "exposure_ratio_linearity", "exposure_ratio_debevec_malik",
              "exposure_ratio_recorded", "ratio_curve_max_deviation"):
        out[k] = first[k]
    return out
