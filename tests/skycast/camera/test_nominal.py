"""The nominal camera of an instrument config (skycast.camera.nominal): what an uncalibrated
camera maps with, and the refusal where there is no image circle."""

import numpy as np
import pytest

from skycast.camera.nominal import nominal_camera
from skycast.config import InstrumentConfig
from skycast.errors import BadInputError


def _inst(**kw):
    return InstrumentConfig(id="cam", site="s", kind="generic", image_size=(320, 240),
                            projection="equidistant", **kw)


def test_the_image_circle_and_projection_of_the_config_north_up():
    m = nominal_camera(_inst(circle_center_xy_px=(161.0, 119.0), circle_radius_px=110.0))
    x, y = m.project(np.array([0.0, 90.0, 45.0]), np.array([0.0, 0.0, 90.0]))
    assert (x[0], y[0]) == pytest.approx((161.0, 119.0), abs=1e-9)   # zenith at the centre
    assert np.hypot(x[1] - 161.0, y[1] - 119.0) == pytest.approx(110.0, abs=1e-6)  # horizon
    # equidistant: 45 deg zenith at half the radius (eq. 3.8b)
    assert np.hypot(x[2] - 161.0, y[2] - 119.0) == pytest.approx(55.0, abs=1e-6)
    assert m.tilt_deg == m.rotation_deg == 0.0 and m.image_size == (320, 240)


def test_no_image_circle_is_refused_naming_skycast_calibrate():
    with pytest.raises(BadInputError, match="skycast calibrate"):
        nominal_camera(_inst())
    with pytest.raises(BadInputError, match="skycast calibrate"):
        nominal_camera(None, source="archive:site/cam")
