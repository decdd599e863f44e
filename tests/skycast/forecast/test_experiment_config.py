"""The comparison experiment's configuration (skycast.forecast.experiment): per-instrument
detection method and ray-trace options, unknown keys and names refused."""

import pydantic
import pytest

from skycast.forecast.experiment import CompareExperiment, InstrumentRun

BASE = {"id": "x", "archive": "a.zarr", "site": "s", "domain": "d", "start": "2024-05-01",
        "end": "2024-05-02"}


def _exp(**usi):
    return {**BASE, "instruments": [{"label": "USI", "instrument": "usi", **usi},
                                    {"label": "TSI", "instrument": "tsi"}]}


def test_detect_method_defaults_to_auto_and_accepts_registered_names():
    e = CompareExperiment.model_validate(_exp(detect_method=" Learned_HDR "))
    assert e.instruments[0].detect_method == "learned_hdr"
    assert e.instruments[1].detect_method == "auto"
    assert InstrumentRun(label="T", instrument="tsi", detect_method="rbr").detect_method == "rbr"


def test_unknown_detect_method_lists_the_valid_ones():
    with pytest.raises(pydantic.ValidationError, match="unknown detection method 'cls'.*"
                       "valid: auto, .*csl"):
        CompareExperiment.model_validate(_exp(detect_method="cls"))
    with pytest.raises(pydantic.ValidationError, match="detect_methd"):
        CompareExperiment.model_validate(_exp(detect_methd="csl"))
