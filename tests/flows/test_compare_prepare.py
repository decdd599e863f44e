"""The comparison's prepare stage on a small twin (seed chapter 7; issue 21: blind by default).

A truth-camera instrument of a comparison (its truth-assisted upper bound) detects through its
own blind geometry (the class product has no truth-named variant) and maps its motion through
the twin's true camera into ``motion/<id>_truth``, over the experiment's days only; its
forecast is read from ``forecast/<id>_truth``. A blind instrument's products keep their names.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd


def _experiment(url: str, dom: str, camera: str):
    from skycast.forecast.experiment import CompareExperiment

    return CompareExperiment.model_validate({
        "id": "tiny-prepare", "archive": url, "site": "tiny", "domain": dom,
        "start": "2024-05-01", "end": "2024-05-01", "prepare": ["detect", "motion"],
        "instruments": [{"label": "USI", "instrument": "cam", "camera": camera,
                         "detect_method": "rbr"},
                        {"label": "TSI", "instrument": "tsi", "camera": "nominal"}]})


def test_truth_camera_instrument_detects_blind_and_maps_motion_into_truth_names(
        forecast_twin, tmp_path):
    from skycast.flows.compare import prepare_instrument
    from skycast.storage.archive import Archive
    from skycast.tasks.compare import forecast_product
    from skycast.tasks.forecast_inputs import open_product

    src, dom, _ = forecast_twin
    url = str(tmp_path / "a.zarr")
    shutil.copytree(src, url)  # the session's archive stays as it is
    exp = _experiment(url, dom, "truth")
    usi = exp.instruments[0]
    assert forecast_product(usi) == "forecast/cam_truth"
    assert forecast_product(exp.instruments[1]) == "forecast/tsi"
    done = prepare_instrument(exp, usi)
    assert set(done) == {"detect", "motion"}
    arc = Archive(url, "r")
    cls = open_product(arc, "tiny", "cloud_class/cam")
    assert cls is not None
    assert cls.attrs["camera_source"] == "nominal"  # no calibration stored: its nominal camera
    assert "truth" not in json.loads(cls.attrs["provenance"]).get("calibration_id", "")
    mot = open_product(arc, "tiny", "motion/cam_truth")
    assert mot is not None and json.loads(mot.attrs["truth_assisted"]) == ["camera"]
    t = pd.DatetimeIndex(mot["time"].values)
    assert t.min() >= pd.Timestamp("2024-05-01") and t.max() < pd.Timestamp("2024-05-02")
    blind = open_product(arc, "tiny", "motion/cam")  # the fixture's blind motion, untouched
    assert blind is not None and "truth_assisted" not in blind.attrs
    assert np.array_equal(np.asarray(blind["u"].values),
                          np.asarray(open_product(Archive(src, "r"), "tiny",
                                                  "motion/cam")["u"].values), equal_nan=True)
    # prepared again: every product is there, nothing is rerun
    assert prepare_instrument(exp, usi) == {}
