"""Reading a stereo pair's inputs, the height product, and the ceilometer readers."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import xarray as xr
import yaml
from stereo_pair_files import SIZE, TIME, write_twin_pair

from skycast.camera.model import CameraModel
from skycast.errors import BadInputError, ConfigError
from skycast.height.pair_config import parse_pair, rbr_cloud_mask, savoy_to_enu
from skycast.storage.archive import Archive
from skycast.storage.ceilometer import (
    read_arm_ceilometer,
    read_ceilometer,
    read_cl31,
    twin_ceilometer,
)
from skycast.storage.configs import default_configs_dir
from skycast.storage.heights import read_heights, stored_times, write_heights
from skycast.storage.stereo import load_pair_inputs, rescale_model


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return write_twin_pair(tmp_path_factory.mktemp("pair"))


def _edit(pair_path, fn, out):
    d = yaml.safe_load(pair_path.read_text())
    fn(d)
    out.write_text(yaml.safe_dump(d))
    return out


def test_load_pair_inputs(files):
    pair, site, a, b = load_pair_inputs(files["pair"], TIME, data_dir=files["data"],
                                        configs_dir=files["configs"])
    assert pair.id == "twin-files" and site.id == "twin-stereo"
    assert a.image.shape == (SIZE, SIZE, 3) and a.image.dtype == np.float32
    assert a.time == pd.Timestamp(TIME) and b.time == a.time
    truth = files["frames"][1].camera
    assert b.camera.position_enu_m == pytest.approx(truth.position_enu_m)
    assert b.camera.model.to_dict() == truth.model.to_dict()
    assert a.cloud.dtype == np.uint8 and set(np.unique(a.cloud)) <= {0, 2, 255}
    assert b.calibration_id.endswith("cam2.json") and b.sources[0].endswith("-cam2.png")


def test_missing_calibration_names_the_file(files, tmp_path):
    p = _edit(files["pair"], lambda d: d["cameras"][1]["calibration"].update(
        path="calibrations/nope.json"), tmp_path / "p.yaml")
    with pytest.raises(BadInputError, match="nope.json.*not found"):
        load_pair_inputs(p, TIME, data_dir=files["data"], configs_dir=files["configs"])


def test_mismatched_calibration_names_the_file(files, tmp_path):
    cal = files["configs"] / "calibrations" / "wrong.json"
    d = json.loads((files["configs"] / "calibrations" / "cam2.json").read_text())
    d["image_size"] = [320, 320]  # the calibration of another camera
    cal.write_text(json.dumps(d))
    p = _edit(files["pair"], lambda d: d["cameras"][1]["calibration"].update(
        path="calibrations/wrong.json"), tmp_path / "p.yaml")
    with pytest.raises(BadInputError, match="wrong.json.*mismatched calibration"):
        load_pair_inputs(p, TIME, data_dir=files["data"], configs_dir=files["configs"])


def test_images_at_different_times_name_the_file(tmp_path):
    f = write_twin_pair(tmp_path, time_offset_s=30)
    with pytest.raises(BadInputError, match=r"18-30-30-cam2\.png.*30 s away"):
        load_pair_inputs(f["pair"], TIME, data_dir=f["data"], configs_dir=f["configs"])


def test_no_image_near_the_time_and_missing_instrument(files, tmp_path):
    with pytest.raises(BadInputError, match="cam1.*no image of camera cam1 within"):
        load_pair_inputs(files["pair"], "2024-05-01T19:00:00Z", data_dir=files["data"],
                         configs_dir=files["configs"])
    p = _edit(files["pair"], lambda d: d["cameras"][0].update(instrument="instruments/x.yaml"),
              tmp_path / "p.yaml")
    with pytest.raises(BadInputError, match="x.yaml"):
        load_pair_inputs(p, TIME, data_dir=files["data"], configs_dir=files["configs"])
    with pytest.raises(ConfigError, match="unknown key"):
        parse_pair({**yaml.safe_load(files["pair"].read_text()), "colour": 1}, source="p")


def test_rescale_model_keeps_pixel_centres():
    m = CameraModel.simple(image_size=(5184, 3456), center_xy_px=(2592.0, 1724.0),
                           radius_px=1470.0)
    r = rescale_model(m, 2592, 1728, source="cal")
    z, a = np.array([10.0, 40.0, 70.0]), np.array([30.0, 150.0, 300.0])
    x, y = m.project(z, a)
    xr_, yr = r.project(z, a)
    assert np.allclose(xr_, (x + 0.5) / 2 - 0.5) and np.allclose(yr, (y + 0.5) / 2 - 0.5)
    with pytest.raises(BadInputError, match="mismatched"):
        rescale_model(m, 2000, 1728, source="cal")


def test_savoy_rotation_convention_reproduces_their_imager_model():
    """Savoy et al.'s world2cam: ``M = rot^T W`` (W north-east-down), zenith from ``-M2``,
    ``row = c0 + r M0 / rho``, ``col = c1 + r M1 / rho``, ``r = R / sin(45 deg) sin(theta/2)``
    (FSavoy/cloud-base-reconstruction, imager.py), against our camera model with
    :func:`savoy_to_enu` (rotation of wahrsis4 in geometry.yaml)."""
    rot = np.array([[0.9710936, -0.23401871, 0.04703662], [0.234924, 0.97190314, -0.01466276],
                    [-0.04228367, 0.02528894, 0.99878553]])
    c_row, c_col, rad = 2000.0, 2975.0, 1665.0
    model = CameraModel.from_matrix(savoy_to_enu(rot), projection="equisolid",
                                    image_size=(6000, 4000), alpha_x_px=rad / np.sqrt(2),
                                    alpha_y_px=rad / np.sqrt(2), skew=0.0, x0_px=c_col,
                                    y0_px=c_row)
    assert not model.mirrored
    rng = np.random.default_rng(0)
    zen, az = rng.uniform(0, 80, 50), rng.uniform(0, 360, 50)
    e = np.sin(np.radians(zen)) * np.sin(np.radians(az))
    n = np.sin(np.radians(zen)) * np.cos(np.radians(az))
    u = np.cos(np.radians(zen))
    M = rot.T @ np.stack([n, e, -u])
    theta = np.arccos(-M[2] / np.linalg.norm(M, axis=0))
    r = rad / np.sin(np.pi / 4) * np.sin(theta / 2)
    azc = np.arctan2(M[0], M[1])
    row, col = c_row + r * np.sin(azc), c_col + r * np.cos(azc)
    x, y = model.project(zen, az)
    assert np.allclose(x, col, atol=1e-6) and np.allclose(y, row, atol=1e-6)


def test_rbr_mask():
    rgb = np.array([[[0.5, 0.7, 1.0], [0.95, 0.97, 1.0], [1.0, 1.0, 0.0]]], np.float32)
    assert rbr_cloud_mask(rgb, threshold=0.8).tolist() == [[0, 2, 255]]


def _rec(t, h, layers=1):
    lay = [{"height_m": h, "p20_m": h - 50, "p80_m": h + 50, "fraction": 1.0 / layers}]
    if layers == 2:
        lay.append({"height_m": 3 * h, "p20_m": 3 * h - 50, "p80_m": 3 * h + 50,
                    "fraction": 0.5})
    return {"time": t, "height_p20_m": h - 50, "height_p50_m": h, "height_p80_m": h + 50,
            "n_points": 1000, "seconds": 1.5, "layers": lay, "time_difference_s": 0.0,
            "provenance": {"method": "dp"}}


def test_height_product_roundtrip_and_merge(tmp_path):
    arc = Archive(str(tmp_path / "a.zarr"), "a")
    arc.ensure_site("s1")
    write_heights(arc, "s1", "p", [_rec("2024-05-01T18:30:00Z", 1500.0),
                                   _rec("2024-05-01T18:30:30Z", 1510.0, layers=2)], method="dp")
    write_heights(arc, "s1", "p", [_rec("2024-05-01T18:30:30Z", 1520.0),  # replaced
                                   _rec("2024-05-01T18:31:00Z", 1530.0)], method="dp")
    ds = read_heights(Archive(str(tmp_path / "a.zarr"), "r"), "s1", "p")
    assert ds.sizes == {"time": 3, "layer": 2}
    assert ds["height_p50_m"].values.tolist() == [1500.0, 1520.0, 1530.0]
    assert ds["n_layers"].values.tolist() == [1, 1, 1]
    assert np.isnan(ds["layer_height_m"].values[:, 1]).all()
    assert ds["height_p50_m"].attrs["units"] == "m"
    assert json.loads(str(ds["provenance"].values[0]))["method"] == "dp"
    assert list(stored_times(arc, "s1", "p")) == list(pd.to_datetime(
        ["2024-05-01T18:30:00Z", "2024-05-01T18:30:30Z", "2024-05-01T18:31:00Z"]))


def test_arm_ceilometer_netcdf(tmp_path):
    """The ARM ``ceil`` layout: first/second/third_cbh [m], -9999 fill, detection_status."""
    t = pd.date_range("2013-04-09T00:00:00", periods=4, freq="16s")
    ds = xr.Dataset({"first_cbh": ("time", np.array([1200.0, -9999.0, 1250.0, 1300.0])),
                     "second_cbh": ("time", np.array([-9999.0, -9999.0, 4000.0, -9999.0])),
                     "third_cbh": ("time", np.full(4, -9999.0)),
                     "detection_status": ("time", np.array([1, 0, 2, 1])),
                     "alt": ((), 318.0)}, coords={"time": t})
    path = tmp_path / "sgpceilC1.b1.20130409.000000.nc"
    ds.to_netcdf(path)
    out = read_ceilometer(path)
    assert out.attrs["instrument_altitude_m"] == 318.0
    h = out["cloud_base_height"].values
    assert h[0, 0] == 1200.0 and np.isnan(h[1]).all() and h[2, 1] == 4000.0
    assert out["detection_status"].values.tolist() == [1, 0, 2, 1]
    with pytest.raises(BadInputError, match="not found"):
        read_arm_ceilometer(tmp_path / "none.nc")


CL31 = (
    "-2013-04-09 00:04:00\n\x01CL020212\x02\n10 00412 ///// ///// 000000000080\n"
    "some profile line\n"
    "-2013-04-09 00:04:16\n\x01CL020212\x02\n20 01250 04100 ///// 000000000080\n"
    "-2013-04-09 00:04:32\n\x01CL020212\x02\n10 04100 ///// ///// 000000000000\n"
    "-2013-04-09 00:04:48\n\x01CL020212\x02\n40 00085 ///// ///// 000000000080\n"
)


def test_cl31_messages(tmp_path):
    p = tmp_path / "cl31.dat"
    p.write_bytes(CL31.encode("latin-1"))
    ds = read_cl31(p)
    h = ds["cloud_base_height"].values
    assert h[0, 0] == 412.0 and h[1, 0] == 1250.0 and h[1, 1] == 4100.0
    assert h[2, 0] == pytest.approx(4100 * 0.3048)  # internal status bit 0x0080 clear: feet
    assert np.isnan(h[3]).all()  # status 4: vertical visibility, not a cloud base
    assert ds["detection_status"].values.tolist() == [1, 2, 1, 4]
    assert str(ds["time"].values[1])[:19] == "2013-04-09T00:04:16"
    bad = tmp_path / "bad.dat"
    bad.write_bytes(b"\x01CL020212\x02\n10 00412 ///// ///// 000000000080\n")
    with pytest.raises(BadInputError, match="bad.dat:1"):
        read_cl31(bad)


def test_twin_ceilometer_product(tmp_path):
    arc = Archive(str(tmp_path / "a.zarr"), "a")
    t = pd.date_range("2024-05-01T18:00", periods=3, freq="30s").values
    ds = xr.Dataset({"cloud_base_height": (("time", "station"),
                                           np.array([[1400.0], [np.nan], [1410.0]]))},
                    coords={"time": t, "station": np.array(["ceil1"], dtype=object)})
    arc.write_product("s", "truth_ceilometer", ds)
    out = twin_ceilometer(arc, "s")
    assert out["cloud_base_height"].values[:, 0].tolist()[0] == 1400.0
    assert out["detection_status"].values.tolist() == [1, 0, 1]


@pytest.mark.data
def test_wahrsis_published_poses_against_the_sun(shared_data):
    """How well the published poses (geometry.yaml) place the sun that both images show:
    within 2.0 deg for wahrsis3 and 4.0 deg for wahrsis4 (measured 1.3 and 3.3 deg). The
    relative error between the two poses bounds the accuracy of stereo heights on this pair."""
    from skycast.camera.solar import sun_position
    from skycast.camera.sun import detect_sun
    from skycast.storage.configs import load_config
    from skycast.storage.images import read_image
    from skycast.storage.stereo import load_pair

    pair, site, cdir = load_pair(default_configs_dir() / "pairs" / "wahrsis.yaml")
    t = pd.DatetimeIndex([pd.Timestamp("2015-10-29T04:58:01Z")])
    zen, az = sun_position(t, site.latitude, site.longitude, site.altitude_m)
    offsets = {}
    for cam in pair.cameras:
        inst = load_config(cdir / cam.instrument, "instrument")
        col, row = inst.circle_center_xy_px
        base = CameraModel.simple(projection=inst.projection, image_size=inst.image_size,
                                  center_xy_px=(col, row), radius_px=inst.circle_radius_px)
        d = base.to_dict()
        for k in ("rotation_deg", "tilt_deg", "tilt_azimuth_deg", "mirrored"):
            d.pop(k)
        model = CameraModel.from_matrix(savoy_to_enu(cam.calibration.rotation_matrix), **d)
        img = read_image(shared_data / "wahrsis-stereo" / cam.id /
                         f"2015-10-29-12-58-01-{cam.id}-low.jpg", inst, reduce=4)
        small = rescale_model(model, img.shape[1], img.shape[0], source=cam.id)
        det = detect_sun(img.astype(float), kind="jpeg")
        assert det.ok
        szen, saz = small.backproject(np.array(det.x_px), np.array(det.y_px))
        from skycast.geometry.rays import scattering_angle_deg

        offsets[cam.id] = float(scattering_angle_deg(szen, saz, zen[0], az[0]))
    print("sun offsets [deg]", offsets)
    assert offsets["wahrsis3"] < 2.0 and offsets["wahrsis4"] < 4.0, offsets


def test_ceilometer_ingest_roundtrip(tmp_path):
    from skycast.storage.ceilometer import archive_ceilometer, store_ceilometer

    p = tmp_path / "cl31.dat"
    p.write_bytes(CL31.encode("latin-1"))
    ds = read_cl31(p)
    arc = Archive(str(tmp_path / "a.zarr"), "a")
    store_ceilometer(arc, "s", "ceilometers", "cl31-1", ds)
    store_ceilometer(arc, "s", "ceilometers", "cl31-1", ds)  # idempotent
    back = archive_ceilometer(Archive(str(tmp_path / "a.zarr"), "r"), "s", "ceilometers")
    assert back.sizes["time"] == 4
    assert np.allclose(back["cloud_base_height"].values, ds["cloud_base_height"].values,
                       equal_nan=True)
    assert back["detection_status"].values.tolist() == [1, 2, 1, 4]
