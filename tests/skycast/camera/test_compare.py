import numpy as np

from skycast.camera.compare import model_difference_px
from skycast.camera.model import CameraModel


def _cam(**kw):
    base = dict(projection="equisolid", image_size=(400, 400), center_xy_px=(200.0, 200.0),
                radius_px=190.0)
    base.update(kw)
    return CameraModel.simple(**base)


def test_identical_models_have_zero_difference():
    m = _cam(rotation_deg=10.0, tilt_deg=1.0, tilt_azimuth_deg=45.0)
    d = model_difference_px(m, m)
    assert d["n"] > 1000 and d["max_px"] < 1e-9


def test_principal_point_shift_is_recovered_in_pixels():
    # a pure 1.5 px shift of the principal point moves every direction by exactly 1.5 px
    d = model_difference_px(_cam(center_xy_px=(201.5, 200.0)), _cam())
    assert abs(d["rmse_px"] - 1.5) < 1e-6 and abs(d["max_px"] - 1.5) < 1e-6


def test_rotation_error_grows_with_zenith():
    # a 1 deg rotation about the vertical moves the zenith-angle-z ring by r(z) * 1 deg
    a, b = _cam(rotation_deg=1.0), _cam()
    near = model_difference_px(a, b, np.full(36, 10.0), np.arange(0, 360, 10.0))
    far = model_difference_px(a, b, np.full(36, 80.0), np.arange(0, 360, 10.0))
    r80 = 190.0 * np.sin(np.radians(40.0)) / np.sin(np.radians(45.0))
    assert far["mae_px"] > 3 * near["mae_px"]
    assert abs(far["mae_px"] - r80 * np.radians(1.0)) < 0.05
