"""``skycast characterise ...``: camera characterisation from lab folders (seed section 2.5).

Every verb reads plain lab folders (16-bit PNG/TIFF frames named ``<exposure in ms>ms_<repeat>
.<ext>``, :mod:`skycast.storage.lab_frames`); no archive is needed. ``--json`` prints one JSON
object on stdout (NaN and infinities as null), everything else goes to stderr. Data errors
(a bad frame, mixed sizes, a single frame, a saturated dark, ...) print one line naming the
file and exit 1; usage errors (an unknown Bayer pattern, a malformed date) exit 2. Optional outputs on every verb:
``--archive`` (versioned references with ``--site``, ``--instrument``, ``--valid-from``),
``--report DIR`` (figures and a standalone HTML page), ``--export DIR`` (``dark.npy``,
``flat.npy``) and ``--write-config OUT.yaml`` (the ``--instrument-config`` with the linear window,
colour matrix and references filled in).
"""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from skycast.flows.cli_options import JsonOption, check_archive_url, config_callback


class FlatMethod(StrEnum):
    """How the flat reference is made (``skycast.characterise.interface.METHODS``)."""

    uniform = "uniform"
    surface = "surface"


app = typer.Typer(help="Camera characterisation from lab folders (seed section 2.5): dark, "
                  "photon transfer, PRNU, linearity, HDR noise, stray light, colour.",
                  no_args_is_help=True)

Json = JsonOption
Shift = Annotated[int, typer.Option("--shift", min=0, max=15,
                                    help="Right shift for MSB-aligned data [bits]")]
BitDepth = Annotated[int, typer.Option("--bit-depth", min=1, max=16,
                                       help="Bits of the counts after the shift")]
Bayer = Annotated[str | None, typer.Option("--bayer", help="Bayer pattern of raw frames "
                                           "(RGGB, BGGR, GRBG, GBRG): results per channel")]
Archive = Annotated[str | None, typer.Option(
    "--archive", help="Store the results as versioned references in this archive",
    callback=lambda v: check_archive_url(v, "--archive"))]
Site = Annotated[str | None, typer.Option("--site", help="Site id (with --archive)")]
Instrument = Annotated[str | None, typer.Option("--instrument", help="Instrument id")]
ValidFrom = Annotated[str | None, typer.Option("--valid-from", help="Start of validity "
                                               "(UTC, e.g. 2024-05-01; default now)")]
Report = Annotated[Path | None, typer.Option("--report", help="Folder for figures and an "
                                             "HTML report")]
Export = Annotated[Path | None, typer.Option("--export", help="Folder for dark.npy and "
                                             "flat.npy reference files")]
InstConfig = Annotated[Path | None, typer.Option(
    "--instrument-config", help="Instrument YAML of the camera, or the id of a shipped one",
    callback=config_callback("instruments", "--instrument-config"))]
WriteConfig = Annotated[Path | None, typer.Option("--write-config", help="Write the instrument "
                                                  "config with the measured window, colour "
                                                  "matrix and references here")]
DarkDir = Annotated[Path | None, typer.Option("--dark", help="Dark series folder (the dark "
                                              "model corrects the other stacks)")]
FlatsDir = Annotated[Path | None, typer.Option("--flats", help="Flat series folder (gain, "
                                               "read noise and flat reference)")]
AdHalves = Annotated[bool, typer.Option("--ad-halves", help="Sensor read by two A/D "
                                        "converters: balance the halves before the PRNU fit")]


def register(root: typer.Typer) -> None:
    """Add ``skycast characterise ...`` to the root command line."""
    root.add_typer(app, name="characterise")


def _emit(out: dict, as_json: bool, keys: tuple[str, ...]) -> None:
    from skycast.flows.cli_output import clean_json, emit_json, stdout_console

    if as_json:
        emit_json(out)
        return
    from rich.table import Table

    out = clean_json(out)
    tab = Table(title="characterisation")
    tab.add_column("quantity")
    tab.add_column("value", justify="right")
    for k in keys:
        if k in out:
            v = out[k]
            tab.add_row(k, f"{v:.5g}" if isinstance(v, float) else json.dumps(v))
    for k in ("references", "report", "exported", "instrument_config_written"):
        if k in out:
            tab.add_row(k, json.dumps(out[k]))
    stdout_console().print(tab)


def _check_reference_home(url: str, site: str, instrument: str) -> None:
    """References go to an instrument the archive knows (images or earlier references at the
    site); a new archive path is created for them, as asked (a lab before deployment)."""
    from pathlib import Path

    from skycast.flows.checks import existing_archive, require_instrument
    from skycast.storage.repository import location

    if "://" not in url and not Path(location(url)).exists():
        return
    arc = existing_archive(url)
    refs = f"{site}/products/references/{instrument}"
    if site in arc.sites() and arc._has(refs):
        return
    require_instrument(arc, site, instrument)


def _check_folders(folders: dict | None, lab_dir: Path | None) -> None:
    """Every lab folder given exists and is a folder, else a usage error naming it (exit 2,
    before any frame is read)."""
    from skycast.errors import UsagePathError

    given = {k: v for k, v in (folders or {}).items() if v is not None}
    if lab_dir is not None:
        given["lab"] = lab_dir
    for key, path in given.items():
        p = Path(path)
        if not p.is_dir():
            what = "is a file" if p.exists() else "does not exist"
            raise UsagePathError(f"{p}: {what}; give the folder of the {key} frames")


def _run(folders: dict | None, lab_dir: Path | None, *, as_json: bool, keys: tuple[str, ...],
         shift: int, bit_depth: int, bayer: str | None, ad_halves: bool = False,
         flat_method: str = "uniform", tolerance: float = 0.01, archive=None, site=None,
         instrument=None, valid_from=None, report=None, export=None, instrument_config=None,
         write_config=None, **kw) -> None:
    from skycast.flows.cli_options import usage_error
    from skycast.imaging._checks import BAYER_PATTERNS
    from skycast.tasks.characterise import LabOptions, characterise_lab, finish_run

    # data errors (SkycastError) propagate: the root command prints one line naming the file
    # and exits 1; usage errors exit 2
    _check_folders(folders, lab_dir)
    inst = None
    if instrument_config is not None:
        from skycast.storage.configs import load_config

        inst = load_config(instrument_config, "instrument")
    if bayer is None and inst is not None and inst.bayer_pattern:
        bayer = inst.bayer_pattern
    if bayer is not None:
        if bayer.upper() not in BAYER_PATTERNS:
            raise usage_error("--bayer", f"unknown Bayer pattern {bayer!r}; known: "
                              f"{', '.join(BAYER_PATTERNS)}")
        bayer = bayer.upper()
    if inst is not None and bit_depth == 12 and inst.bit_depth != 12:
        bit_depth = inst.bit_depth
    vf = None
    if valid_from is not None:
        from skycast.times import to_utc_timestamp

        try:
            vf = to_utc_timestamp(valid_from, source="--valid-from", timezone="UTC")
        except Exception as exc:  # noqa: BLE001 - any unparseable date is a usage error
            raise usage_error("--valid-from", f"{valid_from!r} is not a date or time "
                              f"({exc})") from None
    if archive is not None:  # the references' home is checked before the lab frames are read
        iid = instrument or (inst.id if inst else None)
        sid = site or (inst.site if inst else None)
        if iid is None or sid is None:
            raise usage_error("--archive", "storing references needs --site and --instrument "
                              "(or --instrument-config)")
        _check_reference_home(str(archive), sid, iid)
    opts = LabOptions(shift=shift, bit_depth=bit_depth, bayer=bayer, ad_halves=ad_halves,
                      flat_method=flat_method, tolerance=tolerance)
    run = characterise_lab(lab_dir, opts, folders=folders, **kw)
    out = finish_run(run, opts, archive=archive, site=site, instrument=instrument,
                     valid_from=vf, report_dir=str(report) if report else None,
                     export_dir=str(export) if export else None,
                     instrument_config=str(instrument_config) if instrument_config else None,
                     write_config=str(write_config) if write_config else None)
    _emit(out, as_json, keys)


_DARK_KEYS = ("bias_counts", "dark_current_counts_per_s", "read_noise_counts", "hot_pixels")
_PTC_KEYS = ("gain_e_per_count", "read_noise_counts", "full_well_e", "prnu_percent",
             "dynamic_range_db", "linear_window_counts", "warnings")


@app.command("dark")
def dark_cmd(folder: Annotated[Path, typer.Argument(help="Dark series folder")],
             as_json: Json = False, shift: Shift = 0, bit_depth: BitDepth = 12,
             archive: Archive = None, site: Site = None, instrument: Instrument = None,
             valid_from: ValidFrom = None, report: Report = None, export: Export = None,
             instrument_config: InstConfig = None, write_config: WriteConfig = None) -> None:
    """Bias, dark current, hot pixels, read noise and the dark reference (seed 2.5.2)."""
    _run({"dark": folder}, None, as_json=as_json, keys=_DARK_KEYS, shift=shift,
         bit_depth=bit_depth, bayer=None, archive=archive, site=site, instrument=instrument,
         valid_from=valid_from, report=report, export=export,
         instrument_config=instrument_config, write_config=write_config)


@app.command("ptc")
def ptc_cmd(folder: Annotated[Path, typer.Argument(help="Flat series folder: uniformly lit "
                                                   "frames at several exposures, >= 2 repeats")],
            as_json: Json = False, shift: Shift = 0, bit_depth: BitDepth = 12,
            bayer: Bayer = None, dark: DarkDir = None,
            bias_counts: Annotated[float | None, typer.Option(
                help="Dark level without a dark series [counts] (default: estimated)")] = None,
            flat_method: Annotated[FlatMethod, typer.Option(
                case_sensitive=False,
                help="uniform (a uniformly lit flat) or surface (a smooth source)")]
            = "uniform",
            ad_halves: AdHalves = False, archive: Archive = None, site: Site = None,
            instrument: Instrument = None, valid_from: ValidFrom = None,
            report: Report = None, export: Export = None, instrument_config: InstConfig = None,
            write_config: WriteConfig = None) -> None:
    """Gain, read noise, full well, dynamic range, PRNU and the flat reference (2.5.1-2.5.3)."""
    _run({"flat": folder, "dark": dark}, None, as_json=as_json, keys=_PTC_KEYS, shift=shift,
         bit_depth=bit_depth, bayer=bayer, ad_halves=ad_halves, flat_method=str(flat_method),
         bias_counts=bias_counts, archive=archive, site=site, instrument=instrument,
         valid_from=valid_from, report=report, export=export,
         instrument_config=instrument_config, write_config=write_config)


@app.command("linearity")
def linearity_cmd(folder: Annotated[Path, typer.Argument(help="Steady scene (thin overcast) at "
                                                         "three or more exposures")],
                  as_json: Json = False, shift: Shift = 0, bit_depth: BitDepth = 12,
                  bayer: Bayer = None, dark: DarkDir = None,
                  bias_counts: Annotated[float | None, typer.Option(
                      help="Dark level without a dark series [counts]")] = None,
                  tolerance: Annotated[float, typer.Option(
                      help="|deviation| bound of the linear window")] = 0.01,
                  archive: Archive = None, site: Site = None, instrument: Instrument = None,
                  valid_from: ValidFrom = None, report: Report = None,
                  instrument_config: InstConfig = None,
                  write_config: WriteConfig = None) -> None:
    """Ratio of measured to modelled exposure and the linear window (seed 2.5.4, fig. 2.8)."""
    _run({"linearity": folder, "dark": dark}, None, as_json=as_json,
         keys=("linear_window_counts", "linear_window"), shift=shift, bit_depth=bit_depth,
         bayer=bayer, tolerance=tolerance, bias_counts=bias_counts, archive=archive, site=site,
         instrument=instrument, valid_from=valid_from, report=report,
         instrument_config=instrument_config, write_config=write_config)


@app.command("hdr-noise")
def hdr_noise_cmd(folder: Annotated[Path, typer.Argument(help="Repeated brackets of a steady "
                                                         "scene")],
                  as_json: Json = False, shift: Shift = 0, bit_depth: BitDepth = 12,
                  dark: DarkDir = None, flats: FlatsDir = None,
                  gain_e_per_count: Annotated[float | None, typer.Option(
                      help="Gain without a flat series [e- per count]")] = None,
                  read_noise_counts: Annotated[float | None, typer.Option(
                      help="Read noise without a flat series [counts]")] = None,
                  report: Report = None) -> None:
    """Noise of HDR composites against the shot-noise limit (seed 2.5.6, fig. 2.11b)."""
    _run({"hdr": folder, "dark": dark, "flat": flats}, None, as_json=as_json,
         keys=("hdr_noise",), shift=shift, bit_depth=bit_depth, bayer=None,
         gain_e_per_count=gain_e_per_count, read_noise_counts=read_noise_counts, report=report)


@app.command("stray-light")
def stray_cmd(shaded: Annotated[Path, typer.Argument(help="Brackets with the sun shaded")],
              unshaded: Annotated[Path, typer.Argument(help="Brackets without the shade")],
              as_json: Json = False, shift: Shift = 0, bit_depth: BitDepth = 12,
              bayer: Bayer = None, dark: DarkDir = None, flats: FlatsDir = None,
              sun_xy_px: Annotated[tuple[float, float] | None, typer.Option(
                  help="Sun (x, y) [px] (default: found)")] = None,
              center_xy_px: Annotated[tuple[float, float] | None, typer.Option(
                  help="Image centre (x, y) [px] (default: the middle)")] = None,
              archive: Archive = None, site: Site = None, instrument: Instrument = None,
              valid_from: ValidFrom = None, report: Report = None,
              instrument_config: InstConfig = None) -> None:
    """Residual fractional intensity and RBR shift of shaded/unshaded pairs (seed 2.5.7)."""
    _run({"stray_shaded": shaded, "stray_unshaded": unshaded, "dark": dark, "flat": flats},
         None, as_json=as_json, keys=("stray_light_mean_fraction", "stray_light"), shift=shift,
         bit_depth=bit_depth, bayer=bayer, sun_xy_px=sun_xy_px, center_xy_px=center_xy_px,
         archive=archive, site=site, instrument=instrument, valid_from=valid_from,
         report=report, instrument_config=instrument_config)


@app.command("colour")
def colour_cmd(folder: Annotated[Path, typer.Argument(help="Brackets of a colour chart")],
               patches: Annotated[Path | None, typer.Option(
                   help="Patch table CSV row0,row1,col0,col1,r,g,b (default FOLDER/patches.csv)")]
               = None,
               as_json: Json = False, shift: Shift = 0, bit_depth: BitDepth = 12,
               bayer: Bayer = None, dark: DarkDir = None, flats: FlatsDir = None,
               archive: Archive = None, site: Site = None, instrument: Instrument = None,
               valid_from: ValidFrom = None, report: Report = None,
               instrument_config: InstConfig = None, write_config: WriteConfig = None) -> None:
    """Colour-correction matrix from a chart (seed 2.5.8), written into the config."""
    _run({"colour": folder, "dark": dark, "flat": flats}, None, as_json=as_json,
         keys=("color_correction_matrix", "colour"), shift=shift, bit_depth=bit_depth,
         bayer=bayer, patches=patches, archive=archive, site=site, instrument=instrument,
         valid_from=valid_from, report=report, instrument_config=instrument_config,
         write_config=write_config)


@app.command("all")
def all_cmd(lab: Annotated[Path, typer.Argument(help="Lab root with dark/, flat/, linearity/, "
                                                "hdr/, stray/shaded, stray/unshaded, colour/")],
            as_json: Json = False, shift: Shift = 0, bit_depth: BitDepth = 12,
            bayer: Bayer = None, ad_halves: AdHalves = False,
            archive: Archive = None, site: Site = None, instrument: Instrument = None,
            valid_from: ValidFrom = None, report: Report = None, export: Export = None,
            instrument_config: InstConfig = None, write_config: WriteConfig = None) -> None:
    """Every analysis the lab root's stacks allow (a twin lab: skycast twin generate
    configs/twin/characterise.yaml)."""
    from skycast.tasks.characterise import TOP_KEYS

    if instrument_config is None and (lab / "instrument.yaml").is_file():
        instrument_config = lab / "instrument.yaml"
    _run(None, lab, as_json=as_json, keys=TOP_KEYS, shift=shift, bit_depth=bit_depth,
         bayer=bayer, ad_halves=ad_halves, archive=archive, site=site, instrument=instrument,
         valid_from=valid_from, report=report, export=export,
         instrument_config=instrument_config, write_config=write_config)


@app.command("jpeg-response")
def jpeg_response_cmd(
    source: Annotated[Path, typer.Argument(help="Folder or files of 8-bit JPEG brackets")],
    instrument_config: Annotated[Path, typer.Option(
        "--instrument-config", help="Instrument YAML (labels, times), or a shipped id",
        callback=config_callback("instruments", "--instrument-config"))],
    site_config: Annotated[Path | None, typer.Option(
        "--site-config", help="Site YAML, or the id of a shipped site",
        callback=config_callback("sites", "--site-config"))] = None,
    reduce: Annotated[int, typer.Option(min=1, help="Down-scaling of the images")] = 4,
    as_json: Json = False,
) -> None:
    """The camera response of JPEG brackets by the exposure-pair linearity fit, against the
    ingest's Debevec-Malik response (seed 2.5.4 on a nonlinear camera)."""
    from skycast.tasks.characterise import jpeg_response_from_source

    out = jpeg_response_from_source(str(source), str(instrument_config),
                                    str(site_config) if site_config else None, reduce=reduce)
    _emit(out, as_json, ("captures", "response_rms_ln", "exposure_ratio_linearity",
                         "exposure_ratio_debevec_malik", "ratio_curve_max_deviation"))
