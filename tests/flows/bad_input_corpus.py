"""A corpus of bad input, tried through the ``skycast`` command line as a user would.

Every :class:`Case` writes its files into a fresh folder, runs one ``skycast`` command in-process
(typer's ``CliRunner``) and states the exact outcome it must have:

- ``error``: exit 1, one line ``error: ...`` on stderr naming the file (``names``) and the problem
  (``match``), no traceback;
- ``usage``: exit 2, one line naming the option;
- ``quarantine``: exit 0, a quarantine record naming the file with the reason, and the rest of
  the input stored (``check``);
- ``ok``: input that looks odd but is valid (a night-time -10 W m-2, MIDC missing codes) is
  stored (``check``).

``tests/flows/test_bad_input.py`` runs every case; ``docs/make_bad_input_table.py`` runs them
again and writes the outcome table ``docs/bad_input.md``.

Real files (``../shared/data``, see its README: MIDC/SRML/SURFRAD from pvlib-python tests/data,
BSD-3; ARM SGP SIRS from ARM-DOE/arm-test-data, MIT; the sample PV plant via solarspatialtools,
BSD-3) are copied into the case folder and damaged there; cases needing them are skipped when
the folder is absent.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("SKYCAST_SHARED_DATA", ROOT.parent / "shared" / "data"))
IRR = DATA / "irradiance"

ARCHIVE = "a.zarr"
SITE_YAML = ("id: syn\nlatitude: 1.35\nlongitude: 103.68\naltitude: 40\n"
             "camera_timezone: UTC+08:00\n")
INST_YAML = ("id: cam\nsite: syn\nimage_size: [64, 48]\n"
             "filename_time_regex: '(?P<ts>\\d{8}_\\d{6})'\nfilename_time_format: '%Y%m%d_%H%M%S'\n")
BRACKET_YAML = INST_YAML + ("exposure_times_s: [0.001, 0.01, 0.1]\n"
                            "exposure_regex: '_(?P<exp>[a-z]+)\\.(jpg|png)$'\n"
                            "exposure_labels: [low, med, high]\n")
USI_YAML = ("id: usi\nsite: syn\nkind: usi\nimage_size: [32, 24]\nbit_depth: 12\n"
            "bayer_pattern: RGGB\nexposure_times_s: [0.001]\n"
            "filename_time_regex: '(?P<ts>\\d{8}_\\d{6})'\nfilename_time_format: '%Y%m%d_%H%M%S'\n")
TINY_SCENE = {
    "id": "tiny",
    "site": {"id": "tiny-site", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120},
    "cadence_s": 60, "start_hour_utc": 19.0, "hours": 0.05, "seed": 3,
    "cameras": [{"id": "u1", "kind": "usi", "image_size": [32, 32]}],
    "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.4, "grid_size": 64,
                "seed": 1}],
    "stations": [{"id": "s1", "position_enu_m": [0, 0, 0]}],
}


@dataclass
class Case:
    """One bad input and the outcome it must have (module docstring)."""

    id: str
    group: str
    what: str
    build: Callable[[Path], list[str]]
    expect: str
    match: str
    names: str | None = None
    check: Callable[[Path], None] | None = None
    data: bool = False
    requires: Callable[[], str | None] | None = field(default=None, repr=False)

    def skip_reason(self) -> str | None:
        if self.data and not IRR.is_dir():
            return f"real data folder {DATA} not present"
        return self.requires() if self.requires else None


# ------------------------------------------------------------------------------------------------
# file helpers
# ------------------------------------------------------------------------------------------------


def _rgb(seed: int = 0, shape=(48, 64)) -> np.ndarray:
    return np.random.default_rng(seed).integers(20, 230, (*shape, 3), dtype=np.uint8)


def _png(path: Path, arr: np.ndarray | None = None, **kw) -> Path:
    from PIL import Image

    Image.fromarray(_rgb() if arr is None else arr).save(path, **kw)
    return path


def _jpg(path: Path, arr: np.ndarray | None = None, exif: dict | None = None) -> Path:
    from PIL import Image

    im = Image.fromarray(_rgb() if arr is None else arr)
    ex = Image.Exif()
    sub = {}
    for k, v in (exif or {}).items():
        sub[{"time": 0x9003, "exposure": 0x829A}[k]] = v
    if sub:
        ex[0x8769] = sub
    im.save(path, quality=90, exif=ex.tobytes() if sub else b"")
    return path


def _truncate(path: Path, frac: float = 0.5) -> Path:
    b = path.read_bytes()
    path.write_bytes(b[: int(len(b) * frac)])
    return path


def _configs(tmp: Path, inst: str = INST_YAML, site: str = SITE_YAML) -> tuple[Path, Path]:
    (tmp / "site.yaml").write_text(site)
    (tmp / "inst.yaml").write_text(inst)
    return tmp / "site.yaml", tmp / "inst.yaml"


def _images_cmd(tmp: Path, src: Path, *extra: str, inst: str = INST_YAML,
                site: str = SITE_YAML) -> list[str]:
    s, i = _configs(tmp, inst, site)
    return ["ingest", "images", str(src), "-a", str(tmp / ARCHIVE), "--site-config", str(s),
            "--instrument-config", str(i), *extra]


def _frames(tmp: Path, n: int = 3, start: str = "2024-06-01 12:00:00") -> Path:
    src = tmp / "imgs"
    src.mkdir(exist_ok=True)
    for k, t in enumerate(pd.date_range(start, periods=n, freq="min")):
        _png(src / f"cam_{t:%Y%m%d_%H%M%S}.png", _rgb(k))
    return src


def _bracket(src: Path, t: str, labels=("low", "med", "high"), seed: int = 0) -> dict[str, Path]:
    src.mkdir(exist_ok=True)
    ts = pd.Timestamp(t)
    out = {}
    for k, lab in enumerate(labels):
        exp = (0.001, 0.01, 0.1)[k]
        out[lab] = _jpg(src / f"cam_{ts:%Y%m%d_%H%M%S}_{lab}.jpg",
                        np.clip(_rgb(seed).astype(int) * (k + 1) // 2, 0, 255).astype(np.uint8),
                        exif={"exposure": exp})
    return out


def _sensors_cmd(tmp: Path, f: Path, *extra: str, site: str = "syn",
                 network: str = "net") -> list[str]:
    return ["ingest", "sensors", str(f), "-a", str(tmp / ARCHIVE), "--site", site,
            "--network", network, "--new-site", *extra]


def _csv(tmp: Path, text: str, name: str = "pyr.csv", encoding: str = "utf-8") -> Path:
    p = tmp / name
    p.write_bytes(text.encode(encoding) if isinstance(text, str) else text)
    return p


def _rows(n: int = 5, start: str = "2020-06-01T12:00:00Z", value: float = 500.0,
          stations=("st1", "st2")) -> str:
    t = pd.date_range(start.rstrip("Z"), periods=n, freq="min")
    z = "Z" if start.endswith("Z") else ""
    lines = [",".join(["time", *stations])]
    for k, ti in enumerate(t):
        lines.append(",".join([f"{ti:%Y-%m-%dT%H:%M:%S}{z}", *(f"{value + k:g}"
                                                              for _ in stations)]))
    return "\n".join(lines) + "\n"


def _set(text: str, line: int, col: int, value: str) -> str:
    """Replace field ``col`` of ``line`` (0 = header) in CSV text."""
    rows = text.splitlines()
    parts = rows[line].split(",")
    parts[col] = value
    rows[line] = ",".join(parts)
    return "\n".join(rows) + "\n"


def _real(tmp: Path, rel: str, name: str | None = None) -> Path:
    dst = tmp / (name or Path(rel).name)
    shutil.copyfile(IRR / rel, dst)
    dst.chmod(0o644)
    return dst


def _edit_lines(path: Path, fn: Callable[[list[str]], list[str]]) -> Path:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")
    return path


def _hdf_hope(path: Path, values: np.ndarray) -> Path:
    t = pd.date_range("2013-09-08 09:15", periods=values.shape[0], freq="s", tz="UTC")
    cols = list(range(1, values.shape[1] + 1))
    with pd.HDFStore(path, "w") as s:
        s["data"] = pd.DataFrame(values, index=t, columns=cols)
        s["latlon"] = pd.DataFrame({"lat": np.full(len(cols), 51.53),
                                    "lon": np.full(len(cols), 12.93)}, index=cols)
    return path


def _net_yaml(tmp: Path, stations: list[dict], name: str = "net.yaml", **top) -> Path:
    p = tmp / name
    p.write_text(yaml.safe_dump({"id": "net", "site": "syn", "stations": stations, **top}))
    return p


def _track(tmp: Path, times, x, y, name: str = "track.csv") -> Path:
    p = tmp / name
    pd.DataFrame({"time_utc": times, "x_px": x, "y_px": y}).to_csv(p, index=False)
    return p


def _track_cmd(tmp: Path, track: Path, *extra: str) -> list[str]:
    (tmp / "site.yaml").write_text("id: skippd\nlatitude: 37.424107\nlongitude: -122.174199\n"
                                   "altitude_m: 30\n")
    return ["calibrate-track", str(track), "--site", str(tmp / "site.yaml"), "--image-size",
            "64", "64", *extra]


def _siting(tmp: Path, *, dt_s: float = 1, stations=("1", "2"), path: str = "hope.h5") -> list[str]:
    if path == "hope.h5":
        rng = np.random.default_rng(0)
        _hdf_hope(tmp / "hope.h5", 600 + 50 * rng.standard_normal((120, 3)))
    cfg = {"id": "study", "source": {"kind": "sensor_file", "path": path,
                                     "format": "hope-melpitz"},
           "sites": [{"id": f"p{k}", "stations": [s]} for k, s in enumerate(stations)],
           "power": {"capacity_kw": 1000}, "ramps": {"dt_s": dt_s},
           "study": {"percentiles": [99], "population": 8, "generations": 2,
                     "grid_check": False}}
    (tmp / "study.yaml").write_text(yaml.safe_dump(cfg))
    return ["siting", str(tmp / "study.yaml"), "--out", str(tmp / "out")]


def _no_module(name: str) -> Callable[[], str | None]:
    def req() -> str | None:
        import importlib.util

        return f"{name} is installed" if importlib.util.find_spec(name) else None

    return req


# ------------------------------------------------------------------------------------------------
# checks of what was stored
# ------------------------------------------------------------------------------------------------


def _archive(tmp: Path):
    from skycast.storage.archive import Archive

    return Archive(str(tmp / ARCHIVE), "r")


def stored_images(n: int, site: str = "syn", inst: str = "cam") -> Callable[[Path], None]:
    def check(tmp: Path) -> None:
        got = _archive(tmp).images(site, inst).sizes["time"]
        assert got == n, f"{got} images stored, expected {n}"

    return check


def stored_table(n_time: int, n_finite: int | None = None, var: str = "ghi",
                 network: str = "net") -> Callable[[Path], None]:
    def check(tmp: Path) -> None:
        ds = _archive(tmp).sensors("syn", network)
        assert ds.sizes["time"] == n_time, f"{ds.sizes['time']} times stored, expected {n_time}"
        if n_finite is not None:
            k = int(np.isfinite(ds[var].values).sum())
            assert k == n_finite, f"{k} finite {var} values stored, expected {n_finite}"

    return check


# ------------------------------------------------------------------------------------------------
# the cases
# ------------------------------------------------------------------------------------------------

CASES: list[Case] = []


def case(id: str, group: str, what: str, expect: str, match: str, names: str | None = None,
         check=None, data: bool = False, requires=None):  # noqa: A002 - a case id
    """Decorator registering ``build`` as a case."""

    def deco(build: Callable[[Path], list[str]]) -> Callable[[Path], list[str]]:
        CASES.append(Case(id, group, what, build, expect, match, names, check, data, requires))
        return build

    return deco


# -- images ---------------------------------------------------------------------------------------

@case("img-truncated-png", "images", "a PNG cut in half", "error",
      "truncated or corrupt image file", "cam_20240601_120100.png")
def _(tmp):
    src = _frames(tmp)
    _truncate(src / "cam_20240601_120100.png")
    return _images_cmd(tmp, src)


@case("img-truncated-png-skip", "images", "a PNG cut in half, --skip-bad", "quarantine",
      "truncated or corrupt image file", "cam_20240601_120100.png", check=stored_images(2))
def _(tmp):
    src = _frames(tmp)
    _truncate(src / "cam_20240601_120100.png")
    return _images_cmd(tmp, src, "--skip-bad")


@case("img-truncated-jpeg", "images", "a JPEG cut in half", "error",
      "truncated or corrupt image file", "cam_20240601_120000.jpg")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    _truncate(_jpg(src / "cam_20240601_120000.jpg"), 0.4)
    return _images_cmd(tmp, src)


@case("img-empty-file", "images", "a zero-byte .png", "error", "truncated or corrupt",
      "cam_20240601_120000.png")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    (src / "cam_20240601_120000.png").write_bytes(b"")
    return _images_cmd(tmp, src)


@case("img-not-an-image", "images", "a text file named .jpg", "error", "truncated or corrupt",
      "cam_20240601_120000.jpg")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    (src / "cam_20240601_120000.jpg").write_text("this is not a JPEG\n")
    return _images_cmd(tmp, src)


@case("img-wrong-size", "images", "an 80x60 image for a 64x48 camera", "error",
      "wrong image size 80x60 px, expected 64x48", "cam_20240601_120200.png")
def _(tmp):
    src = _frames(tmp)
    _png(src / "cam_20240601_120200.png", _rgb(shape=(60, 80)))
    return _images_cmd(tmp, src)


@case("img-wrong-size-skip", "images", "an 80x60 image, --skip-bad", "quarantine",
      "wrong image size 80x60 px", "cam_20240601_120200.png", check=stored_images(2))
def _(tmp):
    src = _frames(tmp)
    _png(src / "cam_20240601_120200.png", _rgb(shape=(60, 80)))
    return _images_cmd(tmp, src, "--skip-bad")


@case("img-16bit-colour", "images", "a 16-bit colour PNG for an 8-bit camera", "error",
      "wrong bit depth: 16-bit colour PNG", "cam_20240601_120000.png")
def _(tmp):
    import cv2

    src = tmp / "imgs"
    src.mkdir()
    cv2.imwrite(str(src / "cam_20240601_120000.png"),
                (_rgb().astype(np.uint16) * 256)[..., ::-1].copy())
    return _images_cmd(tmp, src)


@case("img-grey", "images", "a single-channel image for a colour camera", "error",
      "expected 3 colour channels", "cam_20240601_120000.png")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    _png(src / "cam_20240601_120000.png", _rgb()[..., 0])
    return _images_cmd(tmp, src)


@case("img-no-timestamp", "images", "a file name without a timestamp", "error",
      "no timestamp matching", "IMG_0001.png")
def _(tmp):
    src = _frames(tmp)
    _png(src / "IMG_0001.png")
    return _images_cmd(tmp, src)


@case("img-no-timestamp-skip", "images", "a file name without a timestamp, --skip-bad",
      "quarantine", "no timestamp matching", "IMG_0001.png", check=stored_images(3))
def _(tmp):
    src = _frames(tmp)
    _png(src / "IMG_0001.png")
    return _images_cmd(tmp, src, "--skip-bad")


@case("img-bad-timestamp", "images", "month 13 in a file name", "error",
      "unparseable timestamp '20241301_120000'", "cam_20241301_120000.png")
def _(tmp):
    src = _frames(tmp)
    _png(src / "cam_20241301_120000.png")
    return _images_cmd(tmp, src)


@case("img-dst-gap", "images", "a camera time in the spring daylight-saving gap", "error",
      "02:30:00 does not exist in time zone America/Los_Angeles", "cam_20240310_023000.png")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    _png(src / "cam_20240310_023000.png")
    return _images_cmd(tmp, src, site=SITE_YAML.replace("UTC+08:00", "America/Los_Angeles"))


@case("img-dst-fold", "images", "a camera time in the autumn daylight-saving fold", "error",
      "01:30:00 is ambiguous in time zone America/Los_Angeles", "cam_20241103_013000.png")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    _png(src / "cam_20241103_013000.png")
    return _images_cmd(tmp, src, site=SITE_YAML.replace("UTC+08:00", "America/Los_Angeles"))


@case("img-duplicate-time", "images", "a PNG and a JPEG with the same timestamp", "error",
      "duplicate timestamp 2024-06-01T04:00:00+00:00", "cam_20240601_120000")
def _(tmp):
    src = _frames(tmp, 1)
    _jpg(src / "cam_20240601_120000.jpg")
    return _images_cmd(tmp, src)


@case("img-late", "images", "an image older than the archive's last one (late data: added, "
      "read in time order)", "ok", "", "", check=stored_images(3))
def _(tmp):
    src = tmp / "first"
    src.mkdir()
    _png(src / "cam_20240601_120000.png")
    _png(src / "cam_20240601_120200.png")
    from typer.testing import CliRunner

    from skycast.flows.cli import app

    assert CliRunner().invoke(app, _images_cmd(tmp, src)).exit_code == 0
    late = tmp / "late"
    late.mkdir()
    _png(late / "cam_20240601_120100.png")
    return _images_cmd(tmp, late)


@case("img-late-skip", "images", "a late image, --skip-bad (added like any other)", "ok", "",
      "", check=stored_images(4))
def _(tmp):
    src = tmp / "first"
    src.mkdir()
    _png(src / "cam_20240601_120000.png")
    _png(src / "cam_20240601_120200.png")
    from typer.testing import CliRunner

    from skycast.flows.cli import app

    assert CliRunner().invoke(app, _images_cmd(tmp, src)).exit_code == 0
    late = tmp / "late"
    late.mkdir()
    _png(late / "cam_20240601_120100.png")
    _png(late / "cam_20240601_120300.png")
    return _images_cmd(tmp, late, "--skip-bad")


def _no_empty_slot(n: int) -> Callable[[Path], None]:
    def check(tmp: Path) -> None:
        a = _archive(tmp)
        assert a.images("syn", "cam").sizes["time"] == n == a.image_times("syn", "cam").size

    return check


@case("img-truncated-among-stored-skip", "images",
      "a PNG cut in half among new images for a stored cube, --skip-bad (no empty slot kept)",
      "quarantine", "truncated or corrupt image file", "cam_20240601_120400.png",
      check=_no_empty_slot(4))
def _(tmp):
    from typer.testing import CliRunner

    from skycast.flows.cli import app

    first = _frames(tmp, 2)
    assert CliRunner().invoke(app, _images_cmd(tmp, first)).exit_code == 0
    more = tmp / "more"
    more.mkdir()
    for k, m in enumerate((3, 4, 5)):
        _png(more / f"cam_20240601_12{m:02d}00.png", _rgb(k))
    _truncate(more / "cam_20240601_120400.png")
    return _images_cmd(tmp, more, "--skip-bad")


@case("img-empty-folder", "images", "a folder with no images", "error", "no image files",
      "imgs")
def _(tmp):
    (tmp / "imgs").mkdir()
    (tmp / "imgs" / "notes.txt").write_text("x")
    return _images_cmd(tmp, tmp / "imgs")


@case("img-source-missing", "images", "a source folder that does not exist", "usage",
      "does not exist", "'source'")
def _(tmp):
    return _images_cmd(tmp, tmp / "nope")


@case("img-npy-truncated", "images", "a truncated raw .npy frame", "error",
      "corrupt or truncated .npy file", "usi_20240601_120000.npy")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    np.save(src / "usi_20240601_120000.npy", np.zeros((24, 32), np.uint16))
    _truncate(src / "usi_20240601_120000.npy", 0.6)
    return _images_cmd(tmp, src, inst=USI_YAML)


@case("img-raw-over-full-scale", "images", "a 12-bit raw frame holding 5000", "error",
      "value 5000 exceeds the 12-bit full scale 4095", "usi_20240601_120000.npy")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    np.save(src / "usi_20240601_120000.npy", np.full((24, 32), 5000, np.uint16))
    return _images_cmd(tmp, src, inst=USI_YAML)


@case("img-raw-rgb", "images", "an 8-bit RGB PNG for a raw Bayer camera", "error",
      "expected a single-channel raw Bayer frame", "usi_20240601_120000.png")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    _png(src / "usi_20240601_120000.png", _rgb(shape=(24, 32)))
    return _images_cmd(tmp, src, inst=USI_YAML)


@case("img-exif-missing", "images", "EXIF timing and a JPEG without EXIF", "error",
      "no EXIF DateTimeOriginal", "IMG_0001.jpg")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    _jpg(src / "IMG_0001.jpg")
    return _images_cmd(tmp, src, inst=INST_YAML + "time_source: exif\n")


@case("img-exif-clock-backwards", "images", "EXIF times going backwards in file order",
      "error", "camera clock went backwards", "IMG_0002.jpg")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    _jpg(src / "IMG_0001.jpg", exif={"time": "2024:05:01 10:00:00"})
    _jpg(src / "IMG_0002.jpg", exif={"time": "2024:05:01 09:00:00"})
    return _images_cmd(tmp, src, inst=INST_YAML + "time_source: exif\n")


@case("img-exif-bad-time", "images", "an EXIF DateTimeOriginal that is not a time", "error",
      "unparseable EXIF DateTimeOriginal", "IMG_0001.jpg")
def _(tmp):
    src = tmp / "imgs"
    src.mkdir()
    _jpg(src / "IMG_0001.jpg", exif={"time": "2024:13:45 99:00:00"})
    return _images_cmd(tmp, src, inst=INST_YAML + "time_source: exif\n")


# -- exposure brackets ---------------------------------------------------------------------------

@case("brk-missing-exposure", "brackets", "a bracket without its 'med' exposure", "error",
      "is missing exposure(s) ['med']", "cam_20240601_120000_low.jpg")
def _(tmp):
    b = _bracket(tmp / "imgs", "2024-06-01 12:00:00")
    b["med"].unlink()
    return _images_cmd(tmp, tmp / "imgs", inst=BRACKET_YAML)


@case("brk-missing-exposure-skip", "brackets", "a bracket without 'med', --skip-bad",
      "quarantine", "is missing exposure(s) ['med']", "cam_20240601_120100_low.jpg",
      check=stored_images(1))
def _(tmp):
    _bracket(tmp / "imgs", "2024-06-01 12:00:00")
    _bracket(tmp / "imgs", "2024-06-01 12:01:00")["med"].unlink()
    return _images_cmd(tmp, tmp / "imgs", "--skip-bad", inst=BRACKET_YAML)


@case("brk-member-bad-timestamp", "brackets", "one exposure's file name has a garbled time",
      "error", "unparseable timestamp '20240601_126100'", "cam_20240601_126100_med.jpg")
def _(tmp):
    b = _bracket(tmp / "imgs", "2024-06-01 12:01:00")
    b["med"].rename(tmp / "imgs" / "cam_20240601_126100_med.jpg")
    return _images_cmd(tmp, tmp / "imgs", inst=BRACKET_YAML)


@case("brk-member-bad-timestamp-skip", "brackets",
      "one exposure's file name has a garbled time, --skip-bad", "quarantine",
      "has that exposure but its timestamp was refused", "cam_20240601_126100_med.jpg",
      check=stored_images(1))
def _(tmp):
    _bracket(tmp / "imgs", "2024-06-01 12:00:00")
    b = _bracket(tmp / "imgs", "2024-06-01 12:01:00")
    b["med"].rename(tmp / "imgs" / "cam_20240601_126100_med.jpg")
    return _images_cmd(tmp, tmp / "imgs", "--skip-bad", inst=BRACKET_YAML)


@case("brk-member-no-timestamp", "brackets", "one exposure's file name has no time", "error",
      "no timestamp matching", "cam_med.jpg")
def _(tmp):
    b = _bracket(tmp / "imgs", "2024-06-01 12:01:00")
    b["med"].rename(tmp / "imgs" / "cam_med.jpg")
    return _images_cmd(tmp, tmp / "imgs", inst=BRACKET_YAML)


@case("brk-duplicate-exposure", "brackets", "two 'med' files for one time", "error",
      "for exposure 'med'", "cam_20240601_120000_med")
def _(tmp):
    b = _bracket(tmp / "imgs", "2024-06-01 12:00:00")
    _png(b["med"].with_suffix(".png"))
    return _images_cmd(tmp, tmp / "imgs", inst=BRACKET_YAML)


@case("brk-unknown-label", "brackets", "an exposure label the camera does not have", "error",
      "unknown exposure label 'xhigh'", "cam_20240601_120000_xhigh.jpg")
def _(tmp):
    b = _bracket(tmp / "imgs", "2024-06-01 12:00:00")
    _jpg(b["high"].with_name("cam_20240601_120000_xhigh.jpg"))
    return _images_cmd(tmp, tmp / "imgs", inst=BRACKET_YAML)


@case("brk-member-wrong-size", "brackets", "one exposure 80x60 in a 64x48 bracket", "error",
      "wrong image size 80x60 px", "cam_20240601_120000_med.jpg")
def _(tmp):
    b = _bracket(tmp / "imgs", "2024-06-01 12:00:00")
    _jpg(b["med"], _rgb(shape=(60, 80)), exif={"exposure": 0.01})
    return _images_cmd(tmp, tmp / "imgs", inst=BRACKET_YAML)


@case("brk-member-truncated", "brackets", "one exposure cut short", "error",
      "truncated or corrupt image file", "cam_20240601_120000_high.jpg")
def _(tmp):
    b = _bracket(tmp / "imgs", "2024-06-01 12:00:00")
    _truncate(b["high"], 0.4)
    return _images_cmd(tmp, tmp / "imgs", inst=BRACKET_YAML)


@case("brk-member-truncated-skip", "brackets", "one exposure cut short, --skip-bad",
      "quarantine", "truncated or corrupt image file", "cam_20240601_120100_high.jpg",
      check=stored_images(1))
def _(tmp):
    _bracket(tmp / "imgs", "2024-06-01 12:00:00")
    _truncate(_bracket(tmp / "imgs", "2024-06-01 12:01:00")["high"], 0.4)
    return _images_cmd(tmp, tmp / "imgs", "--skip-bad", inst=BRACKET_YAML)


@case("brk-exif-exposure-mismatch", "brackets", "EXIF says 1 s for the 0.01 s exposure",
      "error", "EXIF exposure time 1 s differs from the configured 0.01 s",
      "cam_20240601_120000_med.jpg")
def _(tmp):
    b = _bracket(tmp / "imgs", "2024-06-01 12:00:00")
    _jpg(b["med"], exif={"exposure": 1.0})
    return _images_cmd(tmp, tmp / "imgs", inst=BRACKET_YAML)


# -- sensor CSV ------------------------------------------------------------------------------------

CSV_TZ = ("--timezone", "UTC")


@case("csv-no-header", "sensors-csv", "a CSV without its header row", "error",
      "no header row", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "2020-06-01T12:00:00Z,600,603,606\n"
                                       "2020-06-01T12:01:00Z,601,604,607\n"))


@case("csv-empty", "sensors-csv", "an empty CSV", "error", "empty file", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, ""))


@case("csv-header-only", "sensors-csv", "a header and no rows", "error", "no records",
      "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "time,st1,st2\n"))


@case("csv-one-column", "sensors-csv", "a time column and no station column", "error",
      "needs a time column and at least one station column", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "time\n2020-06-01T12:00:00Z\n"))


@case("csv-duplicate-column", "sensors-csv", "two columns named st1", "error",
      "duplicate column name(s) ['st1']", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "time,st1,st1\n2020-06-01T12:00:00Z,1,2\n"))


@case("csv-naive-no-zone", "sensors-csv", "timestamps without offset and no --timezone",
      "error", "have no UTC offset", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows(start="2020-06-01T12:00:00")))


@case("csv-naive-with-zone", "sensors-csv", "naive timestamps with --timezone Asia/Singapore",
      "ok", "", check=stored_table(5, 10))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows(start="2020-06-01T12:00:00")), "--timezone",
                        "Asia/Singapore")


@case("csv-unknown-zone", "sensors-csv", "--timezone Mars/Olympus", "usage",
      "unknown time zone 'Mars/Olympus'", "--timezone")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows(start="2020-06-01T12:00:00")), "--timezone",
                        "Mars/Olympus")


@case("csv-dst-gap", "sensors-csv", "a local time in the daylight-saving gap", "error",
      "2020-03-29 02:30:00 does not exist in time zone Europe/Berlin", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "time,st1\n2020-03-29T01:30:00,100\n"
                                       "2020-03-29T02:30:00,110\n2020-03-29T03:30:00,120\n"),
                        "--timezone", "Europe/Berlin")


@case("csv-dst-fold", "sensors-csv", "a local time in the daylight-saving fold", "error",
      "2020-10-25 02:30:00 is ambiguous in time zone Europe/Berlin", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "time,st1\n2020-10-25T01:30:00,100\n"
                                       "2020-10-25T02:30:00,110\n"), "--timezone",
                        "Europe/Berlin")


@case("csv-mixed-offsets", "sensors-csv", "some timestamps with an offset, some without",
      "error", "mix values with and without a UTC offset", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "time,st1\n2020-06-01T12:00:00Z,100\n"
                                       "2020-06-01T12:01:00,110\n"), *CSV_TZ)


@case("csv-bad-timestamp", "sensors-csv", "a row whose timestamp is 'not-a-time'", "error",
      "unparseable timestamp 'not-a-time' in column 'time', line 4", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 3, 0, "not-a-time")))


@case("csv-bad-timestamp-skip", "sensors-csv", "a row whose timestamp is 'not-a-time', "
      "--skip-bad", "quarantine", "unparseable timestamp 'not-a-time'", "pyr.csv",
      check=stored_table(4, 8))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 3, 0, "not-a-time")), "--skip-bad")


@case("csv-all-timestamps-bad-skip", "sensors-csv", "no parseable timestamp at all, --skip-bad",
      "error", "unparseable timestamp", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "time,st1\nyesterday,1\ntoday,2\n"), "--skip-bad")


@case("csv-empty-timestamp", "sensors-csv", "a row with an empty timestamp", "error",
      "unparseable timestamp '' in column 'time', line 3", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 2, 0, "")))


@case("csv-duplicate-time", "sensors-csv", "a repeated timestamp", "error",
      "duplicate timestamp 2020-06-01T12:01:00Z", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 3, 0, "2020-06-01T12:01:00Z")))


@case("csv-duplicate-time-skip", "sensors-csv", "a repeated timestamp, --skip-bad",
      "quarantine", "duplicate timestamp 2020-06-01T12:01:00Z", "pyr.csv",
      check=stored_table(4, 8))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 3, 0, "2020-06-01T12:01:00Z")),
                        "--skip-bad")


@case("csv-backwards", "sensors-csv", "a timestamp earlier than the one before", "error",
      "clock goes backwards at 2020-06-01T11:00:00Z", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 3, 0, "2020-06-01T11:00:00Z")))


@case("csv-backwards-skip", "sensors-csv", "a backward timestamp, --skip-bad", "quarantine",
      "clock goes backwards at 2020-06-01T11:00:00Z", "pyr.csv", check=stored_table(4, 8))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 3, 0, "2020-06-01T11:00:00Z")),
                        "--skip-bad")


@case("csv-nan", "sensors-csv", "an empty value cell", "error",
      "NaN value in 'ghi' at 2020-06-01T12:02:00Z, station st2", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 3, 2, "")))


@case("csv-nan-skip", "sensors-csv", "an empty value cell, --skip-bad", "quarantine",
      "NaN value in 'ghi' at 2020-06-01T12:02:00Z, station st2", "pyr.csv",
      check=stored_table(5, 9))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 3, 2, "")), "--skip-bad")


@case("csv-non-numeric", "sensors-csv", "a value 'abc'", "error",
      "non-numeric value 'abc' in column 'st1', line 3", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 2, 1, "abc")))


@case("csv-non-numeric-skip", "sensors-csv", "a value 'abc', --skip-bad", "quarantine",
      "non-numeric value 'abc' in column 'st1'", "pyr.csv", check=stored_table(5, 9))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 2, 1, "abc")), "--skip-bad")


@case("csv-5000", "sensors-csv", "GHI of 5000 W m-2", "error",
      "irradiance above the physical limit", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 4, 1, "5000")))


@case("csv-5000-skip", "sensors-csv", "GHI of 5000 W m-2, --skip-bad", "quarantine",
      "irradiance above the physical limit 2091 W m-2 (1.5 x extraterrestrial 1327 W m-2 "
      "+ 100, BSRN) in 'ghi' at 2020-06-01T12:03:00Z, station st1", "pyr.csv",
      check=stored_table(5, 9))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 4, 1, "5000")), "--skip-bad")


@case("csv-2300", "sensors-csv", "GHI of 2300 W m-2 (above 1.5 S_a + 100 in January)",
      "error", "irradiance above the physical limit 2221 W m-2", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(start="2020-01-03T12:00:00Z"), 2, 1,
                                            "2300")))


@case("csv-inf", "sensors-csv", "an infinite GHI", "error",
      "infinite value in 'ghi' at 2020-06-01T12:01:00Z, station st2", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 2, 2, "inf")))


@case("csv-inf-skip", "sensors-csv", "an infinite GHI, --skip-bad", "quarantine",
      "infinite value in 'ghi'", "pyr.csv", check=stored_table(5, 9))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 2, 2, "inf")), "--skip-bad")


@case("csv-minus-inf", "sensors-csv", "a GHI of -inf", "error", "infinite value in 'ghi'",
      "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 2, 2, "-inf")))


@case("csv-minus-300", "sensors-csv", "a GHI of -300 W m-2", "error",
      "irradiance below -20 W m-2 in 'ghi' at 2020-06-01T12:00:00Z, station st1", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 1, 1, "-300")))


@case("csv-night-offset", "sensors-csv", "a night-time GHI of -10 W m-2 (thermal offset)", "ok",
      "", check=stored_table(5, 10))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(), 1, 1, "-10")))


@case("csv-dni-over-limit", "sensors-csv", "a DNI of 1500 W m-2 (above S_a)", "error",
      "irradiance above the physical limit 1327 W m-2 (1 x extraterrestrial 1327 W m-2 + 0, "
      "BSRN) in 'dni'", "pyr.csv")
def _(tmp):
    net = _net_yaml(tmp, [{"id": "nip", "variable": "dni", "units": "W m-2",
                           "source_column": "st1"}])
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(stations=("st1",)), 2, 1, "1500")),
                        "--network-config", str(net))


@case("csv-percent-over-100", "sensors-csv", "an opaque-cloud percentage of 150", "error",
      "percentage outside 0-100 in 'opaque_cloud_percent'", "pyr.csv")
def _(tmp):
    net = _net_yaml(tmp, [{"id": "tsi", "variable": "opaque_cloud_percent", "units": "%",
                           "source_column": "st1"}])
    return _sensors_cmd(tmp, _csv(tmp, _set(_rows(value=40, stations=("st1",)), 2, 1, "150")),
                        "--network-config", str(net))


@case("csv-not-utf8", "sensors-csv", "a Latin-1 CSV (station 'Zürich')", "error",
      "not a UTF-8 text file", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "time,Zürich\n2020-06-01T12:00:00Z,1\n",
                                  encoding="latin-1"))


@case("csv-binary", "sensors-csv", "random bytes named .csv", "error", "pyr.csv", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, np.random.default_rng(1).bytes(400)))


@case("csv-network-column-missing", "sensors-csv", "a network config naming a missing column",
      "error", "column 'GHI_9' of station p9 not in the file", "pyr.csv")
def _(tmp):
    net = _net_yaml(tmp, [{"id": "p9", "variable": "ghi", "units": "W m-2",
                           "source_column": "GHI_9"}])
    return _sensors_cmd(tmp, _csv(tmp, _rows()), "--network-config", str(net))


@case("csv-network-zone", "sensors-csv", "naive times with the network config's timezone",
      "ok", "", check=stored_table(5, 5))
def _(tmp):
    net = _net_yaml(tmp, [{"id": "st1", "variable": "ghi", "units": "W m-2"}],
                    timezone="Asia/Singapore")
    return _sensors_cmd(tmp, _csv(tmp, _rows(start="2020-06-01T12:00:00", stations=("st1",))),
                        "--network-config", str(net))


@case("csv-option-window", "sensors-csv", "--window on a CSV file", "error",
      "option(s) window do not apply to csv files", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows()), "--window", "a")


@case("csv-folder", "sensors-csv", "a folder given as the sensor file", "usage",
      "is a directory", "'files'")
def _(tmp):
    (tmp / "d.csv").mkdir()
    return _sensors_cmd(tmp, tmp / "d.csv")


@case("csv-missing", "sensors-csv", "a sensor file that does not exist", "usage",
      "does not exist", "'files'")
def _(tmp):
    return _sensors_cmd(tmp, tmp / "none.csv")


@case("sens-format-unknown", "sensors-format", "--format grib", "usage",
      "'grib' is not one of 'auto', 'csv'", "--format")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows()), "--format", "grib")


@case("sens-format-undetectable", "sensors-format", "a file no format matches", "error",
      "cannot tell the sensor-file format; pass --format", "odd.xyz")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "just words\n", name="odd.xyz"))


@case("sens-format-wrong", "sensors-format", "a CSV read as --format arm", "error",
      "not a readable netCDF file", "pyr.csv")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows()), "--format", "arm")


# -- MIDC, SRML, SURFRAD (pvlib formats, real files damaged) ---------------------------------------

MIDC = "pvlib-tests/midc_20181014.txt"
MIDC_RAW = "pvlib-tests/midc_raw_20181018.txt"


@case("midc-truncated", "sensors-midc", "a MIDC file cut in the middle of a line", "error",
      "midc_20181014.txt", "midc_20181014.txt", data=True)
def _(tmp):
    f = _real(tmp, MIDC)
    f.write_text(f.read_text()[: 40_003])
    return _sensors_cmd(tmp, f)


@case("midc-bad-time", "sensors-midc", "a MIDC time 25:61", "error",
      "not a MIDC file or unparseable MIDC timestamps", "midc_20181014.txt", data=True)
def _(tmp):
    f = _edit_lines(_real(tmp, MIDC), lambda ls: [ls[0], ls[1].replace("00:00", "25:61"),
                                                  *ls[2:]])
    return _sensors_cmd(tmp, f)


@case("midc-unknown-zone", "sensors-midc", "a MIDC time column named XYZ", "error",
      "midc_20181014.txt", "midc_20181014.txt", data=True)
def _(tmp):
    f = _edit_lines(_real(tmp, MIDC), lambda ls: [ls[0].replace(",MST,", ",XYZ,"), *ls[1:]])
    return _sensors_cmd(tmp, f, "--format", "midc")


@case("midc-duplicate-line", "sensors-midc", "a MIDC line repeated", "error",
      "duplicate timestamp 2018-10-14T07:10:00Z", "midc_20181014.txt", data=True)
def _(tmp):
    f = _edit_lines(_real(tmp, MIDC), lambda ls: [*ls[:12], ls[11], *ls[12:]])
    return _sensors_cmd(tmp, f)


@case("midc-duplicate-line-skip", "sensors-midc", "a MIDC line repeated, --skip-bad",
      "quarantine", "duplicate timestamp 2018-10-14T07:10:00Z", "midc_20181014.txt",
      check=stored_table(1440), data=True)
def _(tmp):
    f = _edit_lines(_real(tmp, MIDC), lambda ls: [*ls[:12], ls[11], *ls[12:]])
    return _sensors_cmd(tmp, f, "--skip-bad")


def _midc_value(ls: list[str], row: int, value: str) -> list[str]:
    p = ls[row].split(",")
    p[2] = value
    return [*ls[:row], ",".join(p), *ls[row + 1:]]


@case("midc-5000", "sensors-midc", "a MIDC GHI of 5000 W m-2", "error",
      "irradiance above the physical limit", "midc_20181014.txt", data=True)
def _(tmp):
    return _sensors_cmd(tmp, _edit_lines(_real(tmp, MIDC), lambda ls: _midc_value(ls, 700,
                                                                                  "5000")))


@case("midc-5000-skip", "sensors-midc", "a MIDC GHI of 5000 W m-2, --skip-bad", "quarantine",
      "irradiance above the physical limit", "midc_20181014.txt",
      check=stored_table(1440, 1439), data=True)
def _(tmp):
    return _sensors_cmd(tmp, _edit_lines(_real(tmp, MIDC), lambda ls: _midc_value(ls, 700,
                                                                                  "5000")),
                        "--skip-bad")


@case("midc-inf", "sensors-midc", "a MIDC GHI of inf", "error", "infinite value in 'ghi'",
      "midc_20181014.txt", data=True)
def _(tmp):
    return _sensors_cmd(tmp, _edit_lines(_real(tmp, MIDC), lambda ls: _midc_value(ls, 700,
                                                                                  "inf")))


@case("midc-missing-code", "sensors-midc", "MIDC values -7999 (the format's missing code)", "ok",
      "", check=stored_table(1440, 1437), data=True)
def _(tmp):
    return _sensors_cmd(tmp, _edit_lines(_real(tmp, MIDC), lambda ls: _midc_value(
        _midc_value(_midc_value(ls, 10, "-7999"), 11, "-7999"), 12, "-7999")))


@case("midc-no-irradiance", "sensors-midc", "a MIDC file without irradiance columns", "error",
      "no irradiance column ([W/m^2]) in the MIDC file", "midc_20181014.txt", data=True)
def _(tmp):
    f = _edit_lines(_real(tmp, MIDC), lambda ls: [ls[0].replace("[W/m^2]", "[mV]"), *ls[1:]])
    return _sensors_cmd(tmp, f)


@case("midc-raw-truncated", "sensors-midc", "a raw MIDC file cut after its header", "error",
      "midc_raw_20181018.txt", "midc_raw_20181018.txt", data=True)
def _(tmp):
    f = _real(tmp, MIDC_RAW)
    f.write_text(f.read_text().splitlines()[0] + "\n0,2018,291,0,-0.41\n")
    return _sensors_cmd(tmp, f)


@case("srml-truncated", "sensors-srml", "an SRML file cut inside its header", "error",
      "not an SRML file", "SRML-day-EUPO1801.txt", data=True)
def _(tmp):
    f = _real(tmp, "pvlib-tests/SRML-day-EUPO1801.txt")
    f.write_text(f.read_text()[:30])
    return _sensors_cmd(tmp, f)


@case("srml-5000", "sensors-srml", "an SRML GHI of 5000 W m-2", "error",
      "irradiance above the physical limit", "SRML-day-EUPO1801.txt", data=True)
def _(tmp):
    def edit(ls):
        p = ls[700].split("\t")
        p[2] = "5000"
        return [*ls[:700], "\t".join(p), *ls[701:]]

    return _sensors_cmd(tmp, _edit_lines(_real(tmp, "pvlib-tests/SRML-day-EUPO1801.txt"), edit))


@case("surfrad-truncated", "sensors-surfrad", "a SURFRAD file of one header line", "error",
      "not a SURFRAD file", "surfrad-slv16001.dat", data=True)
def _(tmp):
    f = _real(tmp, "pvlib-tests/surfrad-slv16001.dat")
    f.write_text(f.read_text().splitlines()[0] + "\n")
    return _sensors_cmd(tmp, f)


@case("surfrad-5000", "sensors-surfrad", "a SURFRAD GHI of 5000 W m-2", "error",
      "irradiance above the physical limit", "surfrad-slv16001.dat", data=True)
def _(tmp):
    def edit(ls):
        p = ls[700].split()
        p[8] = "5000.0"
        return [*ls[:700], " " + " ".join(p), *ls[701:]]

    return _sensors_cmd(tmp, _edit_lines(_real(tmp, "pvlib-tests/surfrad-slv16001.dat"), edit))


@case("surfrad-5000-skip", "sensors-surfrad", "a SURFRAD GHI of 5000 W m-2, --skip-bad",
      "quarantine", "irradiance above the physical limit", "surfrad-slv16001.dat",
      check=stored_table(1440), data=True)
def _(tmp):
    def edit(ls):
        p = ls[700].split()
        p[8] = "5000.0"
        return [*ls[:700], " " + " ".join(p), *ls[701:]]

    return _sensors_cmd(tmp, _edit_lines(_real(tmp, "pvlib-tests/surfrad-slv16001.dat"), edit),
                        "--skip-bad")


# -- ARM netCDF ------------------------------------------------------------------------------------

ARM = "arm/sgpsirsE13.b1.20190101.000000.cdf"


@case("arm-truncated", "sensors-arm", "an ARM netCDF file cut in half", "error",
      "truncated or corrupt netCDF file", "sgpsirsE13.b1.20190101.000000.cdf", data=True)
def _(tmp):
    return _sensors_cmd(tmp, _truncate(_real(tmp, ARM)))


@case("arm-truncated-skip", "sensors-arm", "an ARM file cut in half, --skip-bad (no rows go in)",
      "error", "truncated or corrupt netCDF file", "sgpsirsE13.b1.20190101.000000.cdf",
      data=True)
def _(tmp):
    return _sensors_cmd(tmp, _truncate(_real(tmp, ARM)), "--skip-bad")


@case("arm-header-only", "sensors-arm", "an ARM file cut inside its header", "error",
      "sgpsirsE13.b1.20190101.000000.cdf", "sgpsirsE13.b1.20190101.000000.cdf", data=True)
def _(tmp):
    return _sensors_cmd(tmp, _truncate(_real(tmp, ARM), 0.02))


@case("arm-not-netcdf", "sensors-arm", "a text file named .cdf", "error",
      "not a readable netCDF file", "x.cdf")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, "not netcdf\n", name="x.cdf"))


@case("arm-no-variables", "sensors-arm", "a netCDF file without ARM variables", "error",
      "none of the ARM variables", "other.nc")
def _(tmp):
    import xarray as xr

    xr.Dataset({"temp": ("time", [1.0, 2.0])},
               coords={"time": pd.date_range("2020-01-01", periods=2, freq="min")}
               ).to_netcdf(tmp / "other.nc")
    return _sensors_cmd(tmp, tmp / "other.nc")


@case("arm-qc-masked", "sensors-arm", "an ARM file with QC-flagged values", "ok", "",
      check=stored_table(1440), data=True)
def _(tmp):
    return _sensors_cmd(tmp, _real(tmp, ARM))


# -- HDF5 (HOPE-Melpitz, PV plant) -----------------------------------------------------------------

@case("hdf-garbage", "sensors-hdf5", "random bytes named .h5", "error",
      "not a readable HDF5/pandas file", "x.h5")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, np.random.default_rng(2).bytes(300), name="x.h5"))


@case("hdf-unknown-keys", "sensors-hdf5", "an HDFStore with unknown keys", "error",
      "match no known sensor layout", "x.h5")
def _(tmp):
    with pd.HDFStore(tmp / "x.h5", "w") as s:
        s["other"] = pd.DataFrame({"a": [1.0]})
    return _sensors_cmd(tmp, tmp / "x.h5")


@case("hope-nan", "sensors-hdf5", "a NaN in a HOPE-Melpitz-layout file", "error",
      "NaN value in 'ghi' at 2013-09-08T09:15:05Z, station 2", "hope.h5")
def _(tmp):
    v = np.full((10, 3), 500.0)
    v[5, 1] = np.nan
    return _sensors_cmd(tmp, _hdf_hope(tmp / "hope.h5", v))


@case("hope-nan-skip", "sensors-hdf5", "a NaN in a HOPE-Melpitz-layout file, --skip-bad",
      "quarantine", "NaN value in 'ghi' at 2013-09-08T09:15:05Z, station 2", "hope.h5",
      check=stored_table(10, 29))
def _(tmp):
    v = np.full((10, 3), 500.0)
    v[5, 1] = np.nan
    return _sensors_cmd(tmp, _hdf_hope(tmp / "hope.h5", v), "--skip-bad")


@case("hope-5000-skip", "sensors-hdf5", "GHI 5000 W m-2 in a HOPE-Melpitz-layout file, "
      "--skip-bad", "quarantine", "irradiance above the physical limit", "hope.h5",
      check=stored_table(10, 29))
def _(tmp):
    v = np.full((10, 3), 500.0)
    v[3, 0] = 5000.0
    return _sensors_cmd(tmp, _hdf_hope(tmp / "hope.h5", v), "--skip-bad")


@case("hope-option-timezone", "sensors-hdf5", "--timezone on a HOPE-Melpitz file (UTC)",
      "error", "option(s) timezone do not apply to hope-melpitz files", "hope.h5")
def _(tmp):
    return _sensors_cmd(tmp, _hdf_hope(tmp / "hope.h5", np.full((4, 2), 500.0)), "--timezone",
                        "UTC")


@case("pv-window-unknown", "sensors-hdf5", "a PV-plant window that does not exist", "error",
      "no window 'z'", "sample_plant_1.h5", data=True)
def _(tmp):
    return _sensors_cmd(tmp, _real(tmp, "pv-plant/sample_plant_1.h5"), "--window", "z")


@case("pv-nan", "sensors-hdf5", "the PV plant's missing combiner-box values", "error",
      "NaN value in 'current'", "sample_plant_1.h5", data=True)
def _(tmp):
    return _sensors_cmd(tmp, _real(tmp, "pv-plant/sample_plant_1.h5"), "--window", "e")


@case("pv-nan-skip", "sensors-hdf5", "the PV plant's missing values, --skip-bad", "quarantine",
      "NaN value in 'current'", "sample_plant_1.h5",
      check=stored_table(361, 361 * 221 - 3, var="current"),
      data=True)
def _(tmp):
    return _sensors_cmd(tmp, _real(tmp, "pv-plant/sample_plant_1.h5"), "--window", "e",
                        "--skip-bad")


# -- configuration files ---------------------------------------------------------------------------

@case("cfg-not-utf8", "configs", "a site config saved as Latin-1", "error",
      "not UTF-8 text", "site.yaml")
def _(tmp):
    cmd = _images_cmd(tmp, _frames(tmp, 1))
    (tmp / "site.yaml").write_bytes((SITE_YAML + "name: Zürich\n").encode("latin-1"))
    return cmd


@case("cfg-folder", "configs", "a site config path that is a folder", "usage",
      "is a folder", "--site-config")
def _(tmp):
    cmd = _images_cmd(tmp, _frames(tmp, 1))
    (tmp / "site.yaml").unlink()
    (tmp / "site.yaml").mkdir()
    return cmd


@case("cfg-missing", "configs", "an instrument config that does not exist", "usage",
      "no such file", "--instrument-config")
def _(tmp):
    cmd = _images_cmd(tmp, _frames(tmp, 1))
    (tmp / "inst.yaml").unlink()
    return cmd


@case("cfg-bad-yaml", "configs", "a config that is not YAML", "error", "not valid YAML",
      "inst.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), inst="id: [unclosed\n")


@case("cfg-empty", "configs", "an empty config file", "error", "empty configuration",
      "inst.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), inst="")


@case("cfg-list", "configs", "a config holding a list", "error", "expected a mapping",
      "inst.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), inst="- 1\n- 2\n")


@case("cfg-unknown-key", "configs", "a misspelt key", "error", "unknown key 'exposure_tmes_s'",
      "inst.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), inst=INST_YAML + "exposure_tmes_s: [0.1]\n")


@case("cfg-bad-latitude", "configs", "latitude 95", "error", "field 'latitude'", "site.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), site=SITE_YAML.replace("1.35", "95"))


@case("cfg-unknown-zone", "configs", "camera_timezone Mars/Olympus", "error",
      "unknown time zone 'Mars/Olympus'", "site.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), site=SITE_YAML.replace("UTC+08:00", "Mars/Olympus"))


@case("cfg-site-id-dotdot", "configs", "site id '..'", "error", "is not a safe name",
      "site.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), site=SITE_YAML.replace("id: syn", "id: '..'"))


@case("cfg-instrument-id-slash", "configs", "instrument id 'a/../b'", "error",
      "is not a safe name", "inst.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), inst=INST_YAML.replace("id: cam", "id: a/../b"))


@case("cfg-network-station-id", "configs", "a network config with station id 'x/../y'",
      "error", "is not a safe name", "net.yaml")
def _(tmp):
    net = _net_yaml(tmp, [{"id": "x/../y", "variable": "ghi", "units": "W m-2"}])
    return _sensors_cmd(tmp, _csv(tmp, _rows()), "--network-config", str(net))


@case("cfg-bad-regex", "configs", "an invalid filename_time_regex", "error",
      "invalid regular expression", "inst.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), inst=INST_YAML.replace(
        "'(?P<ts>\\d{8}_\\d{6})'", "'(?P<ts>[0-9'"))


@case("cfg-exposure-labels", "configs", "three labels for two exposure times", "error",
      "exposure_labels has 3 entries but exposure_times_s has 2", "inst.yaml")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), inst=BRACKET_YAML.replace(
        "[0.001, 0.01, 0.1]", "[0.001, 0.01]"))


# -- sun tracks (calibrate-track) ------------------------------------------------------------------

T40 = pd.date_range("2017-05-20 15:00", periods=40, freq="10min", tz="UTC").strftime(
    "%Y-%m-%dT%H:%M:%SZ")


@case("trk-identical", "tracks", "40 identical rows", "error", "appears twice", "track.csv")
def _(tmp):
    return _track_cmd(tmp, _track(tmp, [T40[0]] * 40, [30.0] * 40, [20.0] * 40), "--json")


@case("trk-motionless", "tracks", "40 times, the same pixel", "error",
      "the sun does not move", "track.csv")
def _(tmp):
    return _track_cmd(tmp, _track(tmp, T40, [30.0] * 40, [20.0] * 40), "--json")


@case("trk-empty", "tracks", "an empty track file", "error", "empty file", "track.csv")
def _(tmp):
    (tmp / "track.csv").write_text("")
    return _track_cmd(tmp, tmp / "track.csv")


@case("trk-header-only", "tracks", "a header and no rows", "error", "no rows", "track.csv")
def _(tmp):
    (tmp / "track.csv").write_text("time_utc,x_px,y_px\n")
    return _track_cmd(tmp, tmp / "track.csv")


@case("trk-too-short", "tracks", "five sun positions", "error",
      "only 5 valid sun positions", "track.csv")
def _(tmp):
    return _track_cmd(tmp, _track(tmp, T40[:5], np.arange(5.0), np.arange(5.0)))


@case("trk-night", "tracks", "40 positions all at night (not 'the opposite handedness')",
      "error", "the sun is below the horizon at every one of the 40 track times", "track.csv")
def _(tmp):
    night = pd.date_range("2017-05-20T08:00:00Z", periods=40, freq="5min")
    ang = np.linspace(0, np.pi, 40)
    return _track_cmd(tmp, _track(tmp, night.strftime("%Y-%m-%dT%H:%M:%SZ"),
                                  32 + 20 * np.cos(ang), 32 + 20 * np.sin(ang)))


@case("trk-all-nan", "tracks", "40 rows without pixels", "error", "no valid sun position",
      "track.csv")
def _(tmp):
    return _track_cmd(tmp, _track(tmp, T40, [np.nan] * 40, [np.nan] * 40))


@case("trk-missing-column", "tracks", "columns time,x,y", "error", "missing column(s)",
      "track.csv")
def _(tmp):
    (tmp / "track.csv").write_text("time,x,y\n2017-05-20T15:00:00Z,1,2\n")
    return _track_cmd(tmp, tmp / "track.csv")


@case("trk-bad-time", "tracks", "a time 'noon'", "error",
      "row 3, column time_utc: unparseable time 'noon'", "track.csv")
def _(tmp):
    t = list(T40)
    t[1] = "noon"
    return _track_cmd(tmp, _track(tmp, t, np.arange(40.0), np.arange(40.0)))


@case("trk-non-numeric", "tracks", "a pixel value 'n/a?'", "error",
      "row 4, column x_px: not a number", "track.csv")
def _(tmp):
    x = [str(v) for v in np.arange(40.0)]
    x[2] = "n/a?"
    return _track_cmd(tmp, _track(tmp, T40, x, np.arange(40.0)))


@case("trk-not-utf8", "tracks", "a track saved as UTF-16", "error", "not UTF-8", "track.csv")
def _(tmp):
    (tmp / "track.csv").write_bytes("time_utc,x_px,y_px\n".encode("utf-16"))
    return _track_cmd(tmp, tmp / "track.csv")


@case("trk-folder", "tracks", "a folder given as the track", "usage", "is a directory",
      "'track'")
def _(tmp):
    (tmp / "track.csv").mkdir()
    return _track_cmd(tmp, tmp / "track.csv")


@case("trk-short-day", "tracks", "a track spanning 10 minutes", "error", "spans only",
      "track.csv")
def _(tmp):
    t = pd.date_range("2017-05-20 19:00", periods=20, freq="30s", tz="UTC").strftime(
        "%Y-%m-%dT%H:%M:%SZ")
    return _track_cmd(tmp, _track(tmp, t, 30 + np.arange(20) * 0.1, 20 + np.arange(20) * 0.1))


# -- command-line options --------------------------------------------------------------------------

@case("cli-calibrate-bad-date", "cli", "calibrate --start 2015-13-45", "usage",
      "'2015-13-45' is not a date YYYY-MM-DD", "--start")
def _(tmp):
    return ["calibrate", "--archive", str(tmp / ARCHIVE), "--site", "syn", "--start",
            "2015-13-45", "--end", "2015-12-31"]


@case("cli-calibrate-end-before-start", "cli", "calibrate --end before --start", "usage",
      "2015-10-01 is before --start 2015-10-29", "--end")
def _(tmp):
    return ["calibrate", "--archive", str(tmp / ARCHIVE), "--site", "syn", "--start",
            "2015-10-29", "--end", "2015-10-01"]


@case("cli-sigmas-text", "cli", "calibrate-uncertainty --sigmas a,b", "usage",
      "'a' in 'a,b' is not a number", "--sigmas")
def _(tmp):
    return ["calibrate-uncertainty", "--sigmas", "a,b", "--out", str(tmp / "out")]


@case("cli-sigmas-negative", "cli", "calibrate-uncertainty --sigmas -1", "usage",
      "'-1' must be a finite number >= 0", "--sigmas")
def _(tmp):
    return ["calibrate-uncertainty", "--sigmas=-1", "--out", str(tmp / "out")]


@case("cli-engine-dask", "cli", "ingest sensors --engine dask", "usage",
      "'dask' is not one of 'local', 'prefect'", "--engine")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows()), "--engine", "dask")


@case("cli-site-dotdot", "cli", "ingest sensors --site ..", "usage", "is not a safe name",
      "--site")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows()), site="..")


@case("cli-network-slash", "cli", "ingest sensors --network a/../b", "usage",
      "is not a safe name", "--network")
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows()), network="a/../b")


@case("cli-calibrate-site-dotdot", "cli", "calibrate --site ../x", "usage",
      "is not a safe name", "--site")
def _(tmp):
    return ["calibrate", "--archive", str(tmp / ARCHIVE), "--site", "../x", "--start",
            "2015-10-29", "--end", "2015-10-29"]


@case("cli-no-network", "cli", "ingest sensors without --network or a network config", "usage",
      "give --site and --network, or --network-config", "--site")
def _(tmp):
    return ["ingest", "sensors", str(_csv(tmp, _rows())), "-a", str(tmp / ARCHIVE), "--site",
            "syn"]


@case("cli-projection", "cli", "calibrate-track --projection fisheye", "usage",
      "'fisheye' is not one of 'perspective'", "--projection")
def _(tmp):
    return _track_cmd(tmp, _track(tmp, T40, np.arange(40.0), np.arange(40.0)),
                      "--projection", "fisheye")


@case("cli-image-size", "cli", "calibrate-track --image-size 0 64", "usage",
      "Input should be greater than or equal to 8", "--image-size")
def _(tmp):
    cmd = _track_cmd(tmp, _track(tmp, T40, np.arange(40.0), np.arange(40.0)))
    i = cmd.index("--image-size")
    cmd[i + 1] = "0"
    return cmd


@case("cli-twin-bad-start", "cli", "twin generate --start 2024-02-30", "usage",
      "'2024-02-30' is not a date", "--start")
def _(tmp):
    (tmp / "scene.yaml").write_text(yaml.safe_dump(TINY_SCENE))
    return ["twin", "generate", str(tmp / "scene.yaml"), "--start", "2024-02-30", "--out",
            str(tmp / ARCHIVE), "--engine", "local"]


@case("cli-unknown-option", "cli", "an option that does not exist", "usage",
      "No such option: --colour", "--colour")
def _(tmp):
    return ["info", str(tmp / ARCHIVE), "--colour"]


@case("cli-missing-archive", "cli", "ingest sensors without --archive", "usage",
      "Missing option '--archive'", "--archive")
def _(tmp):
    return ["ingest", "sensors", str(_csv(tmp, _rows())), "--site", "syn", "--network", "n"]


@case("cli-dask-address-local", "cli", "ingest images --dask-address with the local engine",
      "usage", "--dask-address and --workers need --engine prefect", "--engine")
def _(tmp):
    return _images_cmd(tmp, _frames(tmp, 1), "--dask-address", "tcp://127.0.0.1:1")


@case("cli-s3-without-s3fs", "cli", "an s3:// archive without s3fs", "usage",
      "pip install 'skycast[s3]'", "--archive", requires=_no_module("s3fs"))
def _(tmp):
    return _sensors_cmd(tmp, _csv(tmp, _rows()))[:3] + ["-a", "s3://bucket/skycast.zarr",
                                                        "--site", "syn", "--network", "n"]


@case("cli-gcs-without-gcsfs", "cli", "a gs:// archive without gcsfs", "usage",
      "pip install 'skycast[gcs]'", "ARCHIVE", requires=_no_module("gcsfs"))
def _(tmp):
    return ["info", "gs://bucket/skycast.zarr"]


@case("cli-unknown-protocol", "cli", "an archive URL with an unknown protocol", "usage",
      "no filesystem for the nosuch:// protocol", "ARCHIVE")
def _(tmp):
    return ["info", "nosuch://bucket/skycast.zarr"]


# -- archive paths ---------------------------------------------------------------------------------

def _file_archive(tmp: Path) -> None:
    (tmp / ARCHIVE).write_text("not an archive\n")


@case("arc-file-sensors", "archive", "ingest sensors into an archive path that is a file",
      "usage", "is a file, not an archive", ARCHIVE)
def _(tmp):
    _file_archive(tmp)
    return _sensors_cmd(tmp, _csv(tmp, _rows()))


@case("arc-file-images", "archive", "ingest images into an archive path that is a file",
      "usage", "is a file, not an archive", ARCHIVE)
def _(tmp):
    _file_archive(tmp)
    return _images_cmd(tmp, _frames(tmp, 1))


@case("arc-file-twin", "archive", "twin generate --out a regular file", "usage",
      "is a file, not an archive", ARCHIVE)
def _(tmp):
    _file_archive(tmp)
    (tmp / "scene.yaml").write_text(yaml.safe_dump(TINY_SCENE))
    return ["twin", "generate", str(tmp / "scene.yaml"), "--start", "2024-05-01", "--out",
            str(tmp / ARCHIVE), "--engine", "local"]


@case("arc-file-info", "archive", "skycast info on a regular file", "usage",
      "is a file, not an archive", ARCHIVE)
def _(tmp):
    _file_archive(tmp)
    return ["info", str(tmp / ARCHIVE)]


@case("arc-corrupt-root", "archive", "skycast info with a corrupt zarr.json at the root", "error",
      "unreadable archive metadata", "zarr.json")
def _(tmp):
    (tmp / ARCHIVE).mkdir()
    (tmp / ARCHIVE / "zarr.json").write_text('{"zarr_format": 3, "node_type": ')
    return ["info", str(tmp / ARCHIVE)]


@case("arc-corrupt-root-ingest", "archive", "ingest into an archive with a corrupt zarr.json",
      "error", "unreadable archive metadata", "zarr.json")
def _(tmp):
    (tmp / ARCHIVE).mkdir()
    (tmp / ARCHIVE / "zarr.json").write_bytes(b"\xff\xfe\x00garbage")
    return _sensors_cmd(tmp, _csv(tmp, _rows()))


@case("arc-root-is-array", "archive", "an archive whose root is a Zarr array", "error",
      "unreadable archive metadata", "zarr.json")
def _(tmp):
    import zarr

    zarr.create_array(str(tmp / ARCHIVE), shape=(2,), dtype="int8")
    return ["info", str(tmp / ARCHIVE)]


@case("arc-missing", "archive", "skycast info on a path with no archive", "usage",
      "no skycast archive here", "none.zarr")
def _(tmp):
    return ["info", str(tmp / "none.zarr")]


# -- siting study ----------------------------------------------------------------------------------

@case("siting-dt", "siting", "a ramp interval of 1.5 s on 1 s data", "error",
      "ramps.dt_s: ramp interval 1.5 s is not a positive multiple of the 1 s step", "study.yaml")
def _(tmp):
    return _siting(tmp, dt_s=1.5)


@case("siting-unknown-station", "siting", "a candidate site on a station the file lacks",
      "error", "stations ['99'] not in the sensor table", "study.yaml")
def _(tmp):
    return _siting(tmp, stations=("1", "99"))


@case("siting-missing-file", "siting", "a sensor file that does not exist", "error",
      "sensor file not found", "missing.h5")
def _(tmp):
    return _siting(tmp, path="missing.h5")


# -- evaluation tables (evaluate-table) ------------------------------------------------------------

EVAL_HEADER = "time_utc,horizon_s,forecast,observed,reference\n"
EVAL_ROWS = ["2024-06-01T12:00:00Z,300,500,510,505", "2024-06-01T12:00:30Z,300,520,515,530",
             "2024-06-01T12:01:00Z,300,540,530,520"]


def _eval(tmp: Path, rows: list[str], header: str = EVAL_HEADER) -> list[str]:
    (tmp / "table.csv").write_text(header + "".join(r + "\n" for r in rows))
    return ["evaluate-table", str(tmp / "table.csv"), "--json"]


@case("eval-duplicate", "evaluation", "two rows with the same time and horizon", "error",
      "lines 2 and 5 have the same time_utc 2024-06-01T12:00:00Z and horizon_s 300",
      "table.csv")
def _(tmp):
    return _eval(tmp, EVAL_ROWS + ["2024-06-01T14:00:00+02:00,300.0,1,2,3"])


@case("eval-not-a-number", "evaluation", "a forecast that is not a number", "error",
      "line 3, column forecast: not a number ('n/a5')", "table.csv")
def _(tmp):
    return _eval(tmp, [EVAL_ROWS[0], EVAL_ROWS[1].replace(",520,", ",n/a5,"), EVAL_ROWS[2]])


@case("eval-infinite", "evaluation", "an infinite observation", "error",
      "line 2, column observed: not a finite number ('inf')", "table.csv")
def _(tmp):
    return _eval(tmp, [EVAL_ROWS[0].replace(",510,", ",inf,")] + EVAL_ROWS[1:])


@case("eval-bad-time", "evaluation", "a time that does not parse", "error",
      "line 4, column time_utc: unparseable time", "table.csv")
def _(tmp):
    return _eval(tmp, EVAL_ROWS[:2] + ["noon,300,540,530,520"])


@case("eval-mixed-offsets", "evaluation", "times with and without a UTC offset", "error",
      "times mix values with and without a UTC offset", "table.csv")
def _(tmp):
    return _eval(tmp, EVAL_ROWS[:2] + ["2024-06-01 12:01:00,300,540,530,520"])


@case("eval-fractional-horizon", "evaluation", "a horizon of 30.5 s", "error",
      "line 2, column horizon_s: '30.5' is not a whole number of seconds", "table.csv")
def _(tmp):
    return _eval(tmp, ["2024-06-01T12:00:00Z,30.5,500,510,505"])


@case("eval-negative-horizon", "evaluation", "a negative horizon", "error",
      "line 2, column horizon_s: negative horizon '-300'", "table.csv")
def _(tmp):
    return _eval(tmp, ["2024-06-01T12:00:00Z,-300,500,510,505"])


@case("eval-missing-column", "evaluation", "no reference column", "error",
      "missing column(s) ['reference']", "table.csv")
def _(tmp):
    return _eval(tmp, ["2024-06-01T12:00:00Z,300,500,510"],
                 header="time_utc,horizon_s,forecast,observed\n")


@case("eval-header-only", "evaluation", "a header and no rows", "error", "no data rows",
      "table.csv")
def _(tmp):
    return _eval(tmp, [])


@case("eval-empty-file", "evaluation", "an empty file", "error", "not a readable CSV file",
      "table.csv")
def _(tmp):
    return _eval(tmp, [], header="")


@case("eval-all-missing", "evaluation", "every row with a missing value", "error",
      "no usable rows: all 2 rows have a missing value", "table.csv")
def _(tmp):
    return _eval(tmp, ["2024-06-01T12:00:00Z,300,,510,505", "2024-06-01T12:00:30Z,300,1,2,NA"])


@case("eval-missing-file", "evaluation", "a table that does not exist", "usage",
      "evaluation table not found", "none.csv")
def _(tmp):
    return ["evaluate-table", str(tmp / "none.csv"), "--json"]


@case("eval-empty-horizon", "evaluation", "one horizon whose rows all miss a value (listed "
      "with n 0 and nulls, named in skipped_horizons and partial; exit 3)", "partial",
      "all 1 rows have a missing value")
def _(tmp):
    return _eval(tmp, EVAL_ROWS + ["2024-06-01T12:00:00Z,600,,510,505"])


@case("eval-duplicate-column", "evaluation", "two forecast columns", "error",
      "duplicate column(s) ['forecast']", "table.csv")
def _(tmp):
    return _eval(tmp, [r + ",1" for r in EVAL_ROWS], header=EVAL_HEADER.rstrip("\n")
                 + ",forecast\n")


@case("eval-folder", "evaluation", "a folder given as the table", "usage",
      "is a folder", "table.csv")
def _(tmp):
    (tmp / "table.csv").mkdir()
    return ["evaluate-table", str(tmp / "table.csv"), "--json"]


# ------------------------------------------------------------------------------------------------
# running a case
# ------------------------------------------------------------------------------------------------


@dataclass
class Outcome:
    """What a case did: ``kind`` (error, usage, quarantine, ok, other) and its message."""

    kind: str
    exit_code: int
    message: str
    stdout: str
    stderr: str
    exception: BaseException | None = None
    quarantine: list[dict] = field(default_factory=list)


class _Stderr:
    """Writes to whatever ``sys.stderr`` is at the time (the current case's captured stream)."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()


def _rebind_log_streams() -> None:
    """Point log handlers that an earlier in-process case bound to its captured stderr (Prefect
    configures its console handler at import) at the current one; a command run from a shell
    has one stderr for its whole life, so this is the harness's concern only."""
    import logging

    loggers = [logging.getLogger()] + [lg for lg in logging.root.manager.loggerDict.values()
                                       if isinstance(lg, logging.Logger)]
    for lg in loggers:
        for h in lg.handlers:
            if isinstance(h, logging.StreamHandler) and getattr(h.stream, "closed", False):
                h.stream = _Stderr()  # not setStream: it flushes the closed one
                if hasattr(h, "console"):  # Prefect's handler writes through a rich Console
                    h.console.file = h.stream


def run_case(c: Case, tmp: Path) -> Outcome:
    """Build the case's files in ``tmp`` and run its command in-process."""
    from typer.testing import CliRunner

    from skycast.flows.cli import app

    _rebind_log_streams()
    args = c.build(tmp)
    cwd = os.getcwd()
    os.chdir(tmp)  # relative outputs (and Prefect's home) land in the case folder
    try:
        res = CliRunner().invoke(app, args)
    finally:
        os.chdir(cwd)
    exc = res.exception if not isinstance(res.exception, SystemExit) else None
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    quarantine: list[dict] = []
    if (tmp / ARCHIVE).is_dir() and res.exit_code == 0:
        try:
            arc = _archive(tmp)
            quarantine = [q for s in arc.sites() for q in arc.quarantined(s)]
        except Exception:  # noqa: BLE001 - an archive that does not open has no quarantine
            quarantine = []
    if exc is not None:
        kind, msg = "other", f"{type(exc).__name__}: {exc}"
    elif res.exit_code == 2:
        kind, msg = "usage", errors[0][7:] if errors else res.stderr.strip()
    elif res.exit_code == 1:
        kind, msg = "error", errors[0][7:] if errors else res.stderr.strip()
    elif res.exit_code == 3:
        kind, msg = "partial", res.stdout.strip().splitlines()[-1] if res.stdout.strip() else ""
    elif res.exit_code == 0 and quarantine:
        kind, msg = "quarantine", "; ".join(f"{q['source']}: {q['reason']}" for q in quarantine)
    elif res.exit_code == 0:
        kind, msg = "ok", res.stdout.strip().splitlines()[-1] if res.stdout.strip() else ""
    else:
        kind, msg = "other", f"exit {res.exit_code}: {res.output.strip()[-300:]}"
    return Outcome(kind, res.exit_code, msg, res.stdout, res.stderr, exc, quarantine)


def assert_outcome(c: Case, out: Outcome, tmp: Path) -> None:
    """The exact outcome the case states (module docstring)."""
    text = out.stdout + out.stderr
    assert "Traceback" not in text, f"{c.id}: traceback printed:\n{text[-3000:]}"
    assert out.exception is None, f"{c.id}: raised {out.exception!r}"
    assert out.kind == c.expect, (f"{c.id}: expected {c.expect}, got {out.kind} (exit "
                                  f"{out.exit_code}): {out.message}\n{text[-2000:]}")
    if c.expect in ("error", "usage"):
        lines = [ln for ln in out.stderr.splitlines() if ln.startswith("error: ")]
        assert len(lines) == 1, f"{c.id}: expected one error line, got {lines}"
        assert c.match in out.message, f"{c.id}: {c.match!r} not in {out.message!r}"
        assert c.names and c.names in out.message, f"{c.id}: {c.names!r} not named in " \
                                                   f"{out.message!r}"
    elif c.expect == "partial":
        assert "partial: " in out.stderr and c.match in out.stderr, \
            f"{c.id}: the gap {c.match!r} not named on stderr: {out.stderr[-500:]}"
    elif c.expect == "quarantine":
        hits = [q for q in out.quarantine if c.match in q["reason"]
                and c.names in q["source"]]
        assert hits, f"{c.id}: no quarantine record with {c.match!r} naming {c.names!r}: " \
                     f"{out.quarantine}"
    if c.check is not None:
        c.check(tmp)


def short(message: str, tmp: Path) -> str:
    """The message with the case folder written as ``<tmp>`` (for the outcome table)."""
    text = message.replace(str(tmp) + os.sep, "").replace(str(tmp), "<tmp>")
    text = re.sub(r"/tmp/[^\s,:'\"]*?/(?=[^/\s]+)", "", text)
    return text


def markdown_table(rows: list[tuple[Case, Outcome | None, str]]) -> str:
    """The outcome table: one row per case (``rows``: case, outcome or None if skipped, note)."""
    out = io.StringIO()
    out.write("| case | group | input | expected | outcome | message |\n")
    out.write("| --- | --- | --- | --- | --- | --- |\n")
    for c, o, msg in rows:
        got = o.kind if o is not None else "skipped"
        cell = msg.replace("|", "\\|").replace("\n", " ")
        if len(cell) > 260:
            cell = cell[:257] + "..."
        out.write(f"| `{c.id}` | {c.group} | {c.what} | {c.expect} | {got} | {cell} |\n")
    return out.getvalue()
