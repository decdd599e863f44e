"""Characterisation of one lab folder each: a stack read and handed to one analysis (seed 2.5).

Each function takes a folder in the lab-folder contract of :mod:`skycast.storage.lab_frames`
and the :class:`LabOptions`, and hands the stack to its ``skycast.characterise`` analysis; what
an earlier analysis measured (the dark model, the flat) comes in as an argument.
:mod:`skycast.tasks.characterise` runs them in order over a lab root and re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skycast.characterise.colour import fit_colour_matrix, patch_means
from skycast.characterise.dark import DarkResult, characterise_dark
from skycast.characterise.flats import FlatResult, characterise_flats
from skycast.characterise.hdr_noise import hdr_noise
from skycast.characterise.linearity import fit_response, ratio_curve, series_samples
from skycast.characterise.stray_light import stray_light
from skycast.errors import BadInputError
from skycast.storage.lab_frames import LabSeries, open_lab_series, read_patch_table

__all__ = ["LabOptions", "open_series", "dark_from_dir", "flats_from_dir", "linearity_from_dir",
           "bracket_rgb", "hdr_noise_from_dir", "stray_from_dirs", "colour_from_dir"]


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
