"""Image discovery, timestamps and validated reading: real WAHRSIS files and synthetic bad input.

WAHRSIS images: Savoy et al., FSavoy/cloud-base-reconstruction (BSD-3-Clause).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from skycast.config import InstrumentConfig, SiteConfig
from skycast.errors import BadInputError
from skycast.storage.configs import load_config
from skycast.storage.images import (
    discover,
    exif_time,
    parse_filename_time,
    read_capture,
    read_image,
)

SITE = SiteConfig(id="s", latitude=1.3, longitude=103.7, altitude_m=10, camera_timezone="Asia/Singapore")
GEN = InstrumentConfig(id="g", site="s", image_size=(16, 12),
                       filename_time_regex=r"(?P<ts>\d{8}_\d{6})",
                       filename_time_format="%Y%m%d_%H%M%S")
BRK = GEN.model_copy(update={"exposure_times_s": (0.001, 0.004, 0.016),
                             "exposure_regex": r"_(?P<exp>e\d)\.(png|jpg)$",
                             "exposure_labels": ("e0", "e1", "e2")})
RAW = InstrumentConfig(id="r", site="s", kind="usi", bayer_pattern="RGGB", bit_depth=12,
                       image_size=(16, 12), exposure_times_s=(0.001, 0.004, 0.016),
                       exposure_regex=r"_(?P<exp>e\d)\.(png|npy|tif)$",
                       exposure_labels=("e0", "e1", "e2"),
                       filename_time_regex=r"(?P<ts>\d{8}_\d{6})",
                       filename_time_format="%Y%m%d_%H%M%S")


def _rgb(path, w=16, h=12, seed=0, fmt=None, exif_time=None):
    arr = np.random.default_rng(seed).integers(0, 255, (h, w, 3), dtype=np.uint8)
    im = Image.fromarray(arr)
    kw = {}
    if exif_time:
        ex = Image.Exif()
        ex.get_ifd(0x8769)[0x9003] = exif_time
        kw["exif"] = ex
    im.save(path, format=fmt, **kw)
    return arr


def test_wahrsis_discovery_and_timestamps(shared_data, configs_dir):
    site = load_config(configs_dir / "sites" / "wahrsis-ntu.yaml", "site")
    inst = load_config(configs_dir / "instruments" / "wahrsis4.yaml", "instrument")
    d = discover(shared_data / "wahrsis-stereo" / "wahrsis4", inst, site)
    assert d.rejected == [] and len(d.captures) == 1
    cap = d.captures[0]
    # 12:58:01 Singapore time (UTC+8) -> 04:58:01 UTC
    assert cap.time == pd.Timestamp("2015-10-29 04:58:01", tz="UTC")
    assert [f.name.rsplit("-", 1)[1] for f in cap.files] == ["low.jpg", "med.jpg", "high.jpg"]
    assert exif_time(cap.files[0], site.camera_timezone) == cap.time  # EXIF agrees
    frames = read_capture(cap, inst, reduce=8)
    assert [f.shape for f in frames] == [(500, 750, 3)] * 3
    means = [float(f.mean()) for f in frames]
    assert means[0] < means[1] < means[2]  # longer exposure, brighter image


def test_filename_time_zone_and_errors(tmp_path):
    t = parse_filename_time("cam_20240101_120000.png", GEN, "Asia/Singapore")
    assert t == pd.Timestamp("2024-01-01 04:00", tz="UTC")
    with pytest.raises(BadInputError, match="no timestamp"):
        parse_filename_time("cam_2024.png", GEN)
    with pytest.raises(BadInputError, match="unparseable timestamp '20241301_120000'"):
        parse_filename_time("cam_20241301_120000.png", GEN)
    with pytest.raises(BadInputError, match="02:30:00 does not exist in time zone America"):
        parse_filename_time("cam_20240310_023000.png", GEN, "America/Los_Angeles")  # DST gap


def test_exif_time_source_and_backwards_clock(tmp_path):
    inst = GEN.model_copy(update={"time_source": "exif"})
    _rgb(tmp_path / "IMG_0001.jpg", exif_time="2024:05:01 10:00:00")
    _rgb(tmp_path / "IMG_0002.jpg", exif_time="2024:05:01 10:00:30")
    _rgb(tmp_path / "IMG_0003.jpg", exif_time="2024:05:01 09:00:00")  # clock set back
    with pytest.raises(BadInputError, match="IMG_0003.jpg: camera clock went backwards"):
        discover(tmp_path, inst, SITE)
    d = discover(tmp_path, inst, SITE, skip_bad=True)
    assert [c.time for c in d.captures] == [pd.Timestamp("2024-05-01 02:00", tz="UTC"),
                                            pd.Timestamp("2024-05-01 02:00:30", tz="UTC")]
    assert "backwards" in d.rejected[0].reason
    _rgb(tmp_path / "IMG_0004.jpg")  # no EXIF
    with pytest.raises(BadInputError, match="IMG_0004.jpg: no EXIF DateTimeOriginal"):
        discover(tmp_path / "IMG_0004.jpg", inst, SITE)


def test_bracket_grouping_missing_and_duplicates(tmp_path):
    for t in ("20240101_120000", "20240101_120030"):
        for k in range(3):
            _rgb(tmp_path / f"c_{t}_e{k}.png", seed=k)
    (tmp_path / "c_20240101_120030_e2.png").unlink()  # missing exposure
    _rgb(tmp_path / "c_20240101_120100_e0.png")
    _rgb(tmp_path / "c_20240101_120100_e7.png")  # unknown label
    with pytest.raises(BadInputError, match="unknown exposure label 'e7'"):
        discover(tmp_path, BRK, SITE)
    (tmp_path / "c_20240101_120100_e7.png").rename(tmp_path / "c_20240101_120100_e7.jpg")
    pair = [tmp_path / "c_20240101_120030_e0.png", tmp_path / "c_20240101_120030_e1.png"]
    with pytest.raises(BadInputError, match=r"_e1.png: bracket at 2024-01-01T04:00:30\+00:00 is "
                       r"missing exposure\(s\) \['e2'\]"):
        discover(pair, BRK, SITE)
    d = discover(tmp_path, BRK, SITE, skip_bad=True)
    assert len(d.captures) == 1 and [f.name for f in d.captures[0].files] == [
        "c_20240101_120000_e0.png", "c_20240101_120000_e1.png", "c_20240101_120000_e2.png"]
    reasons = " | ".join(r.reason for r in d.rejected)
    assert "missing exposure(s) ['e2']" in reasons and "unknown exposure label 'e7'" in reasons
    sub = tmp_path / "dup"
    sub.mkdir()
    _rgb(sub / "a_20240101_120000.png")
    _rgb(sub / "b_20240101_120000.jpg")
    with pytest.raises(BadInputError, match="duplicate timestamp 2024-01-01T04:00:00"):
        discover(sub, GEN, SITE)


def test_read_image_bad_files(tmp_path):
    good = tmp_path / "x_20240101_120000.jpg"
    _rgb(good, fmt="JPEG")
    np.testing.assert_equal(read_image(good, GEN).shape, (12, 16, 3))
    data = good.read_bytes()
    trunc = tmp_path / "trunc.jpg"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(BadInputError, match="trunc.jpg: truncated or corrupt"):
        read_image(trunc, GEN)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"\x89PNG not really")
    with pytest.raises(BadInputError, match="junk.png: truncated or corrupt"):
        read_image(junk, GEN)
    big = tmp_path / "big.png"
    _rgb(big, w=20)
    with pytest.raises(BadInputError, match="big.png: wrong image size 20x12 px, expected 16x12"):
        read_image(big, GEN)
    import cv2

    rgb16 = tmp_path / "rgb16.png"
    cv2.imwrite(str(rgb16), np.full((12, 16, 3), 40000, np.uint16))
    with pytest.raises(BadInputError, match="rgb16.png: wrong bit depth: 16-bit colour PNG"):
        read_image(rgb16, GEN)
    grey16 = tmp_path / "g16.png"
    Image.fromarray(np.full((12, 16), 1000, np.uint16)).save(grey16)
    with pytest.raises(BadInputError, match="g16.png: wrong bit depth"):
        read_image(grey16, GEN)


def test_read_raw_frames(tmp_path):
    ok = np.random.default_rng(1).integers(0, 4096, (12, 16), dtype=np.uint16)
    np.save(tmp_path / "r.npy", ok)
    np.testing.assert_array_equal(read_image(tmp_path / "r.npy", RAW), ok)
    Image.fromarray(ok).save(tmp_path / "r.png")
    np.testing.assert_array_equal(read_image(tmp_path / "r.png", RAW), ok)
    Image.fromarray(ok).save(tmp_path / "r.tif")
    np.testing.assert_array_equal(read_image(tmp_path / "r.tif", RAW), ok)
    np.save(tmp_path / "hi.npy", np.full((12, 16), 5000, np.uint16))
    with pytest.raises(BadInputError, match="value 5000 exceeds the 12-bit full scale 4095"):
        read_image(tmp_path / "hi.npy", RAW)
    _rgb(tmp_path / "rgb.png")
    with pytest.raises(BadInputError, match="single-channel raw Bayer"):
        read_image(tmp_path / "rgb.png", RAW)
    Image.fromarray(np.zeros((12, 16), np.uint8)).save(tmp_path / "g8.png")
    with pytest.raises(BadInputError, match="wrong bit depth: uint8"):
        read_image(tmp_path / "g8.png", RAW)
    (tmp_path / "t.npy").write_bytes((tmp_path / "r.npy").read_bytes()[:100])
    with pytest.raises(BadInputError, match="t.npy: corrupt or truncated"):
        read_image(tmp_path / "t.npy", RAW)


def test_exif_exposure_mismatch_named(tmp_path):
    from skycast.storage.images import Capture, check_exposures

    files = []
    for k, t in enumerate((0.001, 0.004, 0.5)):  # the last one contradicts the config (0.016)
        arr = np.zeros((12, 16, 3), np.uint8)
        ex = Image.Exif()
        ex.get_ifd(0x8769)[0x829A] = t
        p = tmp_path / f"c_20240101_120000_e{k}.jpg"
        Image.fromarray(arr).save(p, exif=ex)
        files.append(p)
    cap = Capture(pd.Timestamp("2024-01-01", tz="UTC"), files, BRK.exposure_times_s)
    with pytest.raises(BadInputError, match="_e2.jpg: EXIF exposure time 0.5 s differs from the "
                       "configured 0.016 s"):
        check_exposures(cap)
    check_exposures(Capture(cap.time, files[:2] + files[:1], (0.001, 0.004, 0.001)))
