"""A forecast domain given in latitude/longitude, converted once to the ray tracer's frame.

The seed defines the forecast domain as "any set of latitude, longitude coordinates ... a
regular grid, a set of regular grids or polygons, or a list of latitude, longitude pairs"
(section 6.2), every cell "resolved to a latitude, longitude, and altitude (altitude is
obtained from a digital elevation model)" (section 6.5.1); the sun ray of every ground point is
traced from its own height (eq. 6.3). Here

- :func:`geo_targets`: GeoJSON features (RFC 7946: WGS 84 longitude, latitude, optional
  height) to :class:`~skycast.config.TargetPolygon` outlines and
  :class:`~skycast.config.TargetPoint` targets in the site's east/north/up frame [m];
- :func:`dem_altitudes`: the up coordinate [m] of the ground under every cell centre of the
  ENU grid, from an elevation function (a DEM read by :mod:`skycast.storage.geo`);
- :func:`domain_in_enu`: both applied to a :class:`~skycast.config.ForecastDomainConfig`,
  returning the ENU domain and the per-cell heights for
  :class:`~skycast.forecast.targets.ShadowGrid`.

The conversion is the exact local tangent plane at the reference camera
(:mod:`skycast.geometry.geodetic`), so heights include the Earth's curvature drop. DEM heights
and the site's ``altitude_m`` must share one vertical datum (both above sea level, or both
ellipsoidal): the difference cancels in ``up`` only then.

References
----------
Urquhart, B. (2014), sections 6.2, 6.5.1, eq. 6.3.
Butler, H. et al. (2016), The GeoJSON Format, RFC 7946, doi:10.17487/RFC7946.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from skycast.errors import BadInputError
from skycast.geometry.geodetic import enu_to_geodetic, geodetic_to_enu

__all__ = ["GeoOrigin", "geo_targets", "dem_altitudes", "domain_in_enu"]

ElevationFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``elevation_at(lat_deg, lon_deg) -> height [m]`` (NaN outside the DEM)."""

GeoOrigin = tuple[float, float, float]
"""(latitude [deg], longitude [deg], height [m]) of the ENU origin (the reference camera)."""


def _enu(origin: GeoOrigin, lat, lon, h):
    return geodetic_to_enu(lat, lon, h, lat0_deg=origin[0], lon0_deg=origin[1],
                           h0_m=origin[2])


def _ground_h(source: str, lat, lon, coords_h, elevation_at: ElevationFn | None,
              above_ground_m: float, default_up_m: float, origin: GeoOrigin):
    """Heights [m] above the datum of points: their own third coordinate, else the DEM's
    ground plus ``above_ground_m``; None when neither is known (the default up is used)."""
    if coords_h is not None:
        return np.asarray(coords_h, float)
    if elevation_at is None:
        return None
    g = np.asarray(elevation_at(np.asarray(lat, float), np.asarray(lon, float)), float)
    if not np.all(np.isfinite(g)):
        raise BadInputError(source, "lies outside the DEM (no ground height)")
    return g + above_ground_m


def geo_targets(features: Sequence[Mapping[str, Any]], *, origin: GeoOrigin,
                elevation_at: ElevationFn | None = None, default_up_m: float = 0.0,
                source: str = "GeoJSON") -> tuple[list, list]:
    """Polygon and point targets in ENU [m] from GeoJSON features.

    Parameters
    ----------
    features : GeoJSON ``Feature`` mappings (``geometry`` a ``Polygon`` -- its outer ring --,
        a ``MultiPolygon`` -- one target per part, ids ``<id>-1``, ``<id>-2`` ... -- or a
        ``Point``); ``properties``: ``id`` (else ``name``, else ``target-<n>``), and optional
        ``capacity_w``, ``tilt_deg``, ``azimuth_deg``, ``height_above_ground_m`` (points)
    origin : (lat, lon, height) of the ENU origin [deg, deg, m]
    elevation_at : ground height function (a DEM) for points without a third coordinate and
        for the polygons' mean height
    default_up_m : up [m] where neither a coordinate height nor a DEM gives one
    source : name of the file, for errors

    Returns
    -------
    (polygons, points) : lists of :class:`skycast.config.TargetPolygon` and
        :class:`skycast.config.TargetPoint`
    """
    from skycast.config import TargetPoint, TargetPolygon

    polys, points = [], []
    for k, feat in enumerate(features):
        props = dict(feat.get("properties") or {})
        fid = str(props.get("id", props.get("name", f"target-{k + 1}")))
        where = f"{source}: feature {fid!r}"
        geom = feat.get("geometry") or {}
        gtype = geom.get("type")
        extra = {key: props[key] for key in ("capacity_w", "tilt_deg", "azimuth_deg")
                 if props.get(key) is not None}
        if gtype == "Point":
            c = np.asarray(geom["coordinates"], float)
            h = _ground_h(where, c[1], c[0], c[2] if c.size > 2 else None, elevation_at,
                          float(props.get("height_above_ground_m", 0.0)), default_up_m,
                          origin)
            e, n, u = _enu(origin, c[1], c[0], h if h is not None else origin[2])
            up = float(u) if h is not None else default_up_m
            points.append(TargetPoint(id=fid, position_enu_m=(float(e), float(n), up),
                                      **extra))
            continue
        if gtype == "Polygon":
            parts = [geom["coordinates"]]
        elif gtype == "MultiPolygon":
            parts = list(geom["coordinates"])
        else:
            raise BadInputError(where, f"geometry {gtype!r}: use Polygon, MultiPolygon or Point")
        for j, rings in enumerate(parts):
            ring = np.asarray(rings[0], float)
            if ring.ndim != 2 or ring.shape[0] < 4 or ring.shape[1] < 2:
                raise BadInputError(where, "a polygon ring needs at least 4 positions "
                                    "[lon, lat] (the first repeated last)")
            if np.allclose(ring[0], ring[-1]):
                ring = ring[:-1]
            h = _ground_h(where, ring[:, 1], ring[:, 0],
                          ring[:, 2] if ring.shape[1] > 2 else None, elevation_at, 0.0,
                          default_up_m, origin)
            e, n, u = _enu(origin, ring[:, 1], ring[:, 0],
                           h if h is not None else np.full(len(ring), origin[2]))
            alt = float(np.mean(u)) if h is not None else default_up_m
            pid = fid if len(parts) == 1 else f"{fid}-{j + 1}"
            polys.append(TargetPolygon(id=pid, vertices_enu_m=tuple(
                (float(a), float(b)) for a, b in zip(e, n, strict=True)), altitude_m=alt,
                **extra))
    return polys, points


def dem_altitudes(origin_enu_m: tuple[float, float], spacing_m: float, shape: tuple[int, int],
                  *, origin: GeoOrigin, elevation_at: ElevationFn,
                  source: str = "DEM") -> np.ndarray:
    """Up [m] of the ground under every cell centre of an ENU grid, from a DEM.

    Each cell centre ``(e, n)`` on the tangent plane is converted to latitude/longitude, the
    ground height there is read from ``elevation_at`` and converted back to ``up``. (The
    ground point lies on the ellipsoid normal of that latitude/longitude, which leans from the
    origin's up by ``d / R``: its east/north differ from the cell centre's by ``dh d / R``,
    6 cm for 100 m of relief 4 km away.)

    Returns
    -------
    ndarray (n_north, n_east) [m]

    Raises
    ------
    BadInputError
        Cells outside the DEM or on its no-data cells (counted, with the grid's extent).
    """
    nr, nc = int(shape[0]), int(shape[1])
    e = origin_enu_m[0] + (np.arange(nc) + 0.5) * spacing_m
    n = origin_enu_m[1] + (np.arange(nr) + 0.5) * spacing_m
    ee, nn = np.meshgrid(e, n)
    lat, lon, _ = enu_to_geodetic(ee, nn, np.zeros_like(ee), lat0_deg=origin[0],
                                  lon0_deg=origin[1], h0_m=origin[2])
    g = np.asarray(elevation_at(lat, lon), float)
    bad = ~np.isfinite(g)
    if bad.any():
        raise BadInputError(source, f"does not cover {int(bad.sum())} of the forecast grid's "
                            f"{bad.size} cells (grid latitude {lat.min():.5f}..{lat.max():.5f}, "
                            f"longitude {lon.min():.5f}..{lon.max():.5f} deg)")
    return np.asarray(_enu(origin, lat, lon, g)[2], float)


def domain_in_enu(cfg, *, origin: GeoOrigin, features: Sequence[Mapping] | None = None,
                  elevation_at: ElevationFn | None = None, source_geojson: str = "GeoJSON",
                  source_dem: str = "DEM"):
    """The ENU domain of a config with GeoJSON targets and/or a DEM (read by the caller).

    Returns
    -------
    (ForecastDomainConfig, ndarray or None) : the config with the GeoJSON targets appended to
        its own (and ``targets_geojson``/``dem`` cleared), and the per-cell ground heights of
        its grid [m] (None without a DEM)
    """
    upd: dict[str, Any] = {"targets_geojson": None, "dem": None}
    if features is not None:
        polys, pts = geo_targets(features, origin=origin, elevation_at=elevation_at,
                                 default_up_m=float(cfg.altitude_m), source=source_geojson)
        upd["targets"] = (*cfg.targets, *polys)
        upd["points"] = (*cfg.points, *pts)
        ids = [t.id for t in upd["targets"]] + [p.id for p in upd["points"]]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise BadInputError(source_geojson, f"duplicate target ids: {dup}")
    alt = None
    if elevation_at is not None:
        alt = dem_altitudes(tuple(cfg.origin_enu_m), float(cfg.spacing_m), tuple(cfg.shape),
                            origin=origin, elevation_at=elevation_at, source=source_dem)
    return cfg.model_copy(update=upd), alt
