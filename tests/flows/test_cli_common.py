"""What every verb shares: --version, choices in --help, -v/-q, --json purity, exit codes."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from skycast import __version__
from skycast.flows.cli import app
from skycast.flows.cli_common import clean_json, json_text


def _csv(tmp_path, body="time,a,b\n2020-06-01T12:00:00Z,500,510\n2020-06-01T12:01:00Z,505,inf\n"):
    p = tmp_path / "s.csv"
    p.write_text(body)
    return p


def test_version():
    r = CliRunner().invoke(app, ["--version"])
    assert r.exit_code == 0 and r.stdout.strip() == f"skycast {__version__}"


@pytest.mark.parametrize("verb, choices", [
    (["ingest", "sensors"], ["auto|csv|hope-melpitz|pv-plant|midc|srml|surfrad|arm",
                             "local|prefect"]),
    (["ingest", "images"], ["local|prefect"]),
    (["twin", "generate"], ["local|prefect"]),
    (["siting"], ["local|prefect"]),
    (["calibrate-track"], ["perspective|stereographic|equidistant|equisolid|orthographic",
                           "bic|full"]),
    (["calibrate-uncertainty"], ["bic|full"]),
])
def test_help_lists_the_choices(verb, choices):
    r = CliRunner().invoke(app, [*verb, "--help"], env={"COLUMNS": "400"})
    assert r.exit_code == 0
    for c in choices:
        assert c in r.stdout, (c, r.stdout)
    assert "--json" in r.stdout


def test_json_only_on_stdout_and_nan_as_null(tmp_path):
    url = str(tmp_path / "a.zarr")
    r = CliRunner().invoke(app, ["ingest", "sensors", str(_csv(tmp_path)), "-a", url, "--site",
                                 "s", "--network", "n", "--new-site", "--skip-bad", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)  # the whole of stdout is one object
    assert out["files"][0]["quarantined"] == 1 and out["files"][0]["n_time"] == 2
    assert "n files" in r.stderr  # the progress bar went to stderr
    r = CliRunner().invoke(app, ["info", url, "--json"])
    info = json.loads(r.stdout)
    assert info["rows"][0]["count"] == 2 and "infinite value" in info["quarantine"][0]["reason"]
    # without --json: the human lines, no JSON
    r = CliRunner().invoke(app, ["info", url])
    assert r.exit_code == 0 and "quarantined s:" in r.stdout and not r.stdout.startswith("{")


def test_clean_json_nan_inf_numpy():
    obj = {"a": float("nan"), "b": [np.float64(np.inf), np.int64(3)], "c": np.array([1.0, np.nan]),
           "t": pd.Timestamp("2020-01-01", tz="UTC")}
    assert clean_json(obj) == {"a": None, "b": [None, 3], "c": [1.0, None],
                               "t": "2020-01-01T00:00:00+00:00"}
    assert json.loads(json_text({"x": -math.inf})) == {"x": None}


def test_quiet_hides_progress_verbose_adds_traceback(tmp_path, monkeypatch):
    for key in ("PREFECT_LOGGING_LEVEL", "PREFECT_LOGGING_LOGGERS_PREFECT_FLOW_RUNS_LEVEL",
                "PREFECT_LOGGING_LOGGERS_PREFECT_TASK_RUNS_LEVEL"):
        monkeypatch.delenv(key, raising=False)  # -q/-v set them; restored after the test
    url = str(tmp_path / "a.zarr")
    r = CliRunner().invoke(app, ["-q", "ingest", "sensors", str(_csv(tmp_path)), "-a", url,
                                 "--site", "s", "--network", "n", "--new-site", "--skip-bad"])
    assert r.exit_code == 0 and r.stderr == "" and "2 times x 2 stations" in r.stdout
    bad = _csv(tmp_path, "2020-06-01T12:00:00Z,1\n")
    r = CliRunner().invoke(app, ["ingest", "sensors", str(bad), "-a", url, "--site", "s",
                                 "--network", "n"])
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert r.stderr.strip().splitlines()[-1].startswith(f"error: {bad}: no header row")
    r = CliRunner().invoke(app, ["-v", "ingest", "sensors", str(bad), "-a", url, "--site", "s",
                                 "--network", "n"])
    assert r.exit_code == 1 and "Traceback" in r.stderr  # -v: for a bug report
    from skycast.flows.cli_common import set_verbosity

    set_verbosity(0)


def test_calibrate_uncertainty_writes_under_the_working_directory(tmp_path, monkeypatch):
    import skycast.flows.calibrate as flows_calibrate

    seen = {}

    def fake(sig, **kw):
        seen.update(kw, sigmas=sig)
        return [{"sigma_px": s, "true_rmse_px": {"mean": 0.1, "p5": 0.05, "p95": float("nan")}}
                for s in sig]

    monkeypatch.setattr(flows_calibrate, "run_monte_carlo", fake)
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(app, ["calibrate-uncertainty", "--sigmas", "0.75,5.2", "--trials",
                                 "3", "--json"])
    assert r.exit_code == 0, r.output
    assert seen["out_dir"] == "out/calibration-uncertainty" and seen["sigmas"] == [0.75, 5.2]
    assert json.loads(r.stdout)["rows"][0]["p95"] is None


def test_option_checks_name_the_option_and_what_is_valid():
    import typer

    from skycast.flows.cli_common import (
        HORIZON_MAX_S,
        check_day_range,
        check_horizons,
        check_window,
        exit_partial,
        gap,
    )

    with pytest.raises(typer.BadParameter, match="reversed window: --end 2024-05-01 is before"):
        check_window("2024-05-02", "2024-05-01")
    check_window("2024-05-01", "2024-05-01")  # one day is a window
    check_window("2024-05-01T10:00Z", None)
    with pytest.raises(typer.BadParameter, match="reversed range '2024-05-02..2024-05-01'"):
        check_day_range("2024-05-02..2024-05-01", "--csl-days")
    assert check_day_range("2024-05-01", "--csl-days") == ("2024-05-01", "2024-05-01")
    with pytest.raises(typer.BadParameter, match="horizon 1e\\+12 min is outside the valid "
                       "range 0 to 360 min"):
        check_horizons([6e13], "--horizons", unit_s=60.0)
    assert check_horizons([0.0, HORIZON_MAX_S]) == [0.0, HORIZON_MAX_S]
    exit_partial([])  # nothing missing: no exit
    with pytest.raises(typer.Exit) as ex:
        exit_partial([gap("forecast", "no cloud_class/cam product", site="s", day="d",
                          instrument="cam")])
    assert ex.value.exit_code == 3


def test_native_stdout_goes_to_stderr_under_json(tmp_path):
    """icechunk's own log lines (written by Rust to file descriptor 1) never reach stdout."""
    import subprocess
    import sys

    from skycast.storage.archive import Archive

    url = str(tmp_path / "a.zarr")
    Archive(url, "a")
    code = ("import os, sys; sys.argv = ['skycast', 'info', sys.argv[1], '--json'];"
            "from skycast.flows import cli; cli._native_stdout_to_stderr();"
            "os.write(1, b'NATIVE LOG LINE\\n'); cli.app()")
    out = subprocess.run([sys.executable, "-c", code, url], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert "NATIVE LOG LINE" in out.stderr and "NATIVE" not in out.stdout
    json.loads(out.stdout)
