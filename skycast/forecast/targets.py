"""Forecast targets and the ground grid of the shadow map (seed sections 6.2, 6.5.1, 7.3.3).

"The forecast domain can be defined as any set of latitude, longitude coordinates, either, for
example, in a regular grid, a set of regular grids or polygons, or a list of latitude,
longitude pairs" (section 6.2). Here every location is in the site's east-north-up frame
[m] with its own height ``up`` above the reference camera (the seed takes ground heights from a
digital elevation model, section 6.5.1):

- :class:`ShadowGrid`: a regular grid (the seed's 1,600 x 1,600 cells of 2.5 m) with one height
  or a height per cell, for shadow maps;
- :class:`ForecastTargets`: what the forecast reports on. A point target (a pyranometer) is one
  ground point; a polygon target (an inverter's panel footprint, a plant) is the set of grid
  cells whose centres it holds, so its shadow fraction is the fraction of its cells in shadow
  (the seed's "shadow fraction for relevant forecast domain gridpoints", section 7.3.3).

References
----------
Urquhart, B. (2014), sections 6.2, 6.5.1 and 7.3.3.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from skycast.errors import BadInputError, ConfigError

__all__ = ["ShadowGrid", "ForecastTargets", "FactoredPoints", "build_targets", "point_targets", "polygon_targets",
           "targets_from_domain", "grid_from_domain", "concat_targets", "points_in_polygon"]


@dataclass(frozen=True)
class ShadowGrid:
    """A regular ground grid (rows along north, columns along east).

    Parameters
    ----------
    origin_enu_m : (east, north)
        South-west corner of the grid [m].
    spacing_m : float
        Cell size [m].
    shape : (n_north, n_east)
        Cells.
    altitude_m : float or ndarray (n_north, n_east)
        Ground height above the reference camera [m]: one value or one per cell (a DEM).
    """

    origin_enu_m: tuple[float, float]
    spacing_m: float
    shape: tuple[int, int]
    altitude_m: float | np.ndarray = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.spacing_m) and self.spacing_m > 0):
            raise ConfigError(f"shadow grid: spacing_m must be > 0, got {self.spacing_m}")
        if len(self.shape) != 2 or min(self.shape) < 1:
            raise ConfigError(f"shadow grid: shape {self.shape} needs at least 1 x 1 cells")
        alt = self.altitude_m
        if np.ndim(alt) not in (0, 2) or (np.ndim(alt) == 2 and np.shape(alt) != self.shape):
            raise ConfigError(f"shadow grid: altitude_m must be one value or an array of shape "
                              f"{self.shape}, got shape {np.shape(alt)}")
        if not np.isfinite(alt).all():
            raise BadInputError("shadow grid", "altitude_m holds NaN or infinite heights")

    @property
    def east_m(self) -> np.ndarray:
        """Cell-centre east coordinates (n_east,) [m]."""
        return self.origin_enu_m[0] + (np.arange(self.shape[1]) + 0.5) * self.spacing_m

    @property
    def north_m(self) -> np.ndarray:
        """Cell-centre north coordinates (n_north,) [m], increasing with the row index."""
        return self.origin_enu_m[1] + (np.arange(self.shape[0]) + 0.5) * self.spacing_m

    @property
    def uniform_altitude(self) -> bool:
        return np.ndim(self.altitude_m) == 0

    def altitude_of(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Ground height [m] of cells (rows, cols)."""
        if self.uniform_altitude:
            return np.full(np.shape(rows), float(self.altitude_m))
        return np.asarray(self.altitude_m, float)[rows, cols]

    def cell_of(self, east_m, north_m) -> tuple[np.ndarray, np.ndarray]:
        """Integer (row, col) of the cells holding ENU positions; -1 outside the grid."""
        c = np.floor((np.asarray(east_m, float) - self.origin_enu_m[0]) / self.spacing_m)
        r = np.floor((np.asarray(north_m, float) - self.origin_enu_m[1]) / self.spacing_m)
        ok = (c >= 0) & (c < self.shape[1]) & (r >= 0) & (r < self.shape[0])
        return np.where(ok, r, -1).astype(np.int64), np.where(ok, c, -1).astype(np.int64)


@dataclass(frozen=True)
class FactoredPoints:
    """Ground points as their distinct (east, up) and (north, up) pairs.

    Where a point's sun ray crosses a layer (eq. 6.2, ``x_s = x_g + (H - h_g) tan(theta_s)
    (sin phi_s, cos phi_s)``), the east coordinate depends on the point's east and height
    only, the north on its north and height: the crossings of N points are those of the
    distinct pairs, gathered (a plant rasterised on a grid has about as many distinct pairs as
    grid columns and rows, against columns times rows of points).

    Attributes
    ----------
    east_up, north_up : ndarray (Ne, 3), (Nn, 3)
        Origins holding the distinct (east, up), (north, up) pairs (the other coordinate 0).
    east_of, north_of : ndarray (N,) int64
        Each point's row of ``east_up`` and of ``north_up``.
    """

    east_up: np.ndarray
    north_up: np.ndarray
    east_of: np.ndarray
    north_of: np.ndarray

    @classmethod
    def of(cls, points_enu_m) -> FactoredPoints:
        """Factor ground points (N, 3) [m] (or (N, 2), up = 0)."""
        p = np.asarray(points_enu_m, float)
        if p.ndim != 2 or p.shape[1] not in (2, 3):
            raise BadInputError("ground points", f"(N, 3) or (N, 2) expected, got {p.shape}")
        if p.shape[1] == 2:
            p = np.concatenate([p, np.zeros((p.shape[0], 1))], axis=1)
        eu, e_of = np.unique(p[:, [0, 2]], axis=0, return_inverse=True)
        nu, n_of = np.unique(p[:, [1, 2]], axis=0, return_inverse=True)
        east_up = np.zeros((eu.shape[0], 3))
        east_up[:, [0, 2]] = eu
        north_up = np.zeros((nu.shape[0], 3))
        north_up[:, [1, 2]] = nu
        return cls(east_up, north_up, e_of.reshape(-1).astype(np.int64),
                   n_of.reshape(-1).astype(np.int64))


@dataclass(frozen=True)
class ForecastTargets:
    """Targets and the ground points that represent them.

    Attributes
    ----------
    ids : tuple of str, length T
    kinds : tuple of str, length T
        ``"point"`` or ``"polygon"``.
    points_enu_m : ndarray (N, 3) float64
        Ground points (east, north, up) [m]; up above the reference camera.
    index : ndarray (N,) int64
        Target of each point (0..T-1), ascending (points of one target are contiguous).
    tilt_deg, azimuth_deg : ndarray (T,)
        Panel orientation for plane-of-array irradiance (0 tilt: horizontal).
    capacity_w : ndarray (T,)
        Nameplate DC capacity [W]; NaN for targets without panels (no power forecast).
    grid_cells : ndarray (N, 2) int64 or None
        (row, col) of each point on the :class:`ShadowGrid` it was rasterised on (-1 for point
        targets), so polygon fractions can be read off a shadow map.
    """

    ids: tuple[str, ...]
    kinds: tuple[str, ...]
    points_enu_m: np.ndarray
    index: np.ndarray
    tilt_deg: np.ndarray
    azimuth_deg: np.ndarray
    capacity_w: np.ndarray
    grid_cells: np.ndarray | None = None
    _starts: np.ndarray = field(init=False, repr=False, compare=False)
    _counts: np.ndarray = field(init=False, repr=False, compare=False)
    _code_base: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n_t = len(self.ids)
        if n_t == 0:
            raise BadInputError("forecast targets", "no targets")
        if len(set(self.ids)) != n_t:
            dup = sorted({i for i in self.ids if self.ids.count(i) > 1})
            raise BadInputError("forecast targets", f"duplicate target ids {dup[:5]}")
        p = np.asarray(self.points_enu_m, float)
        idx = np.asarray(self.index, np.int64)
        if p.ndim != 2 or p.shape[1] != 3 or idx.shape != (p.shape[0],):
            raise BadInputError("forecast targets", f"points (N, 3) and index (N,) expected, "
                                f"got {p.shape} and {idx.shape}")
        if not np.isfinite(p).all():
            raise BadInputError("forecast targets", "target points hold NaN coordinates")
        if idx.size and (np.any(np.diff(idx) < 0) or idx[0] < 0 or idx[-1] >= n_t):
            raise BadInputError("forecast targets", "point index must be sorted target numbers")
        counts = np.bincount(idx, minlength=n_t)
        if (counts == 0).any():
            raise BadInputError("forecast targets", f"target {self.ids[int(np.argmin(counts))]!r}"
                                " has no ground point")
        object.__setattr__(self, "points_enu_m", p)
        object.__setattr__(self, "index", idx)
        for name in ("tilt_deg", "azimuth_deg", "capacity_w"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), float).reshape(n_t))
        object.__setattr__(self, "_starts", np.concatenate([[0], np.cumsum(counts)[:-1]]))
        object.__setattr__(self, "_counts", counts)
        object.__setattr__(self, "_code_base", idx * 4)

    @property
    def n_targets(self) -> int:
        return len(self.ids)

    @property
    def n_points(self) -> int:
        return int(self.points_enu_m.shape[0])

    @property
    def counts(self) -> np.ndarray:
        """Ground points per target (T,)."""
        return self._counts

    @property
    def code_base(self) -> np.ndarray:
        """``4 * index`` (N,): the first bin of each point's target in class counts."""
        return self._code_base

    @property
    def factored_points(self) -> FactoredPoints:
        """:attr:`points_enu_m` factored for the ray trace (:class:`FactoredPoints`, made once)."""
        f = self.__dict__.get("_factored")
        if f is None:
            f = FactoredPoints.of(self.points_enu_m)
            object.__setattr__(self, "_factored", f)
        return f


def build_targets(parts) -> ForecastTargets:
    ids, kinds, pts, idx, tilt, az, cap, cells = [], [], [], [], [], [], [], []
    any_cells = any(p[6] is not None for p in parts)
    for k, (tid, kind, p, ti, a, c, ce) in enumerate(parts):
        p = np.atleast_2d(np.asarray(p, float))
        ids.append(str(tid))
        kinds.append(kind)
        pts.append(p)
        idx.append(np.full(len(p), k, np.int64))
        tilt.append(ti)
        az.append(a)
        cap.append(np.nan if c is None else c)
        if any_cells:
            cells.append(np.full((len(p), 2), -1, np.int64) if ce is None else
                         np.asarray(ce, np.int64))
    return ForecastTargets(tuple(ids), tuple(kinds), np.concatenate(pts), np.concatenate(idx),
                           np.asarray(tilt, float), np.asarray(az, float),
                           np.asarray(cap, float),
                           np.concatenate(cells) if any_cells else None)


def point_targets(ids: Sequence[str], positions_enu_m, *, tilt_deg=0.0, azimuth_deg=180.0,
                  capacity_w=None) -> ForecastTargets:
    """One target per ground point (pyranometers).

    Parameters
    ----------
    ids : sequence of str, length T
    positions_enu_m : array_like (T, 3) or (T, 2)
        (east, north[, up]) [m]; a missing up is 0.
    tilt_deg, azimuth_deg, capacity_w : float or array_like (T,)
        Orientation [deg] and capacity [W] (None: no power forecast).
    """
    p = np.atleast_2d(np.asarray(positions_enu_m, float))
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    if p.shape != (len(ids), 3):
        raise BadInputError("forecast targets", f"{len(ids)} ids for positions of shape "
                            f"{p.shape}")
    t = np.broadcast_to(np.asarray(tilt_deg, float), (len(ids),))
    a = np.broadcast_to(np.asarray(azimuth_deg, float), (len(ids),))
    c = np.broadcast_to(np.asarray(np.nan if capacity_w is None else capacity_w, float),
                        (len(ids),))
    return build_targets([(i, "point", p[k], t[k], a[k], c[k], None) for k, i in enumerate(ids)])


def points_in_polygon(east_m, north_m, vertices_enu_m) -> np.ndarray:
    """Even-odd rule: which points (east, north) [m] lie inside the polygon (bool, same shape)."""
    v = np.asarray(vertices_enu_m, float)
    px = np.asarray(east_m, float)
    py = np.asarray(north_m, float)
    inside = np.zeros(np.broadcast(px, py).shape, dtype=bool)
    x1, y1 = v[:, 0], v[:, 1]
    x2, y2 = np.roll(x1, -1), np.roll(y1, -1)
    for a, b, c, d in zip(x1, y1, x2, y2, strict=True):
        if b == d:
            continue
        cond = (b > py) != (d > py)
        xint = a + (py - b) * (c - a) / (d - b)
        inside ^= cond & (px < xint)
    return inside


def polygon_targets(polygons, grid: ShadowGrid) -> ForecastTargets:
    """Polygon targets as the grid cells whose centres they hold.

    Parameters
    ----------
    polygons : sequence of :class:`skycast.config.TargetPolygon`
        ``vertices_enu_m`` [m], ``altitude_m`` (used where the grid has one height), tilt,
        azimuth, capacity.
    grid : ShadowGrid

    Raises
    ------
    BadInputError
        A polygon that holds no cell centre of the grid (too small, or off the grid).
    """
    parts = []
    e_all, n_all = grid.east_m, grid.north_m
    for poly in polygons:
        v = np.asarray(poly.vertices_enu_m, float)
        lo, hi = v.min(axis=0), v.max(axis=0)
        c0 = max(int(np.floor((lo[0] - grid.origin_enu_m[0]) / grid.spacing_m)), 0)
        c1 = min(int(np.ceil((hi[0] - grid.origin_enu_m[0]) / grid.spacing_m)), grid.shape[1])
        r0 = max(int(np.floor((lo[1] - grid.origin_enu_m[1]) / grid.spacing_m)), 0)
        r1 = min(int(np.ceil((hi[1] - grid.origin_enu_m[1]) / grid.spacing_m)), grid.shape[0])
        if c1 <= c0 or r1 <= r0:
            raise BadInputError(f"target {poly.id}", "polygon lies outside the forecast grid")
        ee, nn = np.meshgrid(e_all[c0:c1], n_all[r0:r1])
        ins = points_in_polygon(ee, nn, v)
        rr, cc = np.nonzero(ins)
        if rr.size == 0:
            raise BadInputError(f"target {poly.id}", f"polygon holds no cell centre of the "
                                f"{grid.spacing_m:g} m forecast grid")
        rr, cc = rr + r0, cc + c0
        up = grid.altitude_of(rr, cc) if not grid.uniform_altitude else np.full(
            rr.size, float(getattr(poly, "altitude_m", grid.altitude_m)))
        pts = np.column_stack([e_all[cc], n_all[rr], up])
        parts.append((poly.id, "polygon", pts, poly.tilt_deg, poly.azimuth_deg,
                      poly.capacity_w, np.column_stack([rr, cc])))
    return build_targets(parts)


def grid_from_domain(cfg, *, altitude_m: np.ndarray | None = None) -> ShadowGrid:
    """The :class:`ShadowGrid` of a :class:`skycast.config.ForecastDomainConfig`; ``altitude_m``
    (n_north, n_east) [m] gives per-cell ground heights (a DEM's,
    :func:`skycast.forecast.geo_domain.dem_altitudes`) in place of the config's one value."""
    alt = float(cfg.altitude_m) if altitude_m is None else np.asarray(altitude_m, float)
    return ShadowGrid(tuple(cfg.origin_enu_m), float(cfg.spacing_m), tuple(cfg.shape), alt)


def targets_from_domain(cfg, grid: ShadowGrid | None = None) -> ForecastTargets:
    """Polygon targets (on the domain grid) followed by point targets of a domain config."""
    grid = grid or grid_from_domain(cfg)
    parts: list[ForecastTargets] = []
    if cfg.targets:
        parts.append(polygon_targets(cfg.targets, grid))
    if cfg.points:
        parts.append(point_targets([p.id for p in cfg.points],
                                   [p.position_enu_m for p in cfg.points],
                                   tilt_deg=[p.tilt_deg for p in cfg.points],
                                   azimuth_deg=[p.azimuth_deg for p in cfg.points],
                                   capacity_w=[np.nan if p.capacity_w is None else p.capacity_w
                                               for p in cfg.points]))
    if not parts:
        raise ConfigError(f"domain {cfg.id}: no targets or points to forecast for")
    return concat_targets(*parts)


def concat_targets(*targets: ForecastTargets) -> ForecastTargets:
    """Targets of several sets in order (ids must stay unique)."""
    parts = []
    for t in targets:
        for i, tid in enumerate(t.ids):
            sel = t.index == i
            parts.append((tid, t.kinds[i], t.points_enu_m[sel], t.tilt_deg[i],
                          t.azimuth_deg[i], t.capacity_w[i],
                          None if t.grid_cells is None else t.grid_cells[sel]))
    return build_targets(parts)
