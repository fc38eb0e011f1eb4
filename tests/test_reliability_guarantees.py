"""docs/guarantees.md cites the tests that back each guarantee: every cited test exists, so the
page cannot drift from the suite."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_test_the_guarantees_page_cites_exists():
    text = (ROOT / "docs" / "guarantees.md").read_text(encoding="utf-8")
    cited = set(re.findall(r"`(tests/\w+\.py)(?:::(\w+))?`", text))
    assert len(cited) >= 15
    for path, name in cited:
        source = (ROOT / path).read_text(encoding="utf-8")
        if name:
            assert re.search(rf"^def {name}\(", source, re.M), f"{path}::{name} cited but not defined"
