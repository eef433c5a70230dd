"""Integration: the simulated robot picks a perceived box with the default services (grasp planner,
IK, OMPL, interpolated IK, TOPP-RA) and the simulated controllers."""

from __future__ import annotations

import importlib.util
from collections.abc import Iterator

import numpy as np
import pytest

from bt_manip.geometry import Pose
from bt_manip.services.base import ExecStatus, HandPosture
from bt_manip.services.defaults import DEFAULT_SERVICES
from sim_world.backend import SimSession, open_session

MISSING = [m for _, m, _, _ in DEFAULT_SERVICES if importlib.util.find_spec(m) is None]
pytestmark = pytest.mark.skipif(bool(MISSING), reason=f"service modules not landed yet: {', '.join(MISSING)}")


@pytest.fixture()
def session() -> Iterator[SimSession]:
    s = open_session("tabletop", seed=0)
    yield s
    s.close()


def test_pick_the_box_with_the_default_services(session: SimSession) -> None:
    from bt_manip.msgs import PickupGoal
    from bt_manip.services.contexts import stage_context

    sv, robot = session.services, session.robot
    goal = PickupGoal(collision_object_name="box1", collision_support_surface_name="table",
                      allow_gripper_support_collision=True)

    def wait(ctl: object) -> tuple[ExecStatus, str]:
        for _ in range(2000):
            if ctl.status()[0] is not ExecStatus.RUNNING:  # type: ignore[attr-defined]
                break
            sv.clock.step()
        return ctl.status()  # type: ignore[attr-defined,no-any-return]

    def execute(path: np.ndarray) -> None:
        sv.arm.execute(sv.retimer.retime(path))
        assert wait(sv.arm) == (ExecStatus.SUCCEEDED, "")
        assert sv.arm.max_tracking_error < 0.02  # type: ignore[attr-defined]

    assert session.last_perception is not None
    box = next(o for o in session.last_perception.objects if o.collision_name == "box1")
    z0 = session.object_poses()["box1"].position[2]
    assert sv.cluster_planner is not None
    for grasp in sv.cluster_planner.plan(box):
        pregrasp = grasp.grasp_pose @ Pose.of([0, 0, -grasp.desired_approach_distance])
        ik = sv.kinematics.ik([pregrasp], q_near=sv.arm.joint_positions())
        if not ik.converged[0] or not sv.scene.valid(ik.solutions[0]):
            continue
        q_pre = ik.solutions[0]
        approach = sv.cartesian.line(q_pre, [0, 0, 1], grasp.desired_approach_distance, frame="hand",
                                     ctx=stage_context(robot, goal, "grasp"))
        if approach.distance < grasp.min_approach_distance:
            continue
        plan = sv.motion_planner.plan(sv.arm.joint_positions(), q_pre, time_budget=2.0, seed=0)
        if plan.success:
            break
    else:
        pytest.fail("no feasible grasp of box1")
    execute(plan.path)
    sv.hand.set_posture(HandPosture.PRE_GRASP)
    assert wait(sv.hand)[0] is ExecStatus.SUCCEEDED
    execute(approach.path)
    sv.hand.set_posture(HandPosture.GRASP)
    assert wait(sv.hand)[0] is ExecStatus.SUCCEEDED
    assert sv.hand.is_occupied()
    sv.scene.attach("box1", sv.arm.joint_positions())
    lift = sv.cartesian.line(sv.arm.joint_positions(), [0, 0, 1], 0.10, frame="robot",
                             ctx=stage_context(robot, goal, "lift"))
    assert lift.distance == pytest.approx(0.10)
    execute(lift.path)
    for _ in range(60):
        sv.clock.step()
    assert session.object_poses()["box1"].position[2] == pytest.approx(z0 + 0.10, abs=0.01)
    assert sv.hand.is_occupied()
