"""The lab-folder contract: <exposure in ms>ms_<repeat>.<png|tif>, 16-bit, one channel."""

import numpy as np
import pytest

from skycast.errors import BadInputError
from skycast.storage.lab_frames import (
    lab_frame_name,
    open_lab_series,
    read_patch_table,
    write_lab_frame,
)


def _folder(tmp_path, times=(1, 2.5, 12.5), reps=2, shape=(6, 8), ext="png", value=None):
    for t in times:
        for r in range(reps):
            v = value if value is not None else int(t * 10 + r)
            write_lab_frame(tmp_path, t, r, np.full(shape, v, np.uint16), ext=ext)
    return tmp_path


def test_names_round_trip_and_levels_in_exposure_order(tmp_path):
    assert lab_frame_name(12.5, 3) == "12.5ms_03.png"
    assert lab_frame_name(0.00005, 1, "tif") == "0.00005ms_01.tif"
    s = open_lab_series(_folder(tmp_path, ext="tif"))
    assert s.shape == (6, 8) and s.exposures_s == pytest.approx([0.001, 0.0025, 0.0125])
    seen = [(lv.exposure_s, [int(a[0, 0]) for _, a in lv.frames]) for lv in s.levels()]
    assert seen == [(0.001, [10, 11]), (0.0025, [25, 26]), (0.0125, [125, 126])]
    br = list(s.brackets())
    assert len(br) == 2 and br[1][1][:, 0, 0].tolist() == [11, 26, 126]


def test_shift_for_msb_aligned_data(tmp_path):
    _folder(tmp_path, value=2000 << 4)  # 12-bit counts in the top bits of 16
    with pytest.raises(BadInputError, match=r"exceeds the 12-bit full scale 4095.*right shift of 4"):
        s = open_lab_series(tmp_path)
        s.read(s.frames[0])
    s = open_lab_series(tmp_path, shift=4)
    assert int(s.read(s.frames[0]).max()) == 2000


def test_bad_folders_name_the_file(tmp_path):
    d = _folder(tmp_path / "a")
    write_lab_frame(d, 3, 0, np.zeros((7, 8), np.uint16))
    with pytest.raises(BadInputError, match=r"3ms_00.png: frame is 8x7 px but the series is "
                                            r"8x6 px \(mixed sizes\)"):
        open_lab_series(d)
    d = _folder(tmp_path / "b")
    (d / "sky.png").write_bytes((d / "1ms_00.png").read_bytes())
    with pytest.raises(BadInputError, match=r"sky.png: file name gives no exposure time"):
        open_lab_series(d)
    d = _folder(tmp_path / "c", times=(1,), reps=1)
    with pytest.raises(BadInputError, match="1ms_00.png: a single frame"):
        open_lab_series(d)
    import cv2

    d = tmp_path / "d"
    d.mkdir()
    cv2.imwrite(str(d / "1ms_00.png"), np.zeros((4, 4), np.uint8))
    cv2.imwrite(str(d / "1ms_01.png"), np.zeros((4, 4), np.uint8))
    with pytest.raises(BadInputError, match="1ms_00.png: image mode 'L'"):
        open_lab_series(d)
    d = _folder(tmp_path / "e")
    (d / "1.0ms_00.tif").write_bytes(b"")
    with pytest.raises(BadInputError, match="duplicate frame: exposure 1 ms, repeat 0 is also"):
        open_lab_series(d)
    d = _folder(tmp_path / "f")
    (d / "1ms_00.png").write_bytes((d / "1ms_00.png").read_bytes()[:60])
    with pytest.raises(BadInputError, match="1ms_00.png"):  # truncated
        s = open_lab_series(d)
        s.read(s.frames[0])
    with pytest.raises(BadInputError, match="no such folder"):
        open_lab_series(tmp_path / "missing")


def test_patch_table(tmp_path):
    p = tmp_path / "patches.csv"
    p.write_text("patch,name,row0,row1,col0,col1,r,g,b\n0,white,1,5,2,6,0.9,0.9,0.9\n")
    boxes, ref, names = read_patch_table(p)
    assert boxes.tolist() == [[1, 5, 2, 6]] and names == ["white"]
    p.write_text("row0,row1,col0,col1,r,g\n1,2,3,4,0.1,0.2\n")
    with pytest.raises(BadInputError, match="missing column"):
        read_patch_table(p)
