"""I/O of the PV siting study: sensor tables in, CSV tables, PNG figures and an HTML report out.

Readers return a DataArray (time, station) with naive ``datetime64[ns]`` times meaning UTC
(``attrs["timezone"] == "UTC"``) and station coordinates ``east_m``/``north_m`` where the file has
positions.

Sources (``skycast.siting.config``):

- ``sensor_file`` / ``hope-melpitz``: a pandas HDFStore with key ``data`` (time x sensor GHI,
  W m-2, tz-aware UTC index) and ``utm`` (E, N per sensor); HOPE-Melpitz campaign, Macke et al.
  (2017), ACP 17, 4887, doi:10.5194/acp-17-4887-2017, as redistributed in jranalli/solarspatialtools.
- ``sensor_file`` / ``pv-plant``: an HDFStore with keys ``data_a``, ``data_b``, ... (one window of
  normalised combiner-box output each, 10 s) and ``utm``. The windows carry the same arbitrary
  timestamps, so window ``k`` is shifted by ``k`` days: the record stays monotonic and no ramp
  spans two windows.
- ``archive``: the sensor table of a skycast Zarr archive, the group ``<uri>/<site>/sensors`` with
  a variable (time, station).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError, ConfigError
from skycast.siting.config import SitingConfig
from storage.configs import parse_config, read_text

__all__ = ["load_siting_config", "read_sensors", "write_study_outputs", "write_front_csv"]


def load_siting_config(path: str | os.PathLike) -> SitingConfig:
    """Read and validate a siting YAML file; relative source paths become absolute."""
    cfg = parse_config(read_text(path), SitingConfig, source=str(path))
    src = cfg.source
    if src.kind == "sensor_file" and "://" not in src.path and not Path(src.path).is_absolute():
        resolved = (Path(path).resolve().parent / src.path).resolve()
        if not resolved.exists():
            # also accept paths relative to the working directory, and paths into the shared
            # data folder rebased onto $SKYCAST_SHARED_DATA
            alt = Path(src.path).resolve()
            shared = os.environ.get("SKYCAST_SHARED_DATA")
            marker = "shared/data/"
            if alt.exists():
                resolved = alt
            elif shared and marker in src.path:
                rebased = Path(shared) / src.path.split(marker, 1)[1]
                resolved = rebased if rebased.exists() else resolved
        cfg = cfg.model_copy(update={"source": src.model_copy(update={"path": str(resolved)})})
    return cfg


def _as_utc_naive(index: pd.Index, source: str) -> np.ndarray:
    idx = pd.DatetimeIndex(index)
    if idx.tz is not None:
        idx = idx.tz_convert("UTC").tz_localize(None)
    if not idx.is_monotonic_increasing or idx.has_duplicates:
        raise BadInputError(source, "time index is not strictly increasing")
    return idx.values.astype("datetime64[ns]")


def _positions(store: pd.HDFStore, stations: list[str]) -> dict:
    if "/utm" not in store.keys():
        return {}
    utm = store["utm"]
    utm.index = utm.index.astype(str)
    utm = utm.reindex(stations)
    return {"east_m": ("station", utm["E"].to_numpy(float), {"units": "m"}),
            "north_m": ("station", utm["N"].to_numpy(float), {"units": "m"})}


def _read_hope_melpitz(path: str) -> xr.DataArray:
    try:
        with pd.HDFStore(path, "r") as store:
            if "/data" not in store.keys():
                raise BadInputError(path, f"no key 'data' (keys: {store.keys()})")
            df = store["data"]
            stations = [str(c) for c in df.columns]
            coords = _positions(store, stations)
    except (OSError, ValueError) as exc:
        if isinstance(exc, BadInputError):
            raise
        raise BadInputError(path, f"cannot read HDF5 sensor file: {exc}") from exc
    t = _as_utc_naive(df.index, path)
    da = xr.DataArray(df.to_numpy(float), dims=("time", "station"),
                      coords={"time": t, "station": stations, **coords},
                      attrs={"units": "W m-2", "long_name": "global horizontal irradiance",
                             "standard_name": "surface_downwelling_shortwave_flux_in_air",
                             "source": path})
    da["time"].attrs["timezone"] = "UTC"
    return da


def _read_pv_plant(path: str, windows: tuple[str, ...] | None) -> xr.DataArray:
    try:
        with pd.HDFStore(path, "r") as store:
            keys = [k.lstrip("/") for k in store.keys() if k.startswith("/data")]
            use = list(windows) if windows else sorted(keys)
            bad = [w for w in use if w not in keys]
            if bad:
                raise BadInputError(path, f"windows {bad} not in file (have {sorted(keys)})")
            frames = []
            for k, key in enumerate(use):
                df = store[key].copy()
                df.index = pd.DatetimeIndex(df.index) + pd.Timedelta(days=k)
                frames.append(df)
            stations = [str(c) for c in frames[0].columns]
            coords = _positions(store, stations)
    except (OSError, ValueError) as exc:
        if isinstance(exc, BadInputError):
            raise
        raise BadInputError(path, f"cannot read HDF5 plant file: {exc}") from exc
    df = pd.concat(frames)
    t = _as_utc_naive(df.index, path)
    da = xr.DataArray(df.to_numpy(float), dims=("time", "station"),
                      coords={"time": t, "station": stations, **coords},
                      attrs={"units": "1", "long_name": "normalised combiner-box output",
                             "windows": ",".join(use), "source": path})
    da["time"].attrs["timezone"] = "UTC"
    return da


def _read_archive(src) -> xr.DataArray:
    group = f"{src.site}/sensors"
    try:
        ds = xr.open_zarr(src.uri, group=group, consolidated=None)
    except (FileNotFoundError, KeyError, OSError, ValueError) as exc:
        raise BadInputError(f"{src.uri}/{group}", f"cannot open sensor table: {exc}") from exc
    if src.variable_name not in ds:
        raise BadInputError(f"{src.uri}/{group}",
                            f"no variable {src.variable_name!r} (have {sorted(ds.data_vars)})")
    da = ds[src.variable_name]
    if set(da.dims) != {"time", "station"}:
        raise BadInputError(f"{src.uri}/{group}", f"expected dims (time, station), got {da.dims}")
    if src.start or src.end:
        def _t(s):
            return None if s is None else pd.Timestamp(s).tz_localize(None) \
                if pd.Timestamp(s).tz is None else pd.Timestamp(s).tz_convert(None)
        da = da.sel(time=slice(_t(src.start), _t(src.end)))
    da = da.assign_coords(station=[str(s) for s in da["station"].values])
    return da.transpose("time", "station")


def read_sensors(cfg: SitingConfig) -> xr.DataArray:
    """The sensor table (time, station) a siting config names.

    Raises
    ------
    BadInputError
        If the file or archive group is missing or malformed (the source is named).
    """
    src = cfg.source
    if src.kind == "sensor_file":
        if "://" not in src.path and not Path(src.path).exists():
            raise BadInputError(src.path, "sensor file not found")
        if src.format == "hope-melpitz":
            return _read_hope_melpitz(src.path)
        return _read_pv_plant(src.path, src.windows)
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

    Files: ``pareto_p<q>.csv`` per percentile (the command-line contract), ``pareto_p<a>_p<b>.csv``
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
        name = f"pareto_p{a:g}_p{b:g}.csv"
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
    for name, fig in report.figures(result).items():
        fig.savefig(out / name, dpi=110)
        files[name] = out / name
        import matplotlib.pyplot as plt

        plt.close(fig)
    (out / "report.html").write_text(report.html(result, summary))
    files["report.html"] = out / "report.html"
    return files
