"""The nightly height stage's working size (``height.working_size_px``, seed section 5.3.5):
the config field, and the method options it gives under the pair file's own."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from skycast.nightly_config import HeightOptions
from skycast.tasks.height import run_stereo, working_size_defaults

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from stereo_pair_files import TIME, write_twin_pair  # noqa: E402


def test_working_size_option_is_strict_with_the_measured_default():
    assert HeightOptions().working_size_px == 384
    assert HeightOptions(working_size_px=None).working_size_px is None
    for bad in ({"working_size_px": 8}, {"working_size_px": 300.5}, {"working_size": 256}):
        with pytest.raises(ValidationError):
            HeightOptions(**bad)


def test_working_size_defaults_only_for_the_measured_method():
    assert working_size_defaults("dp", 256) == {"max_size_px": 256}
    assert working_size_defaults("sgbm", 200) == {}  # its error there is not measured
    assert working_size_defaults("gpm", 256) == {}  # no pseudo-images
    assert working_size_defaults("dp", None) == {}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return write_twin_pair(tmp_path_factory.mktemp("pair"))


def test_defaults_sit_under_the_pair_files_options(files, tmp_path):
    kw = dict(data_dir=str(files["data"]), configs_dir=str(files["configs"]))
    # the pair file says dp max_size_px 256: it wins over the nightly default
    rec, res, _ = run_stereo(str(files["pair"]), TIME, defaults={"max_size_px": 64}, **kw)
    assert rec["provenance"]["options"]["max_size_px"] == 256
    # without it, the default applies (and an explicit option wins over both)
    pair = yaml.safe_load(Path(files["pair"]).read_text())
    pair.pop("options")
    bare = Path(files["configs"]) / "pairs" / "bare.yaml"
    bare.write_text(yaml.safe_dump(pair))
    rec, res, _ = run_stereo(str(bare), TIME, defaults={"max_size_px": 64}, **kw)
    assert rec["provenance"]["options"]["max_size_px"] == 64
    assert max(res.info["pseudo_image_px"]) <= 64
    rec, _, _ = run_stereo(str(bare), TIME, defaults={"max_size_px": 64},
                           options={"max_size_px": 96}, **kw)
    assert rec["provenance"]["options"]["max_size_px"] == 96


@pytest.fixture(scope="module")
def archive_pair(tmp_path_factory):
    from stereo_pair_files import write_twin_archive

    root = tmp_path_factory.mktemp("arc")
    return write_twin_archive(str(root / "twin.zarr"), pair_yaml=root / "pair.yaml")


def test_a_reading_session_opens_the_archive_once_with_the_same_records(archive_pair,
                                                                         monkeypatch):
    import skycast.storage.archive as archive_mod
    from skycast.storage.stereo import reading_session
    from skycast.tasks.height import stereo_once

    opened = []
    real = archive_mod.Archive

    class Counting(real):
        def __init__(self, *a, **k):
            opened.append(a[0] if a else k.get("url"))
            super().__init__(*a, **k)

    monkeypatch.setattr(archive_mod, "Archive", Counting)
    pair, times = str(archive_pair["pair_path"]), archive_pair["times"]
    plain = [stereo_once(pair, t) for t in times]
    n_plain = len(opened)
    opened.clear()
    with reading_session():
        held = [stereo_once(pair, t) for t in times]
    assert len(opened) == 1 < n_plain / len(times)  # once for both times, not per read
    for a, b in zip(plain, held, strict=True):
        assert {k: v for k, v in a.items() if k != "seconds"} == \
            {k: v for k, v in b.items() if k != "seconds"}
    opened.clear()
    stereo_once(pair, times[0])  # outside the block: opened afresh again
    assert len(opened) == n_plain / len(times)
