"""Sun detection and calibration on synthetic-twin USI images with known truth (skycast.twin):
HDR composites of rendered 12-bit Bayer brackets (smear, noise, PSF, stray light)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from skycast.camera.calibrate import calibrate
from skycast.camera.solar import sun_position
from skycast.camera.sun import detect_sun
from skycast.camera.track import error_metrics
from skycast.imaging.pipeline import process_raw_bracket
from skycast.twin.generate import render_frame
from skycast.twin.irradiance import sun_ray_optical_depth
from skycast.twin.render import fixed_pattern, prepare_camera
from skycast.twin.scene import parse_scene
from skycast.twin.world import TwinWorld

SITE = {"id": "twin-cal", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}
CAMERA = {"id": "usi1", "image_size": [200, 200], "radial_k": [0.0, -0.004], "tilt_deg": 0.8,
          "tilt_azimuth_deg": 120.0, "rotation_deg": 3.0}
CUMULUS = {"id": "cu", "base_height_m": 1500.0, "cover_fraction": 0.4, "optical_depth": 14.0,
           "texture_scale_m": 1500.0, "velocity_ms": [6.0, 2.0], "grid_size": 512,
           "grid_spacing_m": 25.0, "seed": 3}


def _day(layers, freq):
    sc = parse_scene({"id": "cal", "site": SITE, "cameras": [CAMERA], "layers": layers,
                      "seed": 7})
    cam = sc.cameras[0]
    view = prepare_camera(cam)
    world = TwinWorld(sc)
    dark, prnu = fixed_pattern(cam, seed=sc.seed)
    rows = []
    for t in pd.date_range("2024-05-01 13:30", "2024-05-02 02:30", freq=freq, tz="UTC"):
        st = world.state(t)
        if st.sun_zenith_deg > 88:
            continue
        f = render_frame(view, st, sc, fixed=(dark, prnu))
        hdr = process_raw_bracket(np.stack(f.raw), cam.exposure_times_s, bayer_pattern="RGGB",
                                  full_scale=4095, dark=dark, flat=prnu)
        d = detect_sun(hdr, kind="hdr")
        tau = sun_ray_optical_depth(np.array([cam.position_enu_m]), st.layers,
                                    st.sun_zenith_deg, st.sun_azimuth_deg)[0]
        rows.append({"t": t, "tx": f.sun_xy[0], "ty": f.sun_xy[1], "x": d.x_px, "y": d.y_px,
                     "ok": d.ok, "tau": float(tau)})
    df = pd.DataFrame(rows)
    df["err"] = np.hypot(df.x - df.tx, df.y - df.ty)
    return sc, view.model, df


def _calibrate(sc, truth, df):
    ok = df.ok.to_numpy()
    zen, az = sun_position(pd.DatetimeIndex(df.t[ok]), SITE["latitude"], SITE["longitude"],
                           SITE["altitude_m"])
    res = calibrate(df.x[ok].to_numpy(), df.y[ok].to_numpy(), zen, az, image_size=(200, 200))
    tx, ty = truth.project(zen, az)
    return res, error_metrics(res.predicted_x_px - tx, res.predicted_y_px - ty)["rmse_px"]


def test_twin_clear_day_hourly():
    sc, truth, df = _day([], "60min")
    assert len(df) >= 12
    assert df.ok.mean() >= 0.9  # clear sky: the sun is accepted
    assert df.err[df.ok].mean() < 0.3 and df.err[df.ok].max() < 0.6  # [px]
    res, true_rmse = _calibrate(sc, truth, df)
    assert true_rmse < 0.3  # the twin camera's own model, 200 px image


@pytest.mark.slow
def test_twin_cumulus_day():
    """Broken cumulus (optical depth 14): the detector accepts a clear sun more often than a
    clouded one, rejects most clouded suns, and the fit (outlier rejection at 5 robust sigmas)
    stays within 1 px of the truth.
    Measured (15-min cadence, 52 frames; python docs/calibration_twin_figures.py, 2026-12-24):
    15 accepted (7 of them behind cloud, errors up to 1.9 px), 8 of 21 clear suns accepted;
    true RMSE of the calibration 0.61 px.

    "Clear" is the sun's own ray (optical depth < 0.1); in this scene most such suns have
    thick cumulus within a few degrees, whose forward-scattered glare merges with the saturated
    disc: the region is then too large or its surroundings too bright (seed appendix 3.1), and
    its centroid is off by pixels, so rejecting it is what the calibration needs (loosening the
    clipped-plateau test of skycast.camera.sun to accept 15 of the 21 also accepts 18 of the 31
    clouded suns, errors up to 12 px). The earlier bound, 60 % of clear suns accepted, was set
    against an earlier twin (docs/CALIBRATION.md: 6 of 20 rejected); skycast/camera/sun.py has
    not changed since, the twin's cumulus (rough edges, internal texture) and stray light have
    (git log skycast/twin). What the fit needs, and what is asserted: discrimination, accurate
    accepted suns, and the fit.
    """
    sc, truth, df = _day([CUMULUS], "15min")
    clear = df.tau < 0.1
    assert df.ok[clear].mean() > df.ok[~clear].mean()  # a clear sun is likelier accepted
    assert df.ok[~clear].mean() <= 0.5
    assert df.err[df.ok].median() < 2.0  # [px] the accepted suns are where the sun is
    res, true_rmse = _calibrate(sc, truth, df)
    assert true_rmse < 1.0
