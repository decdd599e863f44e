"""The site-day report says when a stage's result was computed with the twin's truth."""

from skycast.tasks.nightly_report import report_markdown
from skycast.truth import truth_attrs, truth_product_name


def test_truth_assisted_sections_say_so_and_blind_ones_do_not():
    results = {"forecast": {"status": "done", "result": {
                   "u1": {"product": "forecast/u1_truth", "truth_assisted": ["camera"]}}},
               "motion": {"status": "done", "result": {"u1": {"product": "motion/u1"}}}}
    md = report_markdown("s", "2024-05-01", results)
    assert "## forecast (TRUTH-ASSISTED)" in md and "truth_assisted: ['camera']" in md
    assert "the twin's true camera" in md
    assert "## motion\n" in md and "## motion (TRUTH" not in md


def test_truth_names_and_attributes():
    assert truth_product_name("forecast/u1", []) == "forecast/u1"
    assert truth_product_name("forecast/u1", ["classes"]) == "forecast/u1_truth"
    assert truth_attrs([]) == {}
    a = truth_attrs(["height", "camera"])
    assert a["truth_assisted"] == '["camera", "height"]' and "truth_ceilometer" in a["truth_note"]
