"""Cheap report figures from arrays: image previews as PNG bytes, station time series.

Pure functions (arrays in, PNG bytes or ``matplotlib.figure.Figure`` out): no pyplot, no backend
selection, no files. Sizes are capped so a report of many cameras and stations stays small and
fast to build.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
from matplotlib.dates import AutoDateLocator, ConciseDateFormatter
from matplotlib.figure import Figure

__all__ = ["image_png", "time_series_figure", "utc_time_axis", "long_table_figure"]


def utc_time_axis(ax, times, *, what: str = "time") -> None:
    """Hour:minute ticks on a UTC time axis, the date (or dates) in the axis label.

    Parameters
    ----------
    ax : matplotlib Axes whose x axis holds UTC datetimes
    times : the plotted datetime64 values (for the date of the label)
    what : the axis quantity (``valid time``, ``time``)
    """
    from matplotlib.dates import DateFormatter

    t = np.asarray(times, dtype="datetime64[ns]")
    t = t[~np.isnat(t)]
    ax.xaxis.set_major_formatter(DateFormatter("%H:%M"))
    if t.size:
        d0, d1 = (np.datetime_as_string(x, unit="D") for x in (t.min(), t.max()))
        day = d0 if d0 == d1 else f"{d0} to {d1}"
        ax.set_xlabel(f"{what} (UTC, hour:minute) on {day}")
    else:
        ax.set_xlabel(f"{what} (UTC, hour:minute)")


_SUFFIX_UNITS = (("_pct", "%"), ("_deg", "deg"), ("_m_s", "m/s"), ("_m", "m"), ("_px", "px"),
                 ("_s", "s"), ("_w_m2", "W/m2"))


def column_unit(name: str) -> str:
    """The unit a column name's suffix states (``_pct`` %, ``_deg`` deg, ...), or ""."""
    for suf, unit in _SUFFIX_UNITS:
        if name.endswith(suf):
            return unit
    return ""


def long_table_figure(time: np.ndarray, columns: dict[str, np.ndarray], *, title: str,
                      units: dict[str, str] | None = None, max_panels: int = 6,
                      size_in: tuple[float, float] = (10.0, 1.5)) -> Figure:
    """A long per-time table as small multiples: one panel per numeric column over UTC time.

    Parameters
    ----------
    time : (T,) datetime64 UTC
    columns : name -> (T,) values (numeric; at most ``max_panels`` are drawn, in order)
    title : the figure's title
    units : name -> unit for the panel labels (default from the name's suffix)
    size_in : (width, height per panel) [inch]
    """
    names = list(columns)[:max_panels]
    fig = Figure(figsize=(size_in[0], 0.6 + size_in[1] * len(names)))
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    t = np.asarray(time, dtype="datetime64[ns]")
    for ax, name in zip(axes, names, strict=True):
        v = np.asarray(columns[name], dtype=float)
        ax.plot(t, v, ".-", ms=2.5, lw=0.7, color="C0")
        unit = (units or {}).get(name) or column_unit(name)
        ax.set_ylabel(f"{name}\n[{unit}]" if unit else name, fontsize=7, rotation=0,
                      ha="right", va="center")
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.6)
    utc_time_axis(axes[-1], t)
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def image_png(image: np.ndarray, *, max_size_px: int = 480) -> bytes:
    """An 8-bit image as PNG bytes, decimated so its longer side is at most ``max_size_px``.

    Parameters
    ----------
    image : numpy.ndarray, shape (H, W) or (H, W, 3), uint8
        A preview (tone-mapped, display-referred) image in (row, col) order.
    max_size_px : int
        Longest side of the written image [px]; the image is decimated by an integer step.

    Returns
    -------
    bytes
        A PNG file.
    """
    from PIL import Image

    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"image_png takes uint8 display images, not {img.dtype}")
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3, 4)):
        raise ValueError(f"image_png takes (H, W) or (H, W, 3) arrays, not shape {img.shape}")
    step = max(1, int(np.ceil(max(img.shape[:2]) / max_size_px)))
    img = np.ascontiguousarray(img[::step, ::step])
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG", optimize=False, compress_level=6)
    return buf.getvalue()


def _break_at_gaps(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Insert a NaN row after every interval longer than 1.5 x the median (no line over gaps)."""
    if t.size < 3:
        return t, v
    dt = np.diff(t)
    gap = np.flatnonzero(dt > 1.5 * np.median(dt))
    if gap.size == 0:
        return t, v
    t_nan = t[gap] + dt[gap] // 2
    return (np.insert(t, gap + 1, t_nan),
            np.insert(v, gap + 1, np.full((gap.size, v.shape[1]), np.nan), axis=0))


def time_series_figure(time: np.ndarray, values: np.ndarray, labels: Sequence[str], *,
                       ylabel: str, title: str, max_points: int = 3000, max_lines: int = 24,
                       size_in: tuple[float, float] = (10.0, 3.6)) -> tuple[Figure, str]:
    """Line plot of several stations' series over a shared UTC time axis.

    Parameters
    ----------
    time : numpy.ndarray, shape (T,), datetime64
        UTC sample times.
    values : array-like, shape (T, S)
        One column per station; NaN, and intervals longer than 1.5 times the median
        interval, are gaps in the line. Anything sliceable like a numpy
        array (an xarray DataArray, a dask or zarr array): only the plotted samples are read.
    labels : sequence of str, length S
        Station names (the legend lists at most 12).
    ylabel, title : str
        Axis label with its unit in brackets, and the title.
    max_points : int
        Samples plotted per line at most: longer series are decimated by an integer step
        (cheap, and the figure shows the shape of a day, not every 1 s ramp).
    max_lines : int
        Stations plotted at most, evenly spaced over the network.
    size_in : (float, float)
        Figure (width, height) [inch].

    Returns
    -------
    (Figure, str)
        The figure, and a sentence saying what was decimated or left out ("" when nothing).
    """
    t = np.asarray(time)
    shape = tuple(values.shape)
    if len(shape) != 2 or shape[0] != t.shape[0] or shape[1] != len(labels):
        raise ValueError(f"values of shape {shape} do not match {t.shape[0]} times and "
                         f"{len(labels)} labels")
    n_t, n_s = shape
    step = max(1, int(np.ceil(n_t / max_points)))
    cols = (np.arange(n_s) if n_s <= max_lines
            else np.unique(np.linspace(0, n_s - 1, max_lines).round().astype(int)))
    # select before converting: a lazy (xarray / dask / zarr) array reads only what is plotted
    v = np.asarray(values[::step][:, cols], dtype=float)
    tp, v = _break_at_gaps(t[::step], v)
    fig = Figure(figsize=size_in)
    ax = fig.add_subplot(1, 1, 1)
    for k, j in enumerate(cols):
        ax.plot(tp, v[:, k], lw=0.8, label=str(labels[j]))
    if np.issubdtype(tp.dtype, np.datetime64):
        locator = AutoDateLocator()
        ax.xaxis.set_major_locator(locator)
        ax.xaxis.set_major_formatter(ConciseDateFormatter(locator))
    ax.set_ylabel(ylabel)
    ax.set_xlabel("time (UTC)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, lw=0.3, alpha=0.6)
    if len(cols) <= 12:  # beside the axes: never over the data, and no costly "best" search
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    said = []
    if step > 1:
        said.append(f"one sample in {step} of {n_t} plotted")
    if len(cols) < n_s:
        said.append(f"{len(cols)} of {n_s} stations shown, evenly spaced over the network")
    return fig, "; ".join(said)
