"""Shipped configs by id or path on every verb, and ``skycast examples list|copy``.

The resolver (:func:`skycast.storage.configs.resolve_config`): an existing path wins, else a
shipped id under the installed ``skycast.configs`` package (also its file name and its
source-checkout path ``configs/<folder>/<id>.yaml``), else one line listing the shipped ids
(exit 2 on the command line). Each verb that reads a config is run from an empty folder with a
shipped id and must get past the option (checked on what the verb says next, not on a crash).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from skycast.errors import ConfigError
from skycast.flows.cli import app
from skycast.storage.configs import (
    SHIPPED_FOLDERS,
    copy_shipped,
    default_configs_dir,
    resolve_config,
    shipped_ids,
)


def _run(args):
    r = CliRunner().invoke(app, [str(a) for a in args])
    return r.exit_code, r.stdout, r.stderr


def test_resolver_path_id_filename_checkout_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # an empty folder: configs/ of the checkout is not here
    shipped = default_configs_dir() / "pairs" / "wahrsis.yaml"
    for value in ("wahrsis", "wahrsis.yaml", "configs/pairs/wahrsis.yaml"):
        assert Path(resolve_config(value, "pairs")) == shipped
    own = tmp_path / "wahrsis"  # a file of the user's with the same name wins
    own.write_text("id: mine\n")
    assert resolve_config("wahrsis", "pairs") == "wahrsis"
    assert resolve_config("s3://bucket/pair.yaml", "pairs") == "s3://bucket/pair.yaml"
    with pytest.raises(ConfigError) as exc:
        resolve_config("nope", "twin")
    msg = str(exc.value)
    assert "nope" in msg and "demo" in msg and "cumulus" in msg and "examples list" in msg
    (tmp_path / "adir").mkdir()
    with pytest.raises(ConfigError, match="folder"):
        resolve_config("adir", "sites")


def test_every_shipped_folder_has_ids_and_the_ids_are_installed_files():
    for folder in SHIPPED_FOLDERS:
        ids = shipped_ids(folder)
        assert ids, folder
        for i in ids:
            assert (default_configs_dir() / folder / f"{i}.yaml").is_file()


def test_examples_list_and_copy(tmp_path):
    code, out, err = _run(["examples", "list", "--json"])
    assert code == 0, err
    res = json.loads(out)
    assert set(res["configs"]) == set(SHIPPED_FOLDERS)
    assert "wahrsis" in res["configs"]["pairs"] and "example" in res["configs"]["nightly"]
    code, out, err = _run(["examples", "copy", tmp_path / "ex", "--json"])
    assert code == 0, err
    written = json.loads(out)["written"]
    n = sum(len(shipped_ids(f)) for f in SHIPPED_FOLDERS)
    assert len(written) == n
    for folder in SHIPPED_FOLDERS:
        for i in shipped_ids(folder):
            copy = tmp_path / "ex" / folder / f"{i}.yaml"
            assert copy.read_bytes() == (default_configs_dir() / folder / f"{i}.yaml"
                                         ).read_bytes()
    # an edited copy is kept unless --force
    edited = tmp_path / "ex" / "sites" / "wahrsis-ntu.yaml"
    edited.write_text("id: mine\n")
    assert copy_shipped(tmp_path / "ex") == []
    assert edited.read_text() == "id: mine\n"
    code, out, _ = _run(["examples", "copy", tmp_path / "ex", "--force", "--kind", "sites",
                         "--json"])
    assert code == 0 and len(json.loads(out)["written"]) == len(shipped_ids("sites"))
    assert yaml.safe_load(edited.read_text())["id"] == "wahrsis-ntu"
    code, _, err = _run(["examples", "copy", tmp_path / "ex", "--kind", "nope"])
    assert code == 2 and "nope" in err and "pairs" in err
    (tmp_path / "file").write_text("x")
    code, _, err = _run(["examples", "copy", tmp_path / "file"])
    assert code == 2 and "not a folder" in err


# (args with a shipped id, text the verb prints once past the option)
VERBS = [
    (["twin", "generate", "nope", "--start", "2024-01-01", "--out", "{t}/a.zarr"], None),
    (["siting", "nope", "--out", "{t}/o"], None),
    (["stereo", "--pair", "nope", "--time", "2015-10-29T04:58:01Z"], None),
    (["calibrate-track", "{t}/none.csv", "--site", "nope", "--image-size", "64", "64"], None),
    (["nightly", "run", "--archive", "{t}/a.zarr", "--config", "nope", "--engine", "local"],
     None),
    (["reprocess", "--archive", "{t}/a.zarr", "--config", "nope", "--start", "2024-01-01",
      "--end", "2024-01-01"], None),
    (["forecast-folder", "{t}", "--time-pattern", "%H.jpg", "--site", "nope",
      "--measurements", "{t}/g.csv"], None),
    (["compare", "nope"], None),
    (["ingest", "images", "{t}", "--archive", "{t}/a.zarr", "--site-config", "nope",
      "--instrument-config", "wahrsis3"], None),
    (["ingest", "sensors", "{t}/g.csv", "--archive", "{t}/a.zarr", "--network-config", "nope"],
     None),
]


@pytest.mark.parametrize("args", [v[0] for v in VERBS], ids=lambda a: " ".join(a[:2]))
def test_unknown_id_is_a_usage_error_listing_the_shipped_ids(args, tmp_path):
    (tmp_path / "g.csv").write_text("time_utc,ghi\n")
    code, out, err = _run([a.format(t=tmp_path) for a in args])
    assert code == 2, err
    assert "nope" in err and "shipped" in err and len(err.strip().splitlines()) == 1


def test_shipped_ids_get_past_the_option(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # the pair id reaches the data: the WAHRSIS images are looked for under --data
    code, _, err = _run(["stereo", "--pair", "wahrsis", "--data", tmp_path, "--time",
                         "2015-10-29T04:58:01Z"])
    assert code == 1 and "wahrsis" in err and "no shipped" not in err
    # the site id reaches the track file
    (tmp_path / "t.csv").write_text("time_utc,x_px,y_px\n2024-05-01T10:00:00Z,10,10\n")
    code, _, err = _run(["calibrate-track", tmp_path / "t.csv", "--site", "wahrsis-ntu",
                         "--image-size", "64", "64"])
    assert code == 1 and "t.csv" in err and "no shipped" not in err
    assert not (tmp_path / ".prefect").exists()  # neither verb touches Prefect
    # the nightly config id is read: its sites are what --sites is checked against
    code, _, err = _run(["nightly", "run", "--archive", tmp_path / "none.zarr", "--config",
                         "example", "--engine", "local", "--sites", "nosuchsite"])
    assert code == 1 and "nosuchsite" in err and "not in the nightly config" in err
