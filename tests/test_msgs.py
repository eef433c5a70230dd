"""Messages: original code values, dict round trips, precise errors."""

from __future__ import annotations

import json

import pytest

from bt_manip import msgs as m
from bt_manip.geometry import Pose


def test_code_values_match_the_original() -> None:
    assert m.ManipulationResult.CANCELLED == -7 and m.ManipulationResult.LIFT_FAILED == -5
    assert m.GraspResultCode.RETREAT_FAILED == 14 and m.GraspResultCode.PREGRASP_UNFEASIBLE == 7
    assert m.PlaceLocationResultCode.PLACE_FAILED == 12 and m.PlaceLocationResultCode.RETREAT_UNFEASIBLE == 10


def sample_grasp() -> m.Grasp:
    return m.Grasp(
        pre_grasp_posture=m.JointState(("f1", "f2"), (0.04, 0.04)),
        grasp_posture=m.JointState(("f1", "f2"), (0.0, 0.0), (40.0, 40.0)),
        grasp_pose=Pose.of([0.5, 0.0, 0.1], [1, 0, 0, 0]),
        success_probability=0.8, cluster_rep=True)


@pytest.mark.parametrize("msg", [
    sample_grasp(),
    m.PickupGoal(target=m.GraspableObject("base", (m.ObjectModelPose(3, Pose.of([1, 2, 3])),),
                                          m.PointCluster("base", ((0.1, 0.2, 0.3),)), "box1"),
                 desired_grasps=(sample_grasp(),), allow_gripper_support_collision=True,
                 additional_link_padding=(m.LinkPadding("panda_hand", 0.01),)),
    m.PickupResult(m.ManipulationResult.UNFEASIBLE, None, (sample_grasp(),),
                   (m.GraspResult(m.GraspResultCode.LIFT_IN_COLLISION, True),)),
    m.PlaceGoal(place_locations=(Pose.of([0.4, -0.2, 0.05]),), grasp=sample_grasp(), place_padding=0.01),
    m.PlaceResult(m.ManipulationResult.SUCCESS, Pose.of([0.4, -0.2, 0.05]), (Pose(),),
                  (m.PlaceLocationResult(m.PlaceLocationResultCode.SUCCESS),)),
    m.CollisionObject("table", "box", (0.8, 1.2, 0.04), Pose.of([0.55, 0, -0.02]), is_support=True),
])
def test_round_trip_through_json(msg: object) -> None:
    d = m.to_dict(msg)
    text = json.dumps(d)
    back = type(msg).from_dict(json.loads(text))  # type: ignore[attr-defined]
    assert back == msg


def test_codes_are_written_by_name() -> None:
    d = m.to_dict(m.GraspResult(m.GraspResultCode.GRASP_IN_COLLISION, False))
    assert d == {"result_code": "GRASP_IN_COLLISION", "continuation_possible": False, "reason": None}
    assert m.GraspResult.from_dict({"result_code": 3}).result_code is m.GraspResultCode.GRASP_IN_COLLISION


def test_defaults_follow_the_original() -> None:
    g = m.Grasp()
    assert (g.desired_approach_distance, g.min_approach_distance) == (0.10, 0.05)
    assert m.PickupGoal().lift.direction.vector == (0.0, 0.0, 1.0)


@pytest.mark.parametrize("data, message", [
    ({"lift": {"desred_distance": 0.1}}, "PickupGoal.lift: unknown field 'desred_distance' of GripperTranslation"),
    ({"max_contact_force": "strong"}, "PickupGoal.max_contact_force: expected a number, got 'strong'"),
    ({"only_perform_feasibility_test": 1}, "PickupGoal.only_perform_feasibility_test: expected true or false"),
    ({"desired_grasps": [{"grasp_pose": {"position": [1, 2]}}]}, "PickupGoal.desired_grasps[0].grasp_pose: bad pose"),
])
def test_bad_dicts_name_the_field(data: dict, message: str) -> None:
    with pytest.raises(m.MessageError) as info:
        m.PickupGoal.from_dict(data)
    assert message in str(info.value)


def test_unknown_code_lists_valid_names() -> None:
    with pytest.raises(m.MessageError, match="unknown GraspResultCode 'NOPE'; valid: SUCCESS, GRASP_OUT_OF_REACH"):
        m.GraspResult.from_dict({"result_code": "NOPE"})
