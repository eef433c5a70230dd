"""Statuses tick by tick through composites, decorators, TryEach and subtrees (scripted stub leaves)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import py_trees
import pytest

from bt_manip.errors import TreeError
from bt_manip.language import BuiltTree, build, load_tree, loads_tree

S, F, R, I = (  # noqa: E741
             py_trees.common.Status.SUCCESS, py_trees.common.Status.FAILURE, py_trees.common.Status.RUNNING,
              py_trees.common.Status.INVALID)
VALID = Path(__file__).resolve().parents[1] / "fixtures" / "trees" / "valid"


def make(text: str, services: Any = None, **inputs: Any) -> BuiltTree:
    return build(loads_tree(text, "test.yaml"), services, inputs)


def node(tree: BuiltTree, name: str) -> py_trees.behaviour.Behaviour:
    [info] = tree.find(name)
    return info.behaviour


def ticks(tree: BuiltTree, n: int, *names: str) -> list[tuple[py_trees.common.Status, ...]]:
    """Tick ``n`` times; after each tick the root's status and those of ``names``."""
    out = []
    for _ in range(n):
        tree.root.tick_once()
        out.append((tree.root.status, *(node(tree, x).status for x in names)))
    return out


SEQ = """
root:
  Sequence:
    name: seq
    memory: {memory}
    children:
      - Scripted: {{name: a, statuses: [RUNNING, SUCCESS, FAILURE]}}
      - Scripted: {{name: b, statuses: [RUNNING, SUCCESS]}}
"""


def test_sequence_with_and_without_memory() -> None:
    mem = make(SEQ.format(memory="true"))
    assert ticks(mem, 3, "a", "b") == [(R, R, I), (R, S, R), (S, S, S)]
    assert node(mem, "a").calls == 2  # type: ignore[attr-defined]
    nomem = make(SEQ.format(memory="false"))
    assert ticks(nomem, 3, "a", "b") == [(R, R, I), (R, S, R), (F, F, I)]


SEL = """
root:
  Selector:
    name: sel
    memory: {memory}
    children:
      - Scripted: {{name: a, statuses: [FAILURE, SUCCESS]}}
      - Scripted: {{name: b, statuses: [RUNNING, SUCCESS]}}
"""


def test_selector_with_and_without_memory() -> None:
    nomem = make(SEL.format(memory="false"))  # the higher priority child wins on tick 2, b is invalidated
    assert ticks(nomem, 2, "a", "b") == [(R, F, R), (S, S, I)]
    mem = make(SEL.format(memory="true"))  # b resumed, a not re-checked
    assert ticks(mem, 2, "a", "b") == [(R, F, R), (S, I, S)]
    assert node(mem, "a").calls == 1  # type: ignore[attr-defined]


def test_retry_and_repeat() -> None:
    flaky = "root:\n  Retry:\n    num_failures: {n}\n    child: {{Scripted: {{name: x, statuses: [FAILURE, FAILURE, SUCCESS]}}}}\n"
    assert ticks(make(flaky.format(n=3)), 3, "x") == [(R, F), (R, F), (S, S)]
    assert ticks(make(flaky.format(n=2)), 2, "x") == [(R, F), (F, F)]
    rep = "root:\n  Repeat:\n    num_success: 2\n    child: {Scripted: {name: x, statuses: [SUCCESS]}}\n"
    assert ticks(make(rep), 2) == [(R,), (S,)]


def test_status_mappings_inverter_condition_oneshot() -> None:
    assert ticks(make("root: {Inverter: {child: Success}}"), 1) == [(F,)]
    assert ticks(make("root: {SuccessIsFailure: {child: Success}}"), 1) == [(F,)]
    assert ticks(make("root: {FailureIsSuccess: {child: Failure}}"), 1) == [(S,)]
    assert ticks(make("root: {FailureIsRunning: {child: Failure}}"), 1) == [(R,)]
    assert ticks(make("root: {RunningIsSuccess: {child: Running}}"), 1) == [(S,)]
    cond = make("root: {Condition: {status: FAILURE, child: {Scripted: {statuses: [SUCCESS, FAILURE]}}}}")
    assert ticks(cond, 2) == [(R,), (S,)]
    one = make("root: {OneShot: {policy: ON_COMPLETION, child: {Scripted: {name: x, statuses: [FAILURE, SUCCESS]}}}}")
    assert ticks(one, 3) == [(F,), (F,), (F,)]
    assert node(one, "x").calls == 1  # type: ignore[attr-defined]


def test_parallel_policies() -> None:
    par = """
root:
  Parallel:
    policy: {policy}
    {extra}
    children:
      - Scripted: {{name: fast, statuses: [SUCCESS]}}
      - Scripted: {{name: slow, statuses: [RUNNING, RUNNING, SUCCESS]}}
"""
    assert ticks(make(par.format(policy="SuccessOnAll", extra="")), 3) == [(R,), (R,), (S,)]
    assert ticks(make(par.format(policy="SuccessOnOne", extra="")), 1) == [(S,)]
    assert ticks(make(par.format(policy="SuccessOnSelected", extra="selected: [fast]")), 1) == [(S,)]
    with pytest.raises(Exception, match="selected child 'quick' is not the name of a child"):
        make(par.format(policy="SuccessOnSelected", extra="selected: [quick]"))


class FakeClock:
    def __init__(self) -> None:
        self.time = 0.0

    def step(self) -> None:
        self.time += 0.5


def test_timeout_uses_world_clock_and_eternal_guard() -> None:
    clock = FakeClock()
    tree = make("root: {Timeout: {duration: 1.0, child: Running}}", services=SimpleNamespace(clock=clock))
    out = []
    for _ in range(3):
        tree.root.tick_once()
        out.append(tree.root.status)
        clock.step()
    assert out == [R, R, F] and tree.root.feedback_message == "timed out"
    guard = make("inputs: {ok: {type: bool, default: true}}\nroot: {EternalGuard: {condition: $ok, child: Running}}")
    assert ticks(guard, 1) == [(R,)]
    guard.blackboard.set("ok", False)
    assert ticks(guard, 1) == [(F,)]


def test_wait_and_blackboard_nodes() -> None:
    tree = make("""
root:
  Sequence:
    children:
      - Wait: {ticks: 2}
      - SetBlackboard: {key: $x, value: 7}
      - CheckBlackboard: {name: check, key: $x, value: 7}
""")
    assert ticks(tree, 3, "check") == [(R, I), (R, I), (S, S)]
    assert tree.blackboard["x"] == 7 and node(tree, "check").feedback_message == "7 == 7"


TRY = """
inputs:
  items: {{type: list, default: [g1, g2, g3]}}
root:
  TryEach:
    name: each
    items: $items
    item: $item
    index: $current
    count: $total
    child: {child}
"""


def test_tryeach_next_candidate_until_success() -> None:
    tree = make(TRY.format(child="{Scripted: {name: c, statuses: [FAILURE, FAILURE, SUCCESS]}}"))
    seen = []
    for _ in range(3):
        tree.root.tick_once()
        seen.append((tree.root.status, tree.blackboard["item"], tree.blackboard["current"],
                     tree.blackboard["total"]))
    # a failure moves on to the next candidate, ticked on the next tick
    assert seen == [(R, "g2", 2, 3), (R, "g3", 3, 3), (S, "g3", 3, 3)]
    assert tree.root.feedback_message == "candidate 3/3 succeeded"


def test_tryeach_no_candidates_left_and_empty() -> None:
    tree = make(TRY.format(child="{Scripted: {name: c, statuses: [FAILURE]}}"))
    assert ticks(tree, 3) == [(R,), (R,), (F,)]
    assert tree.root.feedback_message == "no candidates left"
    empty = make(TRY.format(child="{Scripted: {name: c, statuses: [SUCCESS]}}"), items=[])
    assert ticks(empty, 1) == [(F,)]
    assert empty.root.feedback_message == "no candidates left"
    assert node(empty, "c").calls == 0  # type: ignore[attr-defined]
    assert empty.blackboard["total"] == 0


def test_tryeach_continue_if_false_stops_at_once() -> None:
    child = ("{Sequence: {children: [{SetBlackboard: {key: $retry, value: false}}, "
             "{Scripted: {name: c, statuses: [FAILURE]}}]}}")
    text = TRY.format(child=child).replace("    child:", "    continue_if: $retry\n    child:")
    tree = make(text)
    assert ticks(tree, 1) == [(F,)]
    assert tree.root.feedback_message == "candidate 1/3 failed; not continuing"
    assert tree.blackboard["current"] == 1


def test_tryeach_restarts_from_first_item() -> None:
    tree = make(TRY.format(child="{Scripted: {name: c, statuses: [FAILURE, SUCCESS]}}"))
    assert ticks(tree, 3) == [(R,), (S,), (S,)]
    assert tree.blackboard["current"] == 1  # the third tick restarted the iteration


def test_subtrees_with_remapping_across_files() -> None:
    tree = build(load_tree(VALID / "pick_and_place.yaml"))
    assert ticks(tree, 4, "pickup", "try_candidates", "approach", "check", "holding") == [
        (R, R, R, R, I, I),
        (R, R, R, S, F, I),  # 'bad' rejected: TryEach moves on
        (R, R, R, R, I, I),
        (S, S, S, S, S, S),
    ]
    bb = tree.blackboard
    # pick's ports are remapped onto the caller's keys, its other keys are private to the instance
    assert bb["held"] == "good" and bb["objects"] == ["bad", "good", "other"]
    assert bb["pickup/current"] == 2 and bb["pickup/total"] == 3 and bb["pickup/candidate"] == "good"
    assert bb["pickup/attempt/wanted"] == "good"  # a subtree input's default, in its own scope
    assert "candidate" not in bb and "picked" not in bb


def test_two_instances_of_a_subtree_have_separate_scopes() -> None:
    tree = make("""
subtrees:
  setter:
    inputs: {value: {type: int, required: true}}
    outputs: {out: {type: int}}
    root:
      Sequence:
        children:
          - SetBlackboard: {key: $tmp, value: $value}
          - SetBlackboard: {key: $out, value: $tmp}
root:
  Sequence:
    children:
      - Subtree: {ref: setter, name: one, ports: {value: 1, out: $a}}
      - Subtree: {ref: setter, name: two, ports: {value: 2, out: $b}}
""")
    assert ticks(tree, 1) == [(S,)]
    bb = tree.blackboard
    assert (bb["a"], bb["b"], bb["one/tmp"], bb["two/tmp"], bb["one/value"], bb["two/value"]) == (1, 2, 1, 2, 1, 2)


def test_build_inputs_are_checked() -> None:
    spec = loads_tree("inputs: {n: {type: int, required: true}}\nroot: Success\n", "in.yaml")
    with pytest.raises(Exception, match="missing required input 'n'"):
        build(spec)
    with pytest.raises(Exception, match="unknown input 'm'"):
        build(spec, None, {"n": 1, "m": 2})
    with pytest.raises(Exception, match="input 'n' \\(int\\): expected an integer"):
        build(spec, None, {"n": "x"})
    assert build(spec, None, {"n": 3}).blackboard["n"] == 3


def test_field_references_read_message_fields_and_remap_into_subtrees() -> None:
    from bt_manip import msgs

    tree = make("""
inputs:
  goal: {type: PickupGoal, required: true}
subtrees:
  check_arm:
    inputs: {target: {type: GraspableObject, required: true}}
    root: {CheckBlackboard: {name: inner, key: $target.collision_name, value: mug}}
root:
  Sequence:
    children:
      - CheckBlackboard: {name: outer, key: $goal.arm_name, value: left}
      - Subtree: {ref: check_arm, ports: {target: $goal.target}}
""", goal={"arm_name": "left", "target": {"collision_name": "mug"}})
    assert ticks(tree, 1, "outer", "inner") == [(S, S, S)]
    assert isinstance(tree.blackboard["goal"], msgs.PickupGoal)


def test_field_reference_problems() -> None:
    with pytest.raises(Exception) as info:
        loads_tree("inputs: {g: {type: PickupGoal}}\n"
                   "root:\n  Sequence:\n    children:\n"
                   "      - CheckBlackboard: {key: $g.target.colision_name, value: 1}\n"
                   "      - SetBlackboard: {key: $g.arm_name, value: 1}\n", "f.yaml")
    assert [str(p) for p in info.value.problems] == [  # type: ignore[attr-defined]
        "f.yaml:5:27: root.children[0].key: $g.target.colision_name: no field 'colision_name' in GraspableObject "
        "(did you mean 'collision_name'?); fields: 'cluster', 'collision_name', 'potential_models', "
        "'reference_frame_id'",
        "f.yaml:6:25: root.children[1].key: port 'key' of SetBlackboard is an output and cannot write to a field "
        "($g.arm_name); write to $g"]
    # an untyped value: fields are checked when read
    tree = make("inputs: {d: {type: any, default: {a: 1}}}\nroot: {CheckBlackboard: {key: $d.b, value: 1}}\n")
    with pytest.raises(Exception, match="reads \\$d.b: no item 'b' in dict"):
        tree.root.tick_once()


IF = """
root:
  Sequence:
    name: seq
    children:
      - If:
          name: if
          children:
            - Scripted: {{name: cond, statuses: {cond}}}
            - Scripted: {{name: then, statuses: [RUNNING, SUCCESS]}}
{orelse}
      - Success: {{name: after}}
"""
ELSE = "            - Scripted: {name: else, statuses: [FAILURE]}"


def test_if_runs_the_branch_the_condition_chooses() -> None:
    # condition true: the then-branch runs on while RUNNING, the condition is not ticked again
    tree = make(IF.format(cond="[SUCCESS]", orelse=ELSE))
    assert ticks(tree, 2, "if", "cond", "then", "else") == [(R, R, S, R, I), (S, S, S, S, I)]
    assert node(tree, "cond").calls == 1  # type: ignore[attr-defined]
    # condition false: the else-branch's status is the If's
    tree = make(IF.format(cond="[FAILURE]", orelse=ELSE))
    assert ticks(tree, 1, "if", "then", "else") == [(F, F, I, F)]
    # condition false, no else-branch: SUCCESS, the sequence goes on
    tree = make(IF.format(cond="[FAILURE]", orelse=""))
    assert ticks(tree, 1, "if", "then", "after") == [(S, S, I, S)]
    # a RUNNING condition keeps the If RUNNING, then it is re-ticked on the next tick
    tree = make(IF.format(cond="[RUNNING, FAILURE]", orelse=ELSE))
    assert ticks(tree, 2, "if", "cond", "else") == [(R, R, R, I), (F, F, F, F)]
    assert node(tree, "cond").calls == 2  # type: ignore[attr-defined]
    # a new run ticks the condition again
    tree = make(IF.format(cond="[SUCCESS, FAILURE]", orelse=ELSE))
    assert ticks(tree, 3, "if", "then", "else") == [(R, R, R, I), (S, S, S, I), (F, F, I, F)]


def test_if_needs_two_or_three_children() -> None:
    with pytest.raises(TreeError) as info:
        loads_tree("root:\n  If:\n    children: [Success]\n", "if.yaml")
    [p] = info.value.problems
    assert str(p) == ("if.yaml:2:3: root: If needs 2 or 3 children (condition, then-branch, optional "
                      "else-branch), got 1")
    with pytest.raises(TreeError, match="got 4"):
        loads_tree("root:\n  If:\n    children: [Success, Success, Success, Failure]\n", "if.yaml")
