"""Attempt bookkeeping: which candidate was tried and with which result code.

A domain node that fails calls :func:`report_failure` with the code of the original action
interface (``MOVE_ARM_FAILED``, ``LIFT_FAILED`` ...); the nearest enclosing :class:`Attempt`
decorator records the candidate with that code and ``continuation_possible``, and publishes the
continuation flag that ``TryEach``'s ``continue_if`` reads (retry-next-grasp).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import py_trees
from py_trees.common import Status

from bt_manip.language import BtDecorator, BtNode, Port
from bt_manip.msgs import (
    AttemptCounts,
    AttemptRecord,
    FailureReason,
    GraspResult,
    GraspResultCode,
    PlaceLocationResult,
    PlaceLocationResultCode,
)

#: Every code name a node may report: the GraspResult and PlaceLocationResult codes.
CODE_NAMES = tuple(dict.fromkeys([*GraspResultCode.__members__, *PlaceLocationResultCode.__members__]))


@dataclass(frozen=True)
class Outcome:
    """A failure reported by a node: code name, whether the next candidate may be tried, why."""

    code: str
    continuation: bool
    message: str
    node: str


def report_failure(node: py_trees.behaviour.Behaviour, code: str | None, continuation: bool, message: str) -> Status:
    """Set ``node``'s feedback message, tell the nearest :class:`Attempt` ancestor, return FAILURE.

    A ``code`` of ``None`` or ``""`` reports nothing (the failure is not an attempt result).
    """
    node.feedback_message = message
    node.failure_code = code or None  # type: ignore[attr-defined] # read by Executive.failure()
    if code:
        parent = node.parent
        while parent is not None and not isinstance(parent, Attempt):
            parent = parent.parent
        if parent is not None:
            parent.report(Outcome(code, continuation, message, node.name))
    return Status.FAILURE


@dataclass(frozen=True)
class AttemptHistory:
    """What a pickup or place result reports, from the feasibility test and the executed attempts.

    Attributes:
        candidates, results: In the order tried, as the original object_manipulator lists them (its
            tester returns at the first feasible candidate, which is executed; a failure that allows
            continuation resumes testing after it): the candidates in candidate order, each with its
            feasibility code, or its execution result if it was executed, up to the executed attempt
            that ended the action (the successful one, if any, last). Candidates after it were never
            tried and are not listed. With ``feasibility_only``, every tested candidate.
        last: The last executed (candidate, result), or None.
        first_feasible: The first candidate that passed feasibility, or None.
        counts: How many of ``candidates`` were executed and how many the feasibility test rejected.
    """

    candidates: tuple[Any, ...]
    results: tuple[Any, ...]
    last: tuple[Any, Any] | None
    first_feasible: Any
    counts: AttemptCounts = AttemptCounts()


def attempt_history(tested: list[tuple[Any, Any]], attempts: list[tuple[Any, Any]], feasibility_only: bool,
                    unwrap: str) -> AttemptHistory:
    """Combine ``tested`` ((candidate, result) from a feasibility node, candidate order) and ``attempts``
    ((plan, result) from :class:`Attempt`, in the order executed; the candidate is the plan's ``unwrap``
    attribute, the very object of ``tested``) into the attempts in the order tried (see
    :class:`AttemptHistory`)."""
    feasible = [c for c, r in tested if r.result_code.name == "SUCCESS"]
    executed_n = 0
    if feasibility_only:
        tried = list(tested)
        last = None
    else:
        executed = [(getattr(item, unwrap, item), r) for item, r in attempts]
        last = executed[-1] if executed else None
        tried = []
        pending = list(executed)
        for c, r in tested:
            if r.result_code.name != "SUCCESS":
                tried.append((c, r))
            elif pending and pending[0][0] is c:
                tried.append(pending.pop(0))
                executed_n += 1
                if not pending and last is not None and (last[1].result_code.name == "SUCCESS"
                                                         or not last[1].continuation_possible):
                    break  # the action ended here: later candidates were never tried
        executed_n += len(pending)
        tried += pending  # executed candidates the feasibility test did not list (none in the shipped trees)
    counts = AttemptCounts(executed_n, len(tried) - executed_n)
    return AttemptHistory(tuple(c for c, _ in tried), tuple(r for _, r in tried), last,
                          feasible[0] if feasible else None, counts)


class Attempt(BtDecorator):
    """Records one candidate's attempt (its result code) in an attempts list; publishes continuation."""

    PORTS = (
        Port.input("item", "any", required=True, description="the candidate tried (a Grasp or a place Pose)"),
        Port.input("kind", "str", default="grasp", choices=("grasp", "place"), literal_only=True,
                   description="grasp (GraspResult codes) or place (PlaceLocationResult codes)"),
        Port.input("default_code", "str", default="", choices=("", *CODE_NAMES),
                   description="code recorded when the child fails without reporting one"),
        Port.output("attempts", "list[AttemptRecord]", description="list of (item, result) appended to, in order"),
        Port.output("continuation", "bool", description="whether the next candidate may be tried"),
    )

    def initialise(self) -> None:
        self._outcome: Outcome | None = None
        self._recorded = False

    def report(self, outcome: Outcome) -> None:
        """Called by a failing descendant (the last report wins)."""
        self._outcome = outcome

    def _result(self, code: str, continuation: bool, reason: FailureReason | None = None) -> Any:
        if self.read("kind") == "place":
            return PlaceLocationResult(PlaceLocationResultCode[code], continuation, reason)
        return GraspResult(GraspResultCode[code], continuation, reason)

    def update(self) -> Status:
        status = self.decorated.status
        if status in (Status.SUCCESS, Status.FAILURE) and not self._recorded:
            self._recorded = True
            reason = None
            if status is Status.SUCCESS:
                code, cont = "SUCCESS", True
            elif self._outcome is not None:
                code, cont = self._outcome.code, self._outcome.continuation
                self.feedback_message = f"{code} at {self._outcome.node}: {self._outcome.message}"
                # execution: the failing node and its (planner's or controller's) message
                reason = FailureReason(stage=self._outcome.node, message=self._outcome.message)
            else:
                code = self.read("default_code") or ("MOVE_ARM_FAILED")
                cont = False
            key = self.bound_key("attempts")
            attempts = list(self.blackboard.get(key, []) or []) if key else []
            attempts.append(AttemptRecord(self.read("item"), self._result(code, cont, reason)))
            self.write("attempts", attempts)
            self.write("continuation", cont)
        return status


class Fail(BtNode):
    """Fails, reporting a result code to the enclosing Attempt."""

    PORTS = (
        Port.input("code", "str", required=True, choices=CODE_NAMES, description="the result code to report"),
        Port.input("continuation", "bool", default=False, description="whether the next candidate may be tried"),
        Port.input("message", "str", default="", description="why"),
    )

    def update(self) -> Status:
        return report_failure(self, self.read("code"), bool(self.read("continuation")),
                              self.read("message") or self.read("code"))
