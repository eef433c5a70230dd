"""Hand nodes: postures and the grasp check (proprioception)."""

from __future__ import annotations

from py_trees.common import Status

from bt_manip.behaviours.outcome import CODE_NAMES, report_failure
from bt_manip.language import BtNode, Port
from bt_manip.services.base import ExecStatus, HandPosture


class SetHandPosture(BtNode):
    """Opens (PRE_GRASP, RELEASE) or closes (GRASP, with an effort limit) the hand; RUNNING until done."""

    PORTS = (
        Port.input("posture", "str", required=True, choices=tuple(HandPosture.__members__),
                   description="PRE_GRASP, GRASP or RELEASE"),
        Port.input("max_effort", "float", default=0.0,
                   description="grasp effort limit (N); 0 or less: the gripper's configured maximum"),
        Port.input("failure_code", "str", default="", choices=("", *CODE_NAMES), description="result code on failure"),
    )

    def initialise(self) -> None:
        s = self.need_services()
        effort = float(self.read("max_effort") or 0.0)
        limit = s.robot.gripper.max_effort
        effort = limit if effort <= 0 else min(effort, limit)
        s.hand.set_posture(HandPosture[self.read("posture")], effort)
        self.feedback_message = f"{self.read('posture')} (max effort {effort:.0f} N)"

    def update(self) -> Status:
        status, why = self.need_services().hand.status()
        if status is ExecStatus.RUNNING:
            return Status.RUNNING
        if status is ExecStatus.SUCCEEDED:
            return Status.SUCCESS
        return report_failure(self, self.read("failure_code"), False, f"hand failed: {why}")


class CheckGrasp(BtNode):
    """Succeeds when the hand holds something (fingers stopped apart after closing)."""

    PORTS = (
        Port.input("failure_code", "str", default="", choices=("", *CODE_NAMES), description="result code on failure"),
    )

    def update(self) -> Status:
        hand = self.need_services().hand
        fingers = hand.finger_positions()
        if hand.is_occupied():
            self.feedback_message = f"holding (fingers at {', '.join(f'{f:.3f}' for f in fingers)} m)"
            return Status.SUCCESS
        return report_failure(self, self.read("failure_code"), False,
                              f"the hand is empty (fingers at {', '.join(f'{f:.3f}' for f in fingers)} m)")
