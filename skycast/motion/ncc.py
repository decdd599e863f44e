"""Normalised cross-correlation (NCC) of cloud-map tiles (seed section 4.3, figure 4.8).

The earlier map is cut into square tiles; each tile is correlated (``cv2.matchTemplate`` with
``TM_CCOEFF_NORMED``, the normalised cross-correlation coefficient) with a search window of the
later map centred on the tile's own position. The window's half width is the largest physically
possible displacement, ``max_speed_ms * dt_s / spacing_m`` cells, so matches outside a realistic
area cannot occur. The correlation peak gives one displacement per tile, refined to sub-cell
precision by a parabola through the peak and its neighbours in each axis.

Tiles without texture (clear sky, uniform overcast) or with too many missing cells are not
correlated; peaks on the rim of the search window (the true match may lie outside it) are
flagged :data:`FLAG_SEARCH_EDGE`. Level-1 quality control (table 4.1) is in
:mod:`skycast.motion.qc`.

References
----------
Urquhart, B. (2014), section 4.3 and figure 4.8.
Chow, C. W. et al. (2011). Intra-hour forecasting with a total sky imager at the UC San Diego
solar energy testbed. Solar Energy 85, 2881-2893. doi:10.1016/j.solener.2011.08.025
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skycast.errors import BadInputError, ConfigError

__all__ = ["TileVectors", "ncc_vectors", "FLAG_SEARCH_EDGE"]

FLAG_SEARCH_EDGE = 64
"""The correlation peak lies on the rim of the search window (set in ``TileVectors.flags``)."""


@dataclass(frozen=True)
class TileVectors:
    """Raw motion vectors of one image pair, one per correlated tile (arrays of shape (n,)).

    Attributes
    ----------
    row, col : tile centre on the map grid [cells] (row along north, col along east)
    d_row, d_col : displacement over ``dt_s`` [cells]
    u_ms, v_ms : velocity toward east and north [m s-1]
    corr : peak normalised cross-correlation [1]
    flags : uint8 bit flags (:data:`FLAG_SEARCH_EDGE`; level-1 QC adds its own)
    n_tiles : number of tiles the map was cut into (correlated or not)
    dt_s, spacing_m : the pair's time step [s] and the grid spacing [m]
    """

    row: np.ndarray
    col: np.ndarray
    d_row: np.ndarray
    d_col: np.ndarray
    u_ms: np.ndarray
    v_ms: np.ndarray
    corr: np.ndarray
    flags: np.ndarray
    n_tiles: int
    dt_s: float
    spacing_m: float

    def __len__(self) -> int:
        return int(self.u_ms.size)

    def select(self, keep: np.ndarray) -> TileVectors:
        """The vectors where ``keep`` (bool (n,)) is true."""
        k = np.asarray(keep, bool)
        return TileVectors(self.row[k], self.col[k], self.d_row[k], self.d_col[k],
                           self.u_ms[k], self.v_ms[k], self.corr[k], self.flags[k],
                           self.n_tiles, self.dt_s, self.spacing_m)


def _fill_with(a: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """``a`` with its missing cells (``ok = isfinite(a)``, false somewhere) replaced by the
    mean of the finite ones (all zeros if none is finite)."""
    known = a[ok]
    if not known.size:
        return np.zeros_like(a)
    # ndarray.mean's own arithmetic (a float32 pairwise sum, divided in float64 by the
    # count, rounded to float32) without its Python wrapper
    fill = np.float32(float(np.add.reduce(known)) / known.size)
    return np.where(ok, a, fill)


def _subcells(c_m: np.ndarray, c_0: np.ndarray, c_p: np.ndarray) -> np.ndarray:
    """Offsets of the parabolas' vertices through (-1, c_m), (0, c_0), (1, c_p), in
    [-0.5, 0.5], element by element (float32, as the correlation surface: the arithmetic of
    the per-tile reference, bit for bit); 0 where the parabola opens upward or a neighbour
    is NaN (a peak on the surface's rim)."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        den = c_m - np.float32(2.0) * c_0 + c_p
        off = np.float32(0.5) * (c_m - c_p) / den
    off = np.clip(off.astype(float), -0.5, 0.5)
    return np.where(np.isfinite(den) & (den < 0), off, 0.0)


def _integral(x: np.ndarray, square: bool = False):
    """Summed-area table(s) (float64, a zero first row and column) of ``x``, and of its
    square when ``square``."""
    import cv2

    if square:
        return cv2.integral2(x, sdepth=cv2.CV_64F, sqdepth=cv2.CV_64F)
    return cv2.integral(x, sdepth=cv2.CV_64F)


def _boxes(s: np.ndarray, r0, c0, r1, c1) -> np.ndarray:
    """Sums over rows r0..r1-1, columns c0..c1-1 (index arrays) from a summed-area table."""
    return s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0]


def ncc_vectors(map0: np.ndarray, map1: np.ndarray, dt_s: float, *, spacing_m: float,
                tile_px: int = 16, step_px: int | None = None, max_speed_ms: float = 40.0,
                min_valid_fraction: float = 0.9, min_texture: float = 0.08) -> TileVectors:
    """Raw NCC motion vectors between two cloud maps (seed section 4.3).

    Parameters
    ----------
    map0, map1 : ndarray, shape (rows, cols)
        Earlier and later cloud maps (any float field: red-blue ratio, cloud class); NaN marks
        cells outside the view. Rows along north, columns along east
        (:mod:`skycast.motion.cloudmap`).
    dt_s : float
        Time from ``map0`` to ``map1`` [s].
    spacing_m : float
        Grid spacing [m].
    tile_px : int
        Tile side [cells].
    step_px : int, optional
        Distance between tile origins [cells] (default: ``tile_px``, no overlap).
    max_speed_ms : float
        Largest physical cloud speed at the map's height [m s-1]; bounds the search window.
    min_valid_fraction : float
        A tile (and its search window) needs at least this fraction of finite cells.
    min_texture : float
        A tile is correlated only if its standard deviation reaches this fraction of the
        map's 5-95 percentile range (clear sky and uniform overcast carry no motion).

    Returns
    -------
    TileVectors

    Notes
    -----
    Every tile is screened at once from summed-area tables (exact finite-cell counts of the
    tile and its window, and the NaN-filled tile's standard deviation to within rounding);
    only tiles near the texture bound are decided by the direct computation, so the result is
    that of testing each tile in turn. Then each remaining tile is correlated with its window
    (the one per-tile step).
    """
    import cv2

    a = np.asarray(map0, dtype=np.float32)
    b = np.asarray(map1, dtype=np.float32)
    if a.shape != b.shape or a.ndim != 2:
        raise BadInputError("ncc", f"maps must be 2-D and alike, got {a.shape} and {b.shape}")
    if not (dt_s > 0 and spacing_m > 0):
        raise ConfigError(f"ncc: dt_s and spacing_m must be > 0, got {dt_s}, {spacing_m}")
    t = int(tile_px)
    step = int(step_px or t)
    if t < 4 or step < 1:
        raise ConfigError(f"ncc: tile_px >= 4 and step_px >= 1, got {tile_px}, {step_px}")
    r = max(2, int(np.ceil(max_speed_ms * dt_s / spacing_m)))
    ok_a = np.isfinite(a)
    finite = a[ok_a]
    if finite.size < t * t:
        return _empty(0, dt_s, spacing_m)
    p5, p95 = np.percentile(finite, [5, 95])
    std_min = max(float(min_texture) * float(p95 - p5), 1e-6)
    ny, nx = a.shape
    r0, c0 = np.meshgrid(np.arange(0, ny - t + 1, step), np.arange(0, nx - t + 1, step),
                         indexing="ij")
    r0, c0 = r0.ravel(), c0.ravel()  # the tiles in row-major order
    n_tiles = int(r0.size)
    if n_tiles == 0:
        return _empty(0, dt_s, spacing_m)
    ia = _integral(ok_a.astype(np.uint8))
    sa, qa = _integral(np.where(ok_a, a, 0.0).astype(np.float64), square=True)
    ib = _integral(np.isfinite(b).astype(np.uint8))
    nf = _boxes(ia, r0, c0, r0 + t, c0 + t)
    s1, s2 = _boxes(sa, r0, c0, r0 + t, c0 + t), _boxes(qa, r0, c0, r0 + t, c0 + t)
    with np.errstate(invalid="ignore", divide="ignore"):
        sd = np.sqrt(np.maximum(s2 - s1 * s1 / nf, 0.0) / (t * t))
    wr0, wc0 = np.maximum(0, r0 - r), np.maximum(0, c0 - r)
    wr1, wc1 = np.minimum(ny, r0 + t + r), np.minimum(nx, c0 + t + r)
    nw = _boxes(ib, wr0, wc0, wr1, wc1)
    wsize = (wr1 - wr0) * (wc1 - wc0)
    cand = ~(nf / (t * t) < min_valid_fraction)
    cand &= ~(sd < 0.999 * std_min - 1e-6)
    cand &= ~(nw / wsize < min_valid_fraction) & (wr1 - wr0 >= t + 2) & (wc1 - wc0 >= t + 2)
    near_bound = sd <= 1.001 * std_min + 1e-6
    ok_b = np.isfinite(b)
    full = t * t
    ks = np.flatnonzero(cand)
    # per tile: the correlation peak (row, col), its value, and its four neighbours (NaN where
    # the peak is on the rim of the correlation surface); the sub-cell step is vectorised below
    peak = np.empty((ks.size, 2), np.int64)
    vals = np.full((ks.size, 5), np.nan, np.float32)  # peak, row -1 / +1, col -1 / +1
    keep = np.zeros(ks.size, bool)
    match, normed, minimum = cv2.matchTemplate, cv2.TM_CCOEFF_NORMED, np.minimum.reduce
    y0s, x0s = r0[ks].tolist(), c0[ks].tolist()
    y1s, x1s = wr0[ks].tolist(), wc0[ks].tolist()
    y2s, x2s = wr1[ks].tolist(), wc1[ks].tolist()
    tile_part = (nf[ks] < full).tolist()
    win_part = (nw[ks] < wsize[ks]).tolist()
    near = near_bound[ks].tolist()
    for j in range(ks.size):
        y0, x0 = y0s[j], x0s[j]
        tile = a[y0:y0 + t, x0:x0 + t]
        if tile_part[j]:
            tile = _fill_with(tile, ok_a[y0:y0 + t, x0:x0 + t])
        if near[j] and float(tile.std()) < std_min:
            continue
        y1, x1, y2, x2 = y1s[j], x1s[j], y2s[j], x2s[j]
        win = b[y1:y2, x1:x2]
        if win_part[j]:
            win = _fill_with(win, ok_b[y1:y2, x1:x2])
        res = match(win, tile, normed)
        i = int(res.argmax())  # the first NaN if any: then the surface is not finite
        if not (math.isfinite(res.flat[i]) and math.isfinite(minimum(res, axis=None))):
            res = np.nan_to_num(res, nan=-1.0)
            i = int(res.argmax())
        nr, nc = res.shape
        pr, pc = divmod(i, nc)
        keep[j] = True
        peak[j] = pr, pc
        v = vals[j]
        v[0] = res[pr, pc]
        if 0 < pr < nr - 1:
            v[1], v[2] = res[pr - 1, pc], res[pr + 1, pc]
        if 0 < pc < nc - 1:
            v[3], v[4] = res[pr, pc - 1], res[pr, pc + 1]
    if not keep.any():
        return _empty(n_tiles, dt_s, spacing_m)
    ks, peak, vals = ks[keep], peak[keep], vals[keep]
    y0, x0 = r0[ks], c0[ks]
    dr_i = wr0[ks] + peak[:, 0] - y0
    dc_i = wc0[ks] + peak[:, 1] - x0
    # rim of the physically bounded window (not of a window clipped by the map edge), or of
    # the correlation surface (no sub-cell step there)
    flag = np.where((np.abs(dr_i) >= r) | (np.abs(dc_i) >= r), FLAG_SEARCH_EDGE, 0)
    flag |= np.where(np.isnan(vals[:, 1]) | np.isnan(vals[:, 3]), FLAG_SEARCH_EDGE, 0)
    dr = dr_i + _subcells(vals[:, 1], vals[:, 0], vals[:, 2])
    dc = dc_i + _subcells(vals[:, 3], vals[:, 0], vals[:, 4])
    corr = vals[:, 0].astype(float)
    return TileVectors(y0 + (t - 1) / 2.0, x0 + (t - 1) / 2.0, dr, dc,
                       dc * spacing_m / dt_s, dr * spacing_m / dt_s, corr,
                       flag.astype(np.uint8), n_tiles, float(dt_s), float(spacing_m))


def _empty(n_tiles: int, dt_s: float, spacing_m: float) -> TileVectors:
    z = np.zeros(0)
    return TileVectors(z, z, z, z, z, z, z, np.zeros(0, np.uint8), n_tiles, float(dt_s),
                       float(spacing_m))
