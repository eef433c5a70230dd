"""Reactive grasp, lift and place nodes, driven by the hand's sensors (after pr2_gripper_reactive_approach).

Each node runs a short program over several ticks (a generator: one ``yield`` per tick): it commands
guarded arm motions and finger moves and reads one :class:`~bt_manip.services.base.HandSample` per
tick. The numbers are the robot config's ``hand.reactive`` section; a robot whose hand has no
sensors is refused with a message naming its config file.

- :class:`ReactiveApproach`: the approach, guarded every tick; stops on palm contact, both fingers,
  or a touch within ``stop_distance`` of the grasp; a one-finger touch backs off, side-steps toward the
  touching finger (the grasp goal moves along) and approaches again, halving the side step once
  contacts were seen on both sides, at most ``max_tries`` approaches.
- :class:`CompliantClose`: closes until a finger touches; then closes in ``close_step`` steps while the
  arm moves toward the touching finger by as much, so that finger stays still (the object is not
  pushed) until the other touches; then squeezes with the grip force.
- :class:`AdjustGrasp`: a contact only on the pads' distal rows moves the hand forward, a contact
  on one side of the pads shifts it toward that side (open, move, close again), at most
  ``max_adjustments`` times; then closes with the goal's force.
- :class:`ReactiveCheckGrasp`: holding = fingers apart beyond ``occupied_threshold`` and both pads touching.
- :class:`EstimateHeldPose`: after the grasp, re-estimates how the object is held from what the hand
  senses: a pad touching over ``held_face_cells`` rows and columns feels a face, and how unevenly its
  cells are loaded (the skin's compression) says how the face leans on the pad; a box's nearest face
  is turned onto the faces felt (a cylinder's axis into them), at most ``held_max_turn``; the centre
  along the closing axis is between the pads (the finger positions). The attached object of the
  planning scene and ``object_in_hand`` are updated before the place is planned.
- :class:`ReactiveLift`: the lift, servoing the grip force on slip (x ``force_gain`` per control cycle
  up to the hand's limit); loss of pad contact or fingers at the closed limit is a drop (``LIFT_FAILED``).
  The grip found is then raised by ``hold_margin`` for the transport.
- :class:`ReactiveDescend`: the place descent with ``place_overshoot`` past the place pose, stopped by
  contact: a finger-side or tip impact, slip, palm contact, a finger effort change or a change of the
  wrist force (the held object meeting the surface).
- :class:`RequireHandSensors`: refuses (with an ``error``) a reactive option on a hand without sensors.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

import numpy as np
from py_trees.common import Status

from bt_manip.behaviours.outcome import CODE_NAMES, report_failure
from bt_manip.geometry import Pose, quat_from_axis_angle, quat_to_matrix
from bt_manip.language import BtNode, Port, register_node
from bt_manip.msgs import GripperTranslation, PickupGoal, from_dict
from bt_manip.robot import ReactiveConfig
from bt_manip.services.base import (
    PAD_CELLS,
    PAD_COLUMNS,
    PAD_ROWS,
    SIDE_CELLS,
    TIP_CELLS,
    ExecStatus,
    FingerServo,
    HandPosture,
    HandSample,
    HandSensors,
    Services,
)
from bt_manip.services.contexts import object_name, stage_context
from bt_manip.services.feasibility import translation_frame

_CODES = ("", *CODE_NAMES)
#: Ticks a finger or arm command may take before the node gives up on it (a stuck controller).
COMMAND_TICKS = 600
#: Depth (m) the measured start of a guarded motion may touch something (the hand is in contact).
ANCHOR_CONTACT = 0.005

Program = Generator[None, None, Status]


def sensing_problem(s: Services | None) -> str:
    """Why the reactive nodes cannot run on these services ("" when they can)."""
    if s is None:
        return "the reactive nodes need the robot's services (run the tree with a scene)"
    robot = s.robot
    if robot.hand.sensors is None or robot.hand.reactive is None:
        return (f"robot '{robot.name}' ({robot.file}): its hand has no sensors; the reactive grasp, lift and "
                "place need 'sensors' and 'reactive' in the config's hand section")
    if s.sensors is None or not isinstance(s.sensors, HandSensors):
        return f"robot '{robot.name}': the backend gives no hand sensors service"
    if not isinstance(s.hand, FingerServo):
        return f"robot '{robot.name}': the hand controller cannot move the fingers to a position or servo the grip"
    return ""


class ReactiveNode(BtNode):
    """Runs :meth:`program` one step per tick; stops the arm when interrupted.

    :attr:`outputs` keeps what the last run wrote to its output ports (bound or not), for results
    and tests.
    """

    def write(self, port: str, value: Any) -> None:
        self.outputs[port] = value
        super().write(port, value)

    def program(self) -> Program:
        raise NotImplementedError

    # ------------------------------------------------------------------ plumbing
    @property
    def s(self) -> Services:
        assert self.services is not None
        return self.services

    @property
    def cfg(self) -> ReactiveConfig:
        assert self.s.robot.hand.reactive is not None
        return self.s.robot.hand.reactive

    @property
    def sensors(self) -> HandSensors:
        assert self.s.sensors is not None
        return self.s.sensors

    @property
    def servo(self) -> FingerServo:
        assert isinstance(self.s.hand, FingerServo)
        return self.s.hand

    def initialise(self) -> None:
        self.outputs: dict[str, Any] = {}
        self._program: Program | None = None
        why = sensing_problem(self.services)
        if not why:
            self._program = self.program()
        self._why = why

    def update(self) -> Status:
        if self._program is None:
            return self.fail(self._why)
        try:
            next(self._program)
        except StopIteration as stop:
            self._program = None
            self._why = "finished"
            return stop.value  # type: ignore[no-any-return]
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self.services is not None:
            if self.s.arm.status()[0] is ExecStatus.RUNNING:
                self.s.arm.stop()
            self._program = None

    def fail(self, message: str, code: str | None = None) -> Status:
        return report_failure(self, code if code is not None else self.read("failure_code"), False, message)

    # ------------------------------------------------------------------ helpers
    def sample(self) -> HandSample:
        return self.sensors.sample()

    def hand_pose(self) -> Pose:
        return Pose.from_matrix(self.s.kinematics.fk(np.asarray(self.s.arm.joint_positions(), dtype=float)))

    def grip_force(self) -> float:
        """The goal's max_contact_force, or the hand's reactive grasp_force, within the gripper's limit."""
        goal = self.read("goal")
        asked = float(getattr(goal, "max_contact_force", 0.0) or 0.0)
        force = asked if asked > 0 else self.cfg.grasp_force
        return min(force, self.s.robot.gripper.max_effort)

    def line(self, direction: Any, frame: str, distance: float, stage: str, velocity_scale: float,
             guard: Callable[[HandSample], bool] | None = None) -> Generator[None, None, tuple[str, Any]]:
        """A straight hand motion; every tick ``guard`` may stop it.

        Returns ("done", achieved planned distance), ("stopped", the sample that stopped it),
        ("short", why) when nothing could be planned, or ("failed", why) when the arm failed.
        """
        s = self.s
        start = np.asarray(s.arm.joint_positions(), dtype=float)
        t0 = time.perf_counter()
        res = s.cartesian.line(start, [float(v) for v in direction], float(distance), frame=frame,
                               ctx=stage_context(s.robot, self.read("goal"), stage),
                               fingers=s.hand.finger_positions(), anchor_contact=ANCHOR_CONTACT)
        s.record("cartesian_path", time.perf_counter() - t0)
        if len(res.path) < 2:
            return "short", f"{res.reason.name}: {res.message}"
        t0 = time.perf_counter()
        traj = s.retimer.retime(res.path, velocity_scale, 1.0)
        s.record("timing", time.perf_counter() - t0)
        s.executed.append((self.name, traj))
        s.arm.execute(traj)
        for _ in range(int(traj.duration / s.robot.control_period) + COMMAND_TICKS):
            yield
            status, why = s.arm.status()
            if guard is not None and status is ExecStatus.RUNNING:
                smp = self.sample()
                if guard(smp):
                    s.arm.stop()
                    return "stopped", smp
            if status is ExecStatus.SUCCEEDED:
                return "done", float(res.distance)
            if status is ExecStatus.FAILED:
                return "failed", why
        s.arm.stop()
        return "failed", "the arm did not finish its motion"

    def wait_hand(self) -> Generator[None, None, bool]:
        """Wait for the finger command to end; True unless it failed."""
        for _ in range(COMMAND_TICKS):
            yield
            status, _ = self.s.hand.status()
            if status is not ExecStatus.RUNNING:
                return status is ExecStatus.SUCCEEDED
        return False

    def opening(self) -> float:
        return float(np.mean(self.s.hand.finger_positions()))

    def pad_touch(self, smp: HandSample, finger: int) -> bool:
        return smp.touching(finger, PAD_CELLS)

    def any_touch(self, smp: HandSample, finger: int) -> bool:
        return smp.touching(finger, tuple(c for c in range(1, 22)))  # every cell but the back

    def compliant_close(self, force: float) -> Generator[None, None, str]:
        """Close on the object without pushing it (see :class:`CompliantClose`); returns what happened."""
        g, cfg = self.s.robot.gripper, self.cfg
        closed = g.closed_position
        self.servo.move_fingers(closed, force)
        first = None
        for _ in range(COMMAND_TICKS):
            yield
            smp = self.sample()
            t0, t1 = self.pad_touch(smp, 0), self.pad_touch(smp, 1)
            if t0 and t1:
                break
            if t0 or t1:
                first = 0 if t0 else 1
                break
            if self.s.hand.status()[0] is not ExecStatus.RUNNING:
                return "closed on nothing"
        else:
            return "the fingers did not close"
        if first is not None:
            side = np.asarray(self.sensors.finger_side(first), dtype=float)
            pos = self.opening()
            self.servo.move_fingers(pos, force)  # hold: the stepped close moves the arm with the fingers
            while pos > closed + 1e-4:
                smp = self.sample()
                if self.pad_touch(smp, 1 - first):
                    break
                step = min(cfg.close_step, pos - closed)
                self.servo.move_fingers(pos - step, force)
                outcome, _ = yield from self.line(side, "hand", step, "grasp", cfg.approach_velocity_scale)
                yield from self.wait_hand()
                if outcome == "failed":
                    break
                pos -= step
        self.servo.move_fingers(closed, force)
        yield from self.wait_hand()
        return "both fingers touch" if first is None else f"finger {first} touched first; the arm followed it"


@register_node
class RequireHandSensors(BtNode):
    """SUCCESS when ``when`` is false or the hand has sensors; else writes ``error`` and fails."""

    PORTS = (
        Port.input("when", "bool", default=True, description="whether a reactive option is asked for"),
        Port.input("option", "str", default="reactive execution", description="the option's name, for the message"),
        Port.output("error", "str", description="why the goal cannot be served"),
    )

    def update(self) -> Status:
        if not self.read("when"):
            return Status.SUCCESS
        why = sensing_problem(self.services)
        if not why:
            return Status.SUCCESS
        message = f"{self.read('option')} requested, but {why}"
        self.write("error", message)
        self.feedback_message = message
        return Status.FAILURE


@register_node
class ReactiveApproach(ReactiveNode):
    """The guarded approach to a grasp with side-steps on one-finger contacts (see the module)."""

    PORTS = (
        Port.input("goal", "PickupGoal", required=True, description="the pickup goal (collision rules, force)"),
        Port.input("plan", "any", required=True, description="the GraspPlan (its grasp pose)"),
        Port.input("failure_code", "str", default="MOVE_ARM_FAILED", choices=_CODES, description="code on failure"),
        Port.output("tries", "int", description="approaches made"),
        Port.output("side_steps", "list", description="the side steps taken (m, hand frame), in order"),
    )

    def program(self) -> Program:
        cfg, s = self.cfg, self.s
        approach = np.asarray(s.robot.hand.hand_approach_direction, dtype=float)
        target = self.read("plan").grasp.grasp_pose
        step = cfg.side_step
        sides: set[int] = set()
        steps: list[list[float]] = []
        tries = 0
        why = "reached the grasp"

        def both_or_palm(smp: HandSample) -> bool:
            return smp.palm_contact or self.any_touch(smp, 0) or self.any_touch(smp, 1)

        while True:
            tries += 1
            hand = self.hand_pose()
            remaining = float((target.p - hand.p) @ (hand.rotation @ approach))
            if remaining <= 1e-3:
                break
            outcome, info = yield from self.line(approach, "hand", remaining, "grasp", cfg.approach_velocity_scale,
                                                 guard=both_or_palm)
            if outcome == "failed":
                self.write("tries", tries)
                return self.fail(f"approach: the arm failed: {info}")
            if outcome != "stopped":
                why = "reached the grasp" if outcome == "done" else f"approach ended early ({info})"
                break
            smp: HandSample = info
            hand = self.hand_pose()
            remaining = float((target.p - hand.p) @ (hand.rotation @ approach))
            t0, t1 = self.any_touch(smp, 0), self.any_touch(smp, 1)
            if smp.palm_contact or (t0 and t1) or remaining <= cfg.stop_distance:
                why = ("palm contact" if smp.palm_contact else "both fingers touch" if t0 and t1
                       else f"a finger touched {remaining * 100:.1f} cm from the grasp")
                break
            finger = 0 if t0 else 1
            sides.add(finger)
            if len(sides) == 2:
                step *= 0.5
                sides = {finger}
            if tries >= cfg.max_tries:
                why = f"gave up side-stepping after {tries} approaches"
                break
            outcome, info = yield from self.line(-approach, "hand", cfg.back_off, "grasp", cfg.approach_velocity_scale)
            if outcome == "failed":
                return self.fail(f"back-off: the arm failed: {info}")
            side = np.asarray(self.sensors.finger_side(finger), dtype=float)
            outcome, info = yield from self.line(side, "hand", step, "grasp", cfg.approach_velocity_scale)
            if outcome == "failed":
                return self.fail(f"side step: the arm failed: {info}")
            moved = self.hand_pose()
            # the goal moves with the hand: by the side step actually made
            delta = moved.p - hand.p
            delta -= (delta @ (moved.rotation @ approach)) * (moved.rotation @ approach)
            target = target.translated(delta)
            steps.append([round(float(v), 4) for v in moved.rotation.T @ delta])
        self.write("tries", tries)
        self.write("side_steps", steps)
        self.feedback_message = f"{why} ({tries} approach{'es' if tries > 1 else ''}, {len(steps)} side steps)"
        return Status.SUCCESS


@register_node
class CompliantClose(ReactiveNode):
    """Closes without pushing the object: the arm follows the first touching finger (see the module)."""

    PORTS = (
        Port.input("goal", "PickupGoal", required=True, description="the pickup goal (max_contact_force)"),
        Port.input("failure_code", "str", default="GRASP_FAILED", choices=_CODES, description="code on failure"),
        Port.output("grip_force", "float", description="the grip force closed with (N)"),
    )

    def program(self) -> Program:
        force = self.grip_force()
        what = yield from self.compliant_close(force)
        self.write("grip_force", force)
        self.feedback_message = f"{what} ({force:.0f} N)"
        return Status.SUCCESS


@register_node
class AdjustGrasp(ReactiveNode):
    """Moves the hand forward (contact only at the tips) or sideways (contact on one side of the pads),
    re-closing each time, at most ``max_adjustments`` times; then closes with the goal's force."""

    PORTS = (
        Port.input("goal", "PickupGoal", required=True, description="the pickup goal (max_contact_force)"),
        Port.input("failure_code", "str", default="GRASP_FAILED", choices=_CODES, description="code on failure"),
        Port.output("adjustments", "list", description="the adjustments made: 'forward' or 'shift +x' / 'shift -x'"),
    )

    def decide(self, smp: HandSample) -> tuple[str, np.ndarray, float] | None:
        """The adjustment a sample asks for: (name, hand-frame direction, distance), or None."""
        cfg = self.cfg
        cents = [smp.pad_centroid(f) for f in range(len(smp.pressure))]
        if any(c is None for c in cents):
            return None
        pads = [smp.pressure[f, list(PAD_CELLS)].reshape(-1, PAD_COLUMNS) > smp.threshold for f in range(len(cents))]
        rows = [np.nonzero(p.any(axis=1))[0] for p in pads]
        if all(r.max() < cfg.distal_rows for r in rows):
            return "forward", np.asarray(self.s.robot.hand.hand_approach_direction, dtype=float), cfg.adjust_forward
        offset = float(np.mean([c[1] - (PAD_COLUMNS - 1) / 2 for c in cents if c is not None]))
        if abs(offset) >= 0.5:
            sign = 1.0 if offset > 0 else -1.0
            return f"shift {'+' if sign > 0 else '-'}x", np.array([sign, 0.0, 0.0]), cfg.adjust_shift
        return None

    def program(self) -> Program:
        cfg, s = self.cfg, self.s
        force = self.grip_force()
        done: list[str] = []
        for _ in range(cfg.max_adjustments):
            choice = self.decide(self.sample())
            if choice is None:
                break
            name, direction, distance = choice
            s.hand.set_posture(HandPosture.PRE_GRASP)
            yield from self.wait_hand()
            outcome, info = yield from self.line(direction, "hand", distance, "grasp", cfg.approach_velocity_scale)
            if outcome == "failed":
                return self.fail(f"adjustment '{name}': the arm failed: {info}")
            done.append(name)
            yield from self.compliant_close(force)
        self.servo.move_fingers(s.robot.gripper.closed_position, force)
        yield from self.wait_hand()
        self.write("adjustments", done)
        self.feedback_message = f"{len(done)} adjustments {done}; closed with {force:.0f} N"
        return Status.SUCCESS


@register_node
class ReactiveCheckGrasp(ReactiveNode):
    """Holding: the fingers stopped apart (beyond ``occupied_threshold``) and both pads touch."""

    PORTS = (Port.input("failure_code", "str", default="", choices=_CODES, description="code on failure"),)

    def program(self) -> Program:
        yield
        smp = self.sample()
        opening = float(np.sum(self.s.hand.finger_positions()))
        pads = [self.pad_touch(smp, f) for f in range(len(smp.pressure))]
        if opening > self.s.robot.gripper.occupied_threshold and all(pads):
            self.feedback_message = f"holding (opening {opening * 100:.1f} cm, grip {smp.grip_force:.1f} N)"
            return Status.SUCCESS
        return self.fail(f"the hand is empty (opening {opening * 100:.1f} cm, pads touching {pads})")


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3x3) turning unit vector ``a`` onto unit vector ``b``."""
    cross = np.cross(a, b)
    sin, cos = float(np.linalg.norm(cross)), float(a @ b)
    if sin < 1e-12:
        return np.eye(3)   # aligned (the pads' faces are never turned half a turn: the nearest axis is used)
    return quat_to_matrix(quat_from_axis_angle(cross / sin, math.atan2(sin, cos)))


def face_normal(smp: HandSample, finger: int, side: np.ndarray, approach: np.ndarray, pad_x: tuple[float, float],
                pad_z: tuple[float, float], skin: float, cells: int) -> np.ndarray | None:
    """The hand-frame unit normal (toward the finger) of the face a finger's pad touches, from its cells'
    loads, or None when the pad touches over fewer than ``cells`` rows or columns (an edge, a point).

    A cell's load grows with the skin's compression there (``skin`` less the face's gap to the pad;
    the most loaded cell is where the face touches, compressed the whole ``skin``): the gaps' plane over
    the touched cells (least squares; columns along the hand's x, rows along ``approach``) is how the
    face leans on the pad.
    """
    pad = smp.pressure[finger, list(PAD_CELLS)].reshape(PAD_ROWS, PAD_COLUMNS)
    touched = pad > smp.threshold
    if int(touched.any(axis=1).sum()) < cells or int(touched.any(axis=0).sum()) < cells:
        return None
    (x0, x1), (z0, z1) = pad_x, pad_z
    rows, cols = np.nonzero(touched)
    x = x0 + (cols + 0.5) * (x1 - x0) / PAD_COLUMNS
    z = z1 - (rows + 0.5) * (z1 - z0) / PAD_ROWS
    load = pad[rows, cols]
    gap = skin * (1.0 - load / load.max())
    design = np.column_stack([np.ones_like(x), x, z])
    (_, slope_x, slope_z), *_ = np.linalg.lstsq(design, gap, rcond=None)
    # the face: points side * (q - gap(x, z)); its normal toward the finger leans by the gap's slopes
    normal = side + slope_x * np.array([1.0, 0.0, 0.0]) + slope_z * approach
    return normal / np.linalg.norm(normal)


@dataclass(frozen=True)
class HeldEstimate:
    """What :func:`estimate_held` found: the new pose in the hand, the turn (rad) and shift (m) from
    the old one, and why (or why not) the orientation was corrected."""

    pose: Pose
    turn: float
    shift: float
    why: str


def estimate_held(held: Pose, shape: str, closing: np.ndarray, centre: float, face: np.ndarray | None,
                  max_turn: float) -> HeldEstimate:
    """The object's pose in the hand re-estimated from the hand's sensing.

    Args:
        held: The believed pose in the hand frame.
        shape: The object's collision shape (``box``, ``cylinder``: axis z, ...).
        closing: Hand-frame unit vector of the closing axis (toward finger 0).
        centre: Where the pads' midpoint is (m along ``closing`` from the hand's centre).
        face: Hand-frame unit normal of the squeezed faces (toward finger 0; :func:`face_normal`), or
            None when the pads felt no face.
        max_turn: A correction of the orientation larger than this (rad) is not believed (kept).
    """
    c = closing / np.linalg.norm(closing)
    rot = held.rotation
    turn, angle = np.eye(3), 0.0
    if shape not in ("box", "cylinder"):
        why = f"a {shape}: orientation kept"
    elif face is None:
        why = "no face felt on the pads: orientation kept"
    else:
        if shape == "box":
            # the box's axis nearest the closing axis becomes the faces' normal
            k = int(np.argmax(np.abs(c @ rot)))
            axis = rot[:, k] * (1.0 if c @ rot[:, k] >= 0 else -1.0)
            target = face
        else:
            # a cylinder's axis lies in the pads' faces
            axis = rot[:, 2]
            target = axis - (axis @ face) * face
            target = target / np.linalg.norm(target) if np.linalg.norm(target) > 1e-9 else axis
        turn = rotation_between(axis, target)
        angle = float(np.arccos(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0)))
        if angle > max_turn:
            turn, angle = np.eye(3), 0.0
            why = f"the pads' faces are {angle:.2f} rad from the belief, more than {max_turn:.2f}: orientation kept"
        else:
            why = f"{'faces' if shape == 'box' else 'axis'} turned onto the faces the pads feel"
    p = held.p
    p = p + (centre - p @ c) * c
    new = Pose.from_matrix(np.block([[turn @ rot, p[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    return HeldEstimate(new, angle, float(np.linalg.norm(p - held.p)), why)


@register_node
class EstimateHeldPose(ReactiveNode):
    """Re-estimates the held object's pose in the hand from the pads and the opening (see the module),
    and moves the attached object of the planning scene to it."""

    PORTS = (
        Port.input("goal", "PickupGoal", required=True, description="the pickup goal (its object)"),
        Port.input("object_in_hand", "pose", required=True, description="the believed pose in the hand frame"),
        Port.input("failure_code", "str", default="", choices=_CODES, description="code on failure"),
        Port.output("estimate", "pose", description="the re-estimated pose in the hand frame"),
        Port.output("correction", "dict", description="turn_rad, shift_m and why"),
    )

    def program(self) -> Program:
        cfg, s = self.cfg, self.s
        sensing = s.robot.hand.sensors
        assert sensing is not None
        yield
        name = object_name(self.read("goal"))
        held: Pose = self.read("object_in_hand")
        if name not in s.scene.attached_objects():
            return self.fail(f"'{name}' is not attached: nothing to re-estimate")
        shape = s.scene.object(name).shape
        smp = self.sample()
        fingers = [float(v) for v in smp.finger_positions]
        sides = [np.asarray(self.sensors.finger_side(f), dtype=float) for f in range(len(smp.pressure))]
        approach = np.asarray(s.robot.hand.hand_approach_direction, dtype=float)
        # each finger's pad is its joint position from the hand's centre, toward its side
        centre = 0.5 * (fingers[0] - fingers[1]) if len(fingers) == 2 else 0.0
        normals = [face_normal(smp, f, sides[f], approach, sensing.pad_x, sensing.pad_z, sensing.skin_depth,
                               cfg.held_face_cells) for f in range(len(sides))]
        # both faces' normals, toward finger 0
        felt = [n if f == 0 else -n for f, n in enumerate(normals) if n is not None]
        face = None
        if felt:
            mean = np.sum(felt, axis=0)
            face = mean / np.linalg.norm(mean)
        est = estimate_held(held, shape, sides[0], centre, face, cfg.held_max_turn)
        q = s.arm.joint_positions()
        hand = self.hand_pose()
        s.scene.detach(name, q)
        s.scene.move_object(name, hand @ est.pose)
        s.scene.attach(name, q)
        correction = {"turn_rad": round(est.turn, 4), "shift_m": round(est.shift, 4), "faces_felt": len(felt),
                      "why": est.why}
        self.write("estimate", est.pose)
        self.write("correction", correction)
        self.feedback_message = (f"held pose re-estimated: turned {est.turn:.3f} rad, shifted {est.shift * 1000:.1f} mm "
                                 f"({est.why}; faces felt on {len(felt)} pads, opening {sum(fingers) * 100:.1f} cm)")
        return Status.SUCCESS


def drop_reason(node: ReactiveNode, smp: HandSample) -> str:
    """Why a sample shows the object lost ("" while held): a pad without contact, or closed fingers."""
    opening = float(np.sum(smp.finger_positions))
    if opening <= node.s.robot.gripper.occupied_threshold:
        return f"the fingers closed to {opening * 100:.1f} cm"
    lost = [f for f in range(len(smp.pressure)) if not node.pad_touch(smp, f)]
    if lost:
        return f"pad contact lost on finger {lost[0]}"
    return ""


@dataclass
class _ServoState:
    """The grip-force servo's state during a lift."""

    force: float
    slips: int = 0
    drop: str = ""


@register_node
class ReactiveLift(ReactiveNode):
    """Lifts while servoing the grip force on slip; a drop fails with LIFT_FAILED."""

    PORTS = (
        Port.input("goal", "PickupGoal", required=True, description="the pickup goal (its lift)"),
        Port.input("failure_code", "str", default="LIFT_FAILED", choices=_CODES, description="code on failure"),
        Port.output("grip_force", "float", description="the grip force at the end (N)"),
        Port.output("slips", "int", description="control cycles in which slip was detected"),
    )

    def program(self) -> Program:
        cfg, s = self.cfg, self.s
        goal: PickupGoal = self.read("goal")
        lift = goal.lift
        if isinstance(lift, dict):
            lift = from_dict(GripperTranslation, lift, self.name)
        limit = s.robot.gripper.max_effort
        state = _ServoState(min(self.servo.effort_limit, limit))

        def servo(smp: HandSample) -> bool:
            why = drop_reason(self, smp)
            if why:
                state.drop = why
                return True
            if smp.slip:
                state.slips += 1
                state.force = min(limit, state.force * cfg.force_gain)
                self.servo.set_grip_effort(state.force)
            return False

        outcome, info = yield from self.line(lift.direction.vector, translation_frame(s.robot, lift),
                                             lift.desired_distance, "lift", cfg.approach_velocity_scale, guard=servo)
        if outcome == "done":
            for _ in range(cfg.slip_lift_ticks):
                yield
                if servo(self.sample()):
                    break
        self.write("slips", state.slips)
        if state.drop:
            self.write("grip_force", state.force)
            return self.fail(f"dropped the object while lifting: {state.drop}")
        # the transport moves at full speed: hold with a margin over what the slow lift needed
        state.force = min(limit, state.force * cfg.hold_margin)
        self.servo.set_grip_effort(state.force)
        self.write("grip_force", state.force)
        if outcome in ("failed", "short"):
            return self.fail(f"lift: {info}")
        if info < lift.min_distance - 1e-6:
            return self.fail(f"lifted {info:.3f} m, short of the minimum {lift.min_distance:.3f} m")
        self.feedback_message = f"lifted {info:.3f} m; {state.slips} slip cycles, grip {state.force:.1f} N"
        return Status.SUCCESS


@dataclass
class ContactWatch:
    """Confirms a contact signal over consecutive control cycles, after the start transient.

    :meth:`update` takes each cycle's signal (a reason, or "" for none): a signal counts once it has
    lasted ``confirm`` consecutive cycles; one that stops sooner is ``ignored`` (counted). ``started``
    is false during the first ``ignore`` cycles, in which the caller reports only impacts.
    """

    ignore: int
    confirm: int
    ticks: int = 0
    run: int = 0
    why: str = ""
    ignored: int = 0

    @property
    def started(self) -> bool:
        return self.ticks >= self.ignore

    def update(self, reason: str) -> bool:
        """One control cycle's signal; True once a contact is confirmed (its reason in ``why``)."""
        self.ticks += 1
        if not reason:
            if self.run:
                self.ignored += 1
            self.run = 0
            return False
        self.run += 1
        if self.run == 1:
            self.why = reason
        return self.run >= self.confirm


@register_node
class ReactiveDescend(ReactiveNode):
    """The place descent, past the place pose by ``place_overshoot``, stopped by contact."""

    PORTS = (
        Port.input("goal", "PlaceGoal", required=True, description="the place goal (its approach)"),
        Port.input("distance", "float", required=True, description="the planned descent (m)"),
        Port.input("failure_code", "str", default="PLACE_FAILED", choices=_CODES, description="code on failure"),
        Port.output("contact", "str", description="what stopped the descent ('' when it went the whole way)"),
    )

    def program(self) -> Program:
        cfg, s = self.cfg, self.s
        tr = self.read("goal").approach
        if isinstance(tr, dict):
            tr = from_dict(GripperTranslation, tr, self.name)
        # still first: the held object swings after the transport (pad forces, slip, wrist force); the
        # baseline is the mean of the settled samples
        settled: list[HandSample] = []
        for _ in range(cfg.place_settle_ticks):
            yield
            settled.append(self.sample())
        base = settled[-1]
        tail = settled[-max(1, min(len(settled), cfg.contact_confirm_ticks * 2)):]
        e0 = float(np.mean([np.mean(x.finger_efforts) for x in tail]))
        w0 = np.mean([np.asarray(x.wrist_force, dtype=float) for x in tail], axis=0)
        edge = [*SIDE_CELLS, *TIP_CELLS]
        # what touches at the start (the held object on a pad's edge, the palm) is not an impact
        # (pybullet moves a curved object's contact between a pad and its edge): an impact is a rise of a
        # finger's edge cells by more than half the grip
        edge0 = np.mean([x.pressure[:, edge].sum(axis=1) for x in tail], axis=0)
        palm0 = float(np.mean([x.palm_force for x in tail]))
        impact = max(base.threshold, 0.5 * base.grip_force)
        watch = ContactWatch(cfg.contact_ignore_ticks, cfg.contact_confirm_ticks)

        def signal(smp: HandSample, started: bool) -> str:
            """The contact this sample shows ('' for none); before ``started`` (the start transient) only impacts."""
            rise = smp.pressure[:, edge].sum(axis=1) - edge0
            wrist = float(np.linalg.norm(np.asarray(smp.wrist_force, dtype=float) - w0))
            # a finger's edge or the held object meeting something pushes back on the arm; the held
            # object's contact moving from a pad onto a finger's edge (a curved or off-centre object: the
            # pad and edge forces change, slip flags) does not: those two count with a wrist force change
            pushed = wrist > 0.5 * cfg.wrist_force_change
            sides = [f for f in range(len(smp.pressure)) if rise[f] > impact]
            if sides and pushed:
                return f"impact on the side or tip of finger {sides[0]}"
            if smp.palm_force > palm0 + smp.threshold:
                return "palm contact"
            if not started:
                return ""
            change = abs(float(np.mean(smp.finger_efforts)) - e0)
            if smp.slip and pushed:
                return "slip"
            if change > cfg.effort_change * max(abs(e0), 1.0):
                return f"finger effort changed by {change:.1f} N"
            if wrist > cfg.wrist_force_change:
                return f"wrist force changed by {wrist:.1f} N"
            return ""

        def contact(smp: HandSample) -> bool:
            return watch.update(signal(smp, watch.started))

        distance = float(self.read("distance")) + cfg.place_overshoot
        outcome, info = yield from self.line(tr.direction.vector, translation_frame(s.robot, tr), distance, "place",
                                             cfg.place_velocity_scale, guard=contact)
        if outcome == "failed":
            return self.fail(f"descent: the arm failed: {info}")
        why = watch.why if outcome == "stopped" else ""
        self.write("contact", why)
        ignored = f"; {watch.ignored} unconfirmed signals ignored" if watch.ignored else ""
        self.feedback_message = (f"stopped by contact: {why} (confirmed over {cfg.contact_confirm_ticks} cycles{ignored})"
                                 if outcome == "stopped" else f"no contact within {distance:.3f} m: releasing there{ignored}")
        return Status.SUCCESS
