"""The verb corpus: every ``skycast`` verb with one thing broken, against a stored archive.

Like the ingest corpus (``bad_input_corpus.py``), each :class:`VerbCase` runs one command
in-process as an operator would, here against a copy of a small stored twin archive
(``tests/forecast_twin.py``: site ``tiny``, cameras ``cam`` and ``tsi``, six pyranometers and a
plant, motion products), and states its exact outcome: ``usage`` (exit 2, one line naming the
option or path), ``error`` (exit 1, one line naming the file or key), ``partial`` (exit 3, the gap
named on stderr and in the result) or ``ok``. For every case that fails, the archive's committed
content must be exactly what it was before: every branch and tag on the same snapshot and every
stored key bit-identical (:func:`committed_state`; the chunk files an undone commit wrote are
referenced by no snapshot and are not content). Cases of a damaged archive compare the branches
and tags only (their damaged chunks cannot be hashed).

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


VERB_CASES: list[VerbCase] = []


def vcase(id: str, verb: str, what: str, expect: str, match: str,  # noqa: A002 - a case id
          names: str | None = None, *, damaged: bool = False, check=None):
    def deco(build):
        VERB_CASES.append(VerbCase(id, verb, what, build, expect, match, names, damaged, check))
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

def _fc(e, *extra):
    return ["forecast", *A, e.url, "--site", SITE, "--instrument", "tsi", "--domain",
            e.domain, "--camera", "nominal", "--classes", "truth", "--engine", "local", *extra]


@vcase("forecast-domain-other-site", "forecast", "a domain whose site: is another site",
       "usage", "is of site 'elsewhere', not 'tiny'", "--domain")
def _(e):
    args = _fc(e)
    args[args.index("--domain") + 1] = _other_domain(e)
    return args


@vcase("forecast-horizon-1e12", "forecast", "--horizons-min 1e12", "usage",
       "outside the valid range 0 to 360 min", "--horizons-min")
def _(e):
    return _fc(e, "--horizons-min", "1e12")


@vcase("forecast-unknown-site", "forecast", "a site the archive does not have (not 'run "
       "skycast detect first')", "usage", "has no site 'nowhere'", "--site")
def _(e):
    args = _fc(e)
    args[args.index("--site") + 1] = "nowhere"
    return args


@vcase("forecast-reversed-window", "forecast", "--end before --start", "usage",
       "reversed window", "--end")
def _(e):
    return _fc(e, "--start", "2024-05-01T18:10:00Z", "--end", "2024-05-01T18:00:00Z")


@vcase("forecast-missing-domain", "forecast", "a domain file that does not exist", "usage",
       "no such file, and no shipped domains config", "nodomain.yaml")
def _(e):
    args = _fc(e)
    args[args.index("--domain") + 1] = str(e.tmp / "nodomain.yaml")
    return args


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
       "no such file (a folder)", "EXPERIMENT")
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


@vcase("nightly-serve-bad-cron", "nightly", "nightly serve with an unparseable cron", "error",
       "'61' is not a valid minute (0-59)", "nightly.yaml")
def _(e):
    return ["nightly", "serve", *A, e.url, "--config",
            _nightly(e, schedule={"cron": "61 3 * * *"})]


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


# -- running a case ------------------------------------------------------------------------------

def committed_state(url: str, *, digests: bool = True) -> dict:
    """What an archive holds as committed content: branches and tags (snapshot ids) and, with
    ``digests``, the sha256 of every stored key."""
    import icechunk

    from skycast.storage.integrity import stored_digests
    from skycast.storage.repository import _storage

    repo = icechunk.Repository.open(_storage(url, {}))
    state = {"branches": {b: repo.lookup_branch(b) for b in sorted(repo.list_branches())},
             "tags": {t: repo.lookup_tag(t) for t in sorted(repo.list_tags())}}
    if digests:
        from skycast.storage.archive import Archive

        state["keys"] = stored_digests(Archive(url, "r"))
    return state


def make_env(base_url: str, domain: str, tmp: Path) -> Env:
    url = tmp / "a.zarr"
    shutil.copytree(base_url, url)
    (tmp / "case").mkdir()
    return Env(tmp / "case", str(url), domain, Path(domain).parent)


def run_verb_case(c: VerbCase, env: Env) -> tuple[Outcome, bool]:
    """Run the case; returns its outcome and whether the archive's committed content changed."""
    before = committed_state(env.url)
    args = c.build(env)
    out = run_case(Case(c.id, c.verb, c.what, lambda tmp: args, c.expect, c.match, c.names),
                   env.tmp)
    after = committed_state(env.url, digests=not c.damaged)
    if c.damaged:
        before = {k: v for k, v in before.items() if k != "keys"}
    return out, before != after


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


def _main() -> None:  # pragma: no cover - the summary command of docs/bad_input.md
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=0, help="kill moments per verb (0: none)")
    ns = ap.parse_args()
    from forecast_twin import build_forecast_twin

    root = Path(tempfile.mkdtemp(prefix="verb-corpus-"))
    url, dom, _ = build_forecast_twin(root / "base")
    results = []
    for k, c in enumerate(VERB_CASES):
        env = make_env(url, dom, root / f"c{k}")
        out, changed = run_verb_case(c, env)
        try:
            assert_verb_outcome(c, env, out, changed)
            ok, why = True, ""
        except AssertionError as exc:
            ok, why = False, str(exc).splitlines()[0]
        results.append({"id": c.id, "verb": c.verb, "expect": c.expect, "clear": ok,
                        "changed": changed})
        print(f"{c.id}: {out.kind} (exit {out.exit_code}) {'ok' if ok else 'FAIL ' + why}",
              file=sys.stderr)
    kills = None
    if ns.kills:
        from test_verb_kills import KILL_VERBS, kill_sweep

        kills = [r for v in KILL_VERBS for r in kill_sweep(v, url, dom, root / f"k-{v}",
                                                           n=ns.kills, seed=7)]
    print(summary(results, kills))
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONPATH", str(HERE.parents[1]))
    _main()
