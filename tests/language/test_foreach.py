"""ForEach: the child once per item, in order; stop on failure or go on and fail at the end."""

from __future__ import annotations

import py_trees

from bt_manip.language import build, loads_tree

S, F, R = py_trees.common.Status.SUCCESS, py_trees.common.Status.FAILURE, py_trees.common.Status.RUNNING

LOOP = """\
inputs:
  items: {{type: list, default: [a, b, c]}}
root:
  ForEach:
    name: each
    items: $items
    item: $item
    index: $index
    count: $count
    failed: $failed
    stop_on_failure: {stop}
    child: {{Scripted: {{name: c, statuses: {statuses}}}}}
"""


def run(stop: bool, statuses: list[str], **inputs: object) -> tuple[list[tuple[object, ...]], dict]:
    tree = build(loads_tree(LOOP.format(stop=str(stop).lower(), statuses=statuses), "loop.yaml"), None, inputs)
    seen = []
    for _ in range(4):
        tree.root.tick_once()
        seen.append((tree.root.status, tree.blackboard.get("item"), tree.blackboard.get("index")))
        if tree.root.status is not R:
            break
    return seen, dict(tree.blackboard.items())


def test_every_item_in_order_then_success() -> None:
    seen, bb = run(True, ["SUCCESS", "SUCCESS", "SUCCESS"])
    assert seen == [(R, "b", 2), (R, "c", 3), (S, "c", 3)]
    assert bb["count"] == 3 and bb["failed"] == []


def test_stop_on_failure() -> None:
    seen, bb = run(True, ["SUCCESS", "FAILURE", "SUCCESS"])
    assert seen == [(R, "b", 2), (F, "b", 2)]
    assert bb["failed"] == ["b"]


def test_go_on_after_failure_and_fail_at_the_end() -> None:
    seen, bb = run(False, ["FAILURE", "SUCCESS", "SUCCESS"])
    assert seen == [(R, "b", 2), (R, "c", 3), (F, "c", 3)]
    assert bb["failed"] == ["a"]


def test_no_items_is_success() -> None:
    seen, _ = run(True, ["FAILURE"], items=[])
    assert seen == [(S, None, None)]
