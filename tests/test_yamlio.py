"""Located YAML: positions, duplicate keys, syntax errors, safety."""

from __future__ import annotations

import pytest

from bt_manip.errors import InputError
from bt_manip.yamlio import Checker, parse_yaml


def test_marks_point_at_keys_and_items() -> None:
    doc = parse_yaml("a: 1\nlist:\n  - {x: 2}\n  - y\n", "f.yaml")
    assert doc.data == {"a": 1, "list": [{"x": 2}, "y"]}
    assert doc.mark(("list",)) == (2, 1)
    assert doc.mark(("list", 0, "x")) == (3, 6)
    assert doc.mark(("list", 1)) == (4, 5)
    assert str(doc.problem(("list", 0, "x"), "bad")) == "f.yaml:3:6: list[0].x: bad"


def test_duplicate_key_and_syntax_error_are_located() -> None:
    with pytest.raises(InputError, match=r"f.yaml:2:1: a: duplicate key 'a'"):
        parse_yaml("a: 1\na: 2\n", "f.yaml")
    with pytest.raises(InputError, match=r"f.yaml:3:1: YAML syntax error: expected ',' or ']'"):
        parse_yaml("a: [1,\nb: 2\n", "f.yaml")


def test_python_tags_are_refused() -> None:
    with pytest.raises(InputError, match="f.yaml:1:4: a: unsupported YAML tag 'tag:yaml.org,2002:python/object/apply:os.system'"):
        parse_yaml("a: !!python/object/apply:os.system ['true']\n", "f.yaml")


def test_checker_reports_every_problem() -> None:
    doc = parse_yaml("size: [1, -2]\ncolour: red\n", "s.yaml")
    c = Checker(doc)
    c.mapping(doc.data, (), ["size", "color"], ["size"])
    c.vector(doc.data["size"], ("size",), 2, positive=True)
    msgs = [str(p) for p in c.problems]
    assert "s.yaml:2:1: colour: unknown key 'colour' (did you mean 'color'?); valid keys: 'color', 'size'" in msgs
    assert "s.yaml:1:11: size[1]: must be positive, got -2" in msgs
