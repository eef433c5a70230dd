"""Attempt bookkeeping: the attempted candidates in the order the original lists them."""

from __future__ import annotations

from dataclasses import dataclass

from bt_manip.behaviours.outcome import attempt_history
from bt_manip.msgs import GraspResult
from bt_manip.msgs import GraspResultCode as G


@dataclass(eq=False)
class Plan:
    grasp: str


def ok() -> GraspResult:
    return GraspResult(G.SUCCESS, True)


def names(h) -> list[tuple[str, str]]:  # type: ignore[no-untyped-def]
    return [(c, r.result_code.name) for c, r in zip(h.candidates, h.results, strict=True)]


TESTED = [("a", GraspResult(G.GRASP_IN_COLLISION, True)), ("b", ok()), ("c", GraspResult(G.LIFT_IN_COLLISION, True)),
          ("d", ok()), ("e", GraspResult(G.GRASP_OUT_OF_REACH, True))]


def test_candidates_after_the_successful_one_were_never_tried() -> None:
    h = attempt_history(TESTED, [(Plan("b"), ok())], False, "grasp")
    assert names(h) == [("a", "GRASP_IN_COLLISION"), ("b", "SUCCESS")]
    assert h.last is not None and h.last[0] == "b" and h.first_feasible == "b"


def test_a_failure_that_allows_continuation_goes_on_in_candidate_order() -> None:
    attempts = [(Plan("b"), GraspResult(G.MOVE_ARM_FAILED, True)), (Plan("d"), ok())]
    h = attempt_history(TESTED, attempts, False, "grasp")
    assert names(h) == [("a", "GRASP_IN_COLLISION"), ("b", "MOVE_ARM_FAILED"), ("c", "LIFT_IN_COLLISION"),
                        ("d", "SUCCESS")]


def test_a_failure_that_ends_the_action_is_last() -> None:
    h = attempt_history(TESTED, [(Plan("b"), GraspResult(G.LIFT_FAILED, False))], False, "grasp")
    assert names(h) == [("a", "GRASP_IN_COLLISION"), ("b", "LIFT_FAILED")]


def test_when_every_candidate_failed_all_are_listed() -> None:
    attempts = [(Plan("b"), GraspResult(G.MOVE_ARM_FAILED, True)), (Plan("d"), GraspResult(G.MOVE_ARM_FAILED, True))]
    h = attempt_history(TESTED, attempts, False, "grasp")
    assert [c for c, _ in names(h)] == ["a", "b", "c", "d", "e"]
    assert attempt_history(TESTED[:1] + TESTED[2:3], [], False, "grasp").candidates == ("a", "c")


def test_feasibility_only_lists_every_candidate() -> None:
    h = attempt_history(TESTED, [], True, "grasp")
    assert [c for c, _ in names(h)] == ["a", "b", "c", "d", "e"] and h.last is None
