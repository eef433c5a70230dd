"""Goal files: the ``pickup:`` and ``place:`` sections a task is run with.

A goal file is YAML whose top-level keys are goal sections; each section becomes the tree input
of the same name (``pickup`` -> a :class:`~bt_manip.msgs.PickupGoal`, ``place`` -> a
:class:`PlaceGoalSpec`, the one type of a place goal until the place tree resolves its locations
into a :class:`~bt_manip.msgs.PlaceGoal`); an ``inputs:`` section gives more tree inputs as they are (checked against
the tree's declared input types when the tree is built). Names of objects are resolved against what perception saw when the task
starts (:func:`resolve_pickup`), so a goal naming an object that is not in the scene is reported
with the goal file's line.

Pickup section keys are PickupGoal's fields, with two conveniences: ``target`` is an object's
collision name, and ``lift`` may give ``direction`` as a plain vector (in the robot frame).

A place location's ``yaw`` (and a region's ``yaws``) turns the object's frame *as perception reports
it* to that absolute yaw about z in the robot frame: a recognised object's model frame, else the
frame of the box fitted to its points, whose x axis is the footprint's longer side. For a square
footprint either side may be that x axis, so the placed object may differ from a scene file's yaw by
90 degrees while covering the same footprint (an elongated object differs by 0 or 180 degrees).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip import msgs
from bt_manip.errors import GoalError, InputError, Problem, choices_text, suggest
from bt_manip.geometry import Pose, quat_from_axis_angle
from bt_manip.yamlio import Checker, YamlDoc, load_yaml, parse_yaml, short

SECTIONS = ("pickup", "place", "inputs")
PICKUP_KEYS = tuple(f.name for f in msgs.PickupGoal.__dataclass_fields__.values())
PLACE_KEYS = ("locations", "region", "yaw_order", "approach", "desired_retreat_distance", "min_retreat_distance",
              "place_padding", "allow_gripper_support_collision", "collision_support_surface_name",
              "only_perform_feasibility_test", "additional_link_padding", "use_reactive_place")
#: The orders of a place section's ``yaw_order`` (see :attr:`PlaceGoalSpec.yaw_order`).
YAW_ORDERS = ("given", "least_turn")
REGION_KEYS = ("surface", "min", "max", "yaws", "spacing", "max_locations")


@dataclass(frozen=True)
class PlaceLocationSpec:
    """A place location as written: a full object pose, or ``xy`` (+ ``yaw``) resting on the support."""

    pose: Pose | None = None
    xy: tuple[float, float] | None = None
    yaw: float = 0.0


@dataclass(frozen=True)
class RegionSpec:
    """A region to generate place locations in: a rectangle on a surface (robot frame x, y), or the
    whole surface when ``min``/``max`` are absent."""

    surface: str = ""
    min: tuple[float, float] | None = None
    max: tuple[float, float] | None = None
    yaws: tuple[float, ...] = (0.0, 1.5707963267948966)
    spacing: float = 0.04
    max_locations: int = 40


@dataclass(frozen=True)
class PlaceGoalSpec:
    """A ``place:`` section before its locations are resolved against the held object and support."""

    goal: msgs.PlaceGoal = field(default_factory=msgs.PlaceGoal)
    locations: tuple[PlaceLocationSpec, ...] = ()
    region: RegionSpec | None = None
    #: ``given``: the locations in the order written; ``least_turn``: at each spot, its yaws in the
    #: order of how little they turn the object from its pick pose (see
    #: :func:`~bt_manip.services.place_locations.least_turn_order`).
    yaw_order: str = "given"


def place_section(value: Any) -> PlaceGoalSpec | None:
    """The port type ``PlaceGoalSpec``: the one type a place goal is passed as before its locations
    are resolved (a goal file's ``place:`` section, ``MakePlaceGoal``'s output, or a
    ``PlaceGoalSpec(goal=PlaceGoal(place_locations=...))`` built in code); None: no place section.

    Raises:
        ValueError: any other value, a resolved PlaceGoal among them.
    """
    if value is None or isinstance(value, PlaceGoalSpec):
        return value
    hint = " (wrap it: PlaceGoalSpec(goal=...))" if isinstance(value, msgs.PlaceGoal) else ""
    raise ValueError(f"expected a place section (PlaceGoalSpec), got {type(value).__name__}{hint}")


@dataclass(frozen=True)
class GoalFile:
    """A parsed goal file: its sections (raw, located) and the converted goals."""

    doc: YamlDoc
    pickup: msgs.PickupGoal | None = None
    place: PlaceGoalSpec | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def inputs(self) -> dict[str, Any]:
        """Tree inputs by section name, then the ``inputs:`` section's entries as they are."""
        out: dict[str, Any] = dict(self.extra)
        if self.pickup is not None:
            out["pickup"] = self.pickup
        if self.place is not None:
            out["place"] = self.place
        return out


def _translation(c: Checker, value: Any, path: tuple[Any, ...], frame: str) -> msgs.GripperTranslation | None:
    if not c.mapping(value, path, ("direction", "desired_distance", "min_distance"), ("direction",)):
        return None
    direction = value["direction"]
    if isinstance(direction, dict):
        try:
            vec = msgs.Vector3Stamped.from_dict(direction)  # type: ignore[attr-defined]
        except msgs.MessageError as exc:
            c.error(path + ("direction",), str(exc).split(": ", 1)[-1])
            return None
    else:
        v = c.vector(direction, path + ("direction",), 3)
        if v is None:
            return None
        vec = msgs.Vector3Stamped(frame, (v[0], v[1], v[2]))
    if np.linalg.norm(vec.vector) < 1e-9:
        c.error(path + ("direction",), "must not be the zero vector")
        return None
    desired = c.number(value.get("desired_distance", 0.10), path + ("desired_distance",), nonneg=True)
    minimum = c.number(value.get("min_distance", 0.0), path + ("min_distance",), nonneg=True)
    if desired is None or minimum is None:
        return None
    if minimum > desired:
        c.error(path + ("min_distance",), f"min_distance ({minimum}) exceeds desired_distance ({desired})")
        return None
    return msgs.GripperTranslation(vec, desired, minimum)


def _paddings(c: Checker, pads: tuple[msgs.LinkPadding, ...], path: tuple[Any, ...]) -> None:
    for i, pad in enumerate(pads):
        if pad.padding < 0:
            c.error(path + (i, "padding"), f"must not be negative, got {pad.padding}")


def _message_field(c: Checker, cls: type, key: str, value: Any, path: tuple[Any, ...]) -> Any:
    try:
        return getattr(cls.from_dict({key: value}), key)  # type: ignore[attr-defined]
    except msgs.MessageError as exc:
        text = str(exc)
        prefix = f"{cls.__name__}.{key}"
        detail = text[len(prefix):].lstrip(":. ") if text.startswith(prefix) else text
        c.error(path, detail or text)
        return None


def _pickup(c: Checker, sec: Any, frame: str) -> msgs.PickupGoal | None:
    if not c.mapping(sec, ("pickup",), PICKUP_KEYS, ("target",)):
        return None
    kwargs: dict[str, Any] = {}
    for key, value in sec.items():
        path = ("pickup", key)
        if key == "target":
            if isinstance(value, str):
                kwargs["target"] = msgs.GraspableObject(reference_frame_id=frame, collision_name=value)
                kwargs["collision_object_name"] = value
            else:
                kwargs["target"] = _message_field(c, msgs.PickupGoal, key, value, path)
        elif key == "lift":
            kwargs["lift"] = _translation(c, value, path, frame)
        elif key == "max_contact_force":
            kwargs[key] = c.number(value, path, nonneg=True)
        elif key in PICKUP_KEYS:
            kwargs[key] = _message_field(c, msgs.PickupGoal, key, value, path)
            if key == "additional_link_padding" and kwargs[key]:
                _paddings(c, kwargs[key], path)
    if any(v is None for k, v in kwargs.items() if k != "collision_object_name"):
        return None
    return msgs.PickupGoal(**kwargs)


def _place(c: Checker, sec: Any, frame: str) -> PlaceGoalSpec | None:
    if not c.mapping(sec, ("place",), PLACE_KEYS):
        return None
    if "locations" not in sec and "region" not in sec:
        c.error(("place",), "give 'locations' (a list of poses or {xy, yaw}) or a 'region'")
        return None
    locs: list[PlaceLocationSpec] = []
    if "locations" in sec and not (isinstance(sec["locations"], list) and sec["locations"]):
        c.error(("place", "locations"), f"expected a non-empty list of locations, got {short(sec['locations'])}")
    for i, loc in enumerate(sec.get("locations", []) if isinstance(sec.get("locations"), list) else []):
        p = ("place", "locations", i)
        if not c.mapping(loc, p, ("xy", "yaw", "position", "orientation")):
            continue
        if "xy" in loc:
            if "position" in loc or "orientation" in loc:
                c.error(p, "give either xy (+ yaw) or position (+ orientation), not both")
                continue
            xy = c.vector(loc["xy"], p + ("xy",), 2)
            yaw = c.number(loc.get("yaw", 0.0), p + ("yaw",))
            if xy is not None and yaw is not None:
                locs.append(PlaceLocationSpec(xy=(xy[0], xy[1]), yaw=yaw))
        elif "position" in loc:
            pos = c.vector(loc["position"], p + ("position",), 3)
            ori = c.vector(loc.get("orientation", [0, 0, 0, 1]), p + ("orientation",), 4)
            if pos is not None and ori is not None:
                if np.linalg.norm(ori) < 1e-9:
                    c.error(p + ("orientation",), "zero quaternion")
                else:
                    locs.append(PlaceLocationSpec(pose=Pose.of(pos, ori)))
        else:
            c.error(p, "a location needs 'xy' or 'position'")
    region = None
    if "region" in sec:
        r = sec["region"]
        rp = ("place", "region")
        if c.mapping(r, rp, REGION_KEYS):
            lo = c.vector(r["min"], rp + ("min",), 2) if "min" in r else None
            hi = c.vector(r["max"], rp + ("max",), 2) if "max" in r else None
            if ("min" in r) != ("max" in r):
                c.error(rp, "give both 'min' and 'max' corners, or neither (the whole surface)")
            elif lo is not None and hi is not None and not (lo[0] < hi[0] and lo[1] < hi[1]):
                c.error(rp + ("max",), f"max {hi} must exceed min {lo} in x and y")
            yaws = r.get("yaws", [0.0, 1.5707963267948966])
            if not isinstance(yaws, list) or not yaws:
                c.error(rp + ("yaws",), "expected a non-empty list of angles (rad)")
                yaws = [0.0]
            yaws = [y for i, y in enumerate(yaws) if c.number(y, rp + ("yaws", i)) is not None]
            spacing = c.number(r.get("spacing", 0.04), rp + ("spacing",), positive=True) or 0.04
            count = r.get("max_locations", 40)
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                c.error(rp + ("max_locations",), f"expected a positive integer, got {count!r}")
                count = 40
            surface = c.string(r.get("surface", ""), rp + ("surface",)) or ""
            region = RegionSpec(surface, None if lo is None else (lo[0], lo[1]), None if hi is None else (hi[0], hi[1]),
                                tuple(float(y) for y in yaws if isinstance(y, (int, float))), spacing, count)
    kwargs: dict[str, Any] = {}
    for key in ("desired_retreat_distance", "min_retreat_distance", "place_padding"):
        if key in sec:
            kwargs[key] = c.number(sec[key], ("place", key), nonneg=True)
    for key in ("allow_gripper_support_collision", "only_perform_feasibility_test", "use_reactive_place"):
        if key in sec:
            kwargs[key] = c.boolean(sec[key], ("place", key))
    if "collision_support_surface_name" in sec:
        kwargs["collision_support_surface_name"] = c.string(sec["collision_support_surface_name"],
                                                            ("place", "collision_support_surface_name"))
    if "additional_link_padding" in sec:
        kwargs["additional_link_padding"] = _message_field(c, msgs.PlaceGoal, "additional_link_padding",
                                                           sec["additional_link_padding"],
                                                           ("place", "additional_link_padding"))
        if kwargs["additional_link_padding"]:
            _paddings(c, kwargs["additional_link_padding"], ("place", "additional_link_padding"))
    if "approach" in sec:
        kwargs["approach"] = _translation(c, sec["approach"], ("place", "approach"), frame)
    if any(v is None for v in kwargs.values()):
        return None
    goal = msgs.PlaceGoal(**kwargs)
    if goal.min_retreat_distance > goal.desired_retreat_distance:
        c.error(("place", "min_retreat_distance"), "exceeds desired_retreat_distance")
    yaw_order = sec.get("yaw_order", "given")
    if yaw_order not in YAW_ORDERS:
        c.error(("place", "yaw_order"), f"expected one of {choices_text(YAW_ORDERS)}, got {short(yaw_order)}")
        return None
    return PlaceGoalSpec(goal, tuple(locs), region, yaw_order)


def goal_from_doc(doc: YamlDoc, robot_frame: str) -> GoalFile:
    """Check and convert a parsed goal file (every problem at once).

    Raises:
        GoalError: each problem with file, line and key.
    """
    c = Checker(doc)
    if doc.data is None:
        c.error((), f"empty goal file; expected sections {choices_text(SECTIONS)}")
        c.raise_if_any(GoalError)
    if not c.mapping(doc.data, (), SECTIONS):
        c.raise_if_any(GoalError)
    pickup = _pickup(c, doc.data["pickup"], robot_frame) if "pickup" in doc.data else None
    place = _place(c, doc.data["place"], robot_frame) if "place" in doc.data else None
    extra = doc.data.get("inputs") or {}
    if not isinstance(extra, dict):
        c.error(("inputs",), "expected a mapping of tree input names to values")
        extra = {}
    if not doc.data:
        c.error((), f"no goal sections; expected {choices_text(SECTIONS)}")
    c.raise_if_any(GoalError)
    return GoalFile(doc, pickup, place, dict(extra))


def load_goal(path: str | Path, robot_frame: str) -> GoalFile:
    """Load a goal file (see :func:`goal_from_doc`)."""
    try:
        doc = load_yaml(path)
    except InputError as exc:
        raise GoalError(exc.problems) from None
    return goal_from_doc(doc, robot_frame)


def parse_goal(text: str, robot_frame: str, file: str = "<goal>") -> GoalFile:
    """Parse goal text (see :func:`goal_from_doc`)."""
    try:
        doc = parse_yaml(text, file)
    except InputError as exc:
        raise GoalError(exc.problems) from None
    return goal_from_doc(doc, robot_frame)


class TargetNotPerceived(GoalError):
    """The goal's target is not among the objects perception saw: an outcome of the world (the target
    may be hidden or out of the camera's view), reported by ``bt-manip run`` as a FAILURE result.

    Attributes:
        target: The target's name.
        seen: The names perception saw.
    """

    def __init__(self, problems: list[Problem], target: str, seen: list[str]) -> None:
        super().__init__(problems)
        self.target = target
        self.seen = seen

    def failure(self) -> Any:
        """The run's :class:`~bt_manip.executive.Failure` (code ``TARGET_NOT_PERCEIVED``, before tick 1)."""
        from bt_manip.executive import Failure

        return Failure("perception", "perception", "Perceive", "TARGET_NOT_PERCEIVED", self.problems[0].message, 0)


def resolve_pickup(goal_file: GoalFile, objects: dict[str, msgs.GraspableObject], support: str) -> msgs.PickupGoal:
    """The pickup goal with its target replaced by what perception saw of that object.

    Raises:
        GoalError: the goal file has no pickup section.
        TargetNotPerceived: the named target is not among the perceived objects (listed).
    """
    goal = goal_file.pickup
    if goal is None:
        raise GoalError([goal_file.doc.problem((), "no 'pickup' section: there is no pickup goal to resolve")])
    name = goal.collision_object_name or goal.target.collision_name
    if name not in objects:
        line = goal_file.doc.problem(("pickup", "target"), "")
        raise TargetNotPerceived([replace(line, message=f"perception saw no object '{name}'{suggest(name, objects)}; "
                                                        f"objects seen: {choices_text(objects) or 'none'}")],
                                 name, sorted(objects))
    target = goal.target
    if not target.cluster.points and not target.potential_models:
        target = objects[name]
    return replace(goal, target=target, collision_object_name=name,
                   collision_support_surface_name=goal.collision_support_surface_name or support)


@dataclass(frozen=True)
class SceneInfo:
    """What a goal is checked against before a world opens (a backend's ``describe`` gives it).

    Attributes:
        name: The scene's name.
        file: The scene file.
        objects: Names of the movable objects.
        surfaces: Names of everything an object may be placed on (the table, obstacles, objects).
        robot_frame: The robot's planning frame (goal vectors are in it).
    """

    name: str
    file: str
    objects: tuple[str, ...]
    surfaces: tuple[str, ...]
    robot_frame: str


def check_task(goal_file: GoalFile, scene: SceneInfo, inputs: dict[str, Any] | None = None,
               tree_file: str = "", required: tuple[str, ...] = ()) -> None:
    """Check a goal against a scene and a tree together, before anything moves.

    Args:
        goal_file: The parsed goal.
        scene: The scene's names.
        inputs: The tree's inputs (name -> declared type name); None skips the tree checks.
        tree_file: The tree file, for messages.
        required: The tree's required inputs.

    Raises:
        GoalError: a target or surface the scene does not have, a section the tree has no input for,
            a required input the goal does not give (every problem, located).
    """
    c = Checker(goal_file.doc)
    data = goal_file.doc.data if isinstance(goal_file.doc.data, dict) else {}
    pick = goal_file.pickup
    if pick is not None:
        name = pick.collision_object_name or pick.target.collision_name
        if name and name not in scene.objects:
            c.error(("pickup", "target"), f"scene '{scene.name}' has no object '{name}'{suggest(name, scene.objects)}; "
                                          f"objects: {choices_text(scene.objects) or 'none'}")
        support = pick.collision_support_surface_name
        if support and support not in scene.surfaces:
            c.error(("pickup", "collision_support_surface_name"),
                    f"scene '{scene.name}' has no surface '{support}'{suggest(support, scene.surfaces)}; "
                    f"surfaces: {choices_text(scene.surfaces)}")
    place = goal_file.place
    if place is not None:
        checks: list[tuple[tuple[str, ...], str]] = [
            (("place", "collision_support_surface_name"), place.goal.collision_support_surface_name)]
        if place.region is not None:
            checks.append((("place", "region", "surface"), place.region.surface))
        for path, surface in checks:
            if surface and surface not in scene.surfaces:
                c.error(path, f"scene '{scene.name}' has no surface '{surface}'{suggest(surface, scene.surfaces)}; "
                              f"surfaces: {choices_text(scene.surfaces)}")
    if inputs is not None:
        given = set(goal_file.inputs())
        for key in data:
            if key in ("pickup", "place") and key not in inputs:
                c.error((key,), f"tree {tree_file} has no input '{key}'; its inputs: {choices_text(inputs) or 'none'}")
        for key in goal_file.extra:
            if key not in inputs:
                c.error(("inputs", key), f"tree {tree_file} has no input '{key}'{suggest(str(key), inputs)}; "
                                         f"its inputs: {choices_text(inputs) or 'none'}")
        for key in required:
            if key not in given and key != "seed":
                c.error((), f"the goal gives no '{key}' section, which tree {tree_file} requires "
                            f"({inputs.get(key, 'any')})")
    c.raise_if_any(GoalError)


def yaw_pose(xy: tuple[float, float], z: float, yaw: float) -> Pose:
    """An object pose at (x, y, z) turned by ``yaw`` about z."""
    return Pose.of([xy[0], xy[1], z], quat_from_axis_angle([0, 0, 1], yaw))
