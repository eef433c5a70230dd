"""A second backend written from the contracts alone: a scripted arm and hand (no physics), a fixed
perception result and a counting clock, with bt_manip's default planning services
(:func:`bt_manip.services.defaults.build_services`); the pickup tree runs on it end to end."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from py_trees.common import Status

from bt_manip.api import goal_inputs
from bt_manip.backend import ResettableSession, Session
from bt_manip.executive import Executive
from bt_manip.geometry import Pose
from bt_manip.goals import goal_from_doc
from bt_manip.language import load_tree
from bt_manip.msgs import CollisionObject, GraspableObject, ManipulationResult, PointCluster
from bt_manip.robot import RobotModel, load_robot
from bt_manip.services.base import (
    ArmController,
    ExecStatus,
    HandController,
    HandPosture,
    MotionChecker,
    Perception,
    PerceptionResult,
    PlanningScene,
    Trajectory,
    WorldClock,
    WorldModel,
)
from bt_manip.services.defaults import build_services
from bt_manip.yamlio import YamlDoc
from tests.conftest import PLANNER_CHECK_BUDGET
from tests.integration.conftest import LIFT

BOX = (0.05, 0.05, 0.10)  # m, standing on the table top (z = 0) at BOX_XY
BOX_XY = (0.5, 0.0)


class Clock:
    """Counts control periods."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.ticks = 0
        self.followers: list[Any] = []

    @property
    def time(self) -> float:
        return self.ticks * self.period

    def step(self) -> None:
        self.ticks += 1
        for f in self.followers:
            f.advance(self.time)


class ScriptedArm:
    """Follows each trajectory exactly, sample by sample, as the clock advances."""

    def __init__(self, clock: Clock, q0: np.ndarray) -> None:
        self.clock = clock
        self.q = np.array(q0, dtype=float)
        self.traj: Trajectory | None = None
        self.t0 = 0.0
        self.done = ExecStatus.IDLE
        clock.followers.append(self)

    def execute(self, trajectory: Trajectory) -> None:
        self.traj, self.t0, self.done = trajectory, self.clock.time, ExecStatus.RUNNING

    def advance(self, now: float) -> None:
        if self.traj is None:
            return
        t = now - self.t0
        self.q = np.array([np.interp(t, self.traj.times, self.traj.positions[:, j])
                           for j in range(self.traj.positions.shape[1])])
        if t >= self.traj.duration:
            self.traj, self.done = None, ExecStatus.SUCCEEDED

    def status(self) -> tuple[ExecStatus, str]:
        return self.done, ""

    def joint_positions(self) -> np.ndarray:
        return self.q.copy()

    def stop(self) -> None:
        self.traj, self.done = None, ExecStatus.FAILED


class ScriptedHand:
    """Opens to the gripper's open position; closing stops on the box's width (it is always there)."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.fingers = robot.hand_posture("open")
        self.postures: list[HandPosture] = []

    def set_posture(self, posture: HandPosture, max_effort: float | None = None) -> None:
        self.postures.append(posture)
        closed = posture is HandPosture.GRASP
        self.fingers = tuple(BOX[0] / 2 for _ in self.robot.hand.hand_joints) if closed \
            else self.robot.hand_posture("open")

    def status(self) -> tuple[ExecStatus, str]:
        return ExecStatus.SUCCEEDED, ""

    def finger_positions(self) -> tuple[float, ...]:
        return self.fingers

    def is_occupied(self) -> bool:
        return bool(self.postures) and self.postures[-1] is HandPosture.GRASP


def box_surface(step: float = 0.005) -> tuple[tuple[float, float, float], ...]:
    """Points on the box's top and sides (robot frame = world frame for the panda)."""
    (dx, dy, dz), (cx, cy) = BOX, BOX_XY
    u = np.arange(-0.5, 0.5 + 1e-9, step / dx)
    w = np.arange(0.0, 1.0 + 1e-9, step / dz)
    pts = [(cx + a * dx, cy + b * dy, dz) for a in u for b in u]
    for a in u:
        for h in w:
            pts += [(cx + a * dx, cy - dy / 2, h * dz), (cx + a * dx, cy + dy / 2, h * dz),
                    (cx - dx / 2, cy + a * dy, h * dz), (cx + dx / 2, cy + a * dy, h * dz)]
    return tuple((float(x), float(y), float(z)) for x, y, z in pts)


class FixedPerception:
    """Always sees the same table and box."""

    def __init__(self, frame: str) -> None:
        table = CollisionObject("table", "box", (0.8, 1.2, 0.04), Pose.of([0.55, 0.0, -0.02]), is_support=True)
        box = CollisionObject("box1", "box", BOX, Pose.of([BOX_XY[0], BOX_XY[1], BOX[2] / 2]))
        obj = GraspableObject(reference_frame_id=frame, cluster=PointCluster(frame, box_surface()),
                              collision_name="box1")
        self.result = PerceptionResult((obj,), (box, table), "table")
        self.calls = 0

    def perceive(self) -> PerceptionResult:
        self.calls += 1
        return self.result


class MinimalSession:
    """The backend's session: its services and (scripted) ground truth."""

    scene_name = "minimal"

    def __init__(self) -> None:
        robot = load_robot("panda")
        self.clock = Clock(robot.control_period)
        self.arm = ScriptedArm(self.clock, robot.home)
        self.hand = ScriptedHand(robot)
        self.perception = FixedPerception(robot.hand.robot_frame)
        self.services = build_services(robot, arm=self.arm, hand=self.hand, perception=self.perception,
                                       clock=self.clock, check_budget=PLANNER_CHECK_BUDGET)
        assert self.services.world_model is not None
        self.services.world_model.refresh()

    def object_poses(self) -> dict[str, Pose]:
        return {"box1": self.services.scene.object_pose("box1")}

    def render(self, width: int = 640, height: int = 480) -> Any:
        return np.zeros((height, width, 3), dtype=np.uint8)

    def close(self) -> None:
        self.services.close()


@pytest.fixture(scope="module")
def session() -> Any:
    s = MinimalSession()
    yield s
    s.close()


def test_the_minimal_backend_meets_the_contracts(session: MinimalSession) -> None:
    s = session.services
    assert isinstance(session, Session) and not isinstance(session, ResettableSession)
    for service, protocol in ((s.arm, ArmController), (s.hand, HandController), (s.perception, Perception),
                              (s.clock, WorldClock), (s.scene, PlanningScene), (s.scene, MotionChecker),
                              (s.world_model, WorldModel)):
        assert isinstance(service, protocol), (service, protocol)
    assert sorted(s.scene.object_names()) == ["box1", "table"]
    assert s.feasibility is not None and s.collision_rules is not None


def test_the_pickup_tree_runs_end_to_end_on_the_minimal_backend(session: MinimalSession) -> None:
    s = session.services
    robot = s.robot
    goal_file = goal_from_doc(YamlDoc("<goal>", {"pickup": {"target": "box1", "lift": LIFT,
                                                            "allow_gripper_support_collision": True}}),
                              robot.hand.robot_frame)
    inputs = goal_inputs(goal_file, session)
    ex = Executive(load_tree("trees/pickup.yaml"), services=s, inputs=inputs)
    status = ex.run(max_ticks=20_000)
    result = ex.get("pickup_result")
    assert status is Status.SUCCESS, result
    assert result.manipulation_result is ManipulationResult.SUCCESS
    assert s.scene.attached_objects() == ["box1"]
    # the scripted arm went where the plans sent it: the last trajectory's end, the box lifted with the hand
    nodes = [name for name, _ in s.rec.executed]
    assert nodes[:1] == ["move_to_pregrasp"] and nodes[-2:] == ["approach", "lift"], nodes
    np.testing.assert_allclose(session.arm.joint_positions(), s.rec.executed[-1][1].positions[-1])
    held = robot.base_pose @ Pose.from_matrix(s.kinematics.fk(session.arm.joint_positions())) @ ex.get("object_in_hand")
    assert held.position[2] - BOX[2] / 2 >= LIFT["min_distance"] - 1e-3
    assert session.hand.postures == [HandPosture.PRE_GRASP, HandPosture.GRASP]
    stages = {stage for stage, _ in s.rec.timings}
    assert {"grasp_planning", "feasibility", "motion_plan", "cartesian_path", "timing"} <= stages
    assert s.rec.planning_time == pytest.approx(sum(t for _, t in s.rec.timings))
