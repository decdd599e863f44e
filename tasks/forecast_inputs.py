"""What a forecast reads from an archive: domain, camera, cloud classes, height, motion, and the
measured clear-sky index of the targets. No science is decided here; every choice a user can
make is an argument, and every missing input is an error naming what to run or pass.

- **Domain**: a ``configs/domains/*.yaml`` file (or the id of a shipped one).
- **Camera** (``camera=``, :func:`skycast.storage.cameras.camera_for`): ``auto`` (the stored
  calibration valid at the issue time, seed chapter 3, else ``nominal``), ``calibration``,
  ``nominal`` (the instrument config's image circle and projection, image up = north, no
  tilt: the assumption is recorded) or ``truth`` (a twin's true camera: truth-assisted).
- **Cloud classes** (``classes=``): ``product`` (``cloud_class/<instrument>`` written by
  ``skycast detect``), ``detect`` (the detection stage's default method run on each image,
  :data:`skycast.detect.interface.DEFAULT_METHOD`) or ``truth`` (a twin's
  ``truth_cloud_class/<instrument>``).
- **Cloud height** (``height=``): ``auto`` takes the latest lowest-layer height of a
  ``height/<pair>`` product at or before the issue (within ``max_height_age_s``), else the
  median ceilometer cloud base of the sensors over the ``max_height_age_s`` before the issue,
  else ``height_m``; with none of these, the last height measured before the issue within
  ``stale_height_age_s`` (3 hours: a ceilometer that sees clear sky overhead for half an hour
  does not make the clouds around it heightless), else none (the issue has no cloud map, flag
  ``no_height``): :func:`skycast.height.ladder.height_at`; ``product``, ``ceilometer`` force
  one source; ``truth`` takes the twin's ``truth_ceilometer`` (truth-assisted); a number is
  used as given.
- **Motion**: the filtered ``u, v`` of ``motion/<instrument>`` at the latest time at or before
  the issue (within ``max_motion_age_s``), rescaled from the product's mapping height to the
  issue's cloud height (velocities on a cloud map scale with the assumed height,
  ``skycast.motion.layers.rescale``).
- **Measurements**: a target whose id is a station of the sensor network is measured there:
  ``ghi`` gives ``kt = GHI / GHI_clr`` (eq. 7.1b), ``power`` gives ``kt = P / P_clr`` with
  ``P_clr`` PVWatts at the clear-sky plane-of-array irradiance of the target (eq. 7.1a).
  Targets without a station take the pooled measurements.

Products written per image (the detection classes, a twin's truth) are read on their own time
axis: ``time`` (layout 1) or ``slot`` with a ``time(slot)`` coordinate (layout 2).
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from skycast.errors import BadInputError
from skycast.storage.archive import Archive

__all__ = ["open_product", "product_names", "class_product", "product_truth_assisted",
           "load_domain", "resolve_geo_domain", "camera_model", "frame_times", "class_raster",
           "ClassRasters", "HeightSource", "MotionSource", "measured_kt"]

CLASS_SOURCES = ("product", "detect", "truth")
CAMERA_SOURCES = ("auto", "calibration", "nominal", "truth")


def load_domain(domain: str):
    """A :class:`skycast.config.ForecastDomainConfig` from a path or a shipped domain id."""
    from skycast.config import ForecastDomainConfig
    from skycast.storage.configs import default_configs_dir, load_config

    p = Path(domain)
    if not p.suffix:
        shipped = default_configs_dir() / "domains" / f"{domain}.yaml"
        if shipped.is_file():
            p = shipped
    if not p.is_file():
        raise BadInputError(str(domain), "no such domain file (a configs/domains/*.yaml path or "
                            "the id of a shipped domain)")
    cfg = load_config(p, ForecastDomainConfig)
    upd = {}
    for key in ("targets_geojson", "dem"):  # files named relative to the domain file
        v = getattr(cfg, key)
        if v is not None and not Path(v).is_absolute():
            upd[key] = str((p.parent / v).resolve())
    return cfg.model_copy(update=upd) if upd else cfg


def resolve_geo_domain(dom, site_cfg):
    """The domain in the site's ENU frame and its per-cell ground heights (None: one height).

    ``targets_geojson`` is read (:func:`skycast.storage.geo.read_geojson_features`) and the
    ``dem`` opened (:func:`skycast.storage.geo.open_dem`), then converted once by
    :func:`skycast.forecast.geo_domain.domain_in_enu` with the site's latitude, longitude and
    ``altitude_m`` as the origin (the reference camera). A domain without either is returned
    as it is.
    """
    if dom.targets_geojson is None and dom.dem is None:
        return dom, None
    from skycast.forecast.geo_domain import domain_in_enu
    from skycast.storage.geo import open_dem, read_geojson_features

    if site_cfg is None:
        raise BadInputError(f"domain {dom.id}", "latitude/longitude targets or a DEM need the "
                            "site's position (a site configuration)")
    feats = read_geojson_features(dom.targets_geojson) if dom.targets_geojson else None
    dem = open_dem(dom.dem) if dom.dem else None
    origin = (float(site_cfg.latitude), float(site_cfg.longitude), float(site_cfg.altitude_m))
    return domain_in_enu(dom, origin=origin, features=feats,
                         elevation_at=dem.elevation_at if dem is not None else None,
                         source_geojson=str(dom.targets_geojson), source_dem=str(dom.dem))


def open_product(arc: Archive, site: str, name: str) -> xr.Dataset | None:
    """The product ``name`` (names may hold ``/``), or None when the archive has none."""
    try:
        return arc.product(site, name)
    except (KeyError, FileNotFoundError, OSError, ValueError):
        return None


def product_names(arc: Archive, site: str, prefix: str) -> list[str]:
    """Products named ``<prefix>/<x>`` (``height/<pair>``, ``motion/<instrument>``)."""
    names = arc.products(site)
    nested = sorted(n for n in names if n.startswith(prefix + "/"))
    if nested or prefix not in names:
        return nested
    try:  # archives listing top-level groups only: look one level down
        g = arc._group(f"{site}/products/{prefix}")
        return sorted(f"{prefix}/{k}" for k, _ in g.groups())
    except (KeyError, AttributeError):
        return []


def _per_image(arc: Archive, site: str, product: str) -> tuple[xr.Dataset, str]:
    """A per-image product and its image axis (``time`` or ``slot``)."""
    ds = open_product(arc, site, product)
    if ds is None:
        raise KeyError(product)
    dim = "slot" if "slot" in ds.dims else "time"
    return ds, dim


def _times_of(ds: xr.Dataset, dim: str) -> np.ndarray:
    t = ds["time"].values
    return np.asarray(t, dtype="datetime64[ns]").astype(np.int64)


def class_product(arc: Archive, site: str, instrument: str, classes: str = "product", *,
                  truth: bool = False) -> str:
    """The product the cloud classes ``classes`` are read from: ``truth_cloud_class/<id>``
    for ``truth``; else ``cloud_class/<id>``, or, for a forecast mapped with truth
    (``truth``), ``cloud_class/<id>_truth`` where detection wrote one (through a calibration
    seeded from the twin's truth, :func:`skycast.tasks.detect.class_product_name`)."""
    if classes == "truth":
        return f"truth_cloud_class/{instrument}"
    name = f"cloud_class/{instrument}"
    if truth and arc._has(f"{site}/products/{name}_truth"):
        return f"{name}_truth"
    return name


def product_truth_assisted(arc: Archive, site: str, name: str) -> list[str]:
    """The ``truth_assisted`` list a stored product states (``[]`` when none)."""
    ds = open_product(arc, site, name)
    raw = None if ds is None else ds.attrs.get("truth_assisted")
    if not raw:
        return []
    return sorted(json.loads(raw) if isinstance(raw, str) else raw)


def frame_times(arc: Archive, site: str, instrument: str, classes: str, *,
                truth: bool = False) -> np.ndarray:
    """UTC ns of the images a forecast can be issued at (sorted, finished only); ``truth``:
    :func:`class_product`."""
    if classes not in CLASS_SOURCES:
        raise BadInputError("classes", f"{classes!r}: use one of {', '.join(CLASS_SOURCES)}")
    src = f"{arc.url}:{site}/{instrument}"
    if classes == "detect":
        if instrument not in arc.instruments(site):
            raise BadInputError(src, "no image cube for this instrument")
        return np.sort(np.asarray(arc.images(site, instrument)["time"].values,
                                  dtype="datetime64[ns]").astype(np.int64))
    name = class_product(arc, site, instrument, classes, truth=truth)
    try:
        ds, dim = _per_image(arc, site, name)
    except KeyError:
        hint = ("run `skycast detect` first, or pass classes='detect'" if classes == "product"
                else "classes='truth' needs a twin archive")
        raise BadInputError(src, f"no product {name} ({hint})") from None
    t = _times_of(ds, dim)
    if "ledger" in ds and ds["ledger"].dims == (dim,):
        t = t[np.asarray(ds["ledger"].values) > 0]
    img = set(np.asarray(arc.images(site, instrument)["time"].values,
                         dtype="datetime64[ns]").astype(np.int64).tolist()) \
        if instrument in arc.instruments(site) else None
    if img is not None:  # rows of images not (yet) written read as fill values
        t = np.array([x for x in t if x in img], dtype=np.int64)
    return np.unique(t)


def class_raster(arc: Archive, site: str, instrument: str, time_ns: int, classes: str, *,
                 sky: np.ndarray | None = None, truth: bool = False) -> np.ndarray:
    """Cloud classes (h, w) uint8 of one image (module docstring; ``truth``:
    :func:`class_product`)."""
    if classes == "detect":  # the per-image step, default method, on the given sky
        from skycast.detect.frame import detect_frame

        t = np.datetime64(int(time_ns), "ns")
        rgb = arc.radiance(site, instrument, t)[..., :3]
        ok = np.ones(rgb.shape[:2], bool) if sky is None else np.asarray(sky, bool)
        return detect_frame(rgb, encoding=arc.image_encoding(site, instrument, time=t),
                            sky=ok).classes
    name = class_product(arc, site, instrument, classes, truth=truth)
    ds, dim = _per_image(arc, site, name)
    t = _times_of(ds, dim)
    hit = np.flatnonzero(t == int(time_ns))
    if hit.size == 0:
        raise BadInputError(f"{arc.url}:{site}/{name}", f"no classes at "
                            f"{pd.Timestamp(int(time_ns), tz='UTC').isoformat()}")
    return np.asarray(ds["cloud_class"].isel({dim: int(hit[-1])}).values, dtype=np.uint8)


class ClassRasters:
    """:func:`class_raster` of many images of one instrument: the class product opened once
    and each raster read from its own chunk (a forecast block reads one per issue). The last
    :attr:`KEEP` rasters read are kept: the motion steering maps the image a few minutes
    before each issue again whenever the cloud height changed, and reads nothing anew then."""

    KEEP = 16

    def __init__(self, arc: Archive, site: str, instrument: str, classes: str, *,
                 truth: bool = False) -> None:
        from collections import OrderedDict

        self.arc, self.site, self.instrument = arc, site, instrument
        self.classes, self.truth = classes, truth
        self._open: tuple | None = None
        self._kept: OrderedDict[int, np.ndarray] = OrderedDict()

    def at(self, time_ns: int, *, sky: np.ndarray | None = None) -> np.ndarray:
        """The classes (h, w) uint8 of the image at ``time_ns`` (as :func:`class_raster`)."""
        if self.classes == "detect":
            return class_raster(self.arc, self.site, self.instrument, time_ns, self.classes,
                                sky=sky, truth=self.truth)
        if self._open is None:
            name = class_product(self.arc, self.site, self.instrument, self.classes,
                                 truth=self.truth)
            ds, dim = _per_image(self.arc, self.site, name)
            # the same variable without a dask graph per read (lazy, one chunk per row)
            var = self.arc._open_xr(f"{self.site}/products/{name}", chunks=None)["cloud_class"]
            self._open = (name, dim, _times_of(ds, dim), var)
        if int(time_ns) in self._kept:
            self._kept.move_to_end(int(time_ns))
            return self._kept[int(time_ns)]
        name, dim, t, var = self._open
        hit = np.flatnonzero(t == int(time_ns))
        if hit.size == 0:
            raise BadInputError(f"{self.arc.url}:{self.site}/{name}", f"no classes at "
                                f"{pd.Timestamp(int(time_ns), tz='UTC').isoformat()}")
        out = np.asarray(var.isel({dim: int(hit[-1])}).values, dtype=np.uint8)
        out.flags.writeable = False  # kept and handed out again: nobody may change it
        self._kept[int(time_ns)] = out
        if len(self._kept) > self.KEEP:
            self._kept.popitem(last=False)
        return out


def camera_model(arc: Archive, site: str, instrument: str, camera: str, at_ns: int | None = None):
    """``(CameraModel, description)`` for ``camera``
    (:func:`skycast.storage.cameras.camera_for`: ``auto``, ``calibration``, ``nominal``,
    ``truth``)."""
    from skycast.storage.cameras import camera_for

    at = None if at_ns is None else pd.Timestamp(int(at_ns), tz="UTC")
    cam = camera_for(arc, site, instrument, camera, at=at)
    return cam.model, cam.note


HEIGHT_MODES = ("auto", "product", "ceilometer", "truth")


class HeightSource:
    """Cloud height per issue time, from past data only: reads the sources of the ladder and
    calls :func:`skycast.height.ladder.height_at` (module docstring). ``height="truth"``
    takes the twin's ``truth_ceilometer`` in the ceilometer's place (truth-assisted).
    ``truth`` (a forecast mapped with truth): a truth-assisted ``height/<pair>_truth`` is
    taken before the blind ones; ``truth_assisted`` lists what the product read came from."""

    def __init__(self, arc: Archive, site: str, height: str | float = "auto", *,
                 height_m: float | None = None, product: str | None = None,
                 max_age_s: float = 1800.0, stale_age_s: float = 10800.0,
                 truth: bool = False):
        from skycast.height.ladder import height_series

        self.src = f"{arc.url}:{site}"
        self.max_age_s = float(max_age_s)
        self.stale_age_s = float(stale_age_s)
        self.height_m = height_m
        self.mode = height
        self._prod = None
        self._ceil = None
        self.truth_assisted: list[str] = []
        if isinstance(height, int | float) and not isinstance(height, bool):
            if not (np.isfinite(height) and height > 0):
                raise BadInputError("cloud height", f"{height!r} m must be positive")
            self.fixed = float(height)
            return
        self.fixed = None
        if height not in HEIGHT_MODES:
            raise BadInputError("cloud height", f"{height!r}: use {', '.join(HEIGHT_MODES)} "
                                "or a height in metres")
        if height in ("auto", "product"):
            # truth-assisted heights (height/<pair>_truth) only ever feed a run mapped with
            # truth, and come first there
            every = product_names(arc, site, "height")
            names = [n for n in every if "truth" not in n]
            if truth:
                names = [n for n in every if n.endswith("_truth")] + names
            if product is not None:
                names = [p for p in names if p.removesuffix("_truth") in
                         (product, f"height/{product}")]
            if names:
                self.truth_assisted = product_truth_assisted(arc, site, names[0])
                ds = arc.product(site, names[0]).load()
                var = "layer_height_m" if "layer_height_m" in ds else "height_p50_m"
                v = ds[var]
                if "layer" in v.dims:
                    v = v.isel(layer=0)
                t = np.asarray(ds["time"].values, "datetime64[ns]").astype(np.int64)
                self._prod = height_series(t, v.values, names[0])
            elif height == "product":
                raise BadInputError(self.src, "no height/<pair> product (run `skycast height`, "
                                    "or use the ceilometer or a fixed height)")
        if height in ("auto", "ceilometer"):
            for net in arc.networks(site):
                ds = arc.sensors(site, net)
                if "cloud_base_height" not in ds:
                    continue
                da = ds["cloud_base_height"].load()
                t = np.asarray(da["time"].values, "datetime64[ns]").astype(np.int64)
                self._ceil = height_series(t, da.values, f"ceilometer sensors/{net}")
                break
            if self._ceil is None and height == "ceilometer":
                raise BadInputError(self.src, "no ceilometer cloud_base_height in the sensors")
        if height == "truth":
            ds = open_product(arc, site, "truth_ceilometer")
            if ds is None:
                raise BadInputError(self.src, "no truth_ceilometer product: height 'truth' "
                                    "needs a twin archive with its ground truth")
            da = ds["cloud_base_height"].load()
            t = np.asarray(da["time"].values, "datetime64[ns]").astype(np.int64)
            self._ceil = height_series(t, da.values, "TRUTH truth_ceilometer")
        if self._prod is None and self._ceil is None and height_m is None:
            raise BadInputError(self.src, "no cloud height: no height/<pair> product, no "
                                "ceilometer in the sensors; pass a cloud height in metres")

    def at(self, time_ns: int) -> tuple[float, str]:
        """``(height above the reference camera [m], source)``; NaN when none is known."""
        from skycast.height.ladder import height_at

        return height_at(time_ns, product=self._prod, ceilometer=self._ceil,
                         height_m=self.height_m, fixed_m=self.fixed, max_age_s=self.max_age_s,
                         stale_age_s=self.stale_age_s)


class MotionSource:
    """Filtered cloud motion of ``motion/<instrument>`` per issue time (module docstring)."""

    def __init__(self, arc: Archive, site: str, instrument: str, *,
                 max_age_s: float = 120.0, truth: bool = False):
        name = f"motion/{instrument}"
        ds = None
        if truth:  # a forecast mapped with truth takes the motion mapped with truth, if any
            ds = open_product(arc, site, f"{name}_truth")
            name = f"{name}_truth" if ds is not None else name
        ds = ds if ds is not None else open_product(arc, site, name)
        self.truth_assisted = product_truth_assisted(arc, site, name) if ds is not None else []
        if ds is None:
            raise BadInputError(f"{arc.url}:{site}", f"no product {name}: run `skycast motion "
                                f"--site {site} --instrument {instrument}` first")
        ds = ds.load()
        t = np.asarray(ds["time"].values, "datetime64[ns]").astype(np.int64)
        o = np.argsort(t)
        self.t = t[o]
        self.u = np.asarray(ds["u"].values, float)[o]
        self.v = np.asarray(ds["v"].values, float)[o]
        self.height_m = float(ds.attrs["cloud_base_height_m"])
        self.map_height_m = (np.asarray(ds["map_height_m"].values, float)[o]
                             if "map_height_m" in ds else np.full(t.size, self.height_m))
        self.method = str(ds.attrs.get("method", ""))
        self.name = name
        self.max_age_ns = int(max_age_s * 1e9)
        self.layer_uv = (np.stack([np.asarray(ds["layer_u"].values, float)[o],
                                   np.asarray(ds["layer_v"].values, float)[o]], axis=-1)
                         if "layer_u" in ds and "layer_v" in ds else None)

    def candidates_at(self, time_ns: int, height_m: float) -> list[np.ndarray]:
        """The pooled motion and each resolved layer's apparent motion at the latest pair at
        or before ``time_ns`` [m s-1], at the layer height ``height_m`` (the first is
        :meth:`at`; :func:`skycast.forecast.steering.choose_velocity` picks among them)."""
        out = [self.at(time_ns, height_m)]
        i = np.searchsorted(self.t, int(time_ns), side="right") - 1
        if self.layer_uv is None or i < 0 or int(time_ns) - self.t[i] > self.max_age_ns:
            return out
        s = float(height_m) / self.map_height_m[i]
        for uv in self.layer_uv[i]:
            if np.isfinite(uv).all():
                out.append(uv * s)
        return out

    def at(self, time_ns: int, height_m: float) -> np.ndarray:
        """(u, v) [m s-1] at the layer height ``height_m``; NaN when there is none."""
        i = np.searchsorted(self.t, int(time_ns), side="right") - 1
        if i < 0 or int(time_ns) - self.t[i] > self.max_age_ns:
            return np.array([np.nan, np.nan])
        s = float(height_m) / self.map_height_m[i]
        return np.array([self.u[i] * s, self.v[i] * s])


def measured_kt(arc: Archive, site: str, targets, clear_sky, start_ns: int, end_ns: int, *,
                network: str | None = None, transposition: str = "haydavies",
                sensors: dict[str, xr.Dataset] | None = None
                ) -> tuple[np.ndarray, np.ndarray, list[str], dict[str, str]]:
    """Measured clear-sky index of each target over ``[start, end]``.

    ``sensors``: the networks' records already read over a span holding ``[start, end]``
    (:func:`skycast.tasks.forecast.load_sensor_span`), sliced here instead of read again.

    Returns
    -------
    times : ndarray (n,) int64 ns
    kt : ndarray (n, T)
        NaN where a target has no station or the value is missing.
    basis : list of str, length T
        ``ghi`` or ``power`` (targets without a station: ``ghi``).
    sources : dict
        Target id -> ``network/station variable``.
    """
    from skycast.forecast.baselines import clear_sky_index, power_clear_sky_index
    from skycast.forecast.cube import irradiance_from_kt
    from skycast.forecast.interface import sun_at

    nets = arc.networks(site)
    if network is not None:
        if network not in nets:
            raise BadInputError(f"{arc.url}:{site}", f"no sensor network {network!r} (has "
                                f"{nets})")
        nets = [network]
    t0 = np.datetime64(int(start_ns), "ns")
    t1 = np.datetime64(int(end_ns), "ns")
    cols: dict[int, tuple[np.ndarray, np.ndarray, str, str]] = {}
    for net in nets:
        ds = sensors[net] if sensors is not None and net in sensors else arc.sensors(site, net)
        stations = [str(s) for s in ds["station"].values]
        # the window read once (one read per network, not one per target and variable)
        sub = ds.sel(time=slice(t0, t1)).load()
        for j, tid in enumerate(targets.ids):
            if j in cols or tid not in stations:
                continue
            for var, basis in (("ghi", "ghi"), ("power", "power")):
                if var not in sub:
                    continue
                da = sub[var].sel(station=tid).load()
                vals = np.asarray(da.values, float)
                if np.isfinite(vals).any():
                    tt = np.asarray(da["time"].values, "datetime64[ns]").astype(np.int64)
                    cols[j] = (tt, vals, basis, f"{net}/{tid} {var}")
                    break
    if not cols:
        raise BadInputError(f"{arc.url}:{site}", f"no measurements for any target of the "
                            f"domain (targets {list(targets.ids)[:5]}..., networks {nets}); the "
                            "clear-sky index modes and persistence need at least one")
    times = np.unique(np.concatenate([c[0] for c in cols.values()]))
    kt = np.full((times.size, targets.n_targets), np.nan)
    basis = ["ghi"] * targets.n_targets
    sources = {}
    cs = clear_sky.ghi(times.astype("datetime64[ns]"))
    need_power = any(c[2] == "power" for c in cols.values())
    if need_power:
        zen, az = sun_at(times[:, None], clear_sky)
        doy = pd.DatetimeIndex(times.astype("datetime64[ns]")).day_of_year.to_numpy()[:, None]
        ones = np.ones((times.size, 1, targets.n_targets))
        p_clr = irradiance_from_kt(ones, cs[:, None], zen, az, doy, targets,
                                   ["power"] * targets.n_targets,
                                   transposition=transposition)["power"][:, 0, :]
    for j, (tt, vals, b, label) in cols.items():
        pos = np.searchsorted(times, tt)
        if b == "ghi":
            kt[pos, j] = clear_sky_index(vals, cs[pos])
        else:
            kt[pos, j] = power_clear_sky_index(vals, p_clr[pos, j])
        basis[j] = b
        sources[targets.ids[j]] = label
    return times, kt, basis, sources


@lru_cache(maxsize=8)
def projector(model_json: str, height_m: float, camera_enu: tuple[float, float, float],
              map_px: int, max_zenith_deg: float):
    """A cached :class:`skycast.motion.cloudmap.CloudMapProjector` (pixel maps computed once)."""
    from skycast.camera.model import CameraModel
    from skycast.motion.cloudmap import CloudMapGrid, CloudMapProjector

    model = CameraModel.from_dict(json.loads(model_json))
    grid = CloudMapGrid.covering(height_m, max_zenith_deg=max_zenith_deg, n=map_px,
                                 center_enu_m=camera_enu[:2])
    proj = CloudMapProjector(model, height_m, grid, camera_enu_m=camera_enu,
                             max_zenith_deg=max_zenith_deg)
    _ = proj.pixel_coords
    return proj
