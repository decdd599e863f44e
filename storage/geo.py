"""Readers of geographic domain files: GeoJSON targets and GeoTIFF elevation models.

- :func:`read_geojson_features`: the ``Feature`` list of a GeoJSON file (a
  ``FeatureCollection``, a single ``Feature`` or a bare geometry), checked for the RFC 7946
  shape; the coordinates stay WGS 84 longitude/latitude (the conversion to the site's frame is
  :mod:`skycast.forecast.geo_domain`'s, pure).
- :class:`DemRaster` / :func:`open_dem`: a GeoTIFF DEM read through rasterio (the optional
  extra ``geo``: ``pip install 'skycast[geo]'``), sampled bilinearly at latitude/longitude;
  a DEM in a projected CRS is sampled through rasterio's own coordinate transform.

Errors are :class:`~skycast.errors.BadInputError` naming the file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skycast.errors import BadInputError

__all__ = ["read_geojson_features", "DemRaster", "open_dem", "write_dem_geotiff",
           "rasterio_available"]

_GEOMETRIES = ("Point", "Polygon", "MultiPolygon")


def read_geojson_features(path: str | Path) -> list[dict]:
    """The features of a GeoJSON file (each with ``geometry`` and ``properties``).

    Raises
    ------
    BadInputError
        No such file, not JSON, not GeoJSON, or a feature without a usable geometry.
    """
    p = Path(path)
    if not p.is_file():
        raise BadInputError(str(p), "no such GeoJSON file")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInputError(str(p), f"not JSON: {exc}") from None
    kind = doc.get("type") if isinstance(doc, dict) else None
    if kind == "FeatureCollection":
        feats = doc.get("features")
    elif kind == "Feature":
        feats = [doc]
    elif kind in _GEOMETRIES:
        feats = [{"type": "Feature", "geometry": doc, "properties": {}}]
    else:
        raise BadInputError(str(p), f"GeoJSON type {kind!r}: expected a FeatureCollection, a "
                            "Feature or a geometry")
    if not isinstance(feats, list) or not feats:
        raise BadInputError(str(p), "no features")
    out = []
    for i, f in enumerate(feats):
        g = f.get("geometry") if isinstance(f, dict) else None
        if not isinstance(g, dict) or g.get("type") not in _GEOMETRIES or \
                "coordinates" not in g:
            got = g.get("type") if isinstance(g, dict) else None
            raise BadInputError(str(p), f"feature {i + 1}: geometry {got!r}; use "
                                f"{', '.join(_GEOMETRIES)} with coordinates")
        crs = doc.get("crs") if isinstance(doc, dict) else None
        if crs and "4326" not in json.dumps(crs) and "CRS84" not in json.dumps(crs):
            raise BadInputError(str(p), f"crs {json.dumps(crs)}: GeoJSON coordinates must be "
                                "WGS 84 longitude/latitude (RFC 7946)")
        out.append({"type": "Feature", "geometry": g,
                    "properties": dict(f.get("properties") or {})})
    return out


def rasterio_available() -> bool:
    """Whether the optional GeoTIFF reader (the ``geo`` extra) is installed."""
    try:
        import rasterio  # noqa: F401
    except ImportError:
        return False
    return True


def _rasterio(path: str):
    try:
        import rasterio
    except ImportError:
        raise BadInputError(path, "reading a GeoTIFF DEM needs rasterio: pip install "
                            "'skycast[geo]' (or pip install rasterio)") from None
    return rasterio


@dataclass
class DemRaster:
    """A DEM in memory: heights, the affine transform and CRS of its grid.

    Attributes
    ----------
    heights_m : (rows, cols) float64, NaN on no-data cells [m]
    transform : rasterio ``Affine`` of cell corners (col, row) -> (x, y) in ``crs``
    crs : rasterio CRS
    source : the file
    """

    heights_m: np.ndarray
    transform: object
    crs: object
    source: str

    def elevation_at(self, lat_deg, lon_deg) -> np.ndarray:
        """Bilinear height [m] at latitude/longitude (NaN outside the DEM or next to no-data)."""
        lat = np.asarray(lat_deg, np.float64)
        lon = np.asarray(lon_deg, np.float64)
        shape = np.broadcast(lat, lon).shape
        lat, lon = np.broadcast_to(lat, shape).ravel(), np.broadcast_to(lon, shape).ravel()
        if self.crs is not None and not self.crs.is_geographic:
            from rasterio.warp import transform as warp

            xs, ys = warp("EPSG:4326", self.crs, lon.tolist(), lat.tolist())
            x, y = np.asarray(xs), np.asarray(ys)
        else:
            x, y = lon, lat
        inv = ~self.transform
        col = inv.a * x + inv.b * y + inv.c
        row = inv.d * x + inv.e * y + inv.f
        # cell centres at half-integer (col, row): bilinear between the four around
        c, r = np.asarray(col) - 0.5, np.asarray(row) - 0.5
        nr, nc = self.heights_m.shape
        c0, r0 = np.floor(c).astype(np.int64), np.floor(r).astype(np.int64)
        fc, fr = c - c0, r - r0
        ok = (c0 >= 0) & (r0 >= 0) & (c0 + 1 < nc) & (r0 + 1 < nr)
        # a point within half a cell of the edge: the edge cell's value
        edge = ~ok & (c >= -0.5) & (r >= -0.5) & (c <= nc - 0.5) & (r <= nr - 0.5)
        out = np.full(c.shape, np.nan)
        if ok.any():
            z = self.heights_m
            a, b = r0[ok], c0[ok]
            out[ok] = ((1 - fr[ok]) * ((1 - fc[ok]) * z[a, b] + fc[ok] * z[a, b + 1])
                       + fr[ok] * ((1 - fc[ok]) * z[a + 1, b] + fc[ok] * z[a + 1, b + 1]))
        if edge.any():
            rr = np.clip(np.rint(r[edge]), 0, nr - 1).astype(np.int64)
            cc = np.clip(np.rint(c[edge]), 0, nc - 1).astype(np.int64)
            out[edge] = self.heights_m[rr, cc]
        return out.reshape(shape)


def open_dem(path: str | Path) -> DemRaster:
    """Read band 1 of a GeoTIFF DEM [m] (no-data cells as NaN).

    Raises
    ------
    BadInputError
        No such file, rasterio missing (the ``geo`` extra), unreadable raster, no CRS.
    """
    p = Path(path)
    if not p.is_file():
        raise BadInputError(str(p), "no such DEM file")
    rasterio = _rasterio(str(p))
    try:
        with rasterio.open(p) as ds:
            z = ds.read(1, masked=True).astype(np.float64).filled(np.nan)
            transform, crs = ds.transform, ds.crs
    except rasterio.errors.RasterioError as exc:
        raise BadInputError(str(p), f"not a readable raster: {exc}") from None
    if crs is None:
        raise BadInputError(str(p), "the DEM has no coordinate reference system")
    return DemRaster(z, transform, crs, str(p))


def write_dem_geotiff(path: str | Path, heights_m: np.ndarray, *, west_deg: float,
                      north_deg: float, cell_deg: float, nodata: float = -9999.0) -> Path:
    """Write a geographic (EPSG:4326) single-band float32 GeoTIFF DEM (tests, examples)."""
    rasterio = _rasterio(str(path))
    from affine import Affine

    z = np.asarray(heights_m, np.float32)
    z = np.where(np.isfinite(z), z, nodata).astype(np.float32)
    with rasterio.open(Path(path), "w", driver="GTiff", height=z.shape[0], width=z.shape[1],
                       count=1, dtype="float32", crs="EPSG:4326", nodata=nodata,
                       transform=Affine(cell_deg, 0.0, west_deg, 0.0, -cell_deg, north_deg)) as ds:
        ds.write(z, 1)
    return Path(path)
