"""Sensor-file readers by format: a registry, the reader contract and the dispatcher.

``METHODS = Registry("sensor-format", "sensor file format")`` holds one reader per format;
:func:`get_method` looks one up by name (an unknown name lists the valid ones) and
:func:`read_sensor_file` detects the format, reads, applies a network config and checks the
bad-input rules (:mod:`skycast.storage.readers.validate`).

Reader contract (pvlib ``iotools`` style: data plus a metadata dict)::

    ds, meta = reader(path: pathlib.Path, **options)

- ``ds``: an :class:`xarray.Dataset` with dims ``(time, station)``; ``time`` naive
  ``datetime64[ns]`` meaning UTC (``attrs["timezone"] = "UTC"``, converted by
  :func:`skycast.times.to_datetime64`), not yet checked for order; station coordinates
  ``station`` (str), ``latitude`` [deg N], ``longitude`` [deg E], ``altitude`` [m a.s.l.] (NaN
  where the file does not say) and ``utm_easting_m``/``utm_northing_m``/``utm_zone`` or
  plant-local ``x_m``/``y_m`` where the source has them; float variables with CF ``units``,
  ``long_name`` and ``standard_name`` where one exists; ``attrs["source_files"]`` and
  ``attrs["quarantine"]`` (notes of rows the reader itself dropped under ``skip_bad``).
- ``meta``: a dict with at least ``missing_convention`` (bool: the format marks missing values
  itself, so NaN is not bad input) and ``n_source_missing`` (int: values the format marked
  missing, now NaN), plus format facts (``source_timezone``, ``header``, ``arm_datastream``,
  ``sampling_interval_s``, ``layout``...).
- options are keyword-only; a reader takes ``skip_bad`` only if it decides row problems itself
  (CSV). :func:`read_sensor_file` refuses options the chosen reader does not take.
- bad input raises :class:`~skycast.errors.BadInputError` naming the file.

:func:`read_sensor_file` returns the dataset alone, the metadata merged into ``ds.attrs``
(``source_format``, ``n_source_missing`` and the format facts), as stored in the archive.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from skycast.config import SensorNetworkConfig
from skycast.errors import BadInputError
from skycast.registry import Registry
from skycast.storage.readers import arm, csvfile, hope_melpitz, midc, pv_plant, srml, surfrad
from skycast.storage.readers.detect import detect_format
from skycast.storage.readers.validate import MIN_IRRADIANCE, validate_sensor_dataset

__all__ = ["METHODS", "get_method", "read_sensor_file", "formats", "reader_options", "apply_network"]

Reader = Callable[..., tuple[xr.Dataset, dict]]

METHODS: Registry[Reader] = Registry("sensor-format", "sensor file format")
METHODS.add("csv", csvfile.read_csv_file,
            doc="A time column and one column per station, or columns named by a network config")
METHODS.add("hope-melpitz", hope_melpitz.read_hope_melpitz,
            doc="HOPE-Melpitz pyranometer network (pandas HDFStore data/latlon/utm)")
METHODS.add("pv-plant", pv_plant.read_pv_plant,
            doc="solarspatialtools sample PV plant (HDFStore data_a..data_e, utm)")
METHODS.add("midc", midc.read_midc_file, doc="NREL MIDC daily text, formatted or raw")
METHODS.add("srml", srml.read_srml_file, doc="UO SRML via pvlib.iotools.read_srml")
METHODS.add("surfrad", surfrad.read_surfrad_file, doc="NOAA SURFRAD via pvlib.iotools.read_surfrad")
METHODS.add("arm", arm.read_arm, doc="ARM netCDF (SIRS irradiance, TSI sky cover)")


def get_method(name: str) -> Reader:
    """The reader registered for format ``name`` (:class:`~skycast.registry.UnknownMethodError`
    lists the valid names)."""
    return METHODS.get(name)


def formats() -> list[str]:
    """The registered format names, in registration order."""
    return METHODS.names()


def reader_options(name: str) -> list[str]:
    """Keyword options the reader of format ``name`` takes (``skip_bad`` and ``network`` left
    out: the dispatcher passes them)."""
    sig = inspect.signature(get_method(name))
    return [p.name for p in sig.parameters.values()
            if p.kind is p.KEYWORD_ONLY and p.name not in ("skip_bad", "network")]


def apply_network(ds: xr.Dataset, network: SensorNetworkConfig, source: str,
                  fmt: str) -> xr.Dataset:
    """Fill station positions from a network config; single-station files take its station id.

    A CSV station not in the config is bad input (the config is the list of stations).
    """
    by_id = {s.id: s for s in network.stations}
    if ds.sizes["station"] == 1 and str(ds.station.values[0]) not in by_id:
        ds = ds.assign_coords(station=("station", np.asarray([network.stations[0].id],
                                                             dtype=object)))
    for coord, field in (("latitude", "latitude"), ("longitude", "longitude"),
                         ("altitude", "altitude_m")):  # CF coordinate <- config field
        vals = ds[coord].values.astype(float).copy()
        for j, sid in enumerate(ds.station.values):
            s = by_id.get(str(sid))
            if s is not None and getattr(s, field) is not None:
                vals[j] = getattr(s, field)
        ds[coord] = ds[coord].copy(data=vals)
    if any(s.position_enu_m is not None for s in network.stations):
        enu = np.full((ds.sizes["station"], 3), np.nan)
        for j, sid in enumerate(ds.station.values):
            s = by_id.get(str(sid))
            if s is not None and s.position_enu_m is not None:
                enu[j] = s.position_enu_m
        for k, name in enumerate(("east_m", "north_m", "up_m")):
            ds = ds.assign_coords({name: ("station", enu[:, k])})
            ds[name].attrs.update({"units": "m", "long_name": f"ENU {name[:-2]} of the station "
                                   "relative to the site's reference camera"})
    unknown = sorted(set(map(str, ds.station.values)) - set(by_id))
    if unknown and fmt == "csv":
        raise BadInputError(source, f"stations {unknown} not in network config {network.id}")
    ds.attrs["network"] = network.id
    return ds


def _attr_value(v: Any) -> Any:
    """Metadata values as archive attributes (JSON-safe)."""
    if isinstance(v, dict):
        import json

        return json.dumps(v, sort_keys=True, default=str)
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_sensor_file(
    path: str | Path,
    format: str = "auto",  # noqa: A002 - the public keyword of the reader API
    *,
    skip_bad: bool = False,
    min_irradiance: float = MIN_IRRADIANCE,
    network: SensorNetworkConfig | None = None,
    **options: Any,
) -> xr.Dataset:
    """Read one sensor file into a ``(time, station)`` dataset (see the module docstring).

    Parameters
    ----------
    path : str or Path
        A local file.
    format : str
        ``auto`` (:func:`~skycast.storage.readers.detect.detect_format`) or a registered format:
        ``csv``, ``hope-melpitz``, ``pv-plant``, ``midc``, ``srml``, ``surfrad``, ``arm``.
    skip_bad : bool
        Mask/drop bad values and record them in ``attrs["quarantine"]`` instead of raising.
    min_irradiance : float
        Lowest plausible irradiance [W m-2] (night-time thermal offset allowance).
    network : SensorNetworkConfig, optional
        Station ids and positions (latitude/longitude/altitude, ENU metres); a single-station
        file takes the first station's id; CSV columns by ``source_column``.
    **options
        Reader options (:func:`reader_options`): ``window`` (pv-plant: ``"a"``..``"e"``),
        ``station`` (single-station formats), ``time_column``, ``timezone``, ``variable``,
        ``units`` (csv), ``variables`` (arm source variable names).

    Returns
    -------
    xarray.Dataset
        Dims ``(time, station)``, UTC ``datetime64[ns]`` time, CF attributes, the reader's
        metadata in ``attrs``.

    Raises
    ------
    BadInputError
        Naming the file: unreadable, unknown format, an option the format does not take,
        unparseable/duplicate/backward timestamps, NaN, infinite or physically impossible
        values (unless ``skip_bad``).
    """
    p = Path(path)
    src = str(p)
    if p.is_dir():
        raise BadInputError(src, "is a folder, not a sensor file")
    if not p.is_file():
        raise BadInputError(src, "sensor file not found")
    fmt = detect_format(p) if format == "auto" else str(format).strip().lower()
    if fmt not in METHODS:
        raise BadInputError(src, f"unknown sensor format {fmt!r}; known: {', '.join(formats())}")
    reader = get_method(fmt)
    takes = reader_options(fmt)
    extra = sorted(k for k, v in options.items() if v is not None and k not in takes)
    if extra:
        raise BadInputError(src, f"option(s) {', '.join(extra)} do not apply to {fmt} files "
                            f"(it takes: {', '.join(takes) or 'none'})")
    kw = {k: v for k, v in options.items() if v is not None}
    params = inspect.signature(reader).parameters
    if "network" in params:
        kw["network"] = network
    if "skip_bad" in params:
        kw["skip_bad"] = skip_bad
    ds, meta = reader(p, **kw)
    ds.attrs["source_format"] = fmt
    ds.attrs["n_source_missing"] = int(meta.get("n_source_missing", 0))
    for k, v in meta.items():
        if k not in ("missing_convention", "n_source_missing"):
            ds.attrs[k] = _attr_value(v)
    if network is not None:
        ds = apply_network(ds, network, src, fmt)
    return validate_sensor_dataset(ds, src, skip_bad=skip_bad,
                                   nan_is_bad=not meta.get("missing_convention", False),
                                   min_irradiance=min_irradiance)
