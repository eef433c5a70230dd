"""The service protocols behaviours depend on, and the plain data they exchange.

Each backend service is a small :class:`typing.Protocol`; the default implementations live in
the sibling modules (``kinematics``, ``planning_scene``, ``motion_planner``, ``cartesian``,
``retimer``, ``grasp_planning``) and in ``sim_world`` for the simulated robot (controllers,
perception, clock). Frames: every pose is in the robot's ``robot_frame`` unless said otherwise;
joint vectors are in ``RobotModel.arm_joints`` order, shape (dof,) or (N, dof).
"""

from __future__ import annotations

import enum
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from bt_manip.geometry import FloatArray, Pose

if TYPE_CHECKING:
    from bt_manip.msgs import CollisionObject, Grasp, GraspableObject
    from bt_manip.robot import RobotModel

#: The special name that, in an allowed pair, stands for every object and link.
ALL = "all"


# --------------------------------------------------------------------------- collision context
@dataclass(frozen=True)
class CollisionContext:
    """What a collision query allows and how much it pads, for one stage of a task.

    Attributes:
        allowed: Pairs ``(a, b)`` that may touch; each name is an object's collision name, a
            robot link name, or :data:`ALL`. Order within a pair does not matter.
        default_padding: Padding (m) of every robot link; ``None`` means the robot's default.
        link_padding: Per-link padding overrides (m), e.g. 0 for the fingertips on approach.
        attached_padding: Padding (m) of attached objects (``place_padding``).
        ignore_all: ``ignore_collisions``: every query is valid.
    """

    allowed: frozenset[tuple[str, str]] = frozenset()
    default_padding: float | None = None
    link_padding: tuple[tuple[str, float], ...] = ()
    attached_padding: float = 0.0
    ignore_all: bool = False

    def allows(self, a: str, b: str) -> bool:
        """Whether ``a`` may touch ``b`` under this context."""
        if self.ignore_all:
            return True
        for x, y in self.allowed:
            if (x in (a, ALL) and y in (b, ALL)) or (x in (b, ALL) and y in (a, ALL)):
                return True
        return False

    def with_allowed(self, *pairs: tuple[str, str]) -> CollisionContext:
        """A copy with more allowed pairs."""
        return CollisionContext(self.allowed | frozenset(pairs), self.default_padding, self.link_padding,
                                self.attached_padding, self.ignore_all)

    def padding_of(self, link: str, default: float) -> float:
        """Padding (m) of a robot link under this context."""
        for name, pad in self.link_padding:
            if name == link:
                return pad
        return default if self.default_padding is None else self.default_padding


@dataclass(frozen=True)
class Contact:
    """One contact (or padded near-contact) found by a collision query, for explanations."""

    a: str  # link name or object name
    b: str
    distance: float  # m; negative is penetration (before padding)


# --------------------------------------------------------------------------- kinematics
@dataclass(frozen=True, eq=False)
class IKResult:
    """Batched IK answer for N targets.

    Attributes:
        solutions: (N, dof) joint vectors (the best seed per target; meaningless where not converged).
        converged: (N,) bool: position error <= 1 mm and orientation error <= 0.01 rad, by FK.
        position_error: (N,) m.
        orientation_error: (N,) rad.
    """

    solutions: FloatArray
    converged: np.ndarray
    position_error: FloatArray
    orientation_error: FloatArray


@runtime_checkable
class Kinematics(Protocol):
    """Forward and inverse kinematics of the arm, poses in ``robot_frame``."""

    def fk(self, q: FloatArray, link: str | None = None) -> FloatArray:
        """Link pose(s) as (4, 4) for q (dof,) or (N, 4, 4) for q (N, dof); default link hand_frame."""
        ...

    def ik(self, targets: Sequence[Pose] | FloatArray, q_near: FloatArray | None = None, num_seeds: int = 8,
           rng: np.random.Generator | None = None) -> IKResult:
        """IK of ``hand_frame`` poses (or (N, 4, 4) matrices); seeds near ``q_near`` (dof,) or (N, dof) when given."""
        ...


# --------------------------------------------------------------------------- planning scene
@runtime_checkable
class PlanningScene(Protocol):
    """The robot's belief of its collision environment (never the physics ground truth)."""

    def add_object(self, obj: CollisionObject) -> None:
        """Add (or replace) an object under its collision name."""
        ...

    def remove_object(self, name: str) -> None:
        """Remove an object; unknown names raise ServiceError listing the known ones."""
        ...

    def move_object(self, name: str, pose: Pose) -> None:
        """Move an object (not attached) to a new world pose."""
        ...

    def object_names(self) -> list[str]:
        """Collision names of every object, attached ones included."""
        ...

    def object_pose(self, name: str) -> Pose:
        """Current pose of an object (an attached object's pose follows the last checked q)."""
        ...

    def object(self, name: str) -> CollisionObject:
        """The collision object (shape and dimensions) as it was added."""
        ...

    def attach(self, name: str, q: FloatArray) -> None:
        """Attach an object to ``attach_link`` rigidly, at its pose relative to the hand at ``q``."""
        ...

    def detach(self, name: str, q: FloatArray) -> Pose:
        """Detach at the hand pose of ``q``; the object stays in the scene there. Returns that pose."""
        ...

    def attached_objects(self) -> list[str]:
        """Names of the attached objects."""
        ...

    def valid(self, q: FloatArray, ctx: CollisionContext | None = None,
              fingers: Sequence[float] | None = None) -> Any:
        """Collision-free? q (dof,) -> bool; q (N, dof) -> bool array (N,)."""
        ...

    def hand_valid(self, hand_pose: Pose, fingers: Sequence[float], ctx: CollisionContext | None = None) -> bool:
        """The floating hand alone (no arm) with ``hand_frame`` at ``hand_pose``: collision-free?"""
        ...

    def hand_valid_many(self, hand_poses: Sequence[Pose], fingers: Sequence[float],
                        ctx: CollisionContext | None = None,
                        contacts: dict[int, list[Contact]] | None = None) -> np.ndarray:
        """:meth:`hand_valid` of N poses: (N,) bool; with ``contacts``, the rejected poses'
        contacts (as :meth:`hand_contacts` gives them) put there by index, from the same pass."""
        ...

    def contacts(self, q: FloatArray, ctx: CollisionContext | None = None,
                 fingers: Sequence[float] | None = None) -> list[Contact]:
        """The disallowed contacts at q, for explanations."""
        ...

    def hand_contacts(self, hand_pose: Pose, fingers: Sequence[float],
                      ctx: CollisionContext | None = None) -> list[Contact]:
        """The disallowed contacts of the floating hand at ``hand_pose``, for explanations."""
        ...

    def hand_contacts_many(self, queries: Sequence[tuple[Pose, Sequence[float], CollisionContext | None]],
                           ) -> list[list[Contact]]:
        """:meth:`hand_contacts` of several (hand pose, fingers, context) queries."""
        ...


# --------------------------------------------------------------------------- motion planning
class PlanCode(enum.Enum):
    """Outcome of a motion planning request."""

    SUCCESS = "SUCCESS"
    START_STATE_IN_COLLISION = "START_STATE_IN_COLLISION"
    GOAL_IN_COLLISION = "GOAL_IN_COLLISION"
    TIMED_OUT = "TIMED_OUT"
    PLANNING_FAILED = "PLANNING_FAILED"
    INVALID_GOAL = "INVALID_GOAL"


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A motion planner's answer.

    Attributes:
        code: The outcome; ``success`` is ``code is PlanCode.SUCCESS``.
        message: Human-readable detail.
        path: (M, dof) waypoints from start to goal (empty (0, dof) on failure).
        goal_index: Which of the goals was reached (-1 on failure).
        planning_time: s.
        simplification_time: s.
        validity_checks: Number of configurations checked.
    """

    code: PlanCode
    message: str
    path: FloatArray
    goal_index: int = -1
    planning_time: float = 0.0
    simplification_time: float = 0.0
    validity_checks: int = 0

    @property
    def success(self) -> bool:
        return self.code is PlanCode.SUCCESS


@runtime_checkable
class MotionPlanner(Protocol):
    """Joint-space planning in the planning scene."""

    def plan(self, start: FloatArray, goals: FloatArray, ctx: CollisionContext | None = None,
             time_budget: float = 1.0, seed: int | None = None) -> PlanResult:
        """Plan from ``start`` (dof,) to any of ``goals`` (dof,) or (G, dof)."""
        ...


# --------------------------------------------------------------------------- Cartesian paths
class StopReason(enum.Enum):
    """Why an interpolated (Cartesian) path stopped."""

    COMPLETE = "COMPLETE"          # the whole distance
    COLLISION = "COLLISION"        # -> *_IN_COLLISION
    OUT_OF_REACH = "OUT_OF_REACH"  # joint limits -> *_OUT_OF_REACH
    UNFEASIBLE = "UNFEASIBLE"      # IK failure or joint jump -> *_UNFEASIBLE


@dataclass(frozen=True, eq=False)
class CartesianResult:
    """An interpolated-IK path.

    Attributes:
        path: (M, dof) the valid part, in execution order (M >= 1 when the anchor is valid).
        poses: the hand poses of ``path`` (robot_frame), computed (by ``pose_fn``) when first read.
        distance: Distance achieved along the line (m).
        requested: Distance asked for (m).
        reason: Why it stopped.
        message: Detail (e.g. the colliding pair).
        stop: The stop in detail: ``""`` (complete), ``collision``, ``joint_jump``, ``joint_limit``,
            ``no_ik``, ``anchor_outside_limits``.
        contacts: At a ``collision`` stop, the contacts of the first colliding waypoint.
        pose_fn: The hand poses of configurations (M, dof) (the planner's FK).
    """

    path: FloatArray
    distance: float
    requested: float
    reason: StopReason
    message: str = ""
    stop: str = ""
    contacts: tuple[Contact, ...] = ()
    pose_fn: Callable[[FloatArray], list[Pose]] | None = field(default=None, repr=False)

    @functools.cached_property
    def poses(self) -> list[Pose]:
        """The hand poses of ``path`` (robot_frame), in path order."""
        if self.pose_fn is None or not len(self.path):
            return []
        return self.pose_fn(self.path)

    def __getstate__(self) -> dict[str, Any]:
        """Copies and pickles carry the poses, not the planner's FK (``pose_fn`` holds the planner,
        which holds modules and a physics client): the poses are computed first, so a copy answers
        ``poses`` alike without its planner (the tick bench's recorded answers, Ray's results)."""
        state = dict(self.__dict__)
        state["poses"] = self.poses
        state["pose_fn"] = None
        return state


@runtime_checkable
class CartesianPlanner(Protocol):
    """Straight-line hand motion by interpolated IK."""

    def line(self, anchor_q: FloatArray, direction: Sequence[float], distance: float, *,
             frame: str = "robot", reverse: bool = False, ctx: CollisionContext | None = None,
             fingers: Sequence[float] | None = None, anchor_contact: float = 0.0) -> CartesianResult:
        """Move the hand from its pose at ``anchor_q`` along ``direction`` by ``distance``.

        ``frame`` is ``"robot"`` (direction in robot_frame, pre-multiplied) or ``"hand"``
        (in hand_frame, post-multiplied). With ``reverse`` the path is returned in reverse order
        (from the far end back to the anchor) and is the longest valid suffix: the original's
        way of computing an approach from the grasp back to the pregrasp. ``anchor_contact`` (m):
        the anchor may touch something down to this depth when the line's next waypoint is free
        (a measured start that tracking left touching, moving away).
        """
        ...

    def lines(self, anchor_qs: FloatArray, directions: Sequence[float] | FloatArray,
              distances: float | Sequence[float] | FloatArray, *, frame: str = "robot", reverse: bool = False,
              ctx: CollisionContext | None = None, fingers: Sequence[float] | None = None,
              anchor_contact: float = 0.0) -> list[CartesianResult]:
        """N independent lines at once: result ``i`` is ``line(anchor_qs[i], directions[i], distances[i], ...)``.

        ``anchor_qs`` (N, dof); ``directions`` (3,) for all or (N, 3); ``distances`` one float or (N,);
        one ``frame``, ``reverse``, ``ctx``, ``fingers`` and ``anchor_contact`` for all. An implementation advances the
        lines together (batched IK and collision queries); results are in the order of the anchors.
        """
        ...


# --------------------------------------------------------------------------- timing
@dataclass(frozen=True, eq=False)
class Trajectory:
    """A timed joint trajectory sampled at the control rate.

    Attributes:
        times: (K,) s from the start, times[0] == 0.
        positions, velocities, accelerations: (K, dof).
    """

    times: FloatArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0


@runtime_checkable
class Retimer(Protocol):
    """Time parameterisation (TOPP-RA) under joint velocity and acceleration limits."""

    def retime(self, path: FloatArray, velocity_scale: float = 1.0, acceleration_scale: float = 1.0) -> Trajectory:
        """Time a (M, dof) path; a single point or repeated waypoints give a valid trajectory."""
        ...


# --------------------------------------------------------------------------- controllers
class ExecStatus(enum.Enum):
    """State of a non-blocking controller."""

    IDLE = "IDLE"
    RUNNING = "RUNNING"
    SUCCEEDED = "SUCCEEDED"
    FAILED = "FAILED"


class HandPosture(enum.Enum):
    """Hand commands of the original's GraspHandPostureExecution."""

    PRE_GRASP = "PRE_GRASP"
    GRASP = "GRASP"
    RELEASE = "RELEASE"


@runtime_checkable
class ArmController(Protocol):
    """Executes timed trajectories without blocking; progress is polled each tick."""

    def execute(self, trajectory: Trajectory) -> None: ...

    def status(self) -> tuple[ExecStatus, str]: ...

    def joint_positions(self) -> FloatArray: ...

    def stop(self) -> None: ...


@runtime_checkable
class HandController(Protocol):
    """Sets hand postures without blocking; reports whether something is held."""

    def set_posture(self, posture: HandPosture, max_effort: float | None = None) -> None: ...

    def status(self) -> tuple[ExecStatus, str]: ...

    def finger_positions(self) -> tuple[float, ...]: ...

    def is_occupied(self) -> bool: ...


#: Cells of one fingertip pressure array (the PR2's layout): 0 back; 1, 2 the -x side (proximal,
#: distal); 3, 4 the +x side (proximal, distal); 5, 6 the tip (-x, +x half); 7 + 3 * row + column the
#: front pad, 5 rows (row 0 at the tip) by 3 columns (column 0 at -x). x is the hand frame's x axis
#: (across the fingers, normal to the closing direction) on every finger, so that a column means the
#: same side of the hand on both pads.
PRESSURE_CELLS = 22
PAD_ROWS, PAD_COLUMNS = 5, 3
BACK_CELL = 0
SIDE_CELLS = (1, 2, 3, 4)
TIP_CELLS = (5, 6)
PAD_CELLS = tuple(range(7, 22))


@dataclass(frozen=True, eq=False)
class HandSample:
    """One sample of the hand's sensors (taken every control tick).

    Attributes:
        time: Simulated time of the sample (s).
        pressure: (fingers, 22) normal force per cell (N), fingers in ``hand_fingertip_links`` order.
        finger_positions: Finger joint positions (m), ``hand_joints`` order.
        finger_efforts: Finger joint efforts (N), ``hand_joints`` order (positive squeezes).
        palm_force: Normal force (N) on the palm link (a touch before the fingers touch).
        wrist_force: (3,) the force (N) the hand exerts on the arm at the wrist joint (a wrist
            force sensor, in that joint's frame): the hand's and the held object's weight, plus
            whatever pushes on them.
        slip: The slip detector's verdict (high-pass filtered pad-force change above a fraction of the grip).
        slip_signal: The filtered pad-force change (N), what the detector thresholds.
        true_slip_speed: Ground truth (simulation only): max tangential speed (m/s) of the pad contacts
            relative to the finger; for tests, never for control.
    """

    time: float
    pressure: FloatArray
    finger_positions: tuple[float, ...]
    finger_efforts: tuple[float, ...]
    palm_force: float
    wrist_force: FloatArray
    slip: bool
    slip_signal: float
    true_slip_speed: float
    threshold: float = 0.5

    def pad_force(self, finger: int) -> float:
        """Total normal force (N) on a finger's front pad."""
        return float(np.sum(self.pressure[finger, list(PAD_CELLS)]))

    @property
    def grip_force(self) -> float:
        """The smaller of the two pads' total forces (N): what squeezes the object."""
        return min(self.pad_force(f) for f in range(len(self.pressure)))

    def touching(self, finger: int, cells: Sequence[int] = tuple(range(PRESSURE_CELLS))) -> bool:
        """Whether any of ``cells`` of ``finger`` is above the contact threshold."""
        return bool(np.any(self.pressure[finger, list(cells)] > self.threshold))

    @property
    def palm_contact(self) -> bool:
        return self.palm_force > self.threshold

    def pad_centroid(self, finger: int) -> tuple[float, float] | None:
        """(row, column) force centroid of a finger's pad cells above the threshold, or None."""
        pad = self.pressure[finger, list(PAD_CELLS)].reshape(PAD_ROWS, PAD_COLUMNS)
        pad = np.where(pad > self.threshold, pad, 0.0)
        total = float(pad.sum())
        if total <= 0:
            return None
        rows, cols = np.mgrid[0:PAD_ROWS, 0:PAD_COLUMNS]
        return float((pad * rows).sum() / total), float((pad * cols).sum() / total)


@runtime_checkable
class HandSensors(Protocol):
    """The hand's tactile and proprioceptive sensing, sampled every control tick."""

    def sample(self) -> HandSample:
        """The latest sample."""
        ...

    def finger_side(self, finger: int) -> tuple[float, float, float]:
        """Unit vector in the hand frame from the hand's centre toward finger ``finger`` (its closing
        direction reversed): where to side-step to move toward that finger."""
        ...


@runtime_checkable
class FingerServo(Protocol):
    """A hand whose fingers take position targets and whose grip force can be changed while holding
    (what the reactive grasp, lift and place command besides postures)."""

    def move_fingers(self, position: float, max_effort: float) -> None: ...

    def set_grip_effort(self, max_effort: float) -> None: ...

    @property
    def effort_limit(self) -> float: ...


@runtime_checkable
class WorldClock(Protocol):
    """The world's clock: one :meth:`step` is one control period."""

    @property
    def time(self) -> float: ...

    def step(self) -> None: ...


# --------------------------------------------------------------------------- perception, grasps
@dataclass(frozen=True)
class PerceptionResult:
    """What perception saw: graspable objects, collision objects, the support surface's name."""

    objects: tuple[GraspableObject, ...]
    collision_objects: tuple[CollisionObject, ...]
    support_surface: str
    #: (collision name, :class:`~bt_manip.services.recognition.Recognition`) of every cluster the
    #: recogniser was asked about, in the order of ``objects``.
    recognitions: tuple[tuple[str, Any], ...] = ()


@runtime_checkable
class Perception(Protocol):
    def perceive(self) -> PerceptionResult: ...


@runtime_checkable
class Recogniser(Protocol):
    """Recognises known object models in a segmented cluster (``bt_manip.services.recognition``).

    ``recognise(points, view, support_z)``: the cluster (N, 3) in a z-up frame, the
    :class:`~bt_manip.services.recognition.CameraView` it was seen by, the height of the support it
    stands on (``None``: unknown) -> a :class:`~bt_manip.services.recognition.Recognition` (the
    accepted model id, pose ``T_frame_model`` and score, or ``None`` and why).
    """

    def recognise(self, points: FloatArray, view: Any, support_z: float | None = None) -> Any: ...


@runtime_checkable
class GraspPlanner(Protocol):
    """Grasp candidates for one object, best first (hand_frame poses in robot_frame).

    ``support_z`` is the height (robot_frame, m) of the surface the object stands on, when known:
    a cluster seen only from above (its sides hidden by a wall) reaches down to it.
    ``surroundings`` (M, 3): points (robot_frame) on what stands around the object, when known
    (a planner may use them to rank its candidates; the cluster planner does).
    """

    def plan(self, target: GraspableObject, support_z: float | None = None,
             surroundings: FloatArray | None = None) -> list[Grasp]: ...


@dataclass
class Services:
    """Every service a tree's behaviours may call, for one robot.

    ``clock`` advances the world by one control period per executive tick (a no-op clock for
    stub services). ``database_planner`` is ``None`` when no grasp database is configured.
    """

    robot: RobotModel
    kinematics: Kinematics
    scene: PlanningScene
    motion_planner: MotionPlanner
    cartesian: CartesianPlanner
    retimer: Retimer
    arm: ArmController
    hand: HandController
    perception: Perception
    clock: WorldClock
    cluster_planner: GraspPlanner | None = None
    database_planner: GraspPlanner | None = None
    #: The hand's sensors, or None when the hand has none (the reactive trees refuse such a robot).
    sensors: HandSensors | None = None
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    extras: dict[str, Any] = field(default_factory=dict)
    #: (stage, seconds) of every planning computation, in order (grasp planning, feasibility,
    #: each motion plan, each Cartesian path, each timing), for results and benchmarks.
    timings: list[tuple[str, float]] = field(default_factory=list)
    #: (node name, trajectory) of every trajectory sent to the arm, in order.
    executed: list[tuple[str, Trajectory]] = field(default_factory=list)

    def record(self, stage: str, seconds: float) -> None:
        """Add a planning timing."""
        self.timings.append((stage, float(seconds)))
