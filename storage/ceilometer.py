"""Ceilometer cloud-base records: ARM ``ceil`` netCDF, Vaisala CL31 messages, the twin's truth.

Every reader returns one layout, an :class:`xarray.Dataset` with

- ``cloud_base_height`` (time, layer): up to three cloud bases per record [m above the
  instrument], layer 0 the lowest; NaN where none was reported;
- ``detection_status`` (time): 0 no significant backscatter, 1-3 that many bases, 4 full
  obscuration (vertical visibility only), 5 some obscuration, -1 unknown;
- ``time`` UTC (``attrs["timezone"] = "UTC"``), ``attrs["source"]`` the file.

Formats:

- ARM ``ceil`` datastream netCDF (Vaisala CL31 at the ARM sites, the seed's section 5.2.2
  instrument): variables ``first_cbh``, ``second_cbh``, ``third_cbh`` [m] and
  ``detection_status``; negative values are fill values. The instrument's altitude (``alt``)
  is kept in ``attrs["instrument_altitude_m"]`` when present.
- Vaisala CL31 data messages 1 and 2 as logged by Vaisala's CL-View (``.dat``): a time line
  (``-YYYY-MM-DD HH:MM:SS``) before each message; the message's second line holds the
  detection status, three cloud bases (5 characters each, ``/////`` when absent) and the status
  words, whose bit ``0x0080`` of the internal status says metres (set) or feet. Time lines are in
  the logging computer's clock: ``timezone`` names it (default UTC).
- The twin's ``truth_ceilometer`` product (``skycast.tasks.twin``): the lowest base above the
  site origin, one station.

Bad input (unreadable file, no records, a message without its time line) raises
:class:`skycast.errors.BadInputError` naming the file and line.

References
----------
ARM Climate Research Facility, Ceilometer (CEIL) instrument handbook, DOE/SC-ARM-TR-020.
Vaisala CL31 User's Guide, data message formats (message 1 and 2).
Urquhart, B. (2014), section 5.2.2.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import xarray as xr

from skycast.errors import BadInputError
from skycast.times import to_datetime64, to_utc

__all__ = ["ceilometer_dataset", "read_arm_ceilometer", "read_cl31", "read_ceilometer",
           "twin_ceilometer", "store_ceilometer", "archive_ceilometer"]

_FT = 0.3048


def ceilometer_dataset(times, bases_m: np.ndarray, status: np.ndarray | None = None, *,
                       source: str, attrs: dict | None = None) -> xr.Dataset:
    """The common layout from UTC times (n,), bases (n, <= 3) [m] and detection status (n,)."""
    b = np.asarray(bases_m, dtype=float)
    if b.ndim == 1:
        b = b[:, None]
    b = np.where(np.isfinite(b) & (b >= 0), b, np.nan)
    b = np.sort(b, axis=1)  # NaN last: layer 0 the lowest
    n = b.shape[0]
    st = np.full(n, -1, dtype="int64") if status is None else np.asarray(status, dtype="int64")
    t = to_datetime64(times, source=source, timezone="UTC") if n else \
        np.array([], "datetime64[ns]")
    order = np.argsort(t, kind="stable")
    ds = xr.Dataset(
        {"cloud_base_height": (("time", "layer"), b[order], {
            "units": "m", "standard_name": "cloud_base_altitude",
            "long_name": "cloud base height above the ceilometer"}),
         "detection_status": ("time", st[order], {
             "units": "1", "long_name": "detection status (0 none, 1-3 bases, 4 obscuration, "
                                        "5 partial obscuration, -1 unknown)"})},
        coords={"time": ("time", t[order], {"timezone": "UTC"}),
                "layer": ("layer", np.arange(b.shape[1]))},
        attrs={"source": str(source), **(attrs or {})},
    )
    return ds


def read_arm_ceilometer(path: str | Path) -> xr.Dataset:
    """Read an ARM ``ceil`` netCDF file (module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise BadInputError(str(p), "ceilometer file not found")
    try:
        with xr.open_dataset(p) as ds:
            names = [v for v in ("first_cbh", "second_cbh", "third_cbh") if v in ds]
            if not names:
                raise BadInputError(str(p), "no first_cbh variable: not an ARM ceil file")
            t = to_utc(ds["time"].values, source=str(p), timezone="UTC")
            bases = np.stack([np.asarray(ds[v].values, float) for v in names], axis=1)
            status = np.asarray(ds["detection_status"].values, float) \
                if "detection_status" in ds else None
            alt = float(np.asarray(ds["alt"].values).ravel()[0]) if "alt" in ds else None
    except BadInputError:
        raise
    except Exception as exc:  # noqa: BLE001 - netCDF/HDF errors come in many types
        raise BadInputError(str(p), f"unreadable netCDF file: {exc}") from None
    if status is not None:
        status = np.where(np.isfinite(status), status, -1)
    return ceilometer_dataset(t, bases, status, source=str(p),
                              attrs={"format": "arm-ceil"} | (
                                  {"instrument_altitude_m": alt} if alt is not None else {}))


_TIME_LINE = re.compile(r"^-?(\d{4}-\d{2}-\d{2}[ T]\d{2}:\d{2}:\d{2})\s*$")
_LINE1 = re.compile(r"^\x01?CL(.)(\d{3})(\d)(\d)\x02?\s*$")
_LINE2 = re.compile(r"^(.)(.) (.{5}) (.{5}) (.{5}) ([0-9A-Fa-f]{4})([0-9A-Fa-f]{4})"
                    r"([0-9A-Fa-f]{4})\s*$")


def _height(text: str) -> float:
    t = text.strip()
    return float(t) if t and not set(t) <= {"/"} else np.nan


def read_cl31(path: str | Path, *, timezone: str = "UTC") -> xr.Dataset:
    """Read Vaisala CL31 messages 1/2 logged with time lines (module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise BadInputError(str(p), "ceilometer file not found")
    try:
        lines = p.read_bytes().decode("latin-1").splitlines()
    except OSError as exc:
        raise BadInputError(str(p), f"unreadable file: {exc}") from None
    times, bases, status = [], [], []
    pending_time = None
    expect_line2 = False
    for no, line in enumerate(lines, start=1):
        s = line.rstrip("\r\n")
        m = _TIME_LINE.match(s)
        if m:
            pending_time = m.group(1)
            continue
        if _LINE1.match(s):
            if pending_time is None:
                raise BadInputError(f"{p}:{no}", "CL31 message without a time line before it")
            expect_line2 = True
            continue
        if expect_line2:
            expect_line2 = False
            m2 = _LINE2.match(s)
            if not m2:
                raise BadInputError(f"{p}:{no}", f"not a CL31 message line 2: {s[:40]!r}")
            ds_char = m2.group(1)
            internal = int(m2.group(8), 16)
            scale = 1.0 if internal & 0x0080 else _FT
            hs = [_height(m2.group(k)) for k in (3, 4, 5)]
            st = int(ds_char) if ds_char.isdigit() else -1
            nb = st if 1 <= st <= 3 else 0  # status 4: vertical visibility, not a cloud base
            row = [h * scale if i < nb else np.nan for i, h in enumerate(hs)]
            times.append(pending_time)
            bases.append(row)
            status.append(st)
            pending_time = None
    if not times:
        raise BadInputError(str(p), "no CL31 messages with time lines found")
    from skycast.times import to_utc

    t = to_utc(times, source=str(p), timezone=timezone)
    return ceilometer_dataset(t, np.asarray(bases), np.asarray(status), source=str(p),
                              attrs={"format": "vaisala-cl31"})


def read_ceilometer(path: str | Path, *, format: str = "auto", timezone: str = "UTC"
                    ) -> xr.Dataset:
    """Read a ceilometer file: ``arm`` (netCDF), ``cl31`` (CL-View messages) or ``auto``."""
    p = Path(path)
    if format == "auto":
        format = "arm" if p.suffix.lower() in (".nc", ".cdf", ".nc4") else "cl31"
    if format == "arm":
        return read_arm_ceilometer(p)
    if format == "cl31":
        return read_cl31(p, timezone=timezone)
    raise BadInputError(str(p), f"unknown ceilometer format {format!r} (arm, cl31, auto)")


def twin_ceilometer(archive, site: str, *, station: str | None = None) -> xr.Dataset:
    """The twin's ``truth_ceilometer`` product as a ceilometer dataset (heights above the site
    origin, i.e. the reference camera)."""
    src = f"{archive.url}:{site}/products/truth_ceilometer"
    try:
        ds = archive.product(site, "truth_ceilometer").load()
    except KeyError:
        raise BadInputError(src, "no truth_ceilometer product (not a twin archive?)") from None
    st = station or str(ds["station"].values[0])
    h = ds["cloud_base_height"].sel(station=st).values
    t = to_utc(ds["time"].values, source=src, timezone="UTC")
    return ceilometer_dataset(t, h[:, None], np.where(np.isfinite(h), 1, 0), source=src,
                              attrs={"format": "twin", "station": st})


def store_ceilometer(archive, site: str, network: str, station: str, ds: xr.Dataset) -> None:
    """Ingest ceilometer records into the archive's sensor table ``/<site>/sensors/<network>``:
    variables ``cloud_base_height_1`` .. ``_3`` [m above the instrument] and
    ``detection_status`` on (time, station) (:meth:`skycast.storage.archive.Archive.write_sensors`:
    merged with what is stored, idempotent)."""
    h = np.asarray(ds["cloud_base_height"].values, float)
    data = {}
    for k in range(h.shape[1]):
        data[f"cloud_base_height_{k + 1}"] = (("time", "station"), h[:, k:k + 1], {
            "units": "m", "standard_name": "cloud_base_altitude",
            "long_name": f"cloud base {k + 1} (lowest first) above the ceilometer"})
    data["detection_status"] = (("time", "station"),
                                np.asarray(ds["detection_status"].values, float)[:, None],
                                {"units": "1", "long_name": "ceilometer detection status"})
    table = xr.Dataset(data, coords={"time": ds["time"].values,
                                     "station": np.array([station], dtype=object)},
                       attrs={"source_files": [str(ds.attrs.get("source", ""))]})
    archive.write_sensors(site, network, table)


def archive_ceilometer(archive, site: str, network: str, station: str | None = None
                       ) -> xr.Dataset:
    """A ceilometer stored by :func:`store_ceilometer`, back in the common layout."""
    src = f"{archive.url}:{site}/sensors/{network}"
    try:
        tab = archive.sensors(site, network).load()
    except KeyError:
        raise BadInputError(src, "no such sensor table") from None
    names = sorted(v for v in tab.data_vars if v.startswith("cloud_base_height_"))
    if not names:
        raise BadInputError(src, "no cloud_base_height_1.. variables: not a ceilometer table")
    st = station or str(tab["station"].values[0])
    h = np.stack([tab[v].sel(station=st).values for v in names], axis=1)
    status = tab["detection_status"].sel(station=st).values if "detection_status" in tab \
        else None
    t = to_utc(tab["time"].values, source=src, timezone="UTC")
    return ceilometer_dataset(t, h, None if status is None else np.nan_to_num(status, nan=-1),
                              source=src, attrs={"format": "archive", "station": st})
