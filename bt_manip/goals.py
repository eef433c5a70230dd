"""Goal files: the ``pickup:`` and ``place:`` sections a task is run with.

A goal file is YAML whose top-level keys are goal sections; each section becomes the tree input
of the same name (``pickup`` -> a :class:`~bt_manip.msgs.PickupGoal`, ``place`` -> a
:class:`PlaceGoalSpec`); an ``inputs:`` section gives more tree inputs as they are (checked against
the tree's declared input types when the tree is built). Names of objects are resolved against what perception saw when the task
starts (:func:`resolve_pickup`), so a goal naming an object that is not in the scene is reported
with the goal file's line.

Pickup section keys are PickupGoal's fields, with two conveniences: ``target`` is an object's
collision name, and ``lift`` may give ``direction`` as a plain vector (in the robot frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip import msgs
from bt_manip.errors import GoalError, InputError, choices_text, suggest
from bt_manip.geometry import Pose, quat_from_axis_angle
from bt_manip.yamlio import Checker, YamlDoc, load_yaml, parse_yaml

SECTIONS = ("pickup", "place", "inputs")
PICKUP_KEYS = tuple(f.name for f in msgs.PickupGoal.__dataclass_fields__.values())
PLACE_KEYS = ("locations", "region", "approach", "desired_retreat_distance", "min_retreat_distance",
              "place_padding", "allow_gripper_support_collision", "collision_support_surface_name",
              "only_perform_feasibility_test", "additional_link_padding")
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
        elif key in PICKUP_KEYS:
            kwargs[key] = _message_field(c, msgs.PickupGoal, key, value, path)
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
    for i, loc in enumerate(sec.get("locations", []) or []):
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
    for key in ("allow_gripper_support_collision", "only_perform_feasibility_test"):
        if key in sec:
            kwargs[key] = c.boolean(sec[key], ("place", key))
    if "collision_support_surface_name" in sec:
        kwargs["collision_support_surface_name"] = c.string(sec["collision_support_surface_name"],
                                                            ("place", "collision_support_surface_name"))
    if "additional_link_padding" in sec:
        kwargs["additional_link_padding"] = _message_field(c, msgs.PlaceGoal, "additional_link_padding",
                                                           sec["additional_link_padding"],
                                                           ("place", "additional_link_padding"))
    if "approach" in sec:
        kwargs["approach"] = _translation(c, sec["approach"], ("place", "approach"), frame)
    if any(v is None for v in kwargs.values()):
        return None
    goal = msgs.PlaceGoal(**kwargs)
    if goal.min_retreat_distance > goal.desired_retreat_distance:
        c.error(("place", "min_retreat_distance"), "exceeds desired_retreat_distance")
    return PlaceGoalSpec(goal, tuple(locs), region)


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


def resolve_pickup(goal_file: GoalFile, objects: dict[str, msgs.GraspableObject], support: str) -> msgs.PickupGoal:
    """The pickup goal with its target replaced by what perception saw of that object.

    Raises:
        GoalError: the named target is not among the perceived objects (listed).
    """
    goal = goal_file.pickup
    assert goal is not None
    name = goal.collision_object_name or goal.target.collision_name
    if name not in objects:
        line = goal_file.doc.problem(("pickup", "target"), "")
        raise GoalError([replace(line, message=f"perception saw no object '{name}'{suggest(name, objects)}; "
                                               f"objects seen: {choices_text(objects) or 'none'}")])
    target = goal.target
    if not target.cluster.points and not target.potential_models:
        target = objects[name]
    return replace(goal, target=target, collision_object_name=name,
                   collision_support_surface_name=goal.collision_support_surface_name or support)


def yaw_pose(xy: tuple[float, float], z: float, yaw: float) -> Pose:
    """An object pose at (x, y, z) turned by ``yaw`` about z."""
    return Pose.of([xy[0], xy[1], z], quat_from_axis_angle([0, 0, 1], yaw))
