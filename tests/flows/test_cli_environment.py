"""What a verb leaves in the user's environment (issue 22, item 4).

Each check runs the command line in a fresh interpreter with ``HOME`` pointed to an empty
folder and an empty working folder, without Prefect settings, as a new user would run it:

- verbs that run no flow (folder verbs, stereo, info, help, evaluate-table, calibrate-track,
  characterise, examples) never import Prefect, and nothing appears in ``HOME`` or the working
  folder but what the verb was told to write (no ``~/.prefect``, no ``./.prefect``);
- ``nightly serve`` without a Prefect server refuses at once (exit 2) naming the command that
  starts one, before it reads the config or the archive, and imports nothing of Prefect;
- ``info s3://...`` without the s3 extra is one line naming the extra (exit 2);
- Prefect's client telemetry is off (``DO_NOT_TRACK``) wherever skycast configures Prefect.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

RUNNER = r"""
import json, sys
block = json.loads(sys.argv[1])
for name in block.get("block", []):
    sys.modules[name] = None  # as if the package were not installed
from skycast.flows.cli import app
out = []
for args in block["runs"]:
    code = app(args, standalone_mode=False)
    out.append({"args": args, "code": code, "prefect": "prefect" in sys.modules})
print("RESULT " + json.dumps(out))
"""


def _env(home: Path) -> dict:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("PREFECT_", "DO_NOT_TRACK", "SKYCAST_"))}
    env["HOME"] = str(home)
    env["XDG_CONFIG_HOME"] = str(home / ".config")
    env["XDG_CACHE_HOME"] = str(home / ".cache")
    env["MPLCONFIGDIR"] = str(home / ".mpl")  # matplotlib's cache, named so it is not counted
    env["NUMBA_CACHE_DIR"] = str(home / ".numba")
    return env


def _run(tmp_path: Path, runs: list[list[str]], block: list[str] | None = None):
    home, work = tmp_path / "home", tmp_path / "work"
    home.mkdir(exist_ok=True)
    work.mkdir(exist_ok=True)
    p = subprocess.run([sys.executable, "-c", RUNNER, json.dumps({"runs": runs,
                                                                  "block": block or []})],
                       cwd=work, env=_env(home), capture_output=True, text=True, timeout=300)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    assert lines, p.stdout + p.stderr
    return json.loads(lines[-1][7:]), p.stderr, home, work


def _user_files(folder: Path) -> set[str]:
    skip = (".mpl", ".numba", ".cache", ".config")
    return {str(p.relative_to(folder)) for p in folder.rglob("*")
            if not str(p.relative_to(folder)).startswith(skip)}


@pytest.fixture
def inputs(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    h, w = 120, 160
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.full((h, w, 3), 2, np.uint8)
    img[(xx - w / 2) ** 2 + (yy - h / 2) ** 2 <= (0.45 * h) ** 2] = (70, 120, 210)
    for i in range(2):
        cv2.imwrite(str(d / f"sky_{i}.jpg"), img[..., ::-1])
    table = tmp_path / "table.csv"
    table.write_text("time_utc,horizon_s,forecast,observed,reference\n" + "\n".join(
        f"2024-05-01T10:{m:02d}:00Z,300,{500 + m},{505 + 2 * m},{510 - m}" for m in range(20))
        + "\n")
    (tmp_path / "empty").mkdir()
    return d, table, tmp_path


def test_verbs_without_flows_do_not_import_prefect_or_write_home(inputs):
    d, table, base = inputs
    masks = base / "masks"
    runs = [
        ["--help"],
        ["examples", "list", "--json"],
        ["info", str(base / "no-archive.zarr")],
        ["detect-folder", str(d), "--out", str(masks), "--method", "hyta"],
        ["evaluate-table", str(table), "--json"],
        ["stereo", "--pair", "no-such-pair", "--time", "2015-10-29T04:58:01Z"],
        ["stereo", "--help"],
        ["calibrate-track", str(base / "no-track.csv"), "--site", "wahrsis-ntu",
         "--image-size", "64", "64"],
        ["forecast-folder", str(d), "--time-pattern", "sky_%S.jpg", "--site", "wahrsis-ntu",
         "--measurements", str(base / "no-ghi.csv")],
        ["motion-folder", "--help"],
        ["characterise", "dark", str(base / "empty")],
        # a shipped study, its data looked for under a folder without it (local engine)
        ["siting", "hope-melpitz-10", "--out", str(base / "siting"), "--data",
         str(base / "empty")],
    ]
    res, err, home, work = _run(base, runs)
    codes = {" ".join(r["args"][:2]): r["code"] for r in res}
    assert codes["detect-folder " + str(d)] == 0, err
    assert codes["evaluate-table " + str(table)] == 0, err
    assert codes["examples list"] == 0
    assert codes["stereo --pair"] == 2 and codes["calibrate-track " + str(base / "no-track.csv")
                                                 ] == 2
    assert codes["info " + str(base / "no-archive.zarr")] == 2  # a missing path: usage
    assert codes["characterise dark"] == 1  # an empty lab folder: bad contents, a data error
    assert codes["siting hope-melpitz-10"] == 1 and "give that folder with --data DIR" in err
    imported = [r["args"] for r in res if r["prefect"]]
    assert not imported, f"Prefect imported by {imported[0]}"
    assert _user_files(home) == set(), _user_files(home)
    assert _user_files(work) == set(), _user_files(work)  # no ./.prefect, nothing else
    assert sorted(p.name for p in masks.iterdir()) == ["sky_0.png", "sky_1.png"]
    assert "usage data" not in err.lower() and "telemetry" not in err.lower()


def test_nightly_serve_without_a_server_and_info_s3_without_the_extra(tmp_path):
    res, err, home, work = _run(tmp_path, [
        ["nightly", "serve", "--archive", str(tmp_path / "a.zarr"), "--config", "no-such"],
        ["info", "s3://bucket/a.zarr"]], block=["s3fs"])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 2, err  # one line each
    # serve: refused at once, naming the command that starts a server
    assert res[0]["code"] == 2
    assert "prefect server start" in lines[0] and "PREFECT_API_URL" in lines[0]
    assert "no-such" not in lines[0]  # the config was not read (nor the archive)
    assert not res[0]["prefect"]
    assert not (tmp_path / "a.zarr").exists()
    # info on s3:// without s3fs: the extra to install
    assert res[1]["code"] == 2 and "pip install 'skycast[s3]'" in lines[1], err
    assert _user_files(home) == set() and _user_files(work) == set()


def test_nightly_serve_refuses_when_the_configured_server_does_not_answer(tmp_path):
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    home = tmp_path / "home"
    (home / ".prefect").mkdir(parents=True)
    (home / ".prefect" / "profiles.toml").write_text(
        f'active = "mine"\n[profiles.mine]\nPREFECT_API_URL = "http://127.0.0.1:{port}/api"\n')
    res, err, _, work = _run(tmp_path, [
        ["nightly", "serve", "--archive", str(tmp_path / "a.zarr"), "--config", "example"]])
    assert res[0]["code"] == 2 and f"127.0.0.1:{port}" in err and "profile mine" in err
    assert "prefect server start" in err and not res[0]["prefect"]
    assert _user_files(work) == set()


def test_configure_prefect_turns_client_telemetry_off(monkeypatch):
    from skycast.flows.runtime import configure_prefect

    for k in ("DO_NOT_TRACK", "PREFECT_SERVER_ANALYTICS_ENABLED", "PREFECT_HOME"):
        monkeypatch.delenv(k, raising=False)
    configure_prefect()
    assert os.environ["DO_NOT_TRACK"] == "1"
    assert os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] == "false"
    from prefect._internal.analytics.enabled import is_telemetry_enabled

    assert not is_telemetry_enabled()
