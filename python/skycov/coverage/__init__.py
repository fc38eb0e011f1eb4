"""Sky coverage: the best asterism of many star fields, coverage statistics, parquet datasets.

    import skycov
    res = skycov.run_coverage(skycov.System.harmoni_ltao(), n_fields=100_000, seed=1)
    res.coverage_at(5.0), res.summary(), res.plot("coverage.png")

Rooms: :mod:`.run` (the driver, local or on Dask), :mod:`.chunks` (the star fields and fields of
one chunk), :mod:`.evaluate` (the best asterism per field: the fields table), :mod:`.statistics`
(coverage curve, Wilson intervals, percentiles), :mod:`.dataset` (parquet parts, marker and
resume) and :mod:`.strata` (stratified sampling by number of stars). Layout of the dataset and
of the fields table: docs/coverage.md.
"""

from .evaluate import FIELDS_SCHEMA, TERMS, evaluate_fields, kernel_arrays
from .run import run_coverage
from .statistics import CoverageResult, wilson_interval

__all__ = ["FIELDS_SCHEMA", "TERMS", "CoverageResult", "evaluate_fields", "kernel_arrays", "run_coverage",
           "wilson_interval"]
