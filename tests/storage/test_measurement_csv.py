"""The measured GHI series of ``skycast forecast-folder``: rules of skycast.storage.measurement_csv."""

import numpy as np
import pytest

from skycast.errors import BadInputError
from skycast.storage.measurement_csv import read_ghi_csv


def _write(tmp_path, text, name="ghi.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_reads_any_cadence_and_counts_missing(tmp_path):
    p = _write(tmp_path, "time_utc,ghi,flag\n2014-11-09T10:00:00-08:00,500.5,0\n"
                         "2014-11-09T18:00:07Z,nan,0\n2014-11-09T18:01:00+00:00,,1\n"
                         "2014-11-09T18:05:00Z,480,0\n")
    s = read_ghi_csv(p)
    assert s.ghi.tolist() == [500.5, 480.0]
    assert s.n_rows == 4 and s.n_missing == 2 and s.ignored_columns == ["flag"]
    assert (np.diff(s.time_ns) == 300e9).all()
    naive = read_ghi_csv(_write(tmp_path, "time_utc,ghi\n2014-11-09 18:00:00,1\n", "n.csv"))
    assert naive.time_ns[0] == s.time_ns[0]  # without an offset the column is UTC


@pytest.mark.parametrize("text, match", [
    ("time,ghi\n2014-11-09T18:00:00Z,1\n", "missing column"),
    ("time_utc,ghi\n", "no data rows"),
    ("time_utc,ghi\n2014-11-09T18:00:00Z,abc\n", "line 2, column ghi: not a number"),
    ("time_utc,ghi\n2014-11-09T18:00:00Z,inf\n", "line 2, column ghi"),
    ("time_utc,ghi\n2014-11-09T18:00:00Z,-300\n", "not a possible GHI"),
    ("time_utc,ghi\n2014-11-09T18:00:00Z,1\n2014-11-09T18:00:00Z,2\n",
     "lines 2 and 3 have the same time_utc"),
    ("time_utc,ghi\n2014-11-09T18:01:00Z,1\n2014-11-09T18:00:00Z,2\n",
     "line 3: time .* earlier than the line before"),
    ("time_utc,ghi\nyesterday,1\n", "line 2, column time_utc"),
    ("time_utc,ghi\n,1\n", "line 2: missing time_utc"),
    ("time_utc,ghi\n2014-11-09T18:00:00Z,\n", "no row with a GHI value"),
])
def test_bad_rows_name_the_line(tmp_path, text, match):
    with pytest.raises(BadInputError, match=match):
        read_ghi_csv(_write(tmp_path, text))


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(BadInputError, match="not found"):
        read_ghi_csv(tmp_path / "none.csv")
    with pytest.raises(BadInputError, match="is a folder"):
        read_ghi_csv(tmp_path)
