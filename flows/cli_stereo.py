"""``skycast stereo`` (one pair at one time) and ``skycast stereo-days`` (the flow over days).

``skycast stereo --pair PAIR.yaml --time T --json`` prints one JSON object: ``height_p20_m``,
``height_p50_m``, ``height_p80_m`` (cloud base above the site's ground altitude, i.e. the
reference camera, percentiles over all valid triangulated points, both layers together),
``n_points``, ``method``, ``seconds`` (wall time of the matching and triangulation), plus
``time``, ``pair``, ``layers``, ``time_difference_s``, ``cameras``, ``images``,
``calibrations`` and ``provenance``; NaN is written as null. Image paths of the pair file are
relative to ``--data`` (default: ``$SKYCAST_SHARED_DATA`` or ``../shared/data`` from the working
directory when it exists). Errors follow :mod:`skycast.flows.cli_common`: a usage error (a
missing pair file, a malformed ``--time``, an unknown ``--method``) exits 2; a data error
(missing or mismatched calibration, missing images, images at different times, no common sky,
a bad pair file) exits 1 with one line naming the file.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from skycast.flows.cli_common import flow_failures
from skycast.flows.cli_options import (
    JsonOption,
    check_archive_url,
    check_date,
    config_callback,
    usage_error,
)
from skycast.flows.cli_output import emit_json, stdout_console


class Method(StrEnum):
    """The registered height methods (``skycast.height.interface``)."""

    dp = "dp"
    sgbm = "sgbm"
    gpm = "gpm"


MethodOption = Annotated[Method | None, typer.Option(
    "--method", case_sensitive=False,
    help="Height method: dp (seed 5.3), sgbm (OpenCV) or gpm (seed 5.1.1); default: the pair "
         "file's")]
PairOption = Annotated[Path, typer.Option(
    "--pair", help="Stereo pair YAML, or the id of a shipped pair (wahrsis, twin-demo)",
    callback=config_callback("pairs", "--pair"))]
DataOption = Annotated[Path | None, typer.Option(
    "--data", help="Data root of the pair's image paths (default ../shared/data)")]
ConfigsOption = Annotated[Path | None, typer.Option(
    "--configs", help="Config folder of the pair's paths (default: the packaged configs)",
    exists=True, file_okay=False)]


def _pair(path: Path) -> Path:
    return path  # resolved (and checked) by the option's callback


def _data_dir(data: Path | None) -> str | None:
    if data is not None:
        if not data.is_dir():
            raise usage_error("--data", f"{data}: no such folder")
        return str(data)
    from skycast.storage.configs import default_data_dir

    d = default_data_dir()
    return str(d) if d else None


def stereo(
    pair: PairOption,
    time: Annotated[str, typer.Option("--time", help="Image time, ISO 8601 UTC "
                                      "(e.g. 2015-10-29T04:58:01Z)")],
    method: MethodOption = None,
    data: DataOption = None,
    archive: Annotated[str | None, typer.Option(
        "--archive", help="Archive of the pair's images, calibrations and masks (overrides the "
        "pair file's)", callback=lambda v: check_archive_url(v, "--archive"))] = None,
    configs: ConfigsOption = None,
    as_json: JsonOption = False,
) -> None:
    """Cloud height from two cameras at one time (seed chapter 5)."""
    from skycast.errors import SkycastError
    from skycast.times import to_utc_timestamp

    try:
        to_utc_timestamp(time, source="--time")
    except SkycastError as exc:
        raise usage_error("--time", f"{exc.reason} (ISO 8601 UTC, e.g. "
                          "2015-10-29T04:58:01Z)") from None
    from skycast.tasks.height import stereo_once

    rec = stereo_once(str(_pair(pair)), time, data_dir=_data_dir(data),
                      configs_dir=str(configs) if configs else None,
                      method=method.value if method else None, archive=archive)
    if as_json:
        emit_json(rec)
        return
    from rich.table import Table

    tab = Table(title=f"cloud height, pair {rec['pair']} at {rec['time']} ({rec['method']})")
    tab.add_column("quantity")
    tab.add_column("value", justify="right")
    for key in ("height_p20_m", "height_p50_m", "height_p80_m", "n_points", "seconds",
                "time_difference_s"):
        v = rec.get(key)
        tab.add_row(key, f"{v:.1f}" if isinstance(v, float) else str(v))
    for i, lay in enumerate(rec.get("layers") or []):
        tab.add_row(f"layer {i} height_m", f"{lay['height_m']:.1f} "
                    f"({100 * lay['fraction']:.0f} % of points)")
    stdout_console().print(tab)


def stereo_days(
    pair: PairOption,
    start: Annotated[str, typer.Option("--start", help="First UTC day, YYYY-MM-DD",
                                       callback=lambda v: check_date(v, "--start"))],
    end: Annotated[str, typer.Option("--end", help="Last UTC day, YYYY-MM-DD",
                                     callback=lambda v: check_date(v, "--end"))],
    archive: Annotated[str, typer.Option(
        "--archive", "-a", help="Archive the height product goes to (and images come from "
        "unless the pair file names one)", callback=lambda v: check_archive_url(v, "--archive"))],
    method: MethodOption = None,
    data: DataOption = None,
    configs: ConfigsOption = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Recompute stored times")]
    = False,
    dask_address: Annotated[str | None, typer.Option("--dask-address",
                                                      help="Existing Dask scheduler")] = None,
    workers: Annotated[int | None, typer.Option("--workers", min=1,
                                                help="Local Dask workers")] = None,
    as_json: JsonOption = False,
) -> None:
    """Heights of every simultaneous pair over UTC days into the archive's height product."""
    if end < start:
        raise usage_error("--end", f"reversed window: --end {end} is before --start {start}; "
                          "give --start <= --end")
    _require_pairs_in(str(_pair(pair)), start, end, archive, data, configs)
    from skycast.flows.height import run_stereo_flow
    from skycast.storage import rollback

    rollback.keep_checkpoints()  # stored pair rows are checkpoints the rerun resumes from

    with flow_failures("stereo flow", "rows already written are kept; rerun to resume"):
        res = run_stereo_flow(str(_pair(pair)), start, end, archive, data_dir=_data_dir(data),
                              configs_dir=str(configs) if configs else None,
                              method=method.value if method else None, overwrite=overwrite,
                              dask_address=dask_address, workers=workers)
    from skycast.flows.cli_common import exit_partial, gap

    gaps = [gap("stereo", f["reason"], pair=res.get("product"), time=f["time"])
            for f in res["failed"]]
    if gaps:
        res["partial"] = gaps
    if as_json:
        emit_json(res)
        exit_partial(gaps)
        return
    stdout_console().print(
        f"{res['pairs']} pairs written to {res['product']} of site {res['site']} "
        f"({res['skipped']} already stored, {len(res['failed'])} failed) in "
        f"{res['seconds']} s", highlight=False)
    for f in res["failed"]:
        stdout_console().print(f"  failed {f['time']}: {f['reason']}", highlight=False)
    exit_partial(gaps)


def _require_pairs_in(pair: str, start: str, end: str, archive: str, data, configs) -> None:
    """At least one simultaneous image pair in the window, else a data error (exit 1) naming
    ``--start/--end``, the cameras and the times they hold (a window without data is never a
    run of 0 pairs that exits 0: README "Exit codes")."""
    from skycast.flows.checks import empty_window
    from skycast.height.pair_config import parse_pair
    from skycast.storage.configs import read_text
    from skycast.tasks.height import pair_times_in

    cfg = parse_pair(read_text(pair), source=pair)
    kw = dict(data_dir=_data_dir(data), configs_dir=str(configs) if configs else None,
              archive=cfg.archive or archive)
    if pair_times_in(pair, start, end, **kw):
        return
    cams = " and ".join(c.id for c in cfg.cameras)
    raise empty_window(pair, f"no simultaneous images of {cams} in {start}..{end} (within "
                       f"{cfg.time_tolerance_s:g} s); give days with images of both cameras")


def register(app: typer.Typer) -> None:
    """Add the stereo commands to the ``skycast`` application."""
    app.command("stereo")(stereo)
    app.command("stereo-days")(stereo_days)
