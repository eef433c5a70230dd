"""Arm motion nodes: planned moves (OMPL) and straight-line hand moves (interpolated IK).

Both time every path with the Retimer (TOPP-RA) and execute it on the ArmController; they are
RUNNING while the arm moves and report a result code on failure (see :mod:`.outcome`).
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

import numpy as np
from py_trees.common import Status

from bt_manip.behaviours.outcome import CODE_NAMES, report_failure
from bt_manip.errors import ServiceError
from bt_manip.geometry import Pose
from bt_manip.language import BtNode, Port
from bt_manip.msgs import GripperTranslation, from_dict
from bt_manip.services.base import (
    ANCHOR_LIMIT_TOLERANCE,
    STAGES,
    CollisionContext,
    ExecStatus,
    Services,
    translation_frame,
)

log = logging.getLogger(__name__)

_CODE_CHOICES = ("", *CODE_NAMES)


class ArmMotion(BtNode):
    """Shared part: compute a path in :meth:`plan_path`, time it, execute it, poll the arm."""

    COMMON_PORTS = (
        Port.input("goal", "any", default=None, description="the Pickup/PlaceGoal whose collision rules apply"),
        Port.input("stage", "str", default="move", choices=STAGES, description="collision rules of this stage"),
        Port.input("velocity_scale", "float", default=1.0, description="fraction of the joint velocity limits"),
        Port.input("acceleration_scale", "float", default=1.0, description="fraction of the acceleration limits"),
        Port.input("failure_code", "str", default="", choices=_CODE_CHOICES, description="result code on failure"),
        Port.input("continuation", "bool", default=False, description="whether the next candidate may be tried"),
    )

    def context(self) -> CollisionContext:
        rules = self.need_services().collision_rules
        if rules is None:
            raise ServiceError(f"{self.name}: the services have no collision rules (Services.collision_rules)")
        return rules.context(self.read("goal"), self.read("stage"))

    def plan_path(self, s: Services) -> tuple[np.ndarray | None, str]:
        """The (M, dof) path to execute, or (None, reason)."""
        raise NotImplementedError

    def initialise(self) -> None:
        s = self.need_services()
        self._error = ""
        path, why = self.plan_path(s)
        if path is None:
            self._error = why
            return
        with s.rec.timed("timing"):
            traj = s.retimer.retime(path, float(self.read("velocity_scale")), float(self.read("acceleration_scale")))
        s.rec.executed_trajectory(self.name, traj)
        s.arm.execute(traj)
        self.feedback_message = f"executing {traj.duration:.2f} s"

    def update(self) -> Status:
        if self._error:
            return self.fail(self._error)
        status, why = self.need_services().arm.status()
        if status is ExecStatus.RUNNING:
            return Status.RUNNING
        if status is ExecStatus.SUCCEEDED:
            return self.succeeded()
        return self.fail(f"execution failed: {why}")

    def succeeded(self) -> Status:
        return Status.SUCCESS

    def fail(self, message: str) -> Status:
        return report_failure(self, self.read("failure_code"), bool(self.read("continuation")), message)

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self.services is not None:
            status, _ = self.services.arm.status()
            if status is ExecStatus.RUNNING:
                self.services.arm.stop()


class MoveArmTo(ArmMotion):
    """Plans (OMPL) to a joint goal or a hand pose, times it (TOPP-RA) and executes it."""

    PORTS = (
        Port.input("joints", "any", default=None, description="joint goal (dof,), or a list of alternatives"),
        Port.input("pose", "any", default=None, description="hand_frame goal pose in robot_frame (IK near current)"),
        Port.input("time_budget", "float", default=1.0, minimum=0.0, description="planning time budget (s)"),
        Port.input("seed", "int", default=0, minimum=0, description="planner seed"),
        *ArmMotion.COMMON_PORTS,
    )

    def plan_path(self, s: Services) -> tuple[np.ndarray | None, str]:
        start = np.asarray(s.arm.joint_positions(), dtype=float)
        # A measured state a little beyond a limit (the arm tracking at it, springing back when the
        # hand lets go) is taken as on it, as the Cartesian planner takes its anchors: the planner
        # refuses a start outside the limits, and every retry would fail the same way.
        tol = ANCHOR_LIMIT_TOLERANCE
        near = (start >= s.robot.lower - tol) & (start <= s.robot.upper + tol)
        start = np.where(near, np.clip(start, s.robot.lower, s.robot.upper), start)
        joints, pose = self.read("joints"), self.read("pose")
        if joints is None and pose is None:
            return None, "neither 'joints' nor 'pose' is given"
        if joints is None:
            if isinstance(pose, dict):
                pose = Pose.from_dict(pose)
            ik = s.kinematics.ik([pose], q_near=start, rng=s.rng)
            if not bool(ik.converged[0]):
                return None, "no IK solution for the goal pose"
            joints = ik.solutions[0]
        goals = np.atleast_2d(np.asarray(joints, dtype=float))
        if goals.shape[1] != s.robot.dof:
            return None, f"joint goal has {goals.shape[1]} values, the arm has {s.robot.dof} joints"
        with s.rec.timed("motion_plan"):
            result = s.motion_planner.plan(start, goals, ctx=self.context(),
                                           time_budget=float(self.read("time_budget")), seed=int(self.read("seed")))
        if not result.success:
            return None, f"{result.code.name}: {result.message}"
        return result.path, ""


def held_start_contacts(s: Services, ctx: CollisionContext, q: np.ndarray) -> CollisionContext:
    """``ctx`` with the pairs of a held object and another object (not a robot link) that are in
    contact at ``q`` allowed: what perception's padded boxes of objects standing side by side
    overlap by where the objects themselves do not touch."""
    held = set(s.scene.attached_objects())
    if not held:
        return ctx
    links = set(s.robot.links)
    pairs = {(c.a, c.b) for c in s.scene.contacts(q, ctx, s.hand.finger_positions())
             if (c.a in held or c.b in held) and c.a not in links and c.b not in links}
    if pairs:
        log.info("%s: the held object touches %s at the start; allowed along the line", ", ".join(sorted(held)),
                 ", ".join(sorted(b if a in held else a for a, b in pairs)))
    return replace(ctx, allowed=ctx.allowed | frozenset(pairs)) if pairs else ctx


class InterpolatedMove(ArmMotion):
    """Moves the hand along a straight line (interpolated IK), honouring min and desired distances."""

    PORTS = (
        Port.input("translation", "any", default=None,
                   description="GripperTranslation (direction with frame, desired_distance, min_distance)"),
        Port.input("along", "str", default="", choices=("", "approach", "retreat"),
                   description="instead of a direction: the hand's approach direction, or its reverse"),
        Port.input("distance", "float", default=-1.0, description="desired distance (m); overrides translation's"),
        Port.input("min_distance", "float", default=-1.0, description="minimum distance (m); overrides translation's"),
        Port.input("anchor_contact", "float", default=0.0,
                   description="depth (m) the measured start may touch something when the line moves away "
                               "(the retreat after a release, tracking error); 0: the start must be free"),
        Port.input("held_start_contacts", "bool", default=False,
                   description="the held object may keep touching the objects it touches at the start (the "
                               "lift: the padded boxes perception fits to a target and a neighbour 2 cm "
                               "away overlap where the objects do not)"),
        Port.output("achieved", "float", description="distance achieved (m)"),
        *ArmMotion.COMMON_PORTS,
    )

    @staticmethod
    def check_ports(ports: dict[str, Any], child_names: list[str]) -> list[str]:
        """Load-time check: the line needs a direction."""
        if ports.get("translation") is None and not ports.get("along"):
            return ["InterpolatedMove needs 'translation' (a GripperTranslation) or 'along' (approach or retreat)"]
        return []

    def _line(self) -> tuple[Any, str, float, float]:
        s = self.need_services()
        tr = self.read("translation")
        if isinstance(tr, dict):
            tr = from_dict(GripperTranslation, tr, self.name)
        along = self.read("along")
        desired = float(self.read("distance"))
        minimum = float(self.read("min_distance"))
        if along:
            sign = 1.0 if along == "approach" else -1.0
            direction, frame = sign * np.asarray(s.robot.hand.hand_approach_direction), "hand"
        elif tr is not None:
            direction, frame = np.asarray(tr.direction.vector, dtype=float), translation_frame(s.robot, tr)
            desired = tr.desired_distance if desired < 0 else desired
            minimum = tr.min_distance if minimum < 0 else minimum
        else:
            raise RuntimeError(f"{self.name}: give 'translation' or 'along'")
        if desired < 0:
            raise RuntimeError(f"{self.name}: no distance given")
        return direction, frame, desired, max(0.0, minimum)

    def plan_path(self, s: Services) -> tuple[np.ndarray | None, str]:
        direction, frame, desired, minimum = self._line()
        start = np.asarray(s.arm.joint_positions(), dtype=float)
        with s.rec.timed("cartesian_path"):
            ctx = self.context()
            if self.read("held_start_contacts"):
                ctx = held_start_contacts(s, ctx, start)
            res = s.cartesian.line(start, direction, desired, frame=frame, ctx=ctx, fingers=s.hand.finger_positions(),
                                   anchor_contact=float(self.read("anchor_contact")))
        self.write("achieved", float(res.distance))
        if res.distance < minimum - 1e-6:
            return None, (f"moved {res.distance:.3f} m of {desired:.3f} m, short of the minimum "
                          f"{minimum:.3f} m ({res.reason.name}: {res.message})")
        if len(res.path) < 2:
            return np.atleast_2d(start), ""
        return res.path, ""
