"""The feasibility stage driver: checks in order over the survivors, codes, evidence, timings."""

from __future__ import annotations

from bt_manip.msgs import GraspResultCode as C
from bt_manip.services.stages import Check, Evidence, Rejection, run_checks


def test_checks_run_in_order_over_the_survivors_and_record_code_evidence_and_time() -> None:
    seen: dict[str, list[int]] = {}

    def reject(name: str, which: set[int], **kw: object) -> Check:
        def run(idx: list[int]) -> dict[int, Rejection]:
            seen[name] = idx
            return {i: Rejection(Evidence(name), **kw) for i in idx if i in which}  # type: ignore[arg-type]
        return Check(name, run, C.GRASP_IN_COLLISION)

    checks = [reject("hand", {1}), reject("ik", {3}, code=C.GRASP_OUT_OF_REACH), reject("arm", {0}, blocked=True),
              reject("never", set())]
    out = run_checks(checks, 5)
    assert seen == {"hand": [0, 1, 2, 3, 4], "ik": [0, 2, 3, 4], "arm": [0, 2, 4], "never": [2, 4]}
    assert out.codes == [C.GRASP_IN_COLLISION, C.GRASP_IN_COLLISION, None, C.GRASP_OUT_OF_REACH, None]
    assert out.alive() == [2, 4] and out.blocked == [0]
    assert {i: ev.stage for i, ev in out.evidence.items()} == {1: "hand", 3: "ik", 0: "arm"}
    assert list(out.timings) == ["hand", "ik", "arm", "never"] and all(t >= 0 for t in out.timings.values())


def test_a_check_is_skipped_once_no_candidate_is_left() -> None:
    calls: list[str] = []

    def everything(name: str) -> Check:
        def run(idx: list[int]) -> dict[int, Rejection]:
            calls.append(name)
            return {i: Rejection(Evidence(name)) for i in idx}
        return Check(name, run, C.LIFT_IN_COLLISION)

    out = run_checks([everything("first"), everything("second")], 3)
    assert calls == ["first"] and out.codes == [C.LIFT_IN_COLLISION] * 3 and set(out.timings) == {"first", "second"}
    assert run_checks([everything("first")], 0).codes == [] and calls == ["first"]
