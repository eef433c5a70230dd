"""Each invalid fixture reports its problem with file, line, column, tree path and message."""

from __future__ import annotations

from pathlib import Path

import pytest

from bt_manip.cli import run as cli_run
from bt_manip.errors import TreeError
from bt_manip.language import load_tree, loads_tree, validate_files

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "trees"
INVALID = FIXTURES / "invalid"
VALID = FIXTURES / "valid"

# fixture -> (file the problem is in, line, column, tree path, message fragment)
CASES = {
    "syntax_error": ("syntax_error.yaml", 4, 7, "", "YAML syntax error: expected the node content"),
    "unknown_node_type": ("unknown_node_type.yaml", 5, 9, "root.children[1]",
                          "unknown node type 'Sequense' (did you mean 'Sequence'?)"),
    "unknown_port": ("unknown_port.yaml", 4, 16, "root.children[0].tick",
                     "unknown port 'tick' of Wait (did you mean 'ticks'?); ports: 'ticks'"),
    "missing_required_port": ("missing_required_port.yaml", 5, 9, "root.children[1]",
                              "missing required port 'statuses' (list[status]) of Scripted"),
    "wrong_literal_type": ("wrong_literal_type.yaml", 5, 11, "root.children[0].ticks",
                           "port 'ticks' of Wait (int): expected an integer, got a string 'many'"),
    "bad_message_literal": ("bad_message_literal.yaml", 4, 5, "inputs.goal.default",
                            "unknown field 'targt' of PickupGoal"),
    "undefined_reference": ("undefined_reference.yaml", 5, 27, "root.children[1].key",
                            "undefined blackboard key 'grasp' (did you mean 'grasps'?)"),
    "unknown_subtree": ("unknown_subtree.yaml", 7, 19, "root.children[0].ref",
                        "unknown subtree 'aproach' (did you mean 'approach'?); defined: 'approach'"),
    "include_cycle_a": ("include_cycle_b.yaml", 2, 5, "include[0]",
                        "include cycle: include_cycle_a.yaml -> include_cycle_b.yaml -> include_cycle_a.yaml"),
    "duplicate_name": ("duplicate_name.yaml", 6, 16, "root.children[2].name",
                       "duplicate node name 'settle' (also at line 4)"),
    "decorator_children": ("decorator_children.yaml", 2, 3, "root",
                           "Retry is a decorator and takes exactly one child ('child: ...'), got 2"),
    "unknown_key": ("unknown_key.yaml", 3, 18, "inputs.n.defualt",
                    "unknown key 'defualt' (did you mean 'default'?)"),
    "output_literal": ("output_literal.yaml", 2, 19, "root.key",
                       "port 'key' of SetBlackboard is an output and must be a blackboard reference like $key"),
    "literal_only_reference": ("literal_only_reference.yaml", 5, 5, "root.num_failures",
                               "port 'num_failures' of Retry takes a literal"),
    "recursive_subtree": ("recursive_subtree.yaml", 6, 13, "subtrees.loop.root.children[0]",
                          "recursive subtree call: loop -> loop"),
    "reference_type_mismatch": ("reference_type_mismatch.yaml", 4, 10, "root.ticks",
                                "$goal holds PickupGoal but the port takes int"),
    "missing_subtree_port": ("missing_subtree_port.yaml", 8, 35, "root.ports.grsp",
                             "unknown port 'grsp' of subtree 'attempt' (did you mean 'grasp'?)"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_invalid_fixture_reports_located_problem(name: str) -> None:
    file, line, col, path, fragment = CASES[name]
    with pytest.raises(TreeError) as info:
        load_tree(INVALID / f"{name}.yaml")
    matches = [p for p in info.value.problems if fragment in p.message]
    assert matches, [str(p) for p in info.value.problems]
    p = matches[0]
    assert Path(p.file).name == file
    assert (p.line, p.column, p.path) == (line, col, path)
    # the rendered form is file:line:col: path: message
    assert str(p).startswith(f"{p.file}:{line}:{col}:")


def test_every_problem_reported_at_once() -> None:
    with pytest.raises(TreeError) as info:
        load_tree(INVALID / "many_problems.yaml")
    got = [(p.line, p.path, p.message.split(":")[0]) for p in info.value.problems]
    assert [(line, path) for line, path, _ in got] == [
        (3, "inputs.n.type"), (6, "root.memory"), (8, "root.children[0].statuses"), (9, "root.children[1]"),
        (11, "root.children[2].policy")]
    text = str(info.value)
    assert "unknown type 'integer' (did you mean 'int'?)" in text
    assert "expected true or false, got a string 'maybe'" in text
    assert "element [1]: expected a status" in text
    assert "Inverter is a decorator and takes exactly one child ('child: ...'), got 0" in text
    assert "unknown value 'SuccessOnSome' (did you mean 'SuccessOnOne'?)" in text


def test_missing_required_subtree_port() -> None:
    with pytest.raises(TreeError) as info:
        load_tree(INVALID / "missing_subtree_port.yaml")
    msgs = {p.message: (p.line, p.path) for p in info.value.problems}
    assert msgs["missing required port 'grasp' (int) of subtree 'attempt'"] == (8, "root")


def test_unknown_top_level_key_and_missing_file() -> None:
    with pytest.raises(TreeError) as info:
        loads_tree("tree: x\nsubtree: {}\nroot: Success\n", "mem.yaml")
    assert str(info.value) == ("mem.yaml:2:1: subtree: unknown key 'subtree' (did you mean 'subtrees'?); valid keys: "
                               "'description', 'include', 'inputs', 'outputs', 'root', 'subtrees', 'tree'")
    with pytest.raises(TreeError, match="file not found"):
        load_tree(INVALID / "no_such_file.yaml")


def test_node_with_two_keys_and_leaf_with_children() -> None:
    text = "root:\n  Sequence:\n    children:\n      - name: x\n        Success: {}\n      - Success: {children: []}\n"
    with pytest.raises(TreeError) as info:
        loads_tree(text, "two.yaml")
    msgs = [str(p) for p in info.value.problems]
    assert msgs[0].startswith("two.yaml:4:9: root.children[0]: a node is a mapping with exactly one key, its type, "
                              "got 2 keys (name, Success)")
    assert msgs[1] == "two.yaml:6:19: root.children[1].children: Success is a leaf and takes no children"


def test_unwritten_output_and_literal_dollar() -> None:
    text = ("outputs: {result: {type: int}}\nroot:\n  Sequence:\n    children:\n"
            "      - SetBlackboard: {key: $other, value: $$5}\n")
    with pytest.raises(TreeError) as info:
        loads_tree(text, "out.yaml")
    assert [p.message for p in info.value.problems] == ["output 'result' is never written by a node of this tree"]
    spec = loads_tree(text.replace("result", "other"), "out.yaml")
    assert spec.root is not None
    assert spec.root.children[0].ports["value"].value == "$5"  # type: ignore[union-attr]


def test_valid_fixtures_and_library_file() -> None:
    results = validate_files([str(p) for p in sorted(VALID.glob("*.yaml"))])
    assert all(problems == [] for problems in results.values()), results
    with pytest.raises(TreeError, match="no 'root': this file only defines subtrees"):
        load_tree(VALID / "common.yaml")


def test_cli_validate_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_run(["validate", str(VALID / "pick_and_place.yaml")]) == 0
    assert "ok" in capsys.readouterr().out
    assert cli_run(["validate", str(VALID / "pick.yaml"), str(INVALID / "unknown_port.yaml")]) == 2
    err = capsys.readouterr().err
    assert "unknown_port.yaml:4:16: root.children[0].tick: unknown port 'tick' of Wait" in err
    assert "Traceback" not in err
    assert "1 of 2 file(s) invalid" in err


def test_included_file_problems_are_located_in_that_file(tmp_path: Path) -> None:
    (tmp_path / "lib.yaml").write_text("subtrees:\n  s:\n    root:\n      Wiat: {ticks: 1}\n")
    (tmp_path / "main.yaml").write_text("include: [lib.yaml]\nroot:\n  Subtree: {ref: lib.s}\n")
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / "main.yaml")
    [p] = info.value.problems
    assert Path(p.file).name == "lib.yaml" and p.line == 4 and "unknown node type 'Wiat' (did you mean 'Wait'?)" in p.message
