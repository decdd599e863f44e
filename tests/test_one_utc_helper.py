"""One helper for UTC (issue 21; CONVENTIONS.md "Time"): times are made UTC, or naive-meaning-UTC
for the archive's coordinates, only in ``skycast/times.py`` (``to_utc``, ``to_utc_timestamp``,
``to_naive_utc``, ``to_naive_utc_timestamp``, ``to_datetime64``, ``to_ns``). A direct pandas
``tz_localize`` / ``tz_convert`` call anywhere else in the project's code is refused, so that
every conversion follows the one rule (naive times only with a named zone, errors naming their
source). The walk reads every call in the syntax tree (inside functions too), not text, so a
docstring that mentions them does not count."""

from __future__ import annotations

import ast
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("skycast", "storage", "tasks", "flows", "bench", "docs")
CALLS = ("tz_localize", "tz_convert")
ALLOWED: dict[str, str] = {
    "skycast/times.py": "the one UTC helper itself",
}
"""Files that may call them, each with the reason."""


def direct_calls(path: Path) -> list[tuple[int, str]]:
    """``[(line, name)]`` of every ``.tz_localize`` / ``.tz_convert`` attribute in a file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return sorted((n.lineno, n.attr) for n in ast.walk(tree)
                  if isinstance(n, ast.Attribute) and n.attr in CALLS)


def _files() -> list[Path]:
    out = [p for p in ROOT.glob("*.py")]
    for folder in FOLDERS:
        out += sorted((ROOT / folder).rglob("*.py"))
    # the shared helpers under tests/ (archive builders, corpora) are project code too; the
    # test modules themselves may build their expected values with pandas directly
    out += sorted(p for p in (ROOT / "tests").rglob("*.py")
                  if not p.name.startswith(("test_", "conftest")))
    return [p for p in out if ".venv" not in p.parts]


def test_no_direct_tz_calls_outside_the_time_helper():
    bad = [f"{p.relative_to(ROOT)}:{line}: .{name}(...) (use skycast.times)"
           for p in _files() if str(p.relative_to(ROOT)) not in ALLOWED
           for line, name in direct_calls(p)]
    assert not bad, "\n".join(bad)
    for rel in ALLOWED:  # an allow-list entry that no longer needs it goes
        assert direct_calls(ROOT / rel), f"{rel} no longer calls {CALLS}: drop it from ALLOWED"


def test_the_walk_finds_a_call(tmp_path):
    p = tmp_path / "m.py"
    p.write_text('"""x.tz_localize("UTC") in a docstring is text"""\n'
                 "def f(t):\n    return t.tz_localize(None)\n")
    assert direct_calls(p) == [(3, "tz_localize")]


@pytest.mark.parametrize("value", ["2024-05-01T12:00:00Z", "2024-05-01T14:00:00+02:00",
                                   pd.Timestamp("2024-05-01T12:00", tz="UTC")])
def test_naive_utc_helpers(value):
    from skycast.times import to_naive_utc, to_naive_utc_timestamp

    t = to_naive_utc_timestamp(value)
    assert t == pd.Timestamp("2024-05-01T12:00") and t.tzinfo is None
    assert list(to_naive_utc([value, value])) == [t, t]


def test_naive_utc_needs_a_zone_for_naive_input():
    from skycast.errors import BadInputError
    from skycast.times import to_naive_utc_timestamp

    with pytest.raises(BadInputError, match="window"):
        to_naive_utc_timestamp("2024-05-01T12:00", source="window")
    assert to_naive_utc_timestamp("2024-05-01T12:00", timezone="UTC+02:00") == \
        pd.Timestamp("2024-05-01T10:00")
