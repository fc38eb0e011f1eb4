"""The studies' CSV (skycov.conditions.write_table, used by `skycov sweep`, `skycov sensitivity`
and the jitter table) is a valid RFC 4180 table: a text field holding commas — the sensitivity
steps' descriptions do — is quoted, so every reader sees the parquet's columns."""

import csv

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from skycov.conditions import write_table


def test_a_description_with_commas_keeps_its_columns(tmp_path):
    """Checked against two independent readers (the stdlib's csv and pyarrow.csv): the same rows
    and columns as the parquet, the description back verbatim; floats at the writer's 6
    significant digits (its stated precision), pinned 0.123457."""
    t = pa.table({"step": ["read noise", "window"],
                  "description": ["read noise 2 e⁻, ×4 the variance", 'a "quoted", comma'],
                  "delta": [0.1234567, -1.5]})
    pq_path, csv_path = write_table(t, {"command": "test"}, tmp_path, "study")
    rows = list(csv.reader(open(csv_path, newline="")))
    assert rows[0] == ["step", "description", "delta"]
    assert [r[1] for r in rows[1:]] == t["description"].to_pylist()
    assert all(len(r) == 3 for r in rows)
    back = pacsv.read_csv(csv_path)
    assert back["description"].to_pylist() == t["description"].to_pylist()
    assert back["delta"].to_pylist() == [0.123457, -1.5]
    assert pq.read_table(pq_path).select(t.column_names).equals(t)
