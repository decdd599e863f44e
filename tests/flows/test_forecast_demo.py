"""The demo's forecast stage and its report section, on the small twin of tests/forecast_twin.py.

:func:`skycast.flows.forecast.demo_forecast` (the name the demo calls; it runs
:func:`skycast.flows.forecast.demo_forecast_stage`) uses what the demo has made (classes from
the default detector when there is no detection product, the instrument config's nominal camera when no
calibration is stored, the stored motion, the ceilometer's height), forecasts 0-15 min at 30 s
(seed section 6.5.1) and verifies the clear-sky index of every measured target against
persistence (section 7.3.4). :func:`skycast.flows.forecast.demo_forecast_section` (through
:func:`skycast.tasks.forecast_report.forecast_report_section`) turns the result into the
report's title, text, tables and figures.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from skycast.storage.archive import Archive


def test_demo_forecast_stage_and_report_section(forecast_twin, tmp_path):
    from skycast.flows.forecast import demo_forecast, demo_forecast_section
    from skycast.report.content import Report, ReportFigure
    from skycast.tasks.report import write_report

    url, dom, _ = forecast_twin
    # the names the demo calls (skycast.flows.demo_stages): demo_forecast_stage underneath
    res = demo_forecast(url, site="tiny", instrument="cam", domain=dom)
    # what the demo had: no detection product, no calibration, a stored motion product
    # (no calibration: the instrument config's nominal camera, never the twin's truth)
    assert res["classes"] == "detect" and res["camera"] == "nominal" and "motion" not in res
    assert res["forecast"]["product"] == "forecast/cam" and res["seconds"] > 0
    ds = Archive(url, "r").product("tiny", "forecast/cam")
    assert ds.sizes["horizon"] == 31  # 0..900 s every 30 s
    assert ds.attrs["camera_source"] == "nominal" and "truth_assisted" not in ds.attrs
    ev = res["evaluation"]
    assert ev["targets"] == ["plant"] + [f"s{i}" for i in range(6)]
    rec = {r["horizon_s"]: r for r in ev["horizons"]}
    # the twin's record is 20 min: horizons up to 19.5 min have verifying observations, and
    # the shortest horizons must match the measured clear-sky index far better than chance
    assert rec[0]["n"] > 100 and rec[900]["n"] > 0
    assert rec[0]["mae"] < 0.25 and np.isfinite(rec[300]["reference_mae"])

    sec = demo_forecast_section(url, res, site="tiny", instrument="cam")
    assert {"title", "text", "tables", "figures"} <= set(sec)
    tab = sec["tables"][0]
    assert isinstance(tab, pd.DataFrame)
    assert list(tab["horizon [min]"]) == [0, 1, 5, 10, 15]
    assert (tab["n"] > 0).all()
    np.testing.assert_allclose(tab["MAE"], [rec[h]["mae"] for h in (0, 60, 300, 600, 900)])
    assert len(sec["figures"]) == 3
    assert all(isinstance(f, ReportFigure) and f.caption for f in sec["figures"])
    assert "PCC_p: Pearson correlation of the persistence" in sec["figures"][0].caption
    assert "took" in sec["text"] and "issues" in sec["notes"]
    rep = Report("forecast section")
    rep.add_section(**sec)
    files = write_report(rep, str(tmp_path), name="report")
    html = open(files["html"], encoding="utf-8").read()
    assert html.count("data:image/png;base64,") == 3 and "Forecast (chapters 6-7)" in html
