"""Fisheye sky-camera geometry: camera model, sun detection, calibration (seed chapter 3)."""

from skycast.camera.model import CameraModel

__all__ = ["CameraModel"]
