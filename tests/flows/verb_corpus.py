"""The verb corpus: every ``skycast`` verb with one thing broken, against a stored archive.

Like the ingest corpus (``bad_input_corpus.py``), each :class:`VerbCase` runs one command
in-process as an operator would, here against a copy of a small stored twin archive
(``tests/forecast_twin.py``: site ``tiny``, cameras ``cam`` and ``tsi``, six pyranometers and a
plant, motion products), and states its exact outcome: ``usage`` (exit 2, one line naming the
option or path), ``error`` (exit 1, one line naming the file or key), ``partial`` (exit 3, the gap
named on stderr and in the result) or ``ok``. For every case that fails, the archive's committed
content must be exactly what it was before: every branch and tag on the same snapshot and every
object file bit-identical (:func:`committed_state`; the chunk files an undone commit wrote are
referenced by no snapshot and are not content). A damaged archive's state is taken after the
damage is done.

``tests/flows/test_verb_corpus.py`` runs every case; ``python tests/flows/verb_corpus.py`` runs
them again, with the kill sweeps of ``test_verb_kills.py``, and prints the summary line that
``docs/bad_input.md`` quotes.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import yaml

import skycast  # noqa: E402,F401 - the installed package before tests/ (its skycast/) is on the path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from bad_input_corpus import Case, Outcome, assert_outcome, run_case  # noqa: E402

DAY = "2024-05-01"
SITE = "tiny"


@dataclass
class Env:
    """One case's folder: ``url`` a copy of the stored archive, ``domain`` its domain YAML."""

    tmp: Path
    url: str
    domain: str
    base: Path  # the stored archive's folder (scene.yaml, domain.yaml)


@dataclass
class VerbCase:
    """One verb with one thing broken, and the outcome it must have (module docstring)."""

    id: str
    verb: str
    what: str
    build: Callable[[Env], list[str]]
    expect: str
    match: str
    names: str | None = None
    damaged: bool = False
    check: Callable[[Env, Outcome], None] | None = None
    forecast: bool = False  # run against the archive holding a forecast of tsi


VERB_CASES: list[VerbCase] = []


def vcase(id: str, verb: str, what: str, expect: str, match: str,  # noqa: A002 - a case id
          names: str | None = None, *, damaged: bool = False, check=None, forecast=False):
    def deco(build):
        VERB_CASES.append(VerbCase(id, verb, what, build, expect, match, names, damaged, check,
                                   forecast))
        return build
    return deco


# -- helpers -------------------------------------------------------------------------------------

def _yaml(path: Path, obj) -> str:
    path.write_text(yaml.safe_dump(obj))
    return str(path)


def _other_domain(e: Env) -> str:
    dom = yaml.safe_load(Path(e.domain).read_text())
    return _yaml(e.tmp / "other-domain.yaml", {**dom, "id": "elsewhere", "site": "elsewhere"})


def _experiment(e: Env, **over) -> str:
    exp = {"id": "tiny-compare", "archive": e.url, "site": SITE, "domain": e.domain,
           "start": DAY, "end": DAY, "targets": ["plant"], "max_horizon_s": 120, "step_s": 60,
           "table_horizons_s": [60, 120], "scatter_horizons_s": [0, 120],
           "instruments": [{"label": "USI", "instrument": "cam", "camera": "truth",
                            "classes": "truth"},
                           {"label": "TSI", "instrument": "tsi", "camera": "nominal",
                            "classes": "truth"}]}
    exp.update(over)
    return _yaml(e.tmp / "exp.yaml", exp)


def _nightly(e: Env, site: dict | None = None, **over) -> str:
    cfg = {"sites": [{"id": SITE, **(site or {})}], "stages": ["report"], **over}
    return _yaml(e.tmp / "nightly.yaml", cfg)


def _damage_chunks(url: str, min_bytes: int = 8000) -> None:
    """Cut every chunk file over ``min_bytes`` in half (the image chunks of the cameras)."""
    d = Path(url) / "chunks"
    for f in d.iterdir():
        if f.stat().st_size > min_bytes:
            f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])


def _frames(folder: Path, n: int, grey: bool = False) -> Path:
    import numpy as np
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for k in range(n):
        a = rng.integers(60, 200, (80, 80, 3), dtype=np.uint8)
        if grey:
            a = np.repeat(a[..., :1], 3, axis=2)
        Image.fromarray(a).save(folder / f"2024-05-01_18-{k:02d}-00.jpg", quality=90)
    return folder


def _no_version(e: Env, out: Outcome) -> None:
    from skycast.storage.archive import Archive
    from skycast.storage.versions import list_versions

    assert list_versions(Archive(e.url, "r")) == [], "a partial run published a version"
    res = json.loads(out.stdout)
    assert res["partial"] and res["version"] is None, res


def _not_created(name: str):
    def check(e: Env, out: Outcome) -> None:
        assert not (e.tmp / name).exists(), f"{name} was created"
    return check


A = ["--archive"]


# -- detect --------------------------------------------------------------------------------------

@vcase("detect-reversed-window", "detect", "--end before --start", "usage",
       "reversed window: --end 2024-04-30 is before --start 2024-05-01", "--end")
def _(e):
    return ["detect", *A, e.url, "--site", SITE, "--start", DAY, "--end", "2024-04-30"]


@vcase("detect-reversed-csl-days", "detect", "--csl-days 2024-05-02..2024-05-01", "usage",
       "reversed range", "--csl-days")
def _(e):
    return ["detect", *A, e.url, "--site", SITE, "--csl-days", "2024-05-02..2024-05-01"]


@vcase("detect-unknown-site", "detect", "a site the archive does not have", "usage",
       "has no site 'nowhere' (sites: tiny)", "--site")
def _(e):
    return ["detect", *A, e.url, "--site", "nowhere"]


@vcase("detect-unknown-instrument", "detect", "an instrument the site does not have", "usage",
       "has no instrument 'usi9' (instruments: cam, tsi)", "--instrument")
def _(e):
    return ["detect", *A, e.url, "--site", SITE, "--instrument", "usi9"]


@vcase("detect-bad-method", "detect", "--method cnn", "usage", "unknown method 'cnn'",
       "--method")
def _(e):
    return ["detect", *A, e.url, "--site", SITE, "--method", "cnn"]


@vcase("detect-missing-archive", "detect", "an archive path that does not exist", "usage",
       "no skycast archive here", "none.zarr", check=_not_created("none.zarr"))
def _(e):
    return ["detect", *A, str(e.tmp / "none.zarr"), "--site", SITE]


@vcase("detect-damaged-chunks", "detect", "image chunk files cut in half (the product "
       "template is not kept)", "error", "damaged archive: a stored file cannot be read",
       "chunks/", damaged=True)
def _(e):
    _damage_chunks(e.url)
    return ["detect", *A, e.url, "--site", SITE, "--instrument", "cam", "--method", "hyta"]


@vcase("detect-local-dask", "detect", "--dask-address with the local engine", "usage",
       "need --engine prefect", "--engine")
def _(e):
    return ["detect", *A, e.url, "--site", SITE, "--dask-address", "tcp://x:1"]


# -- detect-folder -------------------------------------------------------------------------------

@vcase("detect-folder-missing", "detect-folder", "an image folder that does not exist",
       "usage", "does not exist", "nope")
def _(e):
    return ["detect-folder", str(e.tmp / "nope"), "--out", str(e.tmp / "masks")]


@vcase("detect-folder-out-file", "detect-folder", "--out an existing file", "usage",
       "is a file", "masks")
def _(e):
    _frames(e.tmp / "imgs", 2)
    (e.tmp / "masks").write_text("x")
    return ["detect-folder", str(e.tmp / "imgs"), "--out", str(e.tmp / "masks")]


@vcase("detect-folder-grey", "detect-folder", "greyscale images", "error", "greyscale",
       "2024-05-01_18-00-00.jpg")
def _(e):
    import numpy as np
    from PIL import Image

    d = e.tmp / "imgs"
    d.mkdir()
    Image.fromarray(np.full((80, 80), 120, np.uint8)).save(d / "2024-05-01_18-00-00.jpg")
    return ["detect-folder", str(d), "--out", str(e.tmp / "masks")]


# -- motion-folder -------------------------------------------------------------------------------

PATTERN = "%Y-%m-%d_%H-%M-%S.jpg"


@vcase("motion-folder-grey", "motion-folder", "greyscale frames (detect-folder refuses them "
       "too)", "error", "greyscale images", "2024-05-01_18-00-00.jpg")
def _(e):
    return ["motion-folder", str(_frames(e.tmp / "imgs", 4, grey=True)), "--time-pattern",
            PATTERN, "--horizons", "1", "--workers", "1", "--json"]


@vcase("motion-folder-one-image", "motion-folder", "a single image", "error",
       "motion needs a sequence of at least 2", "imgs")
def _(e):
    return ["motion-folder", str(_frames(e.tmp / "imgs", 1)), "--time-pattern", PATTERN,
            "--json"]


@vcase("motion-folder-horizon-1e12", "motion-folder", "--horizons 1e12", "usage",
       "outside the valid range 0 to 360 min", "--horizons")
def _(e):
    return ["motion-folder", str(_frames(e.tmp / "imgs", 2)), "--time-pattern", PATTERN,
            "--horizons", "1e12"]


@vcase("motion-folder-missing", "motion-folder", "a folder that does not exist", "usage",
       "not a folder", "nope")
def _(e):
    return ["motion-folder", str(e.tmp / "nope"), "--time-pattern", PATTERN]


# -- motion --------------------------------------------------------------------------------------

@vcase("motion-unknown-instrument", "motion", "an instrument the site does not have", "usage",
       "has no instrument 'usi9'", "--instrument")
def _(e):
    return ["motion", *A, e.url, "--site", SITE, "--instrument", "usi9"]


@vcase("motion-reversed-window", "motion", "--end before --start", "usage",
       "reversed window", "--end")
def _(e):
    return ["motion", *A, e.url, "--site", SITE, "--instrument", "cam", "--start",
            "2024-05-01T18:10:00Z", "--end", "2024-05-01T18:00:00Z"]


@vcase("motion-negative-height", "motion", "--height-m -5", "usage", "must be > 0",
       "--height-m")
def _(e):
    return ["motion", *A, e.url, "--site", SITE, "--instrument", "cam", "--height-m", "-5"]


# -- stereo --------------------------------------------------------------------------------------

@vcase("stereo-days-reversed", "stereo", "stereo-days --end before --start", "usage",
       "reversed window", "--end")
def _(e):
    p = _yaml(e.tmp / "pair.yaml", {"id": "p"})
    return ["stereo-days", "--pair", p, "--start", "2024-05-02", "--end", DAY, *A, e.url]


@vcase("stereo-bad-time", "stereo", "stereo --time noon", "usage", "ISO 8601", "--time")
def _(e):
    p = _yaml(e.tmp / "pair.yaml", {"id": "p"})
    return ["stereo", "--pair", p, "--time", "noon"]


# -- forecast ------------------------------------------------------------------------------------

def _with(args: list[str], *pairs) -> list[str]:
    """``args`` with each ``option, value`` of ``pairs`` set: the value after the option
    replaced where ``args`` has it, else both added."""
    out = list(args)
    for opt, val in zip(pairs[::2], pairs[1::2], strict=True):
        if opt in out:
            out[out.index(opt) + 1] = val
        else:
            out += [opt, val]
    return out


def _option_cases(verb: str, build: Callable[[Env], list[str]], rows: list[tuple]) -> None:
    """One ``usage`` case per row ``(id, what, match, names, option, value, ...)``: the
    arguments of ``build(e)`` with those options set (:func:`_with`; a value may be a function
    of the case's folder), in the order of the rows."""
    for cid, what, match, names, *pairs in rows:
        def make(e, pairs=tuple(pairs)):
            return _with(build(e), *(v(e) if callable(v) else v for v in pairs))
        vcase(cid, verb, what, "usage", match, names)(make)


def _fc(e, *extra):
    return ["forecast", *A, e.url, "--site", SITE, "--instrument", "tsi", "--domain",
            e.domain, "--camera", "nominal", "--classes", "truth", "--engine", "local", *extra]


_option_cases("forecast", _fc, [
    ("forecast-domain-other-site", "a domain whose site: is another site",
     "is of site 'elsewhere', not 'tiny'", "--domain", "--domain", _other_domain),
    ("forecast-horizon-1e12", "--horizons-min 1e12", "outside the valid range 0 to 360 min",
     "--horizons-min", "--horizons-min", "1e12"),
    ("forecast-unknown-site", "a site the archive does not have (not 'run skycast detect "
     "first')", "has no site 'nowhere'", "--site", "--site", "nowhere"),
    ("forecast-reversed-window", "--end before --start", "reversed window", "--end",
     "--start", "2024-05-01T18:10:00Z", "--end", "2024-05-01T18:00:00Z"),
    ("forecast-missing-domain", "a domain file that does not exist",
     "no such file, and no shipped domains config", "nodomain.yaml",
     "--domain", lambda e: str(e.tmp / "nodomain.yaml")),
])


@vcase("forecast-archive-is-file", "forecast", "--archive a regular file", "usage",
       "is a file, not an archive", "a-file.zarr")
def _(e):
    (e.tmp / "a-file.zarr").write_text("x")
    args = _fc(e)
    args[args.index("--archive") + 1] = str(e.tmp / "a-file.zarr")
    return args


# -- forecast-folder -----------------------------------------------------------------------------

def _ff(e, *extra, horizons="5"):
    d = _frames(e.tmp / "imgs", 3)
    site = _yaml(e.tmp / "site.yaml", {"id": "s", "latitude": 32.9, "longitude": -117.2,
                                       "altitude": 100})
    (e.tmp / "ghi.csv").write_text("time_utc,ghi\n2024-05-01T18:00:00Z,700\n")
    return ["forecast-folder", str(d), "--time-pattern", PATTERN, "--site", site,
            "--measurements", str(e.tmp / "ghi.csv"), "--horizons", horizons, *extra]


@vcase("forecast-folder-horizon-1e12", "forecast-folder", "--horizons 1e12", "usage",
       "outside the valid range 0 to 360 min", "--horizons")
def _(e):
    return _ff(e, horizons="1e12")


@vcase("forecast-folder-measurements-folder", "forecast-folder", "--measurements a folder",
       "usage", "no such file", "--measurements")
def _(e):
    args = _ff(e)
    (e.tmp / "m").mkdir()
    args[args.index("--measurements") + 1] = str(e.tmp / "m")
    return args


# -- evaluate ------------------------------------------------------------------------------------

@vcase("evaluate-unknown-instrument", "evaluate", "an instrument the site does not have",
       "usage", "has no instrument 'usi9'", "--instrument")
def _(e):
    return ["evaluate", *A, e.url, "--site", SITE, "--instrument", "usi9", "--engine", "local"]


@vcase("evaluate-reversed-window", "evaluate", "--end before --start", "usage",
       "reversed window", "--end")
def _(e):
    return ["evaluate", *A, e.url, "--site", SITE, "--instrument", "cam", "--start",
            "2024-05-02", "--end", DAY, "--engine", "local"]


@vcase("evaluate-bad-reference", "evaluate", "--reference climatology", "usage",
       "use one of persistence", "--reference")
def _(e):
    return ["evaluate", *A, e.url, "--site", SITE, "--instrument", "cam", "--reference",
            "climatology"]


# -- evaluate-table ------------------------------------------------------------------------------

EVAL = "time_utc,horizon_s,forecast,observed,reference\n2024-06-01T12:00:00Z,300,500,510,505\n"


@vcase("evaluate-table-duplicate-column", "evaluate-table", "two forecast columns", "error",
       "duplicate column(s) ['forecast']", "t.csv")
def _(e):
    (e.tmp / "t.csv").write_text(EVAL.replace("reference\n", "reference,forecast\n", 1)
                                 .replace("505\n", "505,1\n"))
    return ["evaluate-table", str(e.tmp / "t.csv"), "--json"]


@vcase("evaluate-table-folder", "evaluate-table", "a folder given as the table", "usage",
       "is a folder", "t.csv")
def _(e):
    (e.tmp / "t.csv").mkdir()
    return ["evaluate-table", str(e.tmp / "t.csv")]


# -- compare -------------------------------------------------------------------------------------

@vcase("compare-unknown-instrument", "compare", "an experiment naming an instrument the "
       "archive lacks (no forecast is committed)", "error",
       "instrument 'usi9' is not in", "exp.yaml")
def _(e):
    p = _experiment(e)
    exp = yaml.safe_load(Path(p).read_text())
    exp["instruments"][1]["instrument"] = "usi9"
    return ["compare", _yaml(Path(p), exp), "--out", str(e.tmp / "out")]


@vcase("compare-unmeasured-target", "compare", "a target with no measurements", "error",
       "have no kt measurements", "exp.yaml")
def _(e):
    dom = yaml.safe_load(Path(e.domain).read_text())
    dom["points"].append({"id": "nowhere", "position_enu_m": [10.0, 10.0, 0.0]})
    d = _yaml(e.tmp / "dom2.yaml", dom)
    return ["compare", _experiment(e, domain=d, targets=["plant", "nowhere"]), "--out",
            str(e.tmp / "out")]


@vcase("compare-out-is-file", "compare", "--out an existing file", "usage", "is a file",
       "out")
def _(e):
    (e.tmp / "out").write_text("x")
    return ["compare", _experiment(e), "--out", str(e.tmp / "out")]


@vcase("compare-domain-other-site", "compare", "an experiment whose domain is of another site",
       "error", "is of site 'elsewhere', not 'tiny'", "exp.yaml")
def _(e):
    return ["compare", _experiment(e, domain=_other_domain(e)), "--out", str(e.tmp / "out")]


@vcase("compare-experiment-folder", "compare", "a folder given as the experiment", "usage",
       "is a folder, not a configuration file", "exp.yaml")
def _(e):
    (e.tmp / "exp.yaml").mkdir()
    return ["compare", str(e.tmp / "exp.yaml")]


# -- reprocess / nightly -------------------------------------------------------------------------

@vcase("reprocess-missing-image-folder", "reprocess", "an image source folder that does not "
       "exist (partial: no version is tagged)", "partial", "does not exist", None,
       check=_no_version)
def _(e):
    inst = _yaml(e.tmp / "inst.yaml", {"id": "cam9", "site": SITE, "image_size": [64, 48]})
    site = _yaml(e.tmp / "site.yaml", {"id": SITE, "latitude": 32.88, "longitude": -117.23,
                                       "altitude": 120})
    cfg = _nightly(e, {"site_config": site, "sources": [
        {"kind": "images", "instrument": inst, "path": str(e.tmp / "imgs" / "{day}")}]},
        stages=["ingest", "report"])
    return ["reprocess", *A, e.url, "--config", cfg, "--start", DAY, "--end", DAY, "--json"]


@vcase("nightly-forecast-skipped", "nightly", "forecast stage without cloud classes: each "
       "camera's forecast skipped (partial, not a warning only)", "partial",
       "no cloud_class/cam product", None, check=_no_version)
def _(e):
    cfg = _nightly(e, {"options": {"forecast": {"domain": e.domain}}}, stages=["forecast"])
    return ["reprocess", *A, e.url, "--config", cfg, "--start", DAY, "--end", DAY, "--json"]


@vcase("reprocess-reversed", "reprocess", "--end before --start", "usage",
       "reversed window: --end 2024-04-30 is before --start 2024-05-01", "--end")
def _(e):
    return ["reprocess", *A, e.url, "--config", _nightly(e), "--start", DAY, "--end",
            "2024-04-30"]


@vcase("reprocess-unknown-stage", "reprocess", "--stages ingest,warp", "usage",
       "unknown stage(s) ['warp']", "--stages")
def _(e):
    return ["reprocess", *A, e.url, "--config", _nightly(e), "--start", DAY, "--end", DAY,
            "--stages", "ingest,warp"]


@vcase("nightly-run-bad-cron", "nightly", "nightly run with an unparseable cron (nightly serve "
       "reads the config the same way: tests/flows/test_verb_corpus.py)", "error",
       "'61' is not a valid minute (0-59)", "nightly.yaml")
def _(e):
    return ["nightly", "run", *A, e.url, "--config",
            _nightly(e, schedule={"cron": "61 3 * * *"}), "--engine", "local"]


@vcase("nightly-run-bad-zone", "nightly", "nightly run with an unknown schedule time zone",
       "error", "unknown time zone 'Mars/Olympus'", "nightly.yaml")
def _(e):
    return ["nightly", "run", *A, e.url, "--config",
            _nightly(e, schedule={"timezone": "Mars/Olympus"}), "--engine", "local"]


# -- gc, migrate, info ---------------------------------------------------------------------------

@vcase("gc-mistyped-path", "gc", "a path with no archive (none is created)", "usage",
       "no skycast archive here", "a.zar", check=_not_created("a.zar"))
def _(e):
    return ["gc", str(e.tmp / "a.zar")]


@vcase("gc-bad-keep", "gc", "--keep 0", "usage", "'--keep'", "--keep")
def _(e):
    return ["gc", e.url, "--keep", "0"]


@vcase("info-damaged-snapshot", "info", "the latest snapshot file missing (six commits, not an "
       "empty repository)", "error", "damaged archive: cannot read its latest snapshot",
       "snapshots/", damaged=True)
def _(e):
    from skycast.storage.archive import Archive

    tip = Archive(e.url, "r").repo.lookup_branch("main")
    (Path(e.url) / "snapshots" / tip).unlink()
    return ["info", e.url, "--json"]


@vcase("ingest-damaged-snapshot", "info", "ingest into an archive whose latest snapshot is "
       "corrupt (never initialised over)", "error", "damaged archive", "snapshots/",
       damaged=True)
def _(e):
    from skycast.storage.archive import Archive

    tip = Archive(e.url, "r").repo.lookup_branch("main")
    (Path(e.url) / "snapshots" / tip).write_bytes(b"garbage")
    (e.tmp / "pyr.csv").write_text("time,st1\n2024-05-01T18:00:00Z,500\n")
    return ["ingest", "sensors", str(e.tmp / "pyr.csv"), *A, e.url, "--site", SITE,
            "--network", "net2"]


def _v1(e: Env) -> Path:
    from tests.storage.test_migrate import build_v1

    p = e.tmp / "old.zarr"
    build_v1(p)
    return p


def _v1_unchanged(e: Env, out: Outcome) -> None:
    assert not (e.tmp / "old.zarr.v2-migrating").exists(), "scratch left behind"
    assert not (e.tmp / "old.zarr.v1").exists()
    assert (e.tmp / "old.zarr" / "zarr.json").is_file()


@vcase("migrate-damaged-v1", "migrate", "a layout-1 archive with a truncated image chunk (no "
       ".v2-migrating left)", "error", "cannot be read", "old.zarr", check=_v1_unchanged)
def _(e):
    p = _v1(e)
    chunk = sorted((p / "s1" / "images" / "cam" / "image").rglob("c/*/*/*/*"))[0]
    chunk.write_bytes(chunk.read_bytes()[:5])
    return ["migrate", str(p)]


@vcase("migrate-layout-2", "migrate", "an archive that is already layout 2", "error",
       "not an archive of layout version 1", "a.zarr")
def _(e):
    return ["migrate", e.url]


@vcase("migrate-missing", "migrate", "a path that does not exist", "usage",
       "does not exist", "nope.zarr", check=_not_created("nope.zarr.v2-migrating"))
def _(e):
    return ["migrate", str(e.tmp / "nope.zarr")]


# -- characterise, twin --------------------------------------------------------------------------

@vcase("characterise-unknown-instrument", "characterise", "dark references for an instrument "
       "the archive does not have", "usage", "has no instrument 'X'", "--instrument")
def _(e):
    (e.tmp / "dark").mkdir()
    return ["characterise", "dark", str(e.tmp / "dark"), "--archive", e.url, "--site", SITE,
            "--instrument", "X"]


@vcase("twin-no-daylight", "twin", "a scene whose sun never rises in its window", "error",
       "no daylight", "scene.yaml", check=_not_created("night.zarr"))
def _(e):
    scene = {"id": "night", "site": {"id": "night-site", "latitude": 32.88,
                                     "longitude": -117.23, "altitude_m": 120},
             "cadence_s": 60, "start_hour_utc": 8.0, "hours": 1.0,
             "cameras": [{"id": "u1", "kind": "usi", "image_size": [32, 32]}],
             "stations": [{"id": "s1", "position_enu_m": [0, 0, 0]}]}
    return ["twin", "generate", _yaml(e.tmp / "scene.yaml", scene), "--start", DAY, "--out",
            str(e.tmp / "night.zarr"), "--engine", "local"]


@vcase("twin-into-other-archive-file", "twin", "--out a regular file", "usage",
       "is a file, not an archive", "x.zarr")
def _(e):
    (e.tmp / "x.zarr").write_text("x")
    scene = e.base / "scene.yaml"
    return ["twin", "generate", str(scene), "--start", DAY, "--out", str(e.tmp / "x.zarr"),
            "--engine", "local"]


CORE = len(VERB_CASES)
"""The cases above (the issue's examples, the first corpus) run in the default suite; of the rest
the first case of each verb does too, the others are marked slow (``test_verb_corpus.py``)."""


# -- the other verbs and sub-verbs (calibrate*, detect-train, demo, siting, version, examples,
#    ingest) and more of each ------------------------------------------------------------

def _track(e, night=False):
    rows = ["time_utc,x_px,y_px"]
    hour = 6 if night else 18  # 06 UTC is night at San Diego (23:00 local)
    for k in range(12):
        rows.append(f"2024-05-01T{hour:02d}:{k * 5:02d}:00Z,{100 + 10 * k},{200 + 5 * k}")
    p = e.tmp / "track.csv"
    p.write_text("\n".join(rows) + "\n")
    return str(p)


def _site_yaml(e):
    return _yaml(e.tmp / "site.yaml", {"id": SITE, "latitude": 32.88, "longitude": -117.23,
                                       "altitude": 120})


@vcase("calibrate-track-sun-down", "calibrate-track", "a sun track whose every point has the "
       "sun below the horizon (not 'opposite handedness')", "error", "below the horizon",
       "track.csv")
def _(e):
    return ["calibrate-track", _track(e, night=True), "--site", _site_yaml(e), "--image-size",
            "480", "480"]


@vcase("calibrate-track-missing", "calibrate-track", "a track file that does not exist",
       "usage", "does not exist", "track.csv")
def _(e):
    return ["calibrate-track", str(e.tmp / "track.csv"), "--site", _site_yaml(e),
            "--image-size", "480", "480"]


@vcase("calibrate-unknown-instrument", "calibrate", "an instrument the site does not have",
       "usage", "has no instrument 'usi9'", "--instrument")
def _(e):
    return ["calibrate", *A, e.url, "--site", SITE, "--start", DAY, "--end", DAY,
            "--instrument", "usi9"]


@vcase("calibrate-reversed-window", "calibrate", "--end before --start", "usage",
       "reversed window", "--end")
def _(e):
    return ["calibrate", *A, e.url, "--site", SITE, "--start", DAY, "--end", "2024-04-30",
            "--instrument", "cam"]


@vcase("calibrate-uncertainty-bad-sigmas", "calibrate-uncertainty", "--sigmas 1,two", "usage",
       "'two'", "--sigmas")
def _(e):
    return ["calibrate-uncertainty", "--sigmas", "1,two", "--trials", "2", "--out",
            str(e.tmp / "cu")]


@vcase("calibrate-uncertainty-out-file", "calibrate-uncertainty", "--out an existing file",
       "usage", "is a file", "--out")
def _(e):
    (e.tmp / "cu").write_text("x")
    return ["calibrate-uncertainty", "--sigmas", "1", "--trials", "2", "--out",
            str(e.tmp / "cu")]


@vcase("detect-train-unknown-source", "detect-train", "--sources twin,imagenet", "usage",
       "'imagenet'", "--sources")
def _(e):
    return ["detect-train", "--out", str(e.tmp / "m.joblib"), "--sources", "twin,imagenet",
            "--data", str(e.tmp)]


@vcase("detect-train-missing-data", "detect-train", "--sources swimseg with a --data folder "
       "that does not exist", "usage", "does not exist", "--data")
def _(e):
    return ["detect-train", "--out", str(e.tmp / "m.joblib"), "--sources", "swimseg",
            "--data", str(e.tmp / "nodata")]


@vcase("demo-out-file", "demo", "--out an existing file", "usage", "is a file", "--out")
def _(e):
    (e.tmp / "rep").write_text("x")
    return ["demo", *A, str(e.tmp / "demo.zarr"), "--out", str(e.tmp / "rep"), "--no-twin",
            "--data", str(e.tmp)]


@vcase("demo-missing-data", "demo", "--data a folder that does not exist", "usage",
       "does not exist", "--data", check=_not_created("demo.zarr"))
def _(e):
    return ["demo", *A, str(e.tmp / "demo.zarr"), "--out", str(e.tmp / "rep"),
            "--data", str(e.tmp / "nodata")]


@vcase("siting-missing-config", "siting", "a config that does not exist", "usage",
       "no such file", "nosite.yaml")
def _(e):
    return ["siting", str(e.tmp / "nosite.yaml"), "--out", str(e.tmp / "front")]


@vcase("siting-bad-population", "siting", "--population 1", "usage", "--population",
       "--population")
def _(e):
    return ["siting", "synthetic-year", "--population", "1", "--out", str(e.tmp / "front")]


@vcase("version-extra-argument", "version", "an extra argument", "usage", "unexpected extra",
       "now")
def _(e):
    return ["version", "now"]


@vcase("examples-list-unknown-kind", "examples", "examples list --kind recipes", "usage",
       "recipes: not a folder of shipped configs", "--kind")
def _(e):
    return ["examples", "list", "--kind", "recipes"]


@vcase("examples-copy-dest-file", "examples", "examples copy onto a regular file", "usage",
       "exists and is not a folder", "dest")
def _(e):
    (e.tmp / "dest").write_text("x")
    return ["examples", "copy", str(e.tmp / "dest")]


@vcase("ingest-images-missing-folder", "ingest", "ingest images of a folder that does not "
       "exist into the stored archive", "usage", "does not exist", "noimgs")
def _(e):
    inst = _yaml(e.tmp / "inst.yaml", {"id": "cam9", "site": SITE, "image_size": [64, 48]})
    return ["ingest", "images", str(e.tmp / "noimgs"), *A, e.url, "--site-config", _site_yaml(e),
            "--instrument-config", inst]


@vcase("stereo-days-missing-pair", "stereo", "stereo-days with a pair file that does not "
       "exist", "usage", "no such file", "nopair.yaml")
def _(e):
    return ["stereo-days", "--pair", str(e.tmp / "nopair.yaml"), "--start", DAY, "--end", DAY,
            *A, e.url]


@vcase("nightly-run-missing-config", "nightly", "nightly run with a config that does not "
       "exist", "usage", "no such file", "nonightly.yaml")
def _(e):
    return ["nightly", "run", *A, e.url, "--config", str(e.tmp / "nonightly.yaml"),
            "--engine", "local"]


@vcase("nightly-run-unknown-stage", "nightly", "nightly run --stages detect,warp", "usage",
       "unknown stage(s) ['warp']", "--stages")
def _(e):
    return ["nightly", "run", *A, e.url, "--config", _nightly(e), "--stages", "detect,warp",
            "--engine", "local"]


@vcase("twin-unknown-camera-kind", "twin", "a scene camera of an unknown kind", "error",
       "kind", "scene.yaml", check=_not_created("k.zarr"))
def _(e):
    scene = yaml.safe_load((e.base / "scene.yaml").read_text())
    scene["cameras"][0]["kind"] = "webcam"
    return ["twin", "generate", _yaml(e.tmp / "scene.yaml", scene), "--start", DAY, "--out",
            str(e.tmp / "k.zarr"), "--engine", "local"]


@vcase("characterise-ptc-missing", "characterise", "characterise ptc of a folder that does "
       "not exist", "usage", "does not exist", "noflat")
def _(e):
    return ["characterise", "ptc", str(e.tmp / "noflat")]


@vcase("characterise-all-empty", "characterise", "characterise all of an empty lab folder",
       "error", "no", "lab")
def _(e):
    (e.tmp / "lab").mkdir()
    return ["characterise", "all", str(e.tmp / "lab")]


@vcase("forecast-folder-bad-timezone", "forecast-folder", "--timezone Mars/Olympus", "usage",
       "unknown time zone 'Mars/Olympus'", "--timezone")
def _(e):
    return _ff(e, "--timezone", "Mars/Olympus")


@vcase("forecast-folder-csv-folder", "forecast-folder", "--csv an existing folder", "usage",
       "is a folder", "--csv")
def _(e):
    (e.tmp / "out.csv").mkdir()
    return _ff(e, "--csv", str(e.tmp / "out.csv"))


@vcase("forecast-folder-bad-projection", "forecast-folder", "--projection fisheye", "usage",
       "'fisheye'", "--projection")
def _(e):
    return _ff(e, "--projection", "fisheye")


@vcase("detect-folder-preview-file", "detect-folder", "--preview an existing file", "usage",
       "is a file", "--preview")
def _(e):
    _frames(e.tmp / "imgs", 2)
    (e.tmp / "prev").write_text("x")
    return ["detect-folder", str(e.tmp / "imgs"), "--out", str(e.tmp / "masks"), "--preview",
            str(e.tmp / "prev")]


@vcase("evaluate-truth-missing", "evaluate", "--truth with no truth-assisted forecast stored",
       "error", "with --camera, --classes or --height truth", "forecast/tsi_truth")
def _(e):
    return ["evaluate", *A, e.url, "--site", SITE, "--instrument", "tsi", "--truth",
            "--engine", "local"]


@vcase("evaluate-no-forecast-local", "evaluate", "no forecast stored, local engine (not "
       "'use --engine local')", "error", "skycast forecast", "forecast/cam")
def _(e):
    return ["evaluate", *A, e.url, "--site", SITE, "--instrument", "cam", "--engine", "local"]


@vcase("info-missing", "info", "a path with no archive", "usage", "no skycast archive here",
       "none.zarr", check=_not_created("none.zarr"))
def _(e):
    return ["info", str(e.tmp / "none.zarr")]


@vcase("motion-folder-zero-workers", "motion-folder", "--workers 0", "usage", "--workers",
       "--workers")
def _(e):
    return ["motion-folder", str(_frames(e.tmp / "imgs", 2)), "--time-pattern", PATTERN,
            "--workers", "0"]


@vcase("compare-missing-experiment", "compare", "an experiment file that does not exist",
       "usage", "no such file", "noexp.yaml")
def _(e):
    return ["compare", str(e.tmp / "noexp.yaml")]


@vcase("reprocess-missing-config", "reprocess", "a config that does not exist", "usage",
       "no such file", "nonightly.yaml")
def _(e):
    return ["reprocess", *A, e.url, "--config", str(e.tmp / "nonightly.yaml"), "--start", DAY,
            "--end", DAY]


@vcase("gc-damaged-snapshot", "gc", "gc of an archive whose latest snapshot is missing",
       "error", "damaged archive", "snapshots/", damaged=True)
def _(e):
    from skycast.storage.archive import Archive

    tip = Archive(e.url, "r").repo.lookup_branch("main")
    (Path(e.url) / "snapshots" / tip).unlink()
    return ["gc", e.url]


@vcase("forecast-damaged-snapshot", "forecast", "forecast into an archive whose latest snapshot "
       "is corrupt", "error", "damaged archive", "snapshots/", damaged=True)
def _(e):
    from skycast.storage.archive import Archive

    tip = Archive(e.url, "r").repo.lookup_branch("main")
    (Path(e.url) / "snapshots" / tip).write_bytes(b"garbage")
    return _fc(e)


@vcase("detect-empty-window", "detect", "a window with no images (2024-06-01): nothing to "
       "detect is not success", "usage", "no images of tiny/cam in 2024-06-01..2024-06-01",
       "--start")
def _(e):
    return ["detect", *A, e.url, "--site", SITE, "--instrument", "cam", "--start",
            "2024-06-01", "--end", "2024-06-01", "--method", "hyta"]


@vcase("detect-bad-date", "detect", "--start yesterday", "usage", "'yesterday'", "--start")
def _(e):
    return ["detect", *A, e.url, "--site", SITE, "--start", "yesterday"]


@vcase("motion-bad-method", "motion", "--method optical", "usage", "'optical'", "--method")
def _(e):
    return ["motion", *A, e.url, "--site", SITE, "--instrument", "cam", "--method", "optical"]


@vcase("motion-empty-window", "motion", "a window with no images", "usage",
       "no images of tiny/cam in", "--start")
def _(e):
    return ["motion", *A, e.url, "--site", SITE, "--instrument", "cam", "--start",
            "2024-06-01T18:00:00Z", "--end", "2024-06-01T18:10:00Z", "--height-m", "1500"]


_option_cases("forecast", _fc, [
    ("forecast-negative-horizon", "--horizons-min -5", "'-5' must be a finite number >= 0",
     "--horizons-min", "--horizons-min", "0,-5"),
    ("forecast-bad-camera", "--camera fisheye", "'fisheye'", "--camera", "--camera", "fisheye"),
    ("forecast-negative-height", "--height -100", "-100", "--height", "--height", "-100"),
    ("forecast-zero-issue-every", "--issue-every-s 0", "--issue-every-s", "--issue-every-s",
     "--issue-every-s", "0"),
    ("forecast-empty-window", "a window with no images", "no images of tiny/tsi in", "--start",
     "--start", "2024-06-01T18:00:00Z", "--end", "2024-06-01T18:10:00Z"),
    ("forecast-bad-method", "--method magic", "'magic'", "--method", "--method", "magic"),
    ("forecast-unknown-classes", "--classes best", "'best'", "--classes", "--classes", "best"),
    ("forecast-shipped-domain-other-site", "a shipped domain id of another site", "not 'tiny'",
     "--domain", "--domain", "twin-plant"),
])


@vcase("evaluate-bad-variable", "evaluate", "--variable dni", "usage", "'dni'", "--variable")
def _(e):
    return ["evaluate", *A, e.url, "--site", SITE, "--instrument", "cam", "--variable", "dni",
            "--engine", "local"]


def _exp_over(e, **over):
    return ["compare", _experiment(e, **over), "--out", str(e.tmp / "out")]


@vcase("compare-reversed-days", "compare", "an experiment whose end is before its start",
       "error", "end 2024-05-01 is before start 2024-05-02", "exp.yaml")
def _(e):
    return _exp_over(e, start="2024-05-02", end=DAY)


@vcase("compare-horizon-1e12", "compare", "an experiment max_horizon_s 1e12", "error",
       "max_horizon_s", "exp.yaml")
def _(e):
    return _exp_over(e, max_horizon_s=1e12)


@vcase("compare-duplicate-labels", "compare", "two instruments with one label", "error",
       "label", "exp.yaml")
def _(e):
    p = _experiment(e)
    exp = yaml.safe_load(Path(p).read_text())
    exp["instruments"][1]["label"] = "USI"
    return ["compare", _yaml(Path(p), exp), "--out", str(e.tmp / "out")]


@vcase("compare-bad-yaml", "compare", "an experiment that is not YAML", "error", "YAML",
       "exp.yaml")
def _(e):
    (e.tmp / "exp.yaml").write_text("id: [unclosed\n")
    return ["compare", str(e.tmp / "exp.yaml"), "--out", str(e.tmp / "out")]


@vcase("compare-unknown-target", "compare", "a target not in the domain", "error",
       "not in domain", "exp.yaml")
def _(e):
    return _exp_over(e, targets=["plant", "ghost"])


EVAL_HDR = "time_utc,horizon_s,forecast,observed,reference\n"


@vcase("evaluate-table-missing-column", "evaluate-table", "no observed column", "error",
       "observed", "t.csv")
def _(e):
    (e.tmp / "t.csv").write_text("time_utc,horizon_s,forecast,reference\n"
                                 "2024-06-01T12:00:00Z,300,500,505\n")
    return ["evaluate-table", str(e.tmp / "t.csv")]


@vcase("evaluate-table-header-only", "evaluate-table", "a table with no rows", "error",
       "no data rows", "t.csv")
def _(e):
    (e.tmp / "t.csv").write_text(EVAL_HDR)
    return ["evaluate-table", str(e.tmp / "t.csv")]


@vcase("evaluate-table-text-horizon", "evaluate-table", "a horizon_s of 'five'", "error",
       "horizon_s", "t.csv")
def _(e):
    (e.tmp / "t.csv").write_text(EVAL_HDR + "2024-06-01T12:00:00Z,five,500,510,505\n")
    return ["evaluate-table", str(e.tmp / "t.csv")]


@vcase("evaluate-table-missing", "evaluate-table", "a table that does not exist", "usage",
       "evaluation table not found", "t.csv")
def _(e):
    return ["evaluate-table", str(e.tmp / "t.csv")]


@vcase("detect-folder-bad-method", "detect-folder", "--method cnn", "usage", "'cnn'",
       "--method")
def _(e):
    _frames(e.tmp / "imgs", 2)
    return ["detect-folder", str(e.tmp / "imgs"), "--out", str(e.tmp / "masks"), "--method",
            "cnn"]


@vcase("detect-folder-sky-mask-size", "detect-folder", "a --sky-mask of another size",
       "error", "does not match the sky mask 50x40 px", "2024-05-01_18-00-00.jpg")
def _(e):
    import numpy as np
    from PIL import Image

    _frames(e.tmp / "imgs", 2)
    Image.fromarray(np.full((40, 50), 255, np.uint8)).save(e.tmp / "mask.png")
    return ["detect-folder", str(e.tmp / "imgs"), "--out", str(e.tmp / "masks"), "--sky-mask",
            str(e.tmp / "mask.png")]


@vcase("detect-folder-missing-model", "detect-folder", "--model that does not exist", "usage",
       "does not exist", "model.txt")
def _(e):
    _frames(e.tmp / "imgs", 2)
    return ["detect-folder", str(e.tmp / "imgs"), "--out", str(e.tmp / "masks"), "--method",
            "learned", "--model", str(e.tmp / "model.txt")]


@vcase("detect-folder-empty", "detect-folder", "a folder with no images", "error",
       "no .jpg/.jpeg/.png images", "imgs")
def _(e):
    (e.tmp / "imgs").mkdir()
    (e.tmp / "imgs" / "notes.txt").write_text("x")
    return ["detect-folder", str(e.tmp / "imgs"), "--out", str(e.tmp / "masks")]


@vcase("motion-folder-pattern-mismatch", "motion-folder", "a --time-pattern no file matches",
       "error", "--time-pattern", "imgs")
def _(e):
    return ["motion-folder", str(_frames(e.tmp / "imgs", 3)), "--time-pattern",
            "%Y%m%d_%H%M%S.jpg"]


@vcase("motion-folder-negative-horizon", "motion-folder", "--horizons -1", "usage",
       "'-1' must be a finite number >= 0", "--horizons")
def _(e):
    return ["motion-folder", str(_frames(e.tmp / "imgs", 2)), "--time-pattern", PATTERN,
            "--horizons", "-1"]


@vcase("forecast-folder-no-ghi-column", "forecast-folder", "measurements without a ghi column",
       "error", "ghi", "ghi.csv")
def _(e):
    args = _ff(e)
    (e.tmp / "ghi.csv").write_text("time_utc,dni\n2024-05-01T18:00:00Z,700\n")
    return args


_option_cases("forecast-folder", _ff, [
    ("forecast-folder-unknown-site-id", "--site an id nothing ships", "no such file", "--site",
     "--site", "atlantis"),
    ("forecast-folder-zero-issue-every", "--issue-every-min 0", "--issue-every-min",
     "--issue-every-min", "--issue-every-min", "0"),
    ("forecast-folder-negative-height", "--cloud-height-m -1", "--cloud-height-m",
     "--cloud-height-m", "--cloud-height-m", "-1"),
])


@vcase("reprocess-unknown-site", "reprocess", "--sites nowhere", "usage",
       "'nowhere' not in the nightly config", "--sites")
def _(e):
    return ["reprocess", *A, e.url, "--config", _nightly(e), "--start", DAY, "--end", DAY,
            "--sites", "nowhere"]


@vcase("reprocess-bad-yaml", "reprocess", "a config that is not YAML", "error", "YAML",
       "nightly.yaml")
def _(e):
    (e.tmp / "nightly.yaml").write_text("sites: [\n")
    return ["reprocess", *A, e.url, "--config", str(e.tmp / "nightly.yaml"), "--start", DAY,
            "--end", DAY]


@vcase("reprocess-site-not-in-archive", "reprocess", "a config site the archive lacks, with "
       "no site_config to create it", "error", "site ghost: no site_config", "nightly config")
def _(e):
    cfg = {"sites": [{"id": "ghost"}], "stages": ["detect", "report"]}
    return ["reprocess", *A, e.url, "--config", _yaml(e.tmp / "nightly.yaml", cfg), "--start",
            DAY, "--end", DAY]


@vcase("nightly-run-unknown-site", "nightly", "nightly run --sites nowhere", "usage",
       "'nowhere'", "--sites")
def _(e):
    return ["nightly", "run", *A, e.url, "--config", _nightly(e), "--sites", "nowhere",
            "--engine", "local"]


@vcase("gc-negative-age", "gc", "--older-than-days -1", "usage", "--older-than-days",
       "--older-than-days")
def _(e):
    return ["gc", e.url, "--older-than-days", "-1"]


@vcase("gc-regular-file", "gc", "a regular file as the archive", "usage", "is a file",
       "f.zarr")
def _(e):
    (e.tmp / "f.zarr").write_text("x")
    return ["gc", str(e.tmp / "f.zarr")]


@vcase("migrate-out-existing", "migrate", "--out an existing archive", "usage",
       "already holds an archive; migrate into a new path (--out)",
       "--out", check=_v1_unchanged)
def _(e):
    return ["migrate", str(_v1(e)), "--out", e.url]


@vcase("characterise-bad-valid-from", "characterise", "--valid-from someday", "usage",
       "'someday'", "--valid-from")
def _(e):
    (e.tmp / "dark").mkdir()
    return ["characterise", "dark", str(e.tmp / "dark"), "--archive", e.url, "--site", SITE,
            "--instrument", "cam", "--valid-from", "someday"]


@vcase("characterise-bad-bayer", "characterise", "--bayer XYZW", "usage", "'XYZW'", "--bayer")
def _(e):
    (e.tmp / "flat").mkdir()
    return ["characterise", "ptc", str(e.tmp / "flat"), "--bayer", "XYZW"]


@vcase("characterise-unknown-site", "characterise", "references for a site the archive lacks",
       "usage", "has no site 'nowhere'", "--site")
def _(e):
    (e.tmp / "dark").mkdir()
    return ["characterise", "dark", str(e.tmp / "dark"), "--archive", e.url, "--site",
            "nowhere", "--instrument", "cam"]


@vcase("twin-zero-days", "twin", "--days 0", "usage", "--days", "--days",
       check=_not_created("z.zarr"))
def _(e):
    return ["twin", "generate", str(e.base / "scene.yaml"), "--start", DAY, "--days", "0",
            "--out", str(e.tmp / "z.zarr"), "--engine", "local"]


@vcase("twin-bad-start", "twin", "--start tomorrow", "usage", "'tomorrow'", "--start",
       check=_not_created("z.zarr"))
def _(e):
    return ["twin", "generate", str(e.base / "scene.yaml"), "--start", "tomorrow", "--out",
            str(e.tmp / "z.zarr"), "--engine", "local"]


@vcase("twin-missing-scene", "twin", "a scene that does not exist", "usage", "no such file",
       "noscene.yaml")
def _(e):
    return ["twin", "generate", str(e.tmp / "noscene.yaml"), "--start", DAY, "--out",
            str(e.tmp / "z.zarr"), "--engine", "local"]


@vcase("info-regular-file", "info", "a regular file as the archive", "usage", "is a file",
       "f.zarr")
def _(e):
    (e.tmp / "f.zarr").write_text("x")
    return ["info", str(e.tmp / "f.zarr")]


@vcase("ingest-sensors-bad-timezone", "ingest", "ingest sensors --timezone Mars/Olympus",
       "usage", "Mars/Olympus", "--timezone")
def _(e):
    (e.tmp / "pyr.csv").write_text("time,st1\n2024-05-01 18:00:00,500\n")
    return ["ingest", "sensors", str(e.tmp / "pyr.csv"), *A, e.url, "--site", SITE,
            "--network", "net2", "--timezone", "Mars/Olympus"]


@vcase("calibrate-track-tiny-image", "calibrate-track", "--image-size 4 4", "usage",
       "--image-size", "--image-size")
def _(e):
    return ["calibrate-track", _track(e), "--site", _site_yaml(e), "--image-size", "4", "4"]


@vcase("calibrate-track-missing-column", "calibrate-track", "a track without y_px", "error",
       "y_px", "track.csv")
def _(e):
    (e.tmp / "track.csv").write_text("time_utc,x_px\n2024-05-01T18:00:00Z,100\n")
    return ["calibrate-track", str(e.tmp / "track.csv"), "--site", _site_yaml(e),
            "--image-size", "480", "480"]


@vcase("calibrate-track-two-points", "calibrate-track", "a track of two points", "error",
       "only 2 valid sun positions", "track.csv")
def _(e):
    (e.tmp / "track.csv").write_text("time_utc,x_px,y_px\n2024-05-01T18:00:00Z,100,200\n"
                                     "2024-05-01T18:05:00Z,110,205\n")
    return ["calibrate-track", str(e.tmp / "track.csv"), "--site", _site_yaml(e),
            "--image-size", "480", "480"]


@vcase("calibrate-uncertainty-negative-sigma", "calibrate-uncertainty", "--sigmas -1",
       "usage", "-1", "--sigmas")
def _(e):
    return ["calibrate-uncertainty", "--sigmas=-1", "--trials", "2", "--out",
            str(e.tmp / "cu")]


@vcase("detect-train-out-folder", "detect-train", "--out an existing folder", "usage",
       "is a folder", "--out")
def _(e):
    (e.tmp / "m").mkdir()
    return ["detect-train", "--out", str(e.tmp / "m"), "--frames", "2"]


@vcase("detect-train-bad-kind", "detect-train", "--kind mono", "usage", "'mono'", "--kind")
def _(e):
    return ["detect-train", "--out", str(e.tmp / "m.txt"), "--kind", "mono"]


def _kept_mine(e: Env, out: Outcome) -> None:
    assert (e.tmp / "dest" / "sites" / "wahrsis-ntu.yaml").read_text() == "mine", \
        "an edited config was overwritten"
    assert "files already there kept" in " ".join(out.stdout.split()), out.stdout  # wrapped


@vcase("examples-copy-existing", "examples", "examples copy over an edited file without "
       "--force (it is kept, and the output says so)", "ok", "files already there kept",
       check=_kept_mine)
def _(e):
    (e.tmp / "dest" / "sites").mkdir(parents=True)
    (e.tmp / "dest" / "sites" / "wahrsis-ntu.yaml").write_text("mine")
    return ["examples", "copy", str(e.tmp / "dest"), "--kind", "sites"]


@vcase("demo-zero-reduce", "demo", "--reduce 0", "usage", "--reduce", "--reduce")
def _(e):
    return ["demo", *A, str(e.tmp / "demo.zarr"), "--reduce", "0"]


@vcase("siting-bad-key", "siting", "a siting config with an unknown key", "error",
       "popluation", "siting.yaml")
def _(e):
    from skycast.storage.configs import resolve_config

    cfg = yaml.safe_load(Path(resolve_config("synthetic-year", "siting")).read_text())
    cfg["popluation"] = 4
    return ["siting", _yaml(e.tmp / "siting.yaml", cfg), "--out", str(e.tmp / "front")]


@vcase("stereo-missing-pair", "stereo", "stereo with a pair file that does not exist",
       "usage", "no such file", "nopair.yaml")
def _(e):
    return ["stereo", "--pair", str(e.tmp / "nopair.yaml"), "--time", "2024-05-01T18:00:00Z"]


@vcase("evaluate-unknown-target", "evaluate", "--targets a target the forecast lacks",
       "error", "targets ['nowhere'] have no measured kt", "nowhere", forecast=True)
def _(e):
    return ["evaluate", *A, e.url, "--site", SITE, "--instrument", "tsi", "--truth", "--targets",
            "nowhere", "--engine", "local"]


@vcase("evaluate-empty-window", "evaluate", "a window with no forecast issues", "error",
       "has no issue times in 2024-06-01..2024-06-01", "forecast/tsi_truth", forecast=True)
def _(e):
    return ["evaluate", *A, e.url, "--site", SITE, "--instrument", "tsi", "--truth", "--start",
            "2024-06-01", "--end", "2024-06-01", "--engine", "local"]


@vcase("evaluate-power-unmeasured", "evaluate", "--variable power --targets s1 (a "
       "pyranometer, no power)", "error", "power", "s1", forecast=True)
def _(e):
    return ["evaluate", *A, e.url, "--site", SITE, "--instrument", "tsi", "--truth", "--variable",
            "power", "--targets", "s1", "--engine", "local"]


# -- running a case ------------------------------------------------------------------------------

OBJECT_FOLDERS = ("snapshots", "manifests", "chunks", "transactions")
"""The folders of an icechunk repository's immutable objects (written once, never rewritten)."""


def committed_state(url: str) -> dict:
    """What an archive holds as committed content: its branches and tags (the snapshot each
    points at) and the sha256 of every object file (snapshots, manifests, chunks).

    Icechunk never rewrites an object file, and a snapshot names its manifests and they their
    chunks, so two states with the same branches and tags whose files present before are
    bit-identical hold the same committed content. A file that appears only after (the chunks
    of an undone commit) is referenced by no branch or tag: it is not content, and
    :func:`changed` ignores it.
    """
    import hashlib

    import icechunk

    from skycast.storage.repository import _storage

    repo = icechunk.Repository.open(_storage(url, {}))
    root = Path(url)
    files = {}
    for d in OBJECT_FOLDERS:
        for f in sorted((root / d).rglob("*")) if (root / d).is_dir() else []:
            if f.is_file():
                files[str(f.relative_to(root))] = hashlib.sha256(f.read_bytes()).hexdigest()
    return {"branches": {b: repo.lookup_branch(b) for b in sorted(repo.list_branches())},
            "tags": {t: repo.lookup_tag(t) for t in sorted(repo.list_tags())}, "files": files}


def changed(before: dict, after: dict) -> list[str]:
    """What differs between two :func:`committed_state`: a moved, new or deleted branch or tag,
    an object file removed or rewritten (empty: the committed content is the same)."""
    out = [f"branch {b}: {before['branches'].get(b)} -> {after['branches'].get(b)}"
           for b in sorted(set(before["branches"]) | set(after["branches"]))
           if before["branches"].get(b) != after["branches"].get(b)]
    out += [f"tag {t}: {before['tags'].get(t)} -> {after['tags'].get(t)}"
            for t in sorted(set(before["tags"]) | set(after["tags"]))
            if before["tags"].get(t) != after["tags"].get(t)]
    out += [f"{f}: {'removed' if f not in after['files'] else 'rewritten'}"
            for f, h in before["files"].items() if after["files"].get(f) != h]
    return out


_FORECASTED: dict[str, str] = {}


def forecasted(base_url: str, domain: str) -> str:
    """The stored archive with a forecast of ``tsi`` (what ``evaluate`` verifies): built once
    per base archive, beside it, by the known-good forecast command."""
    if base_url not in _FORECASTED:
        from typer.testing import CliRunner

        from skycast.flows.cli import app

        url = str(Path(base_url).parent / "a-forecasted.zarr")
        if not Path(url).is_dir():
            tmp = f"{url}.{os.getpid()}.tmp"
            shutil.copytree(base_url, tmp)
            res = CliRunner().invoke(app, [
                "forecast", "--archive", tmp, "--site", SITE, "--instrument", "tsi",
                "--domain", domain, "--camera", "nominal", "--classes", "truth",
                "--horizons-min", "0,1,2", "--engine", "local", "--json"])
            assert res.exit_code == 0, res.output[-2000:]
            try:
                os.rename(tmp, url)
            except OSError:  # another process made it first
                shutil.rmtree(tmp, ignore_errors=True)
        _FORECASTED[base_url] = url
    return _FORECASTED[base_url]


def make_env(base_url: str, domain: str, tmp: Path, *, forecast: bool = False) -> Env:
    """A case's folder with a copy of the stored archive (``forecast``: the one holding a
    forecast of ``tsi``, :func:`forecasted`)."""
    url = tmp / "a.zarr"
    shutil.copytree(forecasted(base_url, domain) if forecast else base_url, url)
    (tmp / "case").mkdir()
    return Env(tmp / "case", str(url), domain, Path(domain).parent)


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


def run_verb_case(c: VerbCase, env: Env) -> tuple[Outcome, bool]:
    """Run the case; returns its outcome and whether the archive's committed content changed
    (:func:`changed`; the state before is taken after the case's files are built, so a
    damaged archive's damage is part of it)."""
    _rebind_log_streams()
    args = c.build(env)
    before = committed_state(env.url)
    out = run_case(Case(c.id, c.verb, c.what, lambda tmp: args, c.expect, c.match, c.names),
                   env.tmp)
    diff = changed(before, committed_state(env.url))
    if diff:
        out.stderr += "\n[corpus] committed content changed: " + "; ".join(diff[:5])
    return out, bool(diff)


def assert_verb_outcome(c: VerbCase, env: Env, out: Outcome, changed: bool) -> None:
    assert_outcome(Case(c.id, c.verb, c.what, lambda tmp: [], c.expect, c.match,
                        c.names or ("partial" if c.expect == "partial" else None)),
                   out, env.tmp)
    if c.expect in ("usage", "error"):
        assert not changed, f"{c.id}: the failed command changed the archive's content"
    if c.check is not None:
        c.check(env, out)


def summary(results: list[dict], kills: list[dict] | None = None) -> str:
    """The corpus line: cases, clear errors, stored changes, kills survived."""
    n = len(results)
    clear = sum(r["clear"] for r in results)
    changed = sum(r["changed"] for r in results if r["expect"] in ("usage", "error"))
    line = (f"{n} cases over {len({r['verb'] for r in results})} verbs: {clear} of {n} "
            f"as stated ({100.0 * clear / max(n, 1):.0f} % clear errors or stated "
            f"outcomes), {changed} stored changes")
    if kills is not None:
        ok = sum(k["survived"] for k in kills)
        line += f", {ok} of {len(kills)} kills survived (rerun equal to an uninterrupted run)"
    return line


def per_verb(results: list[dict]) -> list[str]:
    """One line per verb: its cases, how many had their stated outcome, stored changes."""
    out = []
    for v in sorted({r["verb"] for r in results}):
        rs = [r for r in results if r["verb"] == v]
        out.append(f"{v}: {len(rs)} cases, {sum(r['clear'] for r in rs)} as stated, "
                   f"{sum(r['changed'] for r in rs if r['expect'] in ('usage', 'error'))} "
                   "stored changes")
    return out


def _main() -> None:  # pragma: no cover - the summary command of docs/ARCHIVE.md
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=0, help="kill moments per verb (0: none)")
    ap.add_argument("--base", help="folder of an already built forecast twin (a.zarr, "
                    "domain.yaml); default: build one")
    ap.add_argument("-k", dest="only", help="only the cases whose id contains this")
    ap.add_argument("--part", default="1/1", help="I/N: every N-th case from the I-th (to "
                    "run the corpus in N processes)")
    ns = ap.parse_args()
    from skycast.flows.cli import _native_stdout_to_stderr

    _native_stdout_to_stderr()  # icechunk's own log lines to stderr, as `skycast` does
    root = Path(tempfile.mkdtemp(prefix="verb-corpus-"))
    if ns.base:
        url, dom = str(Path(ns.base) / "a.zarr"), str(Path(ns.base) / "domain.yaml")
    else:
        from forecast_twin import build_forecast_twin

        (root / "base").mkdir()
        url, dom, _ = build_forecast_twin(root / "base")
    results = []
    for k, c in enumerate(VERB_CASES):
        part, of = (int(x) for x in ns.part.split("/"))
        if (ns.only and ns.only not in c.id) or k % of != part - 1:
            continue
        env = make_env(url, dom, root / f"c{k}", forecast=c.forecast)
        out, changed_ = run_verb_case(c, env)
        try:
            assert_verb_outcome(c, env, out, changed_)
            ok, why = True, ""
        except AssertionError as exc:
            ok, why = False, str(exc)[:3000]
        results.append({"id": c.id, "verb": c.verb, "expect": c.expect, "clear": ok,
                        "changed": changed_})
        print(f"{c.id}: {out.kind} (exit {out.exit_code}) {'ok' if ok else 'FAIL ' + why}",
              file=sys.stderr, flush=True)
        shutil.rmtree(root / f"c{k}", ignore_errors=True)
    kills = None
    if ns.kills:
        from test_verb_kills import KILL_VERBS, kill_sweep

        kills = [r for v in KILL_VERBS for r in kill_sweep(v, url, dom, root / f"k-{v}",
                                                           n=ns.kills, seed=7)]
    print("\n".join(per_verb(results)))
    print(summary(results, kills))
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONPATH", str(HERE.parents[1]))
    sys.path.append(str(HERE.parents[1]))  # tests.storage.test_migrate (the layout-1 builder)
    _main()
