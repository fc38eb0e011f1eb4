"""Bundled tables in ``skycov/data`` (installed with the wheel; ``data/`` at the repository root
links here). Every file starts with a ``#`` line naming its sources."""

from __future__ import annotations

import csv
from importlib import resources
from pathlib import Path


def data_path(name: str) -> Path:
    """Path of a bundled data file, from the installed package."""
    p = resources.files("skycov").joinpath("data", name)
    path = Path(str(p))
    if not path.is_file():
        raise FileNotFoundError(f"bundled data file {name!r} is missing from the skycov installation ({path})")
    return path


def provenance(name: str) -> str:
    """The provenance (first comment) line of a bundled table."""
    with open(data_path(name), encoding="utf-8") as fh:
        return fh.readline().lstrip("# ").rstrip()


def read_table(path: str | Path) -> list[dict[str, str]]:
    """Rows of a CSV file whose leading ``#`` lines are comments (provenance)."""
    with open(path, encoding="utf-8", newline="") as fh:
        lines = [ln for ln in fh if not ln.lstrip().startswith("#") and ln.strip()]
    return list(csv.DictReader(lines))
