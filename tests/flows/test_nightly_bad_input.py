"""Bad input through the nightly run: the image cases of the ingest corpus
(``bad_input_corpus.py``, groups ``images`` and ``brackets``) become nightly configs with an
``images`` source (``skip_bad`` from the case's ``--skip-bad``) run by ``skycast reprocess``,
and the nightly run's own bad configs. Each must end as its case states: a one-line error naming
the file, or a quarantine record with its reason and everything else stored. The default suite
runs a sample; the slow suite every case."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tests.flows.bad_input_corpus import (
    ARCHIVE,
    CASES,
    SITE_YAML,
    Case,
    assert_outcome,
    run_case,
)

SAMPLE = {"img-truncated-png", "img-truncated-png-skip", "img-wrong-size-skip",
          "img-no-timestamp-skip", "img-16bit-colour"}


def _as_nightly(case: Case, tmp: Path) -> list[str] | None:
    """The case's ``ingest images`` command as a nightly config and a ``reprocess`` command
    (None when the command uses an option the nightly config does not have)."""
    args = case.build(tmp)
    if args[:2] != ["ingest", "images"]:
        return None
    src, rest = args[2], args[3:]
    opts: dict[str, str | bool] = {}
    i = 0
    while i < len(rest):
        k = rest[i]
        if k in ("-a", "--archive", "--site-config", "--instrument-config", "--reduce"):
            opts[k], i = rest[i + 1], i + 2
        elif k in ("--skip-bad", "--new-site"):  # the nightly config creates its sites
            opts[k], i = True, i + 1
        else:
            return None
    site_cfg = yaml.safe_load(Path(opts["--site-config"]).read_text())
    source = {"kind": "images", "instrument": str(opts["--instrument-config"]), "path": src}
    if "--reduce" in opts:
        source["reduce"] = int(opts["--reduce"])
    cfg = {"sites": [{"id": site_cfg["id"], "site_config": str(opts["--site-config"]),
                      "sources": [source],
                      "options": {"ingest": {"skip_bad": bool(opts.get("--skip-bad"))}}}],
           "stages": ["ingest", "report"]}
    (tmp / "nightly.yaml").write_text(yaml.safe_dump(cfg))
    return ["reprocess", "--archive", str(tmp / ARCHIVE), "--config", str(tmp / "nightly.yaml"),
            "--start", "2024-06-01", "--end", "2024-06-01"]


IMAGE_CASES = [c for c in CASES if c.group in ("images", "brackets")
               and c.expect in ("error", "quarantine", "ok")]


def _sensors_as_nightly(case: Case, tmp: Path) -> list[str] | None:
    """The case's ``ingest sensors`` command as a nightly config with a ``sensors`` source and
    a ``reprocess`` command of the solar day of its first row (None when the command uses an
    option the nightly config does not have, or a site other than the corpus' ``syn``)."""
    import re

    args = case.build(tmp)
    if args[:2] != ["ingest", "sensors"]:
        return None
    path, rest = args[2], args[3:]
    opts: dict[str, str | bool] = {}
    i = 0
    while i < len(rest):
        k = rest[i]
        if k in ("-a", "--archive", "--site", "--network", "--format", "--network-config"):
            opts[k], i = rest[i + 1], i + 2
        elif k == "--skip-bad":
            opts[k], i = True, i + 1
        else:
            return None
    if opts.get("--site") != "syn":
        return None
    (tmp / "site.yaml").write_text(SITE_YAML)
    source = {"kind": "sensors", "network": str(opts["--network"]), "path": path,
              "format": str(opts.get("--format", "auto"))}
    if "--network-config" in opts:
        source["network_config"] = str(opts["--network-config"])
    cfg = {"sites": [{"id": "syn", "site_config": str(tmp / "site.yaml"), "sources": [source],
                      "options": {"ingest": {"skip_bad": bool(opts.get("--skip-bad"))}}}],
           "stages": ["ingest", "report"]}
    (tmp / "nightly.yaml").write_text(yaml.safe_dump(cfg))
    day = "2020-06-01"
    try:
        m = re.search(rb"(\d{4}-\d{2}-\d{2})T", Path(path).read_bytes()[:4000])
        day = m.group(1).decode() if m else day
    except OSError:
        pass
    return ["reprocess", "--archive", str(opts.get("-a") or opts.get("--archive")), "--config",
            str(tmp / "nightly.yaml"), "--start", day, "--end", day]


SENSOR_CASES = [c for c in CASES if c.group == "sensors-csv"
                and c.expect in ("error", "quarantine", "ok")]
SENSOR_SAMPLE = {"csv-nan-skip", "csv-minus-300", "csv-duplicate-time", "csv-bad-timestamp",
                 "csv-5000-skip"}


def _params(cases, sample):
    for c in cases:
        marks = [] if c.id in sample else [pytest.mark.slow]
        yield pytest.param(c, id=c.id, marks=marks)


def _run_as_nightly(case, tmp_path, convert) -> None:
    """Run an ingest corpus case as a nightly config (``convert`` builds the command) and hold
    it to the case's expected outcome."""
    reason = case.skip_reason()
    if reason:
        pytest.skip(reason)
    cmd = convert(case, tmp_path)
    if cmd is None:
        pytest.skip("the case uses an ingest option the nightly config does not have")
    nightly = Case(case.id, case.group, case.what, lambda tmp: cmd, case.expect, case.match,
                   case.names, case.check, case.data, case.requires)
    assert_outcome(nightly, run_case(nightly, tmp_path), tmp_path)


@pytest.mark.parametrize("case", list(_params(SENSOR_CASES, SENSOR_SAMPLE)))
def test_sensor_case_through_the_nightly_run(case, tmp_path):
    _run_as_nightly(case, tmp_path, _sensors_as_nightly)


@pytest.mark.parametrize("case", list(_params(IMAGE_CASES, SAMPLE)))
def test_image_case_through_the_nightly_run(case, tmp_path):
    _run_as_nightly(case, tmp_path, _as_nightly)


def _nightly_case(tmp: Path, text: str) -> list[str]:
    (tmp / "n.yaml").write_text(text)
    return ["reprocess", "--archive", str(tmp / ARCHIVE), "--config", str(tmp / "n.yaml"),
            "--start", "2024-06-01", "--end", "2024-06-01"]


CONFIG_CASES = [
    ("unknown-key", "sites: [{id: s, colour: red}]\n", "error", "colour", "n.yaml"),
    ("not-a-mapping", "- sites\n", "error", "expected a mapping", "n.yaml"),
    ("unsafe-site-id", "sites: [{id: '../x'}]\n", "error", "id", "n.yaml"),
    ("unknown-stage", "sites: [{id: s}]\nstages: [ingest, warp]\n", "error", "stages.1",
     "n.yaml"),
    ("empty", "", "error", "empty configuration file", "n.yaml"),
    ("missing-scene", "sites: [{id: s, sources: [{kind: twin, scene: /nope/scene.yaml}]}]\n",
     "error", "not found", "/nope/scene.yaml"),
    ("no-solar-day", "sites: [{id: s}]\n", "error", "solar day is unknown", "site s"),
]


@pytest.mark.parametrize("cid,text,expect,match,names", CONFIG_CASES,
                         ids=[c[0] for c in CONFIG_CASES])
def test_bad_nightly_config(cid, text, expect, match, names, tmp_path):
    c = Case(f"nightly-{cid}", "nightly", cid, lambda tmp: _nightly_case(tmp, text), expect,
             match, names)
    assert_outcome(c, run_case(c, tmp_path), tmp_path)


def test_missing_day_folder_is_a_partial_run(tmp_path):
    (tmp_path / "site.yaml").write_text("id: syn\nlatitude: 1.35\nlongitude: 103.68\n"
                                        "altitude_m: 40\n")
    (tmp_path / "inst.yaml").write_text("id: cam\nsite: syn\nimage_size: [64, 48]\n")
    cfg = {"sites": [{"id": "syn", "site_config": str(tmp_path / "site.yaml"), "sources": [
        {"kind": "images", "instrument": str(tmp_path / "inst.yaml"),
         "path": str(tmp_path / "imgs" / "{day}")}]}], "stages": ["ingest", "report"]}
    cmd = _nightly_case(tmp_path, yaml.safe_dump(cfg))
    c = Case("nightly-missing-day", "nightly", "", lambda tmp: cmd, "partial",
             "does not exist", "partial")
    out = run_case(c, tmp_path)
    assert_outcome(c, out, tmp_path)  # exit 3, the missing folder named on stderr
    from skycast.storage import nightly_state as state
    from skycast.storage.archive import Archive

    res = state.checkpoints(Archive(str(tmp_path / ARCHIVE), "r"), "syn", "2024-06-01")
    src = res["ingest"]["result"]["images:inst"]
    assert src == {"written": 0, "missing_folder": str(tmp_path / "imgs" / "2024-06-01")}


def test_corpus_breadth_through_the_nightly_run():
    assert len(IMAGE_CASES) + len(CONFIG_CASES) + 1 >= 35
    assert len(SENSOR_CASES) >= 25
