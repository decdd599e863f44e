"""The stereo pair file: two cameras, their poses, calibrations and images (pydantic).

A pair file (YAML, ``configs/pairs/*.yaml``) names the site, the two cameras (the first is the
reference camera, origin of the east-north-up frame), for each camera its instrument config, its
position, where its calibration comes from and where its images are, and the search settings.
With images in an archive, the site may be given by its id and the instrument configs left out:
both are read from the archive (stored there at ingestion).
Paths of configs are relative to the configs folder (the packaged ``skycast.configs`` unless a
folder is given); image paths are relative to the data root (``--data DIR``). This module does
no I/O (:func:`parse_pair` takes YAML text or a mapping); ``skycast.storage.stereo`` reads what
the file points to.

Calibration sources (``calibration.source``):

- ``circle``: the instrument config's projection, image circle centre and radius (an ideal lens,
  eq. 3.20) and a rotation: ``rotation_matrix`` (3 x 3) with ``rotation_convention`` ``enu``
  (rows are the camera axes in ENU, :mod:`skycast.geometry.rotations`) or ``savoy-ned`` (the
  published WAHRSIS matrices, camera -> north-east-down world; see :func:`savoy_to_enu`), or
  the pose angles ``rotation_deg``, ``tilt_deg``, ``tilt_azimuth_deg``;
- ``archive``: the calibration stored in the archive valid at the image time
  (``skycast calibrate``);
- ``product``: a product holding a camera model as JSON (the twin's ``truth_camera/<id>``);
- ``file``: a JSON file of :meth:`skycast.camera.model.CameraModel.to_dict`.

Image sources (``images``): ``files`` (a folder or file under the data root; brackets are grouped
by the instrument config and merged to HDR) or ``archive`` (an image cube of an archive).

Cloud masks (``cloud_mask.source``): ``product`` (a class raster product per camera, e.g. the
twin's ``truth_cloud_class/{camera}``), ``rbr`` (cloud where the red-blue ratio exceeds
``threshold``: a simple stand-in until a cloud detection stage provides masks; seed section
4.2.1) or ``none`` (every sky pixel is matched).

References
----------
Savoy, F. M., Dev, S., Lee, Y. H., Winkler, S. (2017). Stereographic cloud base reconstruction
using high-resolution whole sky imagers. Proc. IEEE ICIP, 141-145. doi:10.1109/ICIP.2017.8296259
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from skycast.config import parse_config

__all__ = [
    "CalibrationSpec",
    "ImageSpec",
    "PairCamera",
    "CloudMaskSpec",
    "PairConfig",
    "parse_pair",
    "savoy_to_enu",
    "rbr_cloud_mask",
    "pair_truth_assisted",
]

_ID = r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$"
Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float],
                tuple[float, float, float]]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, str_strip_whitespace=True)


class CalibrationSpec(_Model):
    """Where a camera's calibrated model comes from (module docstring)."""

    source: Literal["circle", "archive", "product", "file"]
    rotation_matrix: Matrix3 | None = None
    rotation_convention: Literal["enu", "savoy-ned"] = "enu"
    rotation_deg: float = 0.0
    tilt_deg: float = Field(0.0, ge=0, lt=90)
    tilt_azimuth_deg: float = 0.0
    archive: str | None = Field(None, description="Archive URL (default: the pair's archive)")
    site: str | None = Field(None, description="Site id in the archive (default: the pair's)")
    instrument: str | None = Field(None, description="Instrument id (default: the camera id)")
    name: str | None = Field(None, description="Product name; '{camera}' is the camera id")
    path: str | None = Field(None, description="JSON file, relative to the configs folder")

    @model_validator(mode="after")
    def _fields(self) -> CalibrationSpec:
        if self.source == "file" and not self.path:
            raise ValueError("calibration source 'file' needs 'path'")
        if self.source == "product" and not self.name:
            raise ValueError("calibration source 'product' needs 'name'")
        return self


class ImageSpec(_Model):
    """Where a camera's images are."""

    files: str | None = Field(None, description="Folder or file under the data root")
    archive: str | None = Field(None, description="Archive URL (default: the pair's archive)")
    site: str | None = None
    instrument: str | None = None
    reduce: int = Field(1, ge=1, le=16, description="Integer down-scaling of image files")

    @model_validator(mode="after")
    def _one(self) -> ImageSpec:
        if self.files and self.archive:
            raise ValueError("images: give either 'files' or 'archive', not both")
        return self


class PairCamera(_Model):
    """One camera of the pair."""

    id: str = Field(pattern=_ID)
    instrument: str | None = Field(
        None, description="Instrument config, relative to the configs folder; None: the config "
        "stored with the camera's image cube in the archive")
    position_enu_m: tuple[float, float, float] | None = Field(
        None, description="Position [m ENU]; default: the instrument config's position_enu_m")
    calibration: CalibrationSpec
    images: ImageSpec = ImageSpec(archive=None)


class CloudMaskSpec(_Model):
    """Which pixels are matched (module docstring)."""

    source: Literal["product", "rbr", "none"] = "none"
    name: str | None = Field(None, description="Product name; '{camera}' is the camera id")
    threshold: float = Field(0.8, gt=0, description="RBR above which a pixel is cloud (rbr)")

    @model_validator(mode="after")
    def _name(self) -> CloudMaskSpec:
        if self.source == "product" and not self.name:
            raise ValueError("cloud_mask source 'product' needs 'name'")
        return self


class PairConfig(_Model):
    """A stereo pair file (module docstring)."""

    id: str = Field(pattern=_ID)
    description: str | None = None
    site: str = Field(description="Site config (a .yaml path relative to the configs folder) "
                      "or a site id whose config is stored in the pair's archive")
    archive: str | None = Field(None, description="Default archive of images, calibrations, "
                                "masks and the height product")
    cameras: tuple[PairCamera, PairCamera]
    height_range_m: tuple[float, float] = (250.0, 10000.0)
    max_zenith_deg: float = Field(70.0, gt=10, lt=89)
    time_tolerance_s: float = Field(2.0, ge=0, description="Largest time difference of the two "
                                    "images of a pair [s]")
    method: str = "dp"
    options: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="Options per method name, e.g. {dp: {window: 41}}")
    cloud_mask: CloudMaskSpec = CloudMaskSpec()

    @model_validator(mode="after")
    def _check(self) -> PairConfig:
        lo, hi = self.height_range_m
        if not 0 < lo < hi:
            raise ValueError(f"height_range_m {self.height_range_m}: expected 0 < low < high")
        if self.cameras[0].id == self.cameras[1].id:
            raise ValueError(f"the two cameras have the same id {self.cameras[0].id!r}")
        return self


def parse_pair(data: str | Mapping[str, Any], *, source: str = "<pair>") -> PairConfig:
    """Validate a pair file given as YAML text or a mapping (ConfigError names ``source``)."""
    return parse_config(data, PairConfig, source=source)


_NED_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def savoy_to_enu(rotation) -> np.ndarray:
    """World (ENU) -> camera rotation from a published WAHRSIS matrix (Savoy et al. 2017).

    Their imager model maps a camera-frame vector ``M`` to the pixel ``row = c_row + r M0 / rho``,
    ``col = c_col + r M1 / rho`` with the zenith angle measured from ``-M2``, and a point of
    their north-east-down world frame ``W`` to ``M = rot^T W``. Our camera frame is ``x`` along
    columns, ``y`` along rows and ``z`` toward the sky (:mod:`skycast.camera.model`), so
    ``(x, y, z) = S M`` and ``W = S v_ENU`` with ``S`` the swap of the first two axes and the
    sign flip of the third; hence ``R = S rot^T S`` (a proper rotation: not mirrored).
    """
    rot = np.asarray(rotation, dtype=float)
    return _NED_SWAP @ rot.T @ _NED_SWAP


def rbr_cloud_mask(rgb: np.ndarray, *, threshold: float = 0.8) -> np.ndarray:
    """Class raster (H, W) uint8 from the red-blue ratio: 2 (cloud) where R / B > threshold,
    0 clear, 255 where the ratio is undefined (seed section 4.2.1; a simple stand-in)."""
    img = np.asarray(rgb, dtype=np.float32)
    r, b = img[..., 0], img[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        rbr = np.where(b > 0, r / b, np.nan)
    out = np.where(rbr > threshold, 2, 0).astype(np.uint8)
    out[~np.isfinite(rbr)] = 255
    return out


def pair_truth_assisted(pair: PairConfig) -> list[str]:
    """What of a pair's inputs is the twin's ground truth (:mod:`skycast.truth`): ``camera``
    when a camera's calibration is a ``truth*`` product, ``classes`` when the cloud mask is;
    ``[]`` for a blind pair. Heights made with it are truth-assisted."""
    from skycast.truth import is_truth_product

    out = set()
    for cam in pair.cameras:
        c = cam.calibration
        if c.source == "product" and c.name and is_truth_product(c.name.format(camera=cam.id)):
            out.add("camera")
    m = pair.cloud_mask
    if m.source == "product" and m.name and is_truth_product(m.name.format(camera="x")):
        out.add("classes")
    return sorted(out)
