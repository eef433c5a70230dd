"""AttachObject and DetachObject against a recording planning scene and stub kinematics."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from py_trees.common import Status

from bt_manip.behaviours.scene_nodes import AttachObject, DetachObject
from bt_manip.geometry import Pose
from bt_manip.language.node import Bindings
from bt_manip.msgs import GraspableObject, PickupGoal

HAND = Pose.of((0.5, 0.0, 0.2), (0.0, 1.0, 0.0, 0.0))  # hand pointing down above the object
OBJECT = Pose.of((0.5, 0.0, 0.05))
Q = np.array([0.1, -0.2, 0.0, -2.0, 0.0, 1.8, 0.8])


class RecordingScene:
    def __init__(self) -> None:
        self.poses = {"box1": OBJECT, "can": Pose.of((0.4, 0.2, 0.06))}
        self.attached: list[str] = []
        self.calls: list[tuple[str, str, tuple[float, ...]]] = []

    def object_pose(self, name: str) -> Pose:
        return self.poses[name]

    def attach(self, name: str, q: Any) -> None:
        self.calls.append(("attach", name, tuple(q)))
        self.attached.append(name)

    def detach(self, name: str, q: Any) -> Pose:
        self.calls.append(("detach", name, tuple(q)))
        self.attached.remove(name)
        return self.poses[name]

    def attached_objects(self) -> list[str]:
        return list(self.attached)

    def remove_object(self, name: str) -> None:
        self.calls.append(("remove", name, ()))
        del self.poses[name]


def services(scene: RecordingScene) -> Any:
    return SimpleNamespace(scene=scene, arm=SimpleNamespace(joint_positions=lambda: Q),
                           kinematics=SimpleNamespace(fk=lambda q: HAND.matrix()))


def test_attach_names_the_goals_object_and_writes_how_it_is_held() -> None:
    scene = RecordingScene()
    goal = PickupGoal(target=GraspableObject(collision_name="box1"))
    bindings = Bindings.of(goal=goal, object_in_hand="$in_hand", object_pose="$pose")
    node = AttachObject("attach", bindings, services(scene))
    assert node.update() is Status.SUCCESS and node.feedback_message == "attached 'box1'"
    assert scene.calls == [("attach", "box1", tuple(Q))]
    bb = bindings.blackboard.data
    assert bb["pose"] == OBJECT
    assert np.allclose((HAND @ bb["in_hand"]).matrix(), OBJECT.matrix())  # hand pose x object-in-hand = object pose
    assert np.allclose(bb["in_hand"].position, (0.0, 0.0, 0.15))  # 0.15 m along the downward hand z


def test_the_object_port_wins_over_the_goal() -> None:
    scene = RecordingScene()
    node = AttachObject("attach", Bindings.of(object="can", goal=PickupGoal(collision_object_name="box1")),
                        services(scene))
    assert node.update() is Status.SUCCESS and scene.attached == ["can"]


def test_no_object_named_is_an_error_naming_the_ports() -> None:
    node = AttachObject("attach", Bindings.of(), services(RecordingScene()))
    with pytest.raises(RuntimeError, match=r"attach: no object named \(give 'object' or 'goal'\)"):
        node.update()


def test_detach_leaves_the_object_where_the_hand_left_it() -> None:
    scene = RecordingScene()
    scene.attached.append("box1")
    bindings = Bindings.of(object="box1", pose="$left")
    node = DetachObject("detach", bindings, services(scene))
    assert node.update() is Status.SUCCESS and node.feedback_message == "detached 'box1'"
    assert scene.calls == [("detach", "box1", tuple(Q))] and bindings.blackboard.data["left"] == OBJECT
    assert "box1" in scene.poses


def test_forget_removes_a_lost_object_and_is_a_no_op_when_it_is_not_attached() -> None:
    scene = RecordingScene()
    scene.attached.append("box1")
    node = DetachObject("lost", Bindings.of(object="box1", forget=True), services(scene))
    assert node.update() is Status.SUCCESS
    assert [c[:2] for c in scene.calls] == [("detach", "box1"), ("remove", "box1")] and "box1" not in scene.poses
    assert node.feedback_message == "detached 'box1' and removed it from the planning scene"
    again = DetachObject("lost", Bindings.of(object="can", forget=True), services(scene))
    assert again.update() is Status.SUCCESS and again.feedback_message == "'can' is not attached"
    assert len(scene.calls) == 2 and "can" in scene.poses
