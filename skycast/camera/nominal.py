"""The nominal camera of an instrument config: what a camera is known to be before it is
calibrated (seed section 3.5.1, the initial model of a fit).

An instrument config states the image size, the lens projection, the image circle (centre and
the radius of the 90 deg ring) and whether the image is mirrored. The nominal camera is the
ideal lens of those (:meth:`skycast.camera.model.CameraModel.simple`) with its optical axis
vertical and image up = north (rotation, tilt and distortion zero). Products mapped with it
state ``camera_source: nominal``; its errors are those of a camera that was never calibrated
(a few degrees of rotation move a cloud at 60 deg zenith by tens of metres on its plane).

References
----------
Urquhart, B. (2014). Development of a sky imaging system for short-term solar power forecasting.
PhD dissertation, UC San Diego, section 3.5.1.
"""

from __future__ import annotations

from skycast.camera.model import CameraModel
from skycast.errors import BadInputError

__all__ = ["NOMINAL_NOTE", "nominal_camera"]

NOMINAL_NOTE = ("nominal: the instrument config's image circle and projection, optical axis "
                "vertical, image up = north (assumed, not calibrated)")
"""What a product mapped with the nominal camera says about its geometry."""


def nominal_camera(instrument, *, source: str = "instrument config") -> CameraModel:
    """The nominal :class:`~skycast.camera.model.CameraModel` of an instrument config.

    Parameters
    ----------
    instrument : skycast.config.InstrumentConfig
        Needs ``image_size``, ``projection``, ``circle_center_xy_px`` (x, y) [px] and
        ``circle_radius_px`` (radius of the 90 deg ring) [px]; ``mirrored`` is honoured.
    source : str
        Names the config in the error message.

    Returns
    -------
    CameraModel
        Ideal lens, square pixels, no distortion, rotation = tilt = 0.

    Raises
    ------
    BadInputError
        The config lacks the image circle (nominal geometry is not meaningful then): the
        message names ``skycast calibrate``.
    """
    if instrument is None or instrument.circle_center_xy_px is None \
            or instrument.circle_radius_px is None:
        raise BadInputError(source, "no calibration stored and no image circle "
                            "(circle_center_xy_px, circle_radius_px) in the instrument config, "
                            "so there is no nominal geometry: run `skycast calibrate` first")
    x0, y0 = instrument.circle_center_xy_px
    return CameraModel.simple(projection=instrument.projection,
                              image_size=tuple(instrument.image_size),
                              center_xy_px=(float(x0), float(y0)),
                              radius_px=float(instrument.circle_radius_px),
                              mirrored=bool(instrument.mirrored))
