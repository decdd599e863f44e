"""``skycast twin generate`` on a characterisation scene writes lab folders and truth."""

import json

import numpy as np
import yaml
from typer.testing import CliRunner

from skycast.flows.cli import app
from skycast.storage.lab_frames import open_lab_series


def test_twin_generate_characterisation_scene(configs_dir, tmp_path):
    cfg = yaml.safe_load((configs_dir / "twin" / "characterise.yaml").read_text())
    cfg["camera"]["image_size"] = [48, 48]
    cfg["dark"] = {"exposure_times_ms": [1, 10], "repeats": 2}
    cfg["flat"]["exposure_times_ms"] = [1, 2]
    cfg["flat"]["repeats"] = 2
    for k in ("linearity", "hdr", "stray", "colour"):
        cfg.pop(k)
    cfg["sky"]["times_utc"] = cfg["sky"]["times_utc"][:1]
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(cfg))
    res = CliRunner().invoke(app, ["twin", "generate", str(scene), "--start", "2014-05-13",
                                   "--out", str(tmp_path / "lab"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["stacks"] == {"dark": 4, "flat": 4, "sky": 3}
    s = open_lab_series(tmp_path / "lab" / "dark")
    assert s.shape == (48, 48) and s.exposures_s == [0.001, 0.01]
    truth = json.loads((tmp_path / "lab" / "truth.json").read_text())
    assert truth["read_noise_counts"] == 3.6 and truth["hot_pixels"] >= 0
    assert np.load(tmp_path / "lab" / "truth" / "hot.npy").shape == (48, 48)
    assert (tmp_path / "lab" / "instrument.yaml").is_file()
    assert len(list((tmp_path / "lab" / "sky").glob("*ms.png"))) == 3
