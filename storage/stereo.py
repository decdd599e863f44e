"""Read what a stereo pair file points to: configs, calibrations, images, cloud masks.

:func:`load_pair` reads and validates a pair file (``skycast.height.pair_config``);
:func:`load_camera_inputs` returns, for one camera and a requested UTC time, the camera model
(scaled to the image actually read), its position, the image (HDR radiance: 8-bit brackets are
merged with the recovered camera response, ``skycast.imaging.pipeline``), the cloud class
raster when the pair asks for one, the image's own time and its sources;
:func:`load_pair_inputs` does both cameras and checks that the two images are simultaneous.

Every problem is a :class:`skycast.errors.BadInputError` or :class:`skycast.errors.ConfigError`
naming the file, archive or field: a missing instrument or calibration file, a calibration of
another image size (mismatched), no image near the time, images of the two cameras at different
times.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from skycast.camera.model import CameraModel
from skycast.config import InstrumentConfig, SiteConfig
from skycast.errors import BadInputError, ConfigError
from skycast.height.pair import StereoCamera
from skycast.height.pair_config import (
    PairCamera,
    PairConfig,
    parse_pair,
    rbr_cloud_mask,
    savoy_to_enu,
)
from skycast.storage.configs import default_configs_dir, load_config, read_text
from skycast.times import to_naive_utc_timestamp, to_utc, to_utc_timestamp

__all__ = ["CameraInputs", "load_pair", "load_camera_inputs", "load_pair_inputs",
           "rescale_model", "capture_times", "instrument_config", "reading_session"]

_SESSION: contextvars.ContextVar[dict | None] = contextvars.ContextVar(
    "skycast_stereo_reading_session", default=None)


@contextlib.contextmanager
def reading_session():
    """Within the block, the archives the pair files point to are opened once (read-only) and
    their image times, mask products and calibration products listed once, however many pair
    times are loaded: a day of heights (the nightly height stage) reads one snapshot of the
    archive. Nothing written to the archive inside the block is seen by the reads of the
    block; outside it every call opens the archive afresh."""
    token = _SESSION.set({})
    try:
        yield
    finally:
        _SESSION.reset(token)


def _memo(key: tuple, make):
    """``make()``, once per key within a :func:`reading_session` (every time outside one)."""
    memo = _SESSION.get()
    if memo is None:
        return make()
    if key not in memo:
        memo[key] = make()
    return memo[key]


@dataclass
class CameraInputs:
    """Everything the height methods need from one camera at one time."""

    camera: StereoCamera
    image: np.ndarray
    time: pd.Timestamp
    cloud: np.ndarray | None = None
    sources: list[str] = field(default_factory=list)
    calibration_id: str = ""
    instrument: InstrumentConfig | None = None
    truth_assisted: tuple[str, ...] = ()
    """``("calibration",)`` when the camera's archived calibration was seeded from the twin's
    truth (its entry's ``truth_assisted``, :mod:`skycast.truth`); the mask is then the
    ``_truth`` form of the mask product where detection wrote one."""


def load_pair(path: str | Path, *, configs_dir: str | Path | None = None,
              archive: str | None = None) -> tuple[PairConfig, SiteConfig, Path]:
    """The pair config, its site config and the configs folder its paths are relative to.

    ``archive`` replaces the pair file's archive. A site given by id (not a ``.yaml`` path) is
    read from the archive.
    """
    pair = parse_pair(read_text(path), source=str(path))
    if archive is not None:
        pair = pair.model_copy(update={"archive": archive})
    cdir = Path(configs_dir) if configs_dir else default_configs_dir()
    if pair.site.endswith((".yaml", ".yml")):
        site = load_config(_config_path(cdir, pair.site), "site")
    else:
        arc = _archive(None, pair, f"site {pair.site!r}")
        try:
            site = _memo(("site", str(arc.url), pair.site),
                         lambda: arc.site_config(pair.site))
        except KeyError:
            site = None
        if site is None:
            raise BadInputError(arc.url, f"no site config of {pair.site!r} in the archive "
                                f"(pair file {path})")
    return pair, site, cdir


def _config_path(cdir: Path, rel: str) -> Path:
    p = Path(rel)
    return p if p.is_absolute() else cdir / p


def rescale_model(model: CameraModel, width: int, height: int, *, source: str) -> CameraModel:
    """The model of an image reduced by an integer factor (pixel centres kept at integers).

    Raises BadInputError (mismatched calibration) unless ``(width, height)`` is the model's
    image size divided by one integer.
    """
    W, H = model.image_size
    if (W, H) == (width, height):
        return model
    r = round(W / width) if width else 0
    if r < 1 or W // r != width or H // r != height:
        raise BadInputError(source, f"calibration is for {W}x{H} px images but the image is "
                            f"{width}x{height} px (mismatched calibration)")
    sx, sy = width / W, height / H
    return model.replace(image_size=(width, height), alpha_x_px=model.alpha_x_px * sx,
                         alpha_y_px=model.alpha_y_px * sy, skew=model.skew * sx,
                         x0_px=(model.x0_px + 0.5) * sx - 0.5,
                         y0_px=(model.y0_px + 0.5) * sy - 0.5, b=model.b, q=model.q)


def _archive(url: str | None, pair: PairConfig, what: str):
    from skycast.storage.archive import Archive

    url = url or pair.archive
    if not url:
        raise ConfigError(f"pair {pair.id}: {what} needs an archive (set 'archive')")
    try:
        return _memo(("archive", str(url)), lambda: Archive(url, mode="r"))
    except Exception as exc:  # noqa: BLE001 - any failure to open names the archive
        raise BadInputError(url, f"cannot open the archive: {exc}") from None


def _product(arc, site: str, name: str):
    """``arc.product(site, name)`` (KeyError when missing), once per reading session."""
    return _memo(("product", str(arc.url), site, name), lambda: arc.product(site, name))


def _calibration(cam: PairCamera, inst: InstrumentConfig, inst_path, pair: PairConfig,
                 site_id: str, cdir: Path, t: pd.Timestamp
                 ) -> tuple[CameraModel, str, str] | tuple[CameraModel, str, str, tuple]:
    """(model, calibration id, source named in errors), and for an archived calibration what
    of it came from the twin's truth."""
    spec = cam.calibration
    if spec.source == "circle":
        if inst.circle_center_xy_px is None or inst.circle_radius_px is None:
            raise BadInputError(str(inst_path), "a 'circle' calibration needs circle_center_xy_px "
                                "and circle_radius_px in the instrument config")
        col, row = inst.circle_center_xy_px
        model = CameraModel.simple(projection=inst.projection, image_size=inst.image_size,
                                   center_xy_px=(col, row), radius_px=inst.circle_radius_px,
                                   rotation_deg=spec.rotation_deg, tilt_deg=spec.tilt_deg,
                                   tilt_azimuth_deg=spec.tilt_azimuth_deg,
                                   mirrored=inst.mirrored)
        if spec.rotation_matrix is not None:
            R = np.asarray(spec.rotation_matrix, float)
            if spec.rotation_convention == "savoy-ned":
                R = savoy_to_enu(R)
            model = CameraModel.from_matrix(R, **{k: v for k, v in model.to_dict().items()
                                                  if k not in ("rotation_deg", "tilt_deg",
                                                               "tilt_azimuth_deg", "mirrored")})
        return model, f"{pair.id}/{cam.id}/circle", str(inst_path)
    if spec.source == "file":
        path = _config_path(cdir, spec.path)
        try:
            d = json.loads(Path(path).read_text())
        except FileNotFoundError:
            raise BadInputError(str(path), f"calibration file of camera {cam.id} not "
                                "found") from None
        except (OSError, json.JSONDecodeError) as exc:
            raise BadInputError(str(path), f"unreadable calibration file: {exc}") from None
        try:
            model = CameraModel.from_dict(d.get("model", d))
        except (ConfigError, TypeError) as exc:
            raise BadInputError(str(path), f"not a camera model: {exc}") from None
        return model, str(path), str(path)
    arc = _archive(spec.archive, pair, f"calibration of {cam.id}")
    site = spec.site or site_id
    if spec.source == "archive":
        from skycast.storage.calibrations import load_calibration

        model, entry = load_calibration(arc, site, spec.instrument or cam.id, at=t)
        return (model, str(entry["id"]),
                f"{arc.url}:{site}/calibrations/{spec.instrument or cam.id}",
                tuple(sorted(entry.get("truth_assisted") or ())))
    name = spec.name.format(camera=cam.id)
    src = f"{arc.url}:{site}/products/{name}"
    try:
        attrs = _product(arc, site, name).attrs
    except KeyError:
        raise BadInputError(src, f"no calibration product for camera {cam.id}") from None
    if "camera_model" not in attrs:
        raise BadInputError(src, "product has no 'camera_model' attribute")
    return CameraModel.from_dict(json.loads(attrs["camera_model"])), src, src


def _files_root(cam: PairCamera, data_dir: Path | None) -> Path:
    rel = Path(cam.images.files)
    if rel.is_absolute():
        return rel
    if data_dir is None:
        raise BadInputError(str(rel), f"images of camera {cam.id} are relative to a data root: "
                            "pass --data DIR")
    return data_dir / rel


def instrument_config(pair: PairConfig, cam: PairCamera, site: SiteConfig, cdir: Path
                      ) -> tuple[InstrumentConfig, Path | str]:
    """The camera's instrument config (a file, or the one stored with its image cube)."""
    if cam.instrument is None:
        arc = _archive(cam.images.archive, pair, f"the instrument config of {cam.id}")
        iid = cam.images.instrument or cam.id
        inst = _memo(("instrument", str(arc.url), cam.images.site or site.id, iid),
                     lambda: arc.instrument_config(cam.images.site or site.id, iid))
        src = f"{arc.url}:{cam.images.site or site.id}/images/{iid}"
        if inst is None:
            raise BadInputError(src, f"no instrument config of camera {cam.id} in the archive")
        return inst, src
    inst_path = _config_path(cdir, cam.instrument)
    try:
        return load_config(inst_path, "instrument"), inst_path
    except ConfigError as exc:
        if "not found" in str(exc):
            raise BadInputError(str(inst_path), f"instrument config of camera {cam.id} not "
                                "found") from None
        raise


def capture_times(pair: PairConfig, cam: PairCamera, site: SiteConfig, inst: InstrumentConfig,
                  data_dir: Path | None) -> tuple[pd.DatetimeIndex, list]:
    """UTC times of the camera's images and their handles (captures or archive times)."""
    if cam.images.files:
        from skycast.storage.images import discover

        root = _files_root(cam, data_dir)
        disc = discover(root, inst, site)
        caps = disc.captures
        return pd.DatetimeIndex([c.time for c in caps]), caps
    arc = _archive(cam.images.archive, pair, f"images of {cam.id}")
    sid, iid = cam.images.site or site.id, cam.images.instrument or cam.id

    def times() -> pd.DatetimeIndex:
        return to_utc(arc.images(sid, iid)["time"].values, source=f"images of {cam.id}",
                      timezone="UTC")

    t = _memo(("image times", str(arc.url), sid, iid), times)
    return t, [arc] * len(t)


def _nearest(times: pd.DatetimeIndex, t: pd.Timestamp) -> int:
    if len(times) == 0:
        return -1
    return int(np.argmin(np.abs((times - t).total_seconds())))


def _read_image(pair: PairConfig, cam: PairCamera, inst: InstrumentConfig, site: SiteConfig,
                handle, t_img: pd.Timestamp) -> tuple[np.ndarray, list[str]]:
    if cam.images.files:
        from skycast.imaging.pipeline import process_jpeg_bracket
        from skycast.storage.images import read_capture

        frames = read_capture(handle, inst, reduce=cam.images.reduce)
        srcs = [str(f) for f in handle.files]
        if len(frames) > 1 and frames[0].dtype == np.uint8:
            img = process_jpeg_bracket(frames, handle.exposure_times_s)
        elif frames[0].ndim == 3:
            img = frames[0].astype(np.float32)
        else:
            raise BadInputError(srcs[0], "raw Bayer files are read through the archive "
                                "(skycast ingest images), not directly by the stereo stage")
        return np.asarray(img, np.float32), srcs
    sid, iid = cam.images.site or site.id, cam.images.instrument or cam.id
    img = handle.radiance(sid, iid, to_naive_utc_timestamp(t_img, source="image time"))
    return img, [f"{handle.url}:{sid}/images/{iid}@{t_img.isoformat()}"]


def _cloud(pair: PairConfig, cam: PairCamera, site: SiteConfig, image: np.ndarray,
           t_img: pd.Timestamp, *, truth: bool = False) -> np.ndarray | None:
    """The camera's cloud mask; ``truth`` (mapped through a calibration seeded from truth):
    the ``_truth`` form of the mask product where there is one."""
    spec = pair.cloud_mask
    if spec.source == "none":
        return None
    if spec.source == "rbr":
        return rbr_cloud_mask(image, threshold=spec.threshold)
    arc = _archive(None, pair, "a cloud-mask product")
    name = spec.name.format(camera=cam.id)
    if truth and arc._has(f"{site.id}/products/{name}_truth"):
        name = f"{name}_truth"
    src = f"{arc.url}:{site.id}/products/{name}"
    try:
        ds = _product(arc, site.id, name)
    except KeyError:
        raise BadInputError(src, f"no cloud-mask product for camera {cam.id}") from None
    var = "cloud_class" if "cloud_class" in ds else next(iter(ds.data_vars))
    tt = _memo(("product times", str(arc.url), site.id, name),
               lambda: to_utc(ds["time"].values, source=src, timezone="UTC"))
    hit = np.flatnonzero(tt == t_img)
    if hit.size == 0:
        raise BadInputError(src, f"no cloud mask at {t_img.isoformat()}")
    da = ds[var]  # a product aligned with an image cube runs along its slots, else along time
    cls = np.asarray(da.isel({da.dims[0]: int(hit[-1])}).values)
    if cls.shape != image.shape[:2]:
        import cv2

        cls = cv2.resize(cls.astype(np.uint8), (image.shape[1], image.shape[0]),
                         interpolation=cv2.INTER_NEAREST)
    return cls.astype(np.uint8)


def load_camera_inputs(pair: PairConfig, site: SiteConfig, cdir: Path, index: int, time, *,
                       data_dir: str | Path | None = None) -> CameraInputs:
    """The inputs of camera ``index`` (0 or 1) nearest to ``time`` (within the tolerance)."""
    cam = pair.cameras[index]
    t = to_utc_timestamp(time, source="requested time")
    inst, inst_path = instrument_config(pair, cam, site, cdir)
    data = Path(data_dir) if data_dir else None
    times, handles = capture_times(pair, cam, site, inst, data)
    i = _nearest(times, t)
    where = str(_files_root(cam, data)) if cam.images.files else \
        f"{cam.images.archive or pair.archive}:{site.id}/images/{cam.images.instrument or cam.id}"
    if i < 0:
        raise BadInputError(where, f"no images of camera {cam.id}")
    dt = abs((times[i] - t).total_seconds())
    if dt > pair.time_tolerance_s:
        if cam.images.files:
            where = str(handles[i].files[0])
        raise BadInputError(where, f"no image of camera {cam.id} within "
                            f"{pair.time_tolerance_s:g} s of {t.isoformat()} (nearest "
                            f"{times[i].isoformat()}, {dt:.0f} s away)")
    image, srcs = _read_image(pair, cam, inst, site, handles[i], times[i])
    model, cal_id, cal_src, *seeded = _calibration(cam, inst, inst_path, pair, site.id, cdir,
                                                   times[i])
    assisted = tuple(seeded[0]) if seeded else ()
    model = rescale_model(model, image.shape[1], image.shape[0], source=cal_src)
    pos = cam.position_enu_m if cam.position_enu_m is not None else inst.position_enu_m
    cloud = _cloud(pair, cam, site, image, times[i], truth=bool(assisted))
    return CameraInputs(StereoCamera(model, tuple(float(v) for v in pos), cam.id), image,
                        times[i], cloud, srcs, cal_id, inst, assisted)


def load_pair_inputs(path: str | Path, time, *, data_dir: str | Path | None = None,
                     configs_dir: str | Path | None = None, archive: str | None = None
                     ) -> tuple[PairConfig, SiteConfig, CameraInputs, CameraInputs]:
    """Both cameras' inputs at ``time``; the two images must be within the pair's tolerance.

    Raises
    ------
    BadInputError
        Naming camera 2's image when the two images were taken at different times.
    """
    pair, site, cdir = load_pair(path, configs_dir=configs_dir, archive=archive)
    a = load_camera_inputs(pair, site, cdir, 0, time, data_dir=data_dir)
    b = load_camera_inputs(pair, site, cdir, 1, a.time, data_dir=data_dir)
    dt = abs((b.time - a.time).total_seconds())
    if dt > pair.time_tolerance_s:
        raise BadInputError(b.sources[0] if b.sources else pair.cameras[1].id,
                            f"taken at {b.time.isoformat()}, {dt:.0f} s from camera "
                            f"{pair.cameras[0].id}'s image at {a.time.isoformat()} "
                            f"(tolerance {pair.time_tolerance_s:g} s)")
    return pair, site, a, b
