"""Typed messages of the manipulation action interfaces (after object_manipulation_msgs).

Frozen dataclasses and enums with the original field names and code values. Every message
converts to and from plain dicts (:func:`to_dict` / ``Cls.from_dict``) for YAML and JSON; enum
codes are written by name. Poses are :class:`~bt_manip.geometry.Pose` written as
``{"position": [x, y, z], "orientation": [x, y, z, w]}``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any, TypeVar

from bt_manip.errors import BtManipError
from bt_manip.geometry import FloatArray, Pose

T = TypeVar("T")


class MessageError(BtManipError, ValueError):
    """A dict does not describe a message: the path of the bad field and what was expected."""


# --------------------------------------------------------------------------- codes
class ManipulationResult(enum.IntEnum):
    """object_manipulation_msgs/ManipulationResult."""

    SUCCESS = 1
    UNFEASIBLE = -1
    FAILED = -2
    ERROR = -3
    ARM_MOVEMENT_PREVENTED = -4
    LIFT_FAILED = -5
    RETREAT_FAILED = -6
    CANCELLED = -7


class GraspResultCode(enum.IntEnum):
    """object_manipulation_msgs/GraspResult.result_code."""

    SUCCESS = 1
    GRASP_OUT_OF_REACH = 2
    GRASP_IN_COLLISION = 3
    GRASP_UNFEASIBLE = 4
    PREGRASP_OUT_OF_REACH = 5
    PREGRASP_IN_COLLISION = 6
    PREGRASP_UNFEASIBLE = 7
    LIFT_OUT_OF_REACH = 8
    LIFT_IN_COLLISION = 9
    LIFT_UNFEASIBLE = 10
    MOVE_ARM_FAILED = 11
    GRASP_FAILED = 12
    LIFT_FAILED = 13
    RETREAT_FAILED = 14


class PlaceLocationResultCode(enum.IntEnum):
    """object_manipulation_msgs/PlaceLocationResult.result_code."""

    SUCCESS = 1
    PLACE_OUT_OF_REACH = 2
    PLACE_IN_COLLISION = 3
    PLACE_UNFEASIBLE = 4
    PREPLACE_OUT_OF_REACH = 5
    PREPLACE_IN_COLLISION = 6
    PREPLACE_UNFEASIBLE = 7
    RETREAT_OUT_OF_REACH = 8
    RETREAT_IN_COLLISION = 9
    RETREAT_UNFEASIBLE = 10
    MOVE_ARM_FAILED = 11
    PLACE_FAILED = 12
    RETREAT_FAILED = 13


# --------------------------------------------------------------------------- messages
@dataclass(frozen=True)
class JointState:
    """sensor_msgs/JointState, reduced to names and positions (a hand posture)."""

    name: tuple[str, ...] = ()
    position: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()


@dataclass(frozen=True)
class Vector3Stamped:
    """A direction with the frame it is expressed in."""

    frame_id: str = ""
    vector: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class GripperTranslation:
    """object_manipulation_msgs/GripperTranslation: a direction and distances (m)."""

    direction: Vector3Stamped = field(default_factory=Vector3Stamped)
    desired_distance: float = 0.0
    min_distance: float = 0.0


@dataclass(frozen=True)
class CollisionObject:
    """An object of the collision environment (after arm_navigation_msgs/CollisionObject).

    Attributes:
        name: The collision name.
        shape: ``box`` (dimensions = full extents x, y, z), ``cylinder`` (radius, height; axis z),
            ``sphere`` (radius,), or ``mesh`` (``mesh`` = a URDF or mesh file, ``scale``).
        dimensions: As above, metres.
        pose: World pose of the shape's centre (a mesh's base frame).
        mesh: File path for ``mesh``.
        scale: Mesh scale.
        is_support: Whether it is a support surface (tables).
    """

    name: str
    shape: str
    dimensions: tuple[float, ...]
    pose: Pose = field(default_factory=Pose)
    mesh: str = ""
    scale: float = 1.0
    is_support: bool = False


@dataclass(frozen=True)
class ObjectModelPose:
    """household_objects_database_msgs/DatabaseModelPose: a model id and its pose."""

    model_id: int
    pose: Pose = field(default_factory=Pose)
    confidence: float = 1.0


@dataclass(frozen=True)
class PointCluster:
    """sensor_msgs/PointCloud reduced to points (N, 3) in ``frame_id``."""

    frame_id: str = ""
    points: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class GraspableObject:
    """object_manipulation_msgs/GraspableObject."""

    reference_frame_id: str = ""
    potential_models: tuple[ObjectModelPose, ...] = ()
    cluster: PointCluster = field(default_factory=PointCluster)
    collision_name: str = ""


@dataclass(frozen=True)
class Grasp:
    """object_manipulation_msgs/Grasp: ``grasp_pose`` is the hand_frame in the robot_frame."""

    pre_grasp_posture: JointState = field(default_factory=JointState)
    grasp_posture: JointState = field(default_factory=JointState)
    grasp_pose: Pose = field(default_factory=Pose)
    success_probability: float = 0.0
    cluster_rep: bool = False
    desired_approach_distance: float = 0.10
    min_approach_distance: float = 0.05
    moved_obstacles: tuple[GraspableObject, ...] = ()


@dataclass(frozen=True)
class ContactPair:
    """A colliding pair of a rejection: a robot link (or the held object) and what it hit.

    ``depth_mm`` is the penetration depth (mm); negative when the pair is apart but closer than its
    padding (then ``-depth_mm`` is the clearance left)."""

    link: str
    object: str
    depth_mm: float


@dataclass(frozen=True)
class FailureReason:
    """Why a candidate was rejected or its execution failed (not in the original messages).

    Attributes:
        stage: The check or node that failed (e.g. ``floating_hand_grasp``, ``ik``, ``approach``,
            ``lift``, ``pregrasp_configuration``, or the executed node's name).
        contacts: Collisions: the colliding pairs, deepest first.
        ik_position_error_m, ik_angle_error_rad: IK: the best residual over the seeds tried.
        fraction: Cartesian paths: the fraction of the desired distance achieved (0 to 1).
        stop: Cartesian paths: why the path stopped: ``collision``, ``joint_jump``, ``joint_limit``,
            ``no_ik`` (a waypoint without an IK solution), ``anchor_outside_limits``.
        message: Free text: the planner's or the controller's message.
    """

    stage: str = ""
    contacts: tuple[ContactPair, ...] = ()
    ik_position_error_m: float | None = None
    ik_angle_error_rad: float | None = None
    fraction: float | None = None
    stop: str = ""
    message: str = ""


@dataclass(frozen=True)
class GraspResult:
    """object_manipulation_msgs/GraspResult (``reason`` added: why it was rejected or failed)."""

    result_code: GraspResultCode
    continuation_possible: bool = False
    reason: FailureReason | None = None


@dataclass(frozen=True)
class PlaceLocationResult:
    """object_manipulation_msgs/PlaceLocationResult (``reason`` added, as GraspResult's)."""

    result_code: PlaceLocationResultCode
    continuation_possible: bool = False
    reason: FailureReason | None = None


@dataclass(frozen=True)
class LinkPadding:
    """arm_navigation_msgs/LinkPadding."""

    link_name: str
    padding: float


@dataclass(frozen=True)
class PickupGoal:
    """object_manipulation_msgs/PickupGoal."""

    arm_name: str = ""
    target: GraspableObject = field(default_factory=GraspableObject)
    desired_grasps: tuple[Grasp, ...] = ()
    lift: GripperTranslation = field(default_factory=lambda: GripperTranslation(
        Vector3Stamped("", (0.0, 0.0, 1.0)), 0.10, 0.05))
    collision_object_name: str = ""
    collision_support_surface_name: str = ""
    allow_gripper_support_collision: bool = False
    use_reactive_execution: bool = False
    use_reactive_lift: bool = False
    only_perform_feasibility_test: bool = False
    ignore_collisions: bool = False
    max_contact_force: float = 0.0
    additional_link_padding: tuple[LinkPadding, ...] = ()
    movable_obstacles: tuple[GraspableObject, ...] = ()


@dataclass(frozen=True)
class AttemptCounts:
    """How many of a result's attempted candidates were executed, and how many the feasibility test
    rejected before any motion (an addition to the original messages)."""

    executed: int = 0
    rejected_by_feasibility: int = 0


@dataclass(frozen=True)
class PickupResult:
    """object_manipulation_msgs/PickupResult (plus ``attempt_counts``)."""

    manipulation_result: ManipulationResult
    grasp: Grasp | None = None
    attempted_grasps: tuple[Grasp, ...] = ()
    attempted_grasp_results: tuple[GraspResult, ...] = ()
    attempt_counts: AttemptCounts = field(default_factory=AttemptCounts)


@dataclass(frozen=True)
class PlaceGoal:
    """object_manipulation_msgs/PlaceGoal: ``place_locations`` are object poses in the world."""

    arm_name: str = ""
    place_locations: tuple[Pose, ...] = ()
    grasp: Grasp = field(default_factory=Grasp)
    approach: GripperTranslation = field(default_factory=lambda: GripperTranslation(
        Vector3Stamped("", (0.0, 0.0, -1.0)), 0.10, 0.05))
    desired_retreat_distance: float = 0.10
    min_retreat_distance: float = 0.05
    collision_object_name: str = ""
    collision_support_surface_name: str = ""
    allow_gripper_support_collision: bool = False
    use_reactive_place: bool = False
    place_padding: float = 0.0
    only_perform_feasibility_test: bool = False
    additional_link_padding: tuple[LinkPadding, ...] = ()


@dataclass(frozen=True)
class PlaceResult:
    """object_manipulation_msgs/PlaceResult (plus ``attempt_counts``)."""

    manipulation_result: ManipulationResult
    place_location: Pose | None = None
    attempted_locations: tuple[Pose, ...] = ()
    attempted_location_results: tuple[PlaceLocationResult, ...] = ()
    attempt_counts: AttemptCounts = field(default_factory=AttemptCounts)


# --------------------------------------------------------------------------- dict conversion
def to_dict(value: Any) -> Any:
    """A message (or any nesting of them) as plain data: dicts, lists, numbers, strings, code names."""
    if isinstance(value, Pose):
        return value.to_dict()
    if isinstance(value, enum.Enum):
        return value.name
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_dict(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [to_dict(v) for v in value]
    if isinstance(value, dict):
        return {k: to_dict(v) for k, v in value.items()}
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return value.tolist()
    return value


def from_dict(cls: type[T], data: Any, path: str = "") -> T:
    """Build message ``cls`` from plain data; missing fields take their defaults.

    Raises:
        MessageError: naming the field path, the expected type and the valid keys or codes.
    """
    return typing.cast(T, _convert(cls, data, path or cls.__name__))


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _convert(tp: Any, data: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if data is None:
            return None
        return _convert(args[0], data, path)
    if tp is Pose:
        if not isinstance(data, dict) or set(data) - {"position", "orientation"}:
            raise MessageError(f"{path}: expected a pose {{position: [x, y, z], orientation: [x, y, z, w]}}, "
                               f"got {data!r}")
        try:
            pose = Pose.of(data.get("position", (0, 0, 0)), data.get("orientation", (0, 0, 0, 1)))
            if not all(math.isfinite(x) for x in (*pose.position, *pose.orientation)):
                raise ValueError("expected finite numbers")
            return pose
        except (ValueError, TypeError) as exc:
            raise MessageError(f"{path}: bad pose: {exc}") from None
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        if isinstance(data, str) and data in tp.__members__:
            return tp[data]
        if isinstance(data, int) and not isinstance(data, bool):
            try:
                return tp(data)
            except ValueError:
                pass
        raise MessageError(f"{path}: unknown {tp.__name__} {data!r}; valid: {', '.join(tp.__members__)}")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(data, dict):
            raise MessageError(f"{path}: expected a mapping for {tp.__name__}, got {type(data).__name__}")
        hints = _hints(tp)
        names = [f.name for f in dataclasses.fields(tp)]
        unknown = [k for k in data if k not in names]
        if unknown:
            raise MessageError(f"{path}: unknown field '{unknown[0]}' of {tp.__name__}; valid: {', '.join(names)}")
        kwargs = {k: _convert(hints[k], v, f"{path}.{k}") for k, v in data.items()}
        try:
            return tp(**kwargs)
        except TypeError as exc:
            raise MessageError(f"{path}: {exc}") from None
    if origin is tuple:
        targs = typing.get_args(tp)
        if not isinstance(data, (list, tuple)):
            raise MessageError(f"{path}: expected a list, got {type(data).__name__}")
        if len(targs) == 2 and targs[1] is Ellipsis:
            return tuple(_convert(targs[0], v, f"{path}[{i}]") for i, v in enumerate(data))
        if len(targs) != len(data):
            raise MessageError(f"{path}: expected {len(targs)} values, got {len(data)}")
        return tuple(_convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(targs, data, strict=True)))
    if tp is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise MessageError(f"{path}: expected a number, got {data!r}")
        if not math.isfinite(data):
            raise MessageError(f"{path}: expected a finite number, got {data!r}")
        return float(data)
    if tp is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise MessageError(f"{path}: expected an integer, got {data!r}")
        return data
    if tp is bool:
        if not isinstance(data, bool):
            raise MessageError(f"{path}: expected true or false, got {data!r}")
        return data
    if tp is str:
        if not isinstance(data, str):
            raise MessageError(f"{path}: expected a string, got {data!r}")
        return data
    return data


def _add_from_dict(cls: type) -> None:
    def _from(klass: type[T], data: Any, path: str = "") -> T:
        return from_dict(klass, data, path)

    cls.from_dict = classmethod(_from)  # type: ignore[attr-defined]
    cls.to_dict = to_dict  # type: ignore[attr-defined]


MESSAGES: tuple[type, ...] = (AttemptCounts, JointState, Vector3Stamped, GripperTranslation, CollisionObject, ObjectModelPose,
                              PointCluster, GraspableObject, Grasp, ContactPair, FailureReason, GraspResult, PlaceLocationResult, LinkPadding,
                              PickupGoal, PickupResult, PlaceGoal, PlaceResult)
for _cls in MESSAGES:
    _add_from_dict(_cls)


# --------------------------------------------------------------------------- records
# What the pickup and place trees pass between their nodes (not messages of the original: they hold
# arm configurations, and a tree file cannot give them as literals). Registered as port types by
# name, so the loader checks ``list[GraspPlan]`` -> ``TryEach.items`` -> ``item`` wiring.
@dataclass(frozen=True, eq=False)
class GraspPlan:
    """A feasible grasp with the configurations found while testing it (arm joint order).

    Attributes:
        grasp: The candidate.
        grasp_q: Arm at the grasp.
        pregrasp_q: Arm at the pregrasp (the start of the approach).
        lift_q: Arm at the end of the lift.
        approach_distance: Approach length achieved (m), between min and desired.
        lift_distance: Lift length achieved (m).
    """

    grasp: Grasp
    grasp_q: FloatArray
    pregrasp_q: FloatArray
    lift_q: FloatArray
    approach_distance: float
    lift_distance: float


@dataclass(frozen=True, eq=False)
class PlacePlan:
    """A feasible place location with its configurations.

    Attributes:
        location: The object's pose at the place (robot frame).
        hand_pose: The hand at the place (location composed with the grasp).
        place_q, preplace_q, retreat_q: Arm configurations.
        approach_distance: Descent length achieved (m).
        retreat_distance: Retreat length achieved (m).
    """

    location: Pose
    hand_pose: Pose
    place_q: FloatArray
    preplace_q: FloatArray
    retreat_q: FloatArray
    approach_distance: float
    retreat_distance: float


class TestedCandidate(typing.NamedTuple):
    """One candidate of a feasibility test with its result: a Grasp with its GraspResult, or a place
    location (object Pose) with its PlaceLocationResult."""

    candidate: Grasp | Pose
    result: GraspResult | PlaceLocationResult


class AttemptRecord(typing.NamedTuple):
    """One executed attempt: the plan tried (a GraspPlan or a PlacePlan) and its result."""

    item: Any
    result: GraspResult | PlaceLocationResult


#: The records, port types by class name (instances only: they are written by nodes).
RECORDS: tuple[type, ...] = (GraspPlan, PlacePlan, TestedCandidate, AttemptRecord)


# --------------------------------------------------------------------------- code reference
@dataclass(frozen=True)
class CodeDoc:
    """What one result code means here (``docs/result_codes.md`` is generated from :data:`CODE_DOCS`).

    Attributes:
        when: When bt_manip reports it (or that it never does: codes kept from the original interface).
        continuation: For candidate codes, whether ``continuation_possible`` is set with it (the next
            candidate is tried); None for the action-level :class:`ManipulationResult`.
        remedy: What a user can do about it.
    """

    when: str
    continuation: bool | None
    remedy: str


_NEVER = "Not reported by bt_manip; kept for compatibility with the original interface."
_FEAS = "Feasibility test (`TestGrasps`), before anything moves: "
_PFEAS = "Feasibility test (`TestPlaceLocations`), before anything moves: "

CODE_DOCS: dict[tuple[str, str], CodeDoc] = {
    ("ManipulationResult", "SUCCESS"): CodeDoc(
        "The pickup holds the object after the lift, or the place released it and retreated; with "
        "`only_perform_feasibility_test`, at least one candidate is feasible.", None, "Nothing."),
    ("ManipulationResult", "UNFEASIBLE"): CodeDoc(
        "No candidate was feasible, or every executed attempt failed in a way that allowed continuation and "
        "the candidates ran out.", None,
        "Read each attempted candidate's code: collisions point at clutter or the support surface, reach "
        "codes at a target too far or too near the robot. Move the object or the robot, add place locations "
        "or a larger region, or allow more grasps."),
    ("ManipulationResult", "FAILED"): CodeDoc(
        "An executed attempt failed in a way that does not allow continuation (the approach, the grasp, "
        "the descent, ...): the world has changed, so the action stops.", None,
        "Look at the last attempt's code and the node's feedback in the tick log (`bt-manip replay`); the "
        "object may have moved."),
    ("ManipulationResult", "ERROR"): CodeDoc(
        "The goal cannot be served: grasp planning reported an error (for example an unknown target or "
        "no points in its cluster).", None,
        "Check the goal: the target's collision name, the scene's objects, the perception output."),
    ("ManipulationResult", "ARM_MOVEMENT_PREVENTED"): CodeDoc(_NEVER, None, "-"),
    ("ManipulationResult", "LIFT_FAILED"): CodeDoc(
        "The object is held but the lift stopped short of its minimum distance.", None,
        "Lower the lift's `min_distance`, change its direction, or clear what is above the object."),
    ("ManipulationResult", "RETREAT_FAILED"): CodeDoc(
        "The object was placed and released, but the retreat stopped short of `min_retreat_distance`.", None,
        "The object is placed; lower `min_retreat_distance` or clear the space behind the hand."),
    ("ManipulationResult", "CANCELLED"): CodeDoc(_NEVER, None, "-"),
    ("GraspResultCode", "SUCCESS"): CodeDoc(
        "The candidate is feasible (in the feasibility test), or its execution held and lifted the object.",
        True, "Nothing."),
    ("GraspResultCode", "GRASP_OUT_OF_REACH"): CodeDoc(
        _FEAS + "no IK solution for the grasp pose.", True,
        "Bring the object nearer the robot, or add grasps from other directions."),
    ("GraspResultCode", "GRASP_IN_COLLISION"): CodeDoc(
        _FEAS + "the open hand at the grasp pose, or the arm in its IK solution, collides.", True,
        "Clear neighbours around the object; `allow_gripper_support_collision` when it is the table."),
    ("GraspResultCode", "GRASP_UNFEASIBLE"): CodeDoc(_NEVER, True, "-"),
    ("GraspResultCode", "PREGRASP_OUT_OF_REACH"): CodeDoc(
        _FEAS + "the approach line cannot be followed back to the pregrasp within reach, or the pregrasp "
        "configuration is invalid for the move there.", True,
        "Shorten the grasp's approach distances, or move the object nearer."),
    ("GraspResultCode", "PREGRASP_IN_COLLISION"): CodeDoc(
        _FEAS + "the open hand at the pregrasp, or on the approach line, collides.", True,
        "Clear what is behind the grasp direction, or shorten the approach."),
    ("GraspResultCode", "PREGRASP_UNFEASIBLE"): CodeDoc(
        _FEAS + "the approach line stopped short of `min_approach_distance` for another reason (an IK jump).",
        True, "Shorten `min_approach_distance`, or try other grasps."),
    ("GraspResultCode", "LIFT_OUT_OF_REACH"): CodeDoc(
        _FEAS + "the lift line leaves the arm's reach before `min_distance`, or its end configuration is "
        "invalid.", True, "Lower the lift distances, or move the object nearer."),
    ("GraspResultCode", "LIFT_IN_COLLISION"): CodeDoc(
        _FEAS + "the closed hand after the lift, or on the lift line, collides.", True,
        "Clear the space above the object, or change the lift direction."),
    ("GraspResultCode", "LIFT_UNFEASIBLE"): CodeDoc(
        _FEAS + "the lift line stopped short of `min_distance` for another reason (an IK jump).", True,
        "Lower the lift's `min_distance`, or change its direction."),
    ("GraspResultCode", "MOVE_ARM_FAILED"): CodeDoc(
        "Execution: the motion planner found no path to the pregrasp (continuation possible: nothing has "
        "moved), or the approach line stopped short while executing (no continuation).", True,
        "Give the planner more `time_budget`; check the feedback: a path to the pregrasp fails in tight "
        "clutter, an approach when the object moved."),
    ("GraspResultCode", "GRASP_FAILED"): CodeDoc(
        "Execution: the hand closed on nothing (the fingers closed fully); it opens and retreats.", False,
        "The object moved or is thinner than the hand can hold; check perception and the grasp's depth."),
    ("GraspResultCode", "LIFT_FAILED"): CodeDoc(
        "Execution: the object is held but the lift stopped short of its minimum distance.", False,
        "Lower the lift's `min_distance`, or clear what is above the object."),
    ("GraspResultCode", "RETREAT_FAILED"): CodeDoc(_NEVER, False, "-"),
    ("PlaceLocationResultCode", "SUCCESS"): CodeDoc(
        "The location is feasible (in the feasibility test), or the object was placed, released and the "
        "hand retreated.", True, "Nothing."),
    ("PlaceLocationResultCode", "PLACE_OUT_OF_REACH"): CodeDoc(
        _PFEAS + "no IK solution for the hand at the location.", True,
        "Give locations nearer the robot, or a region within reach."),
    ("PlaceLocationResultCode", "PLACE_IN_COLLISION"): CodeDoc(
        _PFEAS + "the hand with the object at the location, or the arm in its IK solution, collides.", True,
        "Choose a free location; raise `place_padding` only if objects should keep more distance."),
    ("PlaceLocationResultCode", "PLACE_UNFEASIBLE"): CodeDoc(
        _PFEAS + "the descent to the location stopped short of the approach's `min_distance`.", True,
        "Lower the approach's `min_distance`, or clear the space above the location."),
    ("PlaceLocationResultCode", "PREPLACE_OUT_OF_REACH"): CodeDoc(
        _PFEAS + "the preplace configuration (above the location) is invalid for the move there.", True,
        "Lower the approach distances, or choose locations nearer the robot."),
    ("PlaceLocationResultCode", "PREPLACE_IN_COLLISION"): CodeDoc(
        _PFEAS + "the hand with the object at the preplace pose collides.", True,
        "Clear the space above the location, or shorten the approach."),
    ("PlaceLocationResultCode", "PREPLACE_UNFEASIBLE"): CodeDoc(_NEVER, True, "-"),
    ("PlaceLocationResultCode", "RETREAT_OUT_OF_REACH"): CodeDoc(
        _PFEAS + "the configuration after the retreat is invalid.", True,
        "Lower the retreat distances."),
    ("PlaceLocationResultCode", "RETREAT_IN_COLLISION"): CodeDoc(
        _PFEAS + "the open hand after the retreat collides.", True,
        "Clear the space behind the hand, or lower `desired_retreat_distance`."),
    ("PlaceLocationResultCode", "RETREAT_UNFEASIBLE"): CodeDoc(
        _PFEAS + "the retreat line stopped short of `min_retreat_distance`.", True,
        "Lower `min_retreat_distance`, or clear the space behind the hand."),
    ("PlaceLocationResultCode", "MOVE_ARM_FAILED"): CodeDoc(
        "Execution: no path to the preplace (continuation possible: nothing has moved).", True,
        "Give the planner more `time_budget`, or choose locations with free space around them."),
    ("PlaceLocationResultCode", "PLACE_FAILED"): CodeDoc(
        "Execution: the descent stopped short while the object was held.", False,
        "Something is under the location that perception missed; choose another location."),
    ("PlaceLocationResultCode", "RETREAT_FAILED"): CodeDoc(
        "Execution: the object was released but the retreat stopped short.", False,
        "The object is placed; lower `min_retreat_distance` or clear the space behind the hand."),
}
"""Every result code of the three enums by ``(enum name, code name)`` (their values overlap), documented
(a test keeps this complete); :func:`code_doc` looks one up."""


def code_doc(code: enum.Enum) -> CodeDoc:
    """The :class:`CodeDoc` of a result code (raises ``KeyError`` for an undocumented one)."""
    return CODE_DOCS[(type(code).__name__, code.name)]
