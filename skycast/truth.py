"""Ground truth of the synthetic twin: what it is, and how what was computed with it is marked.

Truth is every product group whose name starts with ``truth`` (``truth_camera/<id>``,
``truth_cloud_class/<id>``, ``truth_ceilometer``, ...) and the twin's sensor columns ending in
``_true`` (``ghi_true``, ``kt_true``). No stage reads truth unless the user names it
(``--camera truth``, ``--classes truth``, ``--height truth`` or the same keys of a config);
then what it writes carries ``truth_assisted`` (the list of what came from truth) and says so
in words, and the product's name holds ``truth`` (:func:`truth_product_name`), so that a
blind reader never picks it up by its ordinary name.
"""

from __future__ import annotations

import json
from collections.abc import Iterable

__all__ = ["TRUTH_PREFIX", "TRUTH_SUFFIX", "is_truth_product", "is_truth_column",
           "truth_assisted", "truth_product_name", "truth_attrs", "truth_sentence",
           "arrays_equal", "compare_arrays", "values_equal", "compare_attrs"]

TRUTH_PREFIX = "truth"
TRUTH_SUFFIX = "_truth"

_WHAT = {"camera": "the twin's true camera (truth_camera)",
         "classes": "the twin's true cloud classes (truth_cloud_class)",
         "height": "the twin's true cloud base (truth_ceilometer)",
         "calibration": "a calibration seeded from the twin's true camera"}


def is_truth_product(name: str) -> bool:
    """Whether a product path below ``<site>/products/`` is truth (its first part starts
    with ``truth``)."""
    return str(name).strip("/").split("/")[0].startswith(TRUTH_PREFIX)


def is_truth_column(name: str) -> bool:
    """Whether a sensor variable is a twin truth column (``*_true``)."""
    return str(name).endswith("_true")


def truth_assisted(**sources) -> list[str]:
    """The keys whose source is ``truth`` (``camera="truth", classes="product"`` ->
    ``["camera"]``), sorted."""
    return sorted(k for k, v in sources.items() if isinstance(v, str) and v == "truth")


def truth_product_name(name: str, assisted: Iterable[str]) -> str:
    """``name`` itself when nothing is truth-assisted, else with ``_truth`` on its last part
    (``forecast/usi1`` -> ``forecast/usi1_truth``)."""
    return f"{name}{TRUTH_SUFFIX}" if list(assisted) else name


def truth_sentence(assisted: Iterable[str]) -> str:
    """A sentence saying what came from the twin's ground truth ('' when nothing did)."""
    a = list(assisted)
    if not a:
        return ""
    return ("TRUTH-ASSISTED: computed with " + "; ".join(_WHAT.get(k, k) for k in a)
            + " - not a blind result.")


def truth_attrs(assisted: Iterable[str]) -> dict:
    """Attributes of a product written from truth: ``truth_assisted`` (a JSON list) and
    ``truth_note`` (in words); ``{}`` when nothing came from truth."""
    a = sorted(set(assisted))
    if not a:
        return {}
    return {"truth_assisted": json.dumps(a), "truth_note": truth_sentence(a)}


def arrays_equal(a, b, *, rtol: float = 1e-6) -> bool:
    """Whether two arrays are equal: same shape and dtype kind; integers, booleans, times and
    text exactly; floats to a relative ``rtol`` (``|a - b| <= rtol max(|a|, |b|)``), NaN
    equal to NaN."""
    import numpy as np

    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return False
    if a.dtype.kind in "fc":
        with np.errstate(invalid="ignore"):
            both_nan = np.isnan(a) & np.isnan(b)
            close = np.abs(a - b) <= rtol * np.maximum(np.abs(a), np.abs(b))
        return bool(np.all(both_nan | close | (a == b)))
    return bool(np.array_equal(a, b))


def compare_arrays(first: dict, second: dict, *, rtol: float = 1e-6) -> dict:
    """Compare two ``{path: array}`` maps (:func:`arrays_equal`).

    Returns ``{"n_first", "n_second", "only_first", "only_second", "different", "equal"}``
    (sorted path lists; ``equal``: the count of paths present in both and equal)."""
    common = sorted(set(first) & set(second))
    diff = [p for p in common if not arrays_equal(first[p], second[p], rtol=rtol)]
    return {"n_first": len(first), "n_second": len(second),
            "only_first": sorted(set(first) - set(second)),
            "only_second": sorted(set(second) - set(first)),
            "different": diff, "equal": len(common) - len(diff)}


def values_equal(a, b, *, rtol: float = 1e-6) -> bool:
    """Whether two attribute values are equal: numbers (not booleans) to a relative ``rtol``,
    lists and dicts item by item, anything else exactly."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return a == b or abs(a - b) <= rtol * max(abs(a), abs(b)) or (a != a and b != b)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(values_equal(x, y, rtol=rtol) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(values_equal(a[k], b[k], rtol=rtol) for k in a)
    return a == b


def compare_attrs(first: dict, second: dict, *, rtol: float = 1e-6) -> dict:
    """Compare two ``{path: attributes}`` maps (:func:`values_equal` per key): what a product
    says about itself (method, sources, ``camera_source``, ``truth_assisted``) must not
    depend on the truth either, and wall-clock times belong in ledgers only.

    Returns ``{"n_first", "n_second", "only_first", "only_second", "different", "equal"}``;
    ``different`` lists ``path:key`` for every key missing on one side or unequal."""
    common = sorted(set(first) & set(second))
    diff = [f"{p}:{k}" for p in common
            for k in sorted(set(first[p]) | set(second[p]))
            if k not in first[p] or k not in second[p]
            or not values_equal(first[p][k], second[p][k], rtol=rtol)]
    return {"n_first": len(first), "n_second": len(second),
            "only_first": sorted(set(first) - set(second)),
            "only_second": sorted(set(second) - set(first)),
            "different": diff, "equal": sum(len(first[p]) for p in common) - len(diff)}
