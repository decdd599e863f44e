"""Real data: the WAHRSIS brackets' JPEG response through the same linearity code.

WAHRSIS 3 and 4 (Savoy et al., NTU Singapore; BSD-3-Clause, ../shared/data/wahrsis-stereo):
one simultaneous capture of two cameras, three 8-bit JPEG exposures each. The exposure-pair
fit of seed section 2.5.4 recovers the camera response ``g``; the ingest recovers it with
Debevec and Malik (1997). Both must agree with each other and with the recorded exposure
ratios. Nothing here was tuned on these images (the fit's settings come from the twin).
"""

import numpy as np
import pytest

from skycast.characterise.jpeg import compare_jpeg_response

pytestmark = pytest.mark.data


def wahrsis_response(data_dir, configs_dir, camera: str, reduce: int = 4) -> dict:
    """:func:`compare_jpeg_response` on a WAHRSIS camera's first bracket inside 95 % of its sky
    circle (also printed by docs/characterise_figures.py --wahrsis)."""
    from skycast.storage.configs import load_config
    from skycast.storage.images import discover, read_capture

    inst = load_config(configs_dir / "instruments" / f"{camera}.yaml", "instrument")
    cap = discover(data_dir / "wahrsis-stereo" / camera, inst).captures[0]
    frames = np.stack(read_capture(cap, inst, reduce=reduce))
    h, w = frames.shape[1:3]
    c0, r0 = (v / reduce for v in inst.circle_center_xy_px)
    yy, xx = np.mgrid[0:h, 0:w]
    mask = (yy - r0) ** 2 + (xx - c0) ** 2 < (0.95 * inst.circle_radius_px / reduce) ** 2
    return compare_jpeg_response(frames, cap.exposure_times_s, mask=mask)


@pytest.mark.parametrize("camera", ["wahrsis3", "wahrsis4"])
def test_wahrsis_response_agrees_with_debevec_malik(shared_data, configs_dir, camera):
    res = wahrsis_response(shared_data, configs_dir, camera)
    # the two log inverse responses agree to 8 % (RMS, ln units) over codes 12-240
    assert max(res["response_rms_ln"]) < 0.08
    # both imply the recorded exposure ratios (about 4 and 16) to 7 %
    rec = np.asarray(res["exposure_ratio_recorded"])[:, None]
    for key in ("exposure_ratio_linearity", "exposure_ratio_debevec_malik"):
        assert np.all(np.abs(np.asarray(res[key]) / rec - 1) < 0.07), (key, res[key])
    # the seed's fig. 2.8 ratio through the ingest's response stays near 1
    assert max(res["ratio_curve_max_deviation"]) < 0.15
