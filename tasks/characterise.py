"""Characterisation runs: a lab root analysed stack by stack, then what it measured written.

:func:`characterise_lab` runs the per-folder analyses of :mod:`skycast.tasks.characterise_folders`
(seed 2.5) over a lab root; :func:`finish_run` stores, exports and reports the run with
:mod:`skycast.tasks.characterise_outputs`. This module re-exports both modules' names. The
functions take folder paths, archive URLs and ids (never arrays across a task boundary); the
command line (``skycast characterise ...``) and the Prefect task below call them.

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

from skycast.errors import BadInputError
from skycast.tasks import characterise_folders, characterise_outputs
from skycast.tasks.characterise_folders import (  # noqa: F401 - re-exported (its __all__)
    LabOptions,
    bracket_rgb,
    colour_from_dir,
    dark_from_dir,
    flats_from_dir,
    hdr_noise_from_dir,
    linearity_from_dir,
    open_series,
    stray_from_dirs,
)
from skycast.tasks.characterise_outputs import (  # noqa: F401 - re-exported (its __all__)
    export_references,
    store_references,
    updated_instrument,
    write_outputs,
)
from skycast.tasks.lazy_tasks import lazy_tasks

__all__ = ["CharacterisationRun", "characterise_lab", "lab_folders", "LAB_FOLDERS", "finish_run",
           "TOP_KEYS", *characterise_folders.__all__, *characterise_outputs.__all__]

TOP_KEYS = ("gain_e_per_count", "read_noise_counts", "dark_current_counts_per_s", "hot_pixels",
            "bias_counts", "prnu_percent", "linear_window_counts", "full_well_e",
            "dynamic_range_db", "stray_light_mean_fraction", "color_correction_matrix",
            "warnings")
"""The figures ``--json`` prints at the top level, as far as the stacks allow."""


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
