"""The format page's complete example is the test fixtures, verbatim."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "tree_format.md"


@pytest.mark.parametrize("name", ["common.yaml", "pick.yaml", "pick_and_place.yaml"])
def test_doc_example_is_the_fixture(name: str) -> None:
    text = (ROOT / "tests" / "fixtures" / "trees" / "valid" / name).read_text()
    assert f"```yaml\n{text}```" in DOC.read_text(encoding="utf-8")
