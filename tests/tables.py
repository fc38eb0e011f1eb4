"""Table comparison shared by the dataset tests."""

from __future__ import annotations

import pyarrow as pa


def same_table(a: pa.Table, b: pa.Table) -> bool:
    """Equal values, NaN equal to NaN (pyarrow's equals treats NaN as unequal), whatever the
    schema metadata and list field names (parquet reads lists back as 'element')."""
    if a.schema.names != b.schema.names or a.num_rows != b.num_rows:
        return False
    for name in a.schema.names:
        for u, v in zip(a[name].to_pylist(), b[name].to_pylist(), strict=True):
            if u != v and not (isinstance(u, float) and isinstance(v, float) and u != u and v != v):
                return False
    return True
