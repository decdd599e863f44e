"""I/O of the PV siting study: sensor tables in, CSV tables, PNG figures and an HTML report out.

Readers return a DataArray (time, station) with naive ``datetime64[ns]`` times meaning UTC
(``attrs["timezone"] == "UTC"``).

Sources (``skycast.siting.config``):

- ``sensor_file``: any file :func:`skycast.storage.readers.read_sensor_file` reads, for example
  ``hope-melpitz`` (50 pyranometers, variable ``ghi``; HOPE-Melpitz campaign, Macke et al. 2017,
  ACP 17, 4887, doi:10.5194/acp-17-4887-2017, as redistributed in jranalli/solarspatialtools) or
  ``pv-plant`` (221 normalised combiner-box currents, variable ``current``; the windows
  ``data_a``.. are placed on successive days, so no ramp spans two windows).
- ``archive``: the sensor table ``/<site>/sensors/<network>`` of a skycast archive
  (``skycast.storage.archive.Archive.sensors``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError, ConfigError, SkycastError
from skycast.siting.config import SitingConfig
from skycast.storage.configs import parse_config, read_text
from skycast.times import to_naive_utc_timestamp

__all__ = ["load_siting_config", "read_sensors", "write_study_outputs", "write_front_csv"]


def load_siting_config(path: str | os.PathLike, *,
                       data_dir: str | os.PathLike | None = None) -> SitingConfig:
    """Read and validate a siting YAML file; relative source paths become absolute.

    A relative ``source.path`` is looked for beside the YAML file, then from the working
    directory; a path into the shared data folder (``.../shared/data/<rest>``, as the shipped
    studies name theirs) is rebased onto ``data_dir`` when given, else onto
    :func:`skycast.storage.configs.default_data_dir` (``$SKYCAST_SHARED_DATA``, else
    ``../shared/data`` from the working directory), so an installed package finds it.
    """
    from skycast.storage.configs import default_data_dir

    cfg = parse_config(read_text(path), SitingConfig, source=str(path))
    src = cfg.source
    if src.kind == "sensor_file" and "://" not in src.path and not Path(src.path).is_absolute():
        marker = "shared/data/"
        resolved = (Path(path).resolve().parent / src.path).resolve()
        root = Path(data_dir) if data_dir is not None else default_data_dir()
        if marker in src.path and data_dir is not None:
            resolved = (root / src.path.split(marker, 1)[1]).resolve()
        elif not resolved.exists():
            alt = Path(src.path).resolve()
            if alt.exists():
                resolved = alt
            elif marker in src.path and root is not None:
                rebased = root / src.path.split(marker, 1)[1]
                resolved = rebased.resolve() if rebased.exists() else resolved
        if marker in src.path and not resolved.exists():
            raise BadInputError(str(resolved), "sensor file not found: the study reads "
                                f"{src.path.split(marker, 1)[1]} under the real data folder; "
                                "give that folder with --data DIR (or $SKYCAST_SHARED_DATA)")
        cfg = cfg.model_copy(update={"source": src.model_copy(update={"path": str(resolved)})})
    return cfg


def _pick_variable(ds: xr.Dataset, name: str | None, source: str) -> xr.DataArray:
    names = [v for v in ds.data_vars if set(ds[v].dims) == {"time", "station"}]
    if name is None:
        if len(names) != 1:
            raise BadInputError(source, f"several (time, station) variables {names}: set "
                                "source.variable_name")
        name = names[0]
    if name not in ds.data_vars:
        raise BadInputError(source, f"no variable {name!r} (have {sorted(names)})")
    da = ds[name].transpose("time", "station")
    da = da.assign_coords(station=[str(s) for s in da["station"].values])
    da["time"].attrs["timezone"] = "UTC"
    return da


def _read_file(src) -> xr.DataArray:
    from skycast.storage.readers import read_sensor_file

    # NaN samples (a combiner box missing from a window) are kept as NaN and recorded in the
    # dataset's quarantine notes; the study drops the ramps that touch them
    ds = read_sensor_file(src.path, format=src.format, skip_bad=True)
    if src.windows:
        if "window" not in ds.coords:
            raise BadInputError(src.path, "source.windows given but the file has no windows")
        want = [w.removeprefix("data_") for w in src.windows]
        have = sorted({str(w) for w in ds["window"].values})
        bad = [w for w in want if w not in have]
        if bad:
            raise BadInputError(src.path, f"windows {bad} not in file (have {have})")
        ds = ds.isel(time=np.flatnonzero(np.isin(ds["window"].values.astype(str), want)))
    return _pick_variable(ds, src.variable_name, src.path)


def _read_archive(src) -> xr.DataArray:
    from skycast.storage.archive import open_archive

    where = f"{src.uri}/{src.site}/sensors/{src.network}"
    try:
        arch = open_archive(src.uri, "r")
        if src.network not in arch.networks(src.site):
            raise BadInputError(where, f"no such sensor table (networks of {src.site}: "
                                f"{arch.networks(src.site)})")
        ds = arch.sensors(src.site, src.network)
    except BadInputError:
        raise
    except (SkycastError, FileNotFoundError, KeyError, OSError, ValueError) as exc:
        raise BadInputError(where, f"cannot open sensor table: {exc}") from exc
    if src.start or src.end:
        def _t(s):
            if s is None:
                return None
            return to_naive_utc_timestamp(s, source="window", timezone="UTC")
        ds = ds.sel(time=slice(_t(src.start), _t(src.end)))
    return _pick_variable(ds, src.variable_name, where)


def read_sensors(cfg: SitingConfig) -> xr.DataArray:
    """The sensor table (time, station) a siting config names.

    Raises
    ------
    BadInputError
        If the file or archive group is missing or malformed (the source is named).
    """
    src = cfg.source
    if src.kind == "sensor_file":
        if not Path(src.path).exists():
            raise BadInputError(src.path, "sensor file not found")
        return _read_file(src)
    if src.kind == "archive":
        return _read_archive(src)
    if src.kind == "synthetic":
        from skycast.siting.synthetic import synthetic_ghi

        ds = synthetic_ghi(days=src.days, start=src.start, step_s=src.step_s,
                           latitude=src.latitude, longitude=src.longitude, seed=src.seed)
        return ds["ghi"]
    raise ConfigError(f"unknown source kind {src.kind!r}")  # pragma: no cover


def write_front_csv(front, sites: list[str], path: str | os.PathLike) -> Path:
    """One front as CSV: ``energy_kwh``, ``ramp_kw_per_s`` (or one ramp column per percentile
    for multi-percentile fronts) and ``w_<site>`` (fractions summing to 1), sorted by energy."""
    f = front.sorted()
    cols = {"energy_kwh": f.energy_kwh}
    if len(f.percentiles) == 1:
        cols["ramp_kw_per_s"] = f.ramps_kw_per_s[:, 0]
    else:
        for k, q in enumerate(f.percentiles):
            cols[f"ramp_p{q:g}_kw_per_s"] = f.ramps_kw_per_s[:, k]
    for j, s in enumerate(sites):
        cols[f"w_{s}"] = f.weights[:, j]
    path = Path(path)
    pd.DataFrame(cols).to_csv(path, index=False, float_format="%.6g")
    return path


def write_study_outputs(result, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write every table, figure and the HTML report of a study into ``out_dir``.

    Files: ``pareto_p<q>.csv`` per percentile (the command-line contract), ``pareto2_p<a>_p<b>.csv``
    per two-percentile run, ``min_front.csv``, ``scenarios.csv`` (tables A.3-A.4),
    ``ramp_ratio.csv`` (eq. A.4), ``ramp_pdf.csv`` (figure A.7), ``grid_check.csv`` (when run),
    ``summary.json``, ``siting_fronts.png`` (figure A.5), ``siting_ramp_ratio.png`` (A.6),
    ``siting_ramp_pdf.png`` (A.7) and ``report.html``.
    """
    from skycast.siting import report
    from skycast.siting.study import pareto_filename

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    for q, f in result.fronts.items():
        files[pareto_filename(q)] = write_front_csv(f, result.sites, out / pareto_filename(q))
    for (a, b), f in result.fronts_two.items():
        name = f"pareto2_p{a:g}_p{b:g}.csv"
        files[name] = write_front_csv(f, result.sites, out / name)
    files["min_front.csv"] = write_front_csv(result.min_front, result.sites, out / "min_front.csv")
    pd.DataFrame(result.scenario_rows).to_csv(out / "scenarios.csv", index=False,
                                              float_format="%.6g")
    files["scenarios.csv"] = out / "scenarios.csv"
    result.ramp_ratio.to_csv(out / "ramp_ratio.csv", index=False, float_format="%.6g")
    files["ramp_ratio.csv"] = out / "ramp_ratio.csv"
    pdf_rows = [{"scenario": k, "ramp_kw_per_s": c, "probability": p}
                for k, (cs, ps) in result.pdfs.items() for c, p in zip(cs, ps, strict=True)]
    pd.DataFrame(pdf_rows).to_csv(out / "ramp_pdf.csv", index=False, float_format="%.6g")
    files["ramp_pdf.csv"] = out / "ramp_pdf.csv"
    if result.grid:
        g = result.grid
        f = result.fronts[g["percentile"]].sorted()
        pd.DataFrame({"energy_kwh": f.energy_kwh, "ramp_kw_per_s": f.ramps_kw_per_s[:, 0],
                      "rel_diff_vs_grid": g["rel_diff"]}).to_csv(
            out / "grid_check.csv", index=False, float_format="%.6g")
        files["grid_check.csv"] = out / "grid_check.csv"
        write_front_csv(g["front"], result.sites, out / "grid_front.csv")
        files["grid_front.csv"] = out / "grid_front.csv"
    summary = report.summary(result)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    files["summary.json"] = out / "summary.json"
    page = report.build_report(result, summary)
    for name, png in page.figure_files().items():  # the PNGs the page embeds, as files too
        (out / name).write_bytes(png)
        files[name] = out / name
    (out / "report.html").write_text(page.to_html(), encoding="utf-8")
    files["report.html"] = out / "report.html"
    return files
