"""``bt-manip schema``: every shipped tree validates against the generated JSON Schema, and trees
mutated in known ways are rejected; ``bt-manip result-codes`` and docs/result_codes.md are current."""

from __future__ import annotations

import copy
import glob
import json
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from bt_manip import msgs
from bt_manip.cli import run
from bt_manip.export.result_codes import ENUMS, render
from bt_manip.export.schema import tree_schema

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted(glob.glob(str(ROOT / "trees" / "**" / "*.yaml"), recursive=True)
                 + glob.glob(str(ROOT / "tests" / "fixtures" / "trees" / "valid" / "*.yaml")))


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft7Validator:
    schema = tree_schema()
    jsonschema.Draft7Validator.check_schema(schema)
    return jsonschema.Draft7Validator(schema)


def _load(path: str | Path) -> Any:
    return yaml.safe_load(Path(path).read_text())


def test_cli_writes_the_schema(tmp_path: Path) -> None:
    out = tmp_path / "trees.schema.json"
    assert run(["schema", "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == json.loads(json.dumps(tree_schema()))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: Path(p).name)
def test_every_shipped_tree_validates(validator: jsonschema.Draft7Validator, path: str) -> None:
    errors = [f"{list(e.absolute_path)}: {e.message[:200]}" for e in validator.iter_errors(_load(path))]
    assert errors == []


def _node(tree: dict[str, Any], *path: Any) -> Any:
    node = tree
    for p in path:
        node = node[p]
    return node


def _pickup_mutations() -> list[tuple[str, Any]]:
    """(what, mutate(tree)) on trees/pickup.yaml: each makes the tree invalid in a way the schema sees."""
    main = ("root", "Sequence", "children", 0, "FailureIsSuccess", "child", "Sequence", "children")

    def plan(t: dict[str, Any]) -> dict[str, Any]:
        return _node(t, *main, 0, "PlanGrasps")

    def setp(key: str, value: Any) -> Any:
        return lambda t: plan(t).__setitem__(key, value)

    def rename_type(t: dict[str, Any]) -> None:
        kids = _node(t, *main)
        kids[0] = {"PlanGrasp": kids[0]["PlanGrasps"]}

    def drop_children(t: dict[str, Any]) -> None:
        del _node(t, "root", "Sequence")["children"]

    def two_children(t: dict[str, Any]) -> None:
        fis = _node(t, "root", "Sequence", "children", 0, "FailureIsSuccess")
        fis["children"] = [fis["child"]]

    def memory_ref(t: dict[str, Any]) -> None:
        _node(t, "root", "Sequence")["memory"] = "$mem"

    def drop_required(t: dict[str, Any]) -> None:
        del plan(t)["goal"]

    def bad_enum(t: dict[str, Any]) -> None:
        _node(t, "subtrees", "execute_grasp", "root", "Sequence", "children", 0, "MoveArmTo")["failure_code"] = "NOPE"

    def bad_time(t: dict[str, Any]) -> None:
        _node(t, "subtrees", "execute_grasp", "root", "Sequence", "children", 0, "MoveArmTo")["time_budget"] = "soon"

    return [
        ("unknown top-level key", lambda t: t.__setitem__("roots", {})),
        ("unknown node type", rename_type),
        ("unknown port", setp("max_grasp", 3)),
        ("output given a literal", setp("grasps", "some")),
        ("output given a field reference", setp("grasps", "$grasps.first")),
        ("missing required port", drop_required),
        ("composite without children", drop_children),
        ("decorator with child and children", two_children),
        ("literal-only port given a reference", memory_ref),
        ("value outside the port's choices", bad_enum),
        ("wrong literal type", bad_time),
        ("bad input type name", lambda t: t["inputs"]["seed"].__setitem__("type", "integer")),
        ("node with two type keys", lambda t: t["root"].__setitem__("Selector", {"children": ["Success"]})),
        ("no root and no subtrees", lambda t: [t.pop("root"), t.pop("subtrees")]),
    ]


@pytest.mark.parametrize("what,mutate", _pickup_mutations(), ids=[m[0] for m in _pickup_mutations()])
def test_mutated_trees_are_rejected(validator: jsonschema.Draft7Validator, what: str, mutate: Any) -> None:
    tree = _load(ROOT / "trees" / "pickup.yaml")
    assert not list(validator.iter_errors(tree))
    bad = copy.deepcopy(tree)
    mutate(bad)
    assert list(validator.iter_errors(bad)), what


@pytest.mark.parametrize("name", ["decorator_children", "literal_only_reference", "missing_required_port",
                                  "output_literal", "unknown_key", "unknown_node_type", "unknown_port",
                                  "wrong_literal_type", "many_problems"])
def test_invalid_fixtures_the_schema_can_see_are_rejected(validator: jsonschema.Draft7Validator, name: str) -> None:
    assert list(validator.iter_errors(_load(ROOT / "tests" / "fixtures" / "trees" / "invalid" / f"{name}.yaml")))


def test_message_literals_are_checked(validator: jsonschema.Draft7Validator) -> None:
    tree = {"inputs": {"g": "PickupGoal"},
            "root": {"MakePickupResult": {"goal": {"arm_name": "panda", "targt": {}}, "result": "$r"}}}
    errors = list(validator.iter_errors(tree))
    assert any("targt" in e.message for e in errors), [e.message for e in errors]
    tree["root"]["MakePickupResult"]["goal"] = {"arm_name": "panda", "lift": {"desired_distance": 0.1}}
    assert not list(validator.iter_errors(tree))


# --------------------------------------------------------------------------- result codes
def test_every_code_is_documented() -> None:
    for cls in ENUMS:
        for code in cls:
            doc = msgs.code_doc(code)
            assert doc.when and doc.remedy, code
            assert (doc.continuation is None) == (cls is msgs.ManipulationResult), code
    assert len(msgs.CODE_DOCS) == sum(len(c) for c in ENUMS)


def test_result_codes_doc_is_current(tmp_path: Path) -> None:
    text = (ROOT / "docs" / "result_codes.md").read_text()
    assert text == render(), "docs/result_codes.md is stale: bt-manip result-codes --out docs/result_codes.md"
    for cls in ENUMS:
        for code in cls:
            assert f"| `{code.name}` | {int(code.value)} |" in text
    out = tmp_path / "codes.md"
    assert run(["result-codes", "--out", str(out)]) == 0
    assert out.read_text() == text
