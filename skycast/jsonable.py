"""JSON-safe copies of results: one rule for every JSON answer, product attribute and file.

:func:`clean_json` maps NaN and infinities to ``None`` (JSON ``null``: strict JSON has no NaN),
numpy scalars and arrays to Python numbers and lists, mapping keys to strings, datetimes to ISO
text and any other object (a path) to its string, so that ``json.dumps(clean_json(x),
allow_nan=False)`` never fails.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["clean_json"]


def clean_json(obj: Any, *, digits: int | None = None) -> Any:
    """JSON-safe copy: NaN/inf -> None, numpy scalars and arrays -> Python, keys -> str,
    datetimes -> ISO text, other objects (paths) -> str; ``digits``: floats rounded to that
    many decimals (benchmark output), None keeps them whole."""
    if isinstance(obj, dict):
        return {str(k): clean_json(v, digits=digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set):
        return [clean_json(v, digits=digits) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, str):
        return clean_json(obj.tolist(), digits=digits)
    if hasattr(obj, "item") and not isinstance(obj, str):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, float) and digits is not None:
        return round(obj, digits)
    if isinstance(obj, bool | int | float | str) or obj is None:
        return obj
    if hasattr(obj, "isoformat"):
        return obj.isoformat()
    return str(obj)
