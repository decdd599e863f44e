"""``skycast detect-folder``: any folder of 8-bit sky images to class PNGs (palette PNGs whose
indices are the class codes), previews, progress, bad files, stems."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from skycast.flows.cli import app
from skycast.storage.folder_images import CLASS_COLOURS, read_class_png


def _fisheye(h=240, w=320):
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.full((h, w, 3), 2, np.uint8)
    inside = (xx - w / 2) ** 2 + (yy - h / 2) ** 2 <= (0.45 * h) ** 2
    img[inside] = (70, 120, 210)
    cloud = inside & ((xx - w / 2 + 30) ** 2 + (yy - h / 2) ** 2 < 30**2)
    img[cloud] = (205, 208, 212)
    return img


def _patch(h=90, w=130):
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = (80, 130, 215)
    img[:, w // 2:] = (200, 203, 208)
    return img


def _write(path, rgb):
    cv2.imwrite(str(path), rgb[..., ::-1])


@pytest.fixture
def mixed(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    _write(d / "frame.jpg", _fisheye())
    _write(d / "patch.png", _patch())
    return d


def _bad_files(d):
    (d / "corrupt.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    cv2.imwrite(str(d / "deep.png"), np.full((20, 20, 3), 4000, np.uint16))
    cv2.imwrite(str(d / "grey.png"), np.full((20, 20), 128, np.uint8))
    cv2.imwrite(str(d / "dot.png"), np.full((1, 1, 3), 128, np.uint8))


def test_mixed_folder_writes_same_size_masks(mixed, tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(tmp_path / "d")])
    assert r.exit_code == 0, r.output  # the default method
    assert (tmp_path / "d" / "frame.png").is_file() and (tmp_path / "d" / "patch.png").is_file()
    # flat synthetic colours: the threshold method gives exact answers to check the layout
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(out), "--json",
                                 "--method", "hyta"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["written"] == 2 and res["method"] == "hyta"
    kinds = {rec["file"].rsplit("/", 1)[-1]: rec["kind"] for rec in res["images"]}
    assert kinds == {"frame.jpg": "fisheye", "patch.png": "patch"}
    m = read_class_png(out / "frame.png")
    assert m.dtype == np.uint8 and m.shape == (240, 320)
    assert m[0, 0] == 255 and m[120, 160 + 60] == 0  # outside the circle / clear sky
    assert m[120, 130] in (1, 2)  # the cloud
    p = read_class_png(out / "patch.png")
    assert p.shape == (90, 130) and (p != 255).all()
    assert (p[:, :50] == 0).mean() > 0.95 and (p[:, 80:] > 0).mean() > 0.95


def test_masks_are_palette_pngs_with_visible_colours_and_previews(mixed, tmp_path):
    from PIL import Image

    out, prev = tmp_path / "m", tmp_path / "p"
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(out), "--method",
                                 "hyta", "--preview", str(prev)])
    assert r.exit_code == 0, r.output
    with Image.open(out / "frame.png") as im:
        assert im.mode == "P"
        codes = np.asarray(im)
        colours = np.asarray(im.convert("RGB"))
    assert set(np.unique(codes)) <= {0, 1, 2, 255} and {0, 255} <= set(np.unique(codes))
    for code, rgb in CLASS_COLOURS.items():  # each class shows in its palette colour
        if (codes == code).any():
            assert (colours[codes == code] == rgb).all()
    assert colours[codes == 0].mean() > 60  # clear sky is not a black disc
    # OpenCV expands the palette: an 8-bit viewer sees colours, read_class_png the codes
    assert cv2.imread(str(out / "frame.png"), cv2.IMREAD_UNCHANGED).ndim == 3
    p = cv2.imread(str(prev / "frame.jpg"))
    assert p.shape == (240, 320, 3)
    assert sorted(f.name for f in prev.iterdir()) == ["frame.jpg", "patch.jpg"]


def test_progress_bar_not_a_line_per_image(mixed, tmp_path):
    for i in range(5):
        _write(mixed / f"f{i}.jpg", _fisheye())
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(tmp_path / "o"),
                                 "--method", "hyta"])
    assert r.exit_code == 0, r.output
    assert "frame.jpg" not in r.output and "f3.jpg" not in r.output  # no line per image
    assert "7/7" in r.output and "ETA" in r.output  # one bar: done/total and time left
    r = CliRunner().invoke(app, ["-q", "detect-folder", str(mixed), "--out",
                                 str(tmp_path / "o2"), "--method", "hyta"])
    assert r.exit_code == 0 and "ETA" not in r.output and "7/7" not in r.output


@pytest.mark.parametrize("method", ["hyta", "rbr"])
def test_other_methods_and_sky_mask(mixed, tmp_path, method):
    mask = np.zeros((240, 320), np.uint8)
    mask[20:200, 40:300] = 255
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    (mixed / "patch.png").unlink()
    out = tmp_path / "o"
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(out), "--method",
                                 method, "--sky-mask", str(tmp_path / "mask.png")])
    assert r.exit_code == 0, r.output
    m = read_class_png(out / "frame.png")
    assert (m[mask == 0] == 255).all() and (m[mask > 0] != 255).any()


def test_bad_files_error_or_skip(mixed, tmp_path):
    _bad_files(mixed)
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "corrupt" in r.output
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(tmp_path / "o2"),
                                 "--skip-bad", "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout.strip().splitlines()[-1])
    reasons = {s["file"].rsplit("/", 1)[-1]: s["reason"] for s in res["skipped"]}
    assert set(reasons) == {"corrupt.jpg", "deep.png", "grey.png", "dot.png"}
    assert "corrupt" in reasons["corrupt.jpg"] or "truncated" in reasons["corrupt.jpg"]
    assert "16-bit" in reasons["deep.png"]
    assert "greyscale" in reasons["grey.png"]
    assert "too small" in reasons["dot.png"]
    assert res["written"] == 2


def test_duplicate_stems_and_geometry_methods(mixed, tmp_path):
    _write(mixed / "frame.png", _fisheye())
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "frame" in r.output and "stem" in r.output
    (mixed / "frame.png").unlink()
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(tmp_path / "o"),
                                 "--method", "csl"])
    assert r.exit_code == 1 and "geometry" in r.output
    r = CliRunner().invoke(app, ["detect-folder", str(mixed), "--out", str(tmp_path / "o"),
                                 "--method", "nope"])
    assert r.exit_code == 2 and "valid names" in r.output


@pytest.mark.data
def test_wahrsis_folder(shared_data, tmp_path):
    """The real WAHRSIS frames (Savoy et al., BSD-3-Clause), read in place."""
    src = shared_data / "wahrsis-stereo" / "wahrsis4"
    out = tmp_path / "masks"
    r = CliRunner().invoke(app, ["detect-folder", str(src), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["written"] == 3
    for rec in res["images"]:
        assert rec["kind"] == "fisheye" and rec["width"] == 6000 and rec["height"] == 4000
        # a broken-cumulus capture: some cloud, some clear sky (every exposure of the
        # bracket: the over-exposed frame's lens-rim fringe once made it 0.96 cloud)
        assert 0.15 < rec["cloud_fraction"] < 0.95
        # cumulus bodies and bases are thick: most of the cloud is not thin (hyta: 94-98 %
        # thin on these frames; docs/DETECT.md, "Across cameras")
        assert rec["thin_fraction"] < 0.5 * rec["cloud_fraction"]
        m = read_class_png(rec["out"])
        assert m.shape == (4000, 6000) and m[0, 0] == 255


def test_default_auto_classes_the_sun_and_the_whole_circle(tmp_path):
    """The default (auto -> adaptive) gives the sun's pixels and the circle's rim a class:
    a labelled sky pixel marked 255 is an error; 255 only outside the image circle."""
    h, w = 240, 320
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.full((h, w, 3), 2, np.uint8)
    r = 0.45 * h
    inside = (xx - w / 2) ** 2 + (yy - h / 2) ** 2 <= r**2
    img[inside] = (92, 130, 170)
    img[inside & (xx < w / 2 - 40)] = (215, 212, 205)  # a grey-white cloud, R > B
    sun = (xx - w / 2 - 30) ** 2 + (yy - h / 2 + 20) ** 2 <= 6**2
    glow = (xx - w / 2 - 30) ** 2 + (yy - h / 2 + 20) ** 2 <= 12**2
    img[inside & glow] = (235, 240, 250)
    img[inside & sun] = 255
    d = tmp_path / "in"
    d.mkdir()
    _write(d / "sun.png", img)
    res = CliRunner().invoke(app, ["detect-folder", str(d), "--out", str(tmp_path / "o"),
                                   "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["method"] == "auto"
    m = read_class_png(tmp_path / "o" / "sun.png")
    assert (m[sun] != 255).all() and (m[sun] == 0).all()
    ring = inside & ((xx - w / 2) ** 2 + (yy - h / 2) ** 2 >= (r - 3) ** 2)
    assert (m[ring] != 255).mean() > 0.9  # the rim is not shrunk away
    assert m[0, 0] == 255 and (m[inside & (xx < w / 2 - 50)] == 2).mean() > 0.95


def test_detect_train_sources_guards(tmp_path):
    """A model trained on SWIMSEG / SWIMCAT (CC BY-NC) is never written into the package."""
    from pathlib import Path

    import skycast

    inside_pkg = str(Path(skycast.__file__).parent / "detect" / "models" / "nc.txt")
    r = CliRunner().invoke(app, ["detect-train", "--sources", "twin,swimseg", "--data",
                                 str(tmp_path), "--out", inside_pkg])
    assert r.exit_code == 2 and "BSD package" in r.output
    r = CliRunner().invoke(app, ["detect-train", "--sources", "swimseg", "--out",
                                 str(tmp_path / "m.txt")])
    assert r.exit_code == 2 and "--data" in r.output
    r = CliRunner().invoke(app, ["detect-train", "--sources", "nope", "--out",
                                 str(tmp_path / "m.txt")])
    assert r.exit_code == 2 and "valid" in r.output


def test_static_white_wall_found_from_the_folder(tmp_path):
    """A white wall at the rim (as white as cloud in every image) is not sky once the folder
    holds 20 images of the camera with clouds passing; the moving clouds stay classified."""
    h, w = 120, 160
    yy, xx = np.mgrid[0:h, 0:w]
    inside = (xx - w / 2) ** 2 + (yy - h / 2) ** 2 <= (0.45 * h) ** 2
    wall = inside & (xx < w / 2 - 40) & (yy > h / 2)
    d = tmp_path / "seq"
    d.mkdir()
    rng = np.random.default_rng(0)
    for k in range(22):
        img = np.full((h, w, 3), 2, np.uint8)
        # the clear sky's colour changes over the day (the sun moves), the wall's does not
        img[inside] = (int(rng.uniform(75, 110)), 130, 170)
        cx, cy = rng.uniform(40, 120), rng.uniform(20, 100)
        cloud = inside & ((xx - cx) ** 2 + (yy - cy) ** 2 < rng.uniform(15, 30) ** 2)
        img[cloud] = (215, 212, 205)
        img[wall] = (225, 222, 215)
        _write(d / f"im{k:02d}.png", img)
    res = CliRunner().invoke(app, ["detect-folder", str(d), "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    m = read_class_png(tmp_path / "o" / "im05.png")
    assert (m[wall] == 255).mean() > 0.8
    assert (m[inside & ~wall] != 255).mean() > 0.97
