"""The robot description: ``config/<robot>.yaml`` validated against its URDF.

Nothing outside ``config/`` names a link or joint of a particular robot; everything reaches the
code through :class:`RobotModel`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.errors import ConfigError, InputError, Problem, ServiceError, choices_text, suggest
from bt_manip.geometry import FloatArray, Pose
from bt_manip.urdf import read_urdf, resolve_asset
from bt_manip.yamlio import Checker, YamlDoc, load_yaml

#: Directory of the shipped robot configurations.
CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"

HAND_KEYS = ("hand_frame", "robot_frame", "attached_objects_name", "attach_link", "hand_group_name",
             "arm_group_name", "hand_database_name", "hand_joints", "hand_touch_links",
             "hand_fingertip_links", "hand_approach_direction", "arm_joints")
GRIPPER_KEYS = ("open_position", "closed_position", "max_effort", "velocity", "finger_depth",
                "finger_width", "occupied_threshold")
#: The optional ``hand.sensors`` section: the simulated tactile hand (every key required when present).
SENSOR_KEYS = ("palm_link", "pad_x", "pad_z", "face_depth", "noise", "contact_threshold", "slip_cutoff_hz",
               "slip_fraction", "slip_min_force", "slip_min_signal", "slip_vibration", "skin_depth")
#: The optional ``hand.reactive`` section: the numbers of the reactive grasp, lift and place.
REACTIVE_KEYS = ("approach_velocity_scale", "stop_distance", "back_off", "side_step", "max_tries", "close_step",
                 "adjust_forward", "adjust_shift", "max_adjustments", "distal_rows", "grasp_force", "force_gain",
                 "slip_lift_ticks", "hold_margin", "place_overshoot", "place_velocity_scale", "effort_change", "wrist_force_change",
                 "place_settle_ticks", "contact_ignore_ticks", "contact_confirm_ticks", "place_back_off",
                 "release_wrist_force", "held_face_cells", "held_max_turn")
INTEGER_KEYS = ("max_tries", "max_adjustments", "distal_rows", "slip_lift_ticks", "place_settle_ticks",
                "contact_ignore_ticks", "contact_confirm_ticks", "held_face_cells")
LIMIT_KEYS = ("lower", "upper", "velocity", "acceleration", "effort")
TOP_KEYS = ("name", "urdf", "base_pose", "control_rate_hz", "home", "joint_limits", "hand", "gripper",
            "collision")


@dataclass(frozen=True)
class HandDescription:
    """The original object_manipulator's hand description (same key names)."""

    hand_frame: str
    robot_frame: str
    attached_objects_name: str
    attach_link: str
    hand_group_name: str
    arm_group_name: str
    hand_database_name: str
    hand_joints: tuple[str, ...]
    hand_touch_links: tuple[str, ...]
    hand_fingertip_links: tuple[str, ...]
    hand_approach_direction: tuple[float, float, float]
    arm_joints: tuple[str, ...]
    #: The tactile hand, or None: a hand without sensors cannot run the reactive trees.
    sensors: HandSensorConfig | None = None
    #: The reactive behaviours' numbers (present whenever ``sensors`` is).
    reactive: ReactiveConfig | None = None


@dataclass(frozen=True)
class HandSensorConfig:
    """The simulated fingertip sensing of ``hand.sensors`` (PR2 layout: 22 cells per fingertip).

    Attributes:
        palm_link: The link whose contacts are the wrist/palm contact.
        pad_x: (min, max) of the front pad across the finger (m, fingertip link frame): 3 columns.
        pad_z: (min, max) of the front pad along the finger (m, fingertip link frame): 5 rows, row 0 distal.
        face_depth: Contacts further than this behind the pad plane (m) are on the back.
        noise: Std (N) of the Gaussian noise added to every cell each sample (seeded).
        contact_threshold: A cell (or the palm) with more than this force (N) is in contact.
        slip_cutoff_hz: Corner frequency of the slip detector's first-order high-pass filter.
        slip_fraction: Slip when the filtered pad-force change exceeds this fraction of the grip force.
        slip_min_force: No slip is reported while the grip force is below this (N) (not holding).
        slip_min_signal: Nor while the filtered change is below this (N): the floor above the cells' noise.
        slip_vibration: The modelled skin vibration while sliding: std of a loaded cell's force per m/s
            of sliding speed, as a fraction of the cell's force (0: none).
        skin_depth: The pad's skin (m): a body within this of the pad plane loads a cell, by as much as
            it compresses the skin there (this depth less its gap), so a face that leans on the pad
            loads its cells unevenly.
    """

    palm_link: str
    pad_x: tuple[float, float]
    pad_z: tuple[float, float]
    face_depth: float
    noise: float
    contact_threshold: float
    slip_cutoff_hz: float
    slip_fraction: float
    slip_min_force: float
    slip_min_signal: float
    slip_vibration: float
    skin_depth: float


@dataclass(frozen=True)
class ReactiveConfig:
    """The reactive grasp, lift and place numbers of ``hand.reactive`` (the PR2's, chosen for this hand).

    Attributes:
        approach_velocity_scale: Fraction of the joint velocity limits of guarded motions.
        stop_distance: The reactive approach stops this close to the grasp (m).
        back_off: Back-off distance after a one-finger contact (m).
        side_step: Side step toward the touching finger (m); halved after contacts on both sides.
        max_tries: Approaches at most.
        close_step: Finger travel per compliant-close step (m, each finger).
        adjust_forward: Forward move when the contact is only on the distal rows (m).
        adjust_shift: Shift toward the side of a one-sided pad contact (m).
        max_adjustments: Grasp adjustments at most.
        distal_rows: Pad rows (from the tip) that count as "only at the tip".
        grasp_force: Grip force (N) of the reactive grasp when the goal gives none.
        force_gain: Grip-force factor per control cycle while slipping.
        slip_lift_ticks: Control cycles of slip servo after the lift motion ends (the grip settles).
        hold_margin: After the lift, the grip force the servo found is multiplied by this (within the hand's
            limit) for the transport, whose accelerations exceed the slow lift's.
        place_overshoot: The reactive place descends this far below the place pose (m).
        place_velocity_scale: Fraction of the joint velocity limits of the reactive descent.
        effort_change: Finger effort change (fraction of the grip force) that means contact while placing.
        wrist_force_change: Change (N) of the wrist force from the descent's start that means contact.
        place_settle_ticks: Control cycles the hand waits, still, before the descent (the held object's
            swing after the transport dies down); the contact baseline is the mean of the last of them.
        contact_ignore_ticks: Control cycles after the descent starts in which only an impact counts (the
            arm's acceleration shakes the held object: slip, effort and wrist force transients).
        contact_confirm_ticks: Consecutive control cycles a contact signal must last to stop the descent.
        place_back_off: After a contact stopped the descent, the hand rises at most this far (m) before it
            opens: at least as far as it went on while the contact was confirmed, and until the wrist
            force is back within ``release_wrist_force`` of the held baseline (the held object and the
            fingertips no longer pressed onto the surface).
        release_wrist_force: The wrist force change (N) from the descent's start below which the hand
            no longer presses on what stopped it.
        held_face_cells: Pad rows and columns (each) a pad must touch over for a face contact (the held
            pose's re-estimate turns the object's faces onto the pads only then).
        held_max_turn: A re-estimate that turns the held object's pose by more than this (rad) is not
            believed (the orientation is kept).
    """

    approach_velocity_scale: float
    stop_distance: float
    back_off: float
    side_step: float
    max_tries: int
    close_step: float
    adjust_forward: float
    adjust_shift: float
    max_adjustments: int
    distal_rows: int
    grasp_force: float
    force_gain: float
    slip_lift_ticks: int
    hold_margin: float
    place_overshoot: float
    place_velocity_scale: float
    effort_change: float
    wrist_force_change: float
    place_settle_ticks: int
    contact_ignore_ticks: int
    contact_confirm_ticks: int
    place_back_off: float
    release_wrist_force: float
    held_face_cells: int
    held_max_turn: float


@dataclass(frozen=True)
class GripperDescription:
    """Parallel gripper figures: finger joint positions (m), effort (N), geometry (m)."""

    open_position: float
    closed_position: float
    max_effort: float
    velocity: float
    finger_depth: float
    finger_width: float
    occupied_threshold: float

    @property
    def max_opening(self) -> float:
        """Distance between the finger pads when open (m), two fingers."""
        return 2.0 * self.open_position


@dataclass(frozen=True)
class RobotModel:
    """A validated robot description.

    Attributes:
        name: Robot name.
        file: The config file it came from.
        urdf_path: Absolute path of the URDF.
        base_pose: Robot base in the world.
        control_rate_hz: Control rate; one executive tick is one period.
        hand: The hand description.
        gripper: Gripper figures.
        lower, upper, velocity, acceleration, effort: (dof,) arrays in ``hand.arm_joints`` order.
        home: (dof,) home configuration.
        default_padding: Collision padding of the arm links in planning (m).
        links: Every link name of the URDF.
        joints: Every joint name of the URDF.
    """

    name: str
    file: str
    urdf_path: Path
    base_pose: Pose
    control_rate_hz: float
    hand: HandDescription
    gripper: GripperDescription
    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    effort: FloatArray
    home: FloatArray
    default_padding: float
    links: tuple[str, ...]
    joints: tuple[str, ...]

    @property
    def dof(self) -> int:
        """Number of arm joints."""
        return len(self.hand.arm_joints)

    @property
    def arm_joints(self) -> tuple[str, ...]:
        """Arm joint names in planning order."""
        return self.hand.arm_joints

    @property
    def control_period(self) -> float:
        """Seconds per control period."""
        return 1.0 / self.control_rate_hz

    def hand_posture(self, opening: str) -> tuple[float, ...]:
        """Finger joint positions for ``"open"`` or ``"closed"``."""
        value = {"open": self.gripper.open_position, "closed": self.gripper.closed_position}[opening]
        return tuple(value for _ in self.hand.hand_joints)

    def within_limits(self, q: FloatArray, tol: float = 1e-9) -> bool:
        """Whether configuration(s) ``q`` (..., dof) lie within the position limits."""
        q = np.asarray(q)
        return bool(np.all((q >= self.lower - tol) & (q <= self.upper + tol)))


def _urdf_names(path: Path) -> tuple[list[str], dict[str, dict[str, Any]]]:
    doc = read_urdf(path)
    joints = {j.name: {"type": j.type, "lower": j.lower, "upper": j.upper} for j in doc.joints.values()}
    return list(doc.links), joints


def _tactile(c: Checker, hand: dict[str, Any],
             check_link: Any) -> tuple[HandSensorConfig | None, ReactiveConfig | None]:
    """The optional ``hand.sensors`` and ``hand.reactive`` sections (both or neither)."""
    hp = ("hand",)
    if ("sensors" in hand) != ("reactive" in hand):
        have, lack = ("sensors", "reactive") if "sensors" in hand else ("reactive", "sensors")
        c.error(hp + (have,), f"a hand with '{have}' needs '{lack}' too (the reactive behaviours need both)")
        return None, None
    if "sensors" not in hand:
        return None, None
    n = len(c.problems)
    sens, react = hand["sensors"], hand["reactive"]
    sensors = reactive = None
    sp = hp + ("sensors",)
    if c.mapping(sens, sp, SENSOR_KEYS, SENSOR_KEYS):
        if c.string(sens.get("palm_link"), sp + ("palm_link",)) is not None:
            check_link(sens["palm_link"], sp + ("palm_link",))
        ranges = {}
        for key in ("pad_x", "pad_z"):
            v = c.vector(sens.get(key), sp + (key,), 2)
            if v is not None and not v[0] < v[1]:
                c.error(sp + (key,), f"expected [min, max] with min < max, got {v}")
            ranges[key] = v
        vals = {k: c.number(sens.get(k), sp + (k,), nonneg=k in ("noise", "slip_vibration"),
                         positive=k not in ("noise", "slip_vibration"))
                for k in SENSOR_KEYS[3:]}
        if vals.get("slip_fraction") is not None and not vals["slip_fraction"] < 1:  # type: ignore[operator]
            c.error(sp + ("slip_fraction",), f"must be below 1, got {vals['slip_fraction']}")
        if len(c.problems) == n:
            sensors = HandSensorConfig(sens["palm_link"], tuple(ranges["pad_x"]), tuple(ranges["pad_z"]),  # type: ignore[arg-type]
                                       **{k: float(v) for k, v in vals.items()})  # type: ignore[arg-type]
    rp = hp + ("reactive",)
    if c.mapping(react, rp, REACTIVE_KEYS, REACTIVE_KEYS):
        rv: dict[str, Any] = {}
        for k in REACTIVE_KEYS:
            x = c.number(react.get(k), rp + (k,), positive=True)
            if k in INTEGER_KEYS and x is not None and int(x) != x:
                c.error(rp + (k,), f"expected a whole number, got {x}")
            rv[k] = x
        if rv.get("hold_margin") is not None and rv["hold_margin"] < 1:
            c.error(rp + ("hold_margin",), f"must be at least 1, got {rv['hold_margin']}")
        if rv.get("force_gain") is not None and not rv["force_gain"] > 1:
            c.error(rp + ("force_gain",), f"must be greater than 1 (a factor per control cycle), got {rv['force_gain']}")
        for k in ("approach_velocity_scale", "place_velocity_scale"):
            if rv.get(k) is not None and rv[k] > 1:
                c.error(rp + (k,), f"must be at most 1 (a fraction of the velocity limits), got {rv[k]}")
        if rv.get("distal_rows") is not None and rv["distal_rows"] >= 5:
            c.error(rp + ("distal_rows",), f"must be below 5 (the pad has 5 rows), got {rv['distal_rows']}")
        if rv.get("held_face_cells") is not None and rv["held_face_cells"] > 3:
            c.error(rp + ("held_face_cells",), f"must be at most 3 (the pad has 3 columns), got {rv['held_face_cells']}")
        if len(c.problems) == n:
            values: dict[str, Any] = {k: int(x) if k in INTEGER_KEYS else float(x) for k, x in rv.items()}
            reactive = ReactiveConfig(**values)
    return sensors, reactive


def load_robot(name_or_path: str | Path = "panda") -> RobotModel:
    """Load and validate a robot configuration.

    Args:
        name_or_path: A robot name (``config/<name>.yaml``) or a path to a robot file.

    Raises:
        ConfigError: every problem found, each with file, line and key.
    """
    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml"):
        cand = CONFIG_DIR / f"{name_or_path}.yaml"
        if not cand.is_file():
            known = sorted(f.stem for f in CONFIG_DIR.glob("*.yaml"))
            raise ConfigError([Problem(str(name_or_path), 0, 0, "",
                                       f"unknown robot '{name_or_path}'{suggest(str(name_or_path), known)}; "
                                       f"known robots: {choices_text(known)}, or give a path to a .yaml file")])
        p = cand
    try:
        doc = load_yaml(p)
    except InputError as exc:
        raise ConfigError(exc.problems) from None
    return robot_from_doc(doc, p.parent)


def robot_from_doc(doc: YamlDoc, base_dir: Path) -> RobotModel:
    """Validate a parsed robot document (see :func:`load_robot`)."""
    c = Checker(doc)
    d = doc.data
    if not c.mapping(d, (), TOP_KEYS, TOP_KEYS):
        c.raise_if_any(ConfigError)
    name = c.string(d.get("name"), ("name",)) or "robot"
    urdf_path: Path | None = None
    if c.string(d.get("urdf"), ("urdf",)):
        urdf_path = resolve_asset(d["urdf"], base_dir)
        if urdf_path is None:
            c.error(("urdf",), f"URDF '{d['urdf']}' not found (relative to the config file, the "
                               "working directory, or pybullet_data)")
    links: list[str] = []
    ujoints: dict[str, dict[str, Any]] = {}
    if urdf_path is not None:
        try:
            links, ujoints = _urdf_names(urdf_path)
        except ServiceError as exc:
            c.error(("urdf",), f"cannot parse URDF '{urdf_path.name}': {exc}")

    base = Pose()
    bp = d.get("base_pose")
    if c.mapping(bp, ("base_pose",), ("position", "orientation"), ("position",)):
        pos = c.vector(bp.get("position"), ("base_pose", "position"), 3)
        ori = c.vector(bp.get("orientation", [0, 0, 0, 1]), ("base_pose", "orientation"), 4)
        if pos is not None and ori is not None:
            if np.linalg.norm(ori) < 1e-9:
                c.error(("base_pose", "orientation"), "zero quaternion")
            else:
                base = Pose.of(pos, ori)
    rate = c.number(d.get("control_rate_hz"), ("control_rate_hz",), positive=True) or 1.0

    def check_link(value: Any, path: tuple[Any, ...]) -> None:
        if isinstance(value, str) and links and value not in links:
            c.error(path, f"link '{value}' is not in the URDF{suggest(value, links)}; links: {choices_text(links)}")

    def check_joint(value: Any, path: tuple[Any, ...]) -> None:
        if isinstance(value, str) and ujoints and value not in ujoints:
            names = list(ujoints)
            c.error(path, f"joint '{value}' is not in the URDF{suggest(value, names)}; joints: {choices_text(names)}")

    hand = d.get("hand")
    hand_desc: HandDescription | None = None
    sensors: HandSensorConfig | None = None
    reactive: ReactiveConfig | None = None
    if c.mapping(hand, ("hand",), (*HAND_KEYS, "sensors", "reactive"), HAND_KEYS):
        hp = ("hand",)
        for key in ("hand_frame", "robot_frame", "attach_link"):
            if c.string(hand.get(key), hp + (key,)) is not None:
                check_link(hand[key], hp + (key,))
        for key in ("attached_objects_name", "hand_group_name", "arm_group_name", "hand_database_name"):
            c.string(hand.get(key), hp + (key,))
        for key in ("hand_touch_links", "hand_fingertip_links"):
            vals = c.string_list(hand.get(key), hp + (key,))
            for i, v in enumerate(vals or []):
                check_link(v, hp + (key, i))
        for key in ("hand_joints", "arm_joints"):
            vals = c.string_list(hand.get(key), hp + (key,))
            if vals is not None and not vals:
                c.error(hp + (key,), "must not be empty")
            for i, v in enumerate(vals or []):
                check_joint(v, hp + (key, i))
        approach = c.vector(hand.get("hand_approach_direction"), hp + ("hand_approach_direction",), 3)
        if approach is not None and np.linalg.norm(approach) < 1e-9:
            c.error(hp + ("hand_approach_direction",), "must not be the zero vector")
        sensors, reactive = _tactile(c, hand, check_link)
        if not c.problems and approach is not None:
            a = np.asarray(approach) / np.linalg.norm(approach)
            hand_desc = HandDescription(
                hand["hand_frame"], hand["robot_frame"], hand["attached_objects_name"], hand["attach_link"],
                hand["hand_group_name"], hand["arm_group_name"], hand["hand_database_name"],
                tuple(hand["hand_joints"]), tuple(hand["hand_touch_links"]), tuple(hand["hand_fingertip_links"]),
                (float(a[0]), float(a[1]), float(a[2])), tuple(hand["arm_joints"]), sensors, reactive)

    arm_joints = [j for j in (hand.get("arm_joints") or []) if isinstance(j, str)] \
        if isinstance(hand, dict) and isinstance(hand.get("arm_joints"), list) else []
    limits = d.get("joint_limits")
    arrays: dict[str, list[float]] = {k: [] for k in LIMIT_KEYS}
    if c.mapping(limits, ("joint_limits",), arm_joints, arm_joints):
        for jn in arm_joints:
            if jn not in limits:
                continue
            jp = ("joint_limits", jn)
            lim = limits[jn]
            if not c.mapping(lim, jp, LIMIT_KEYS, LIMIT_KEYS):
                continue
            lv: dict[str, float | None] = {}
            for k in LIMIT_KEYS:
                lv[k] = c.number(lim.get(k), jp + (k,), positive=k in ("velocity", "acceleration", "effort"))
            if lv["lower"] is not None and lv["upper"] is not None:
                if not lv["lower"] < lv["upper"]:
                    c.error(jp + ("upper",), f"upper ({lv['upper']}) must be greater than lower ({lv['lower']})")
                u = ujoints.get(jn, {})
                if u.get("lower") is not None and (lv["lower"] < u["lower"] - 1e-6 or lv["upper"] > u["upper"] + 1e-6):
                    c.error(jp, f"limits [{lv['lower']}, {lv['upper']}] exceed the URDF's "
                                f"[{u['lower']}, {u['upper']}]")
            for k in LIMIT_KEYS:
                if (x := lv[k]) is not None:
                    arrays[k].append(x)
    dof = len(arm_joints)
    home = c.vector(d.get("home"), ("home",), dof) if dof else None
    if home is not None and len(arrays["lower"]) == dof and not c.problems:
        lo, hi = np.array(arrays["lower"]), np.array(arrays["upper"])
        if np.any(np.array(home) < lo) or np.any(np.array(home) > hi):
            c.error(("home",), "home configuration is outside the joint limits")

    grip = d.get("gripper")
    gvals: dict[str, float | None] = {}
    if c.mapping(grip, ("gripper",), GRIPPER_KEYS, GRIPPER_KEYS):
        for k in GRIPPER_KEYS:
            gvals[k] = c.number(grip.get(k), ("gripper", k), nonneg=True)
        if gvals.get("open_position") is not None and gvals.get("closed_position") is not None:
            if not gvals["open_position"] > gvals["closed_position"]:  # type: ignore[operator]
                c.error(("gripper", "open_position"), "open_position must be greater than closed_position")
    col = d.get("collision")
    padding = 0.0
    if c.mapping(col, ("collision",), ("default_padding",), ("default_padding",)):
        padding = c.number(col.get("default_padding"), ("collision", "default_padding"), nonneg=True) or 0.0
    c.raise_if_any(ConfigError)
    assert hand_desc is not None and urdf_path is not None and home is not None
    return RobotModel(
        name=name, file=doc.file, urdf_path=urdf_path, base_pose=base, control_rate_hz=rate, hand=hand_desc,
        gripper=GripperDescription(**{k: float(v) for k, v in gvals.items() if v is not None}),
        lower=np.array(arrays["lower"]), upper=np.array(arrays["upper"]), velocity=np.array(arrays["velocity"]),
        acceleration=np.array(arrays["acceleration"]), effort=np.array(arrays["effort"]), home=np.array(home),
        default_padding=padding, links=tuple(links), joints=tuple(ujoints))
