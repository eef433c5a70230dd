"""World faults of the simulated world, and the ground truth the fault campaign checks.

A world fault changes the physics world behind the robot's back (the planning scene is not told):
``bt_manip.faults`` triggers it from a node of the tree and applies it through the session
(:meth:`SimSession.apply_world_fault`). Each is a function ``(world, target, params) -> detail`` in
:data:`WORLD_FAULTS` (:func:`register_world_fault` adds one); ``target`` is the goal's object.

- ``remove_target``: the object vanishes (its body is removed).
- ``drop_target``: the object slips out of the hand: it is moved straight down until its lowest
  point is just above the table, where it settles, and its collisions with the hand stay off until
  the hand has moved clear of it, so that the fingers, still closing, close on nothing.
- ``push_target``: the object is moved by ``offset`` (m, robot frame), keeping its orientation.
- ``target_dynamics``: the object's ``friction`` (Coulomb) and ``mass`` (kg) change.
- ``raise_support``: the table moves up by ``height`` (m), with the objects resting on it (not those
  held); the planning scene keeps the old top.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from bt_manip.errors import choices_text
from bt_manip.geometry import Pose
from sim_world.world import SimError, SimWorld

WorldFault = Callable[[SimWorld, "str | None", dict[str, Any]], str]

#: The world faults by name.
WORLD_FAULTS: dict[str, WorldFault] = {}

#: A dropped object is left this far (m) above the table, to fall and settle.
DROP_CLEARANCE = 0.002


def register_world_fault(name: str) -> Callable[[WorldFault], WorldFault]:
    """Decorator: add a world fault under ``name``."""

    def add(fn: WorldFault) -> WorldFault:
        WORLD_FAULTS[name] = fn
        return fn

    return add


def _target(world: SimWorld, target: str | None) -> str:
    if not target:
        raise SimError("this world fault needs the goal's object, and the tree has no pickup goal")
    if target not in world.movable_names:
        raise SimError(f"no movable object '{target}' in the world; objects: {choices_text(world.movable_names)}")
    return target


@register_world_fault("remove_target")
def remove_target(world: SimWorld, target: str | None, params: dict[str, Any]) -> str:
    name = _target(world, target)
    world.remove_object(name)
    return f"'{name}' removed from the world"


class _Slip:
    """Lets a dropped object fall through the hand: its collisions with the hand's touch links stay off
    until their bounding boxes no longer overlap (the hand has moved on), then come back."""

    def __init__(self, world: SimWorld, name: str) -> None:
        self.world = world
        self.name = name
        self.links = [world.link_index[link] for link in world.robot.hand.hand_touch_links]
        self.done = False
        self._set(False)

    def _set(self, enabled: bool) -> None:
        body = self.world.body(self.name)
        for link in self.links:
            self.world.client.setCollisionFilterPair(self.world.robot_id, body, link, -1, int(enabled))

    def before_step(self) -> None:
        pass

    def substep(self, index: int) -> None:
        pass

    def after_step(self) -> None:
        if self.done:
            return
        if self.name not in self.world.bodies:
            self.done = True
            return
        c = self.world.client
        lo, hi = (np.asarray(v) for v in c.getAABB(self.world.body(self.name)))
        for link in self.links:
            llo, lhi = (np.asarray(v) for v in c.getAABB(self.world.robot_id, link))
            if np.all(lo <= lhi) and np.all(llo <= hi):
                return  # still overlapping: keep falling through
        self._set(True)
        self.done = True


@register_world_fault("drop_target")
def drop_target(world: SimWorld, target: str | None, params: dict[str, Any]) -> str:
    name = _target(world, target)
    pose = world.object_pose(name)
    low = world.client.getAABB(world.body(name))[0][2]
    drop = float(low) - (world.scene.table.top_z + DROP_CLEARANCE)
    world.add_listener(_Slip(world, name))  # the fingers, still closing, close on nothing
    if drop <= 0:
        return f"'{name}' slipped out of the hand (already at the table)"
    world.set_object_pose(name, pose.translated([0.0, 0.0, -drop]))
    return f"'{name}' dropped {drop:.3f} m"


@register_world_fault("push_target")
def push_target(world: SimWorld, target: str | None, params: dict[str, Any]) -> str:
    name = _target(world, target)
    offset = np.asarray(params["offset"], dtype=float)
    base = world.frame_pose(world.robot.hand.robot_frame)
    shift = base.rotation @ offset
    world.set_object_pose(name, world.object_pose(name).translated(shift))
    return f"'{name}' pushed by {np.round(offset, 4).tolist()} m"


@register_world_fault("target_dynamics")
def target_dynamics(world: SimWorld, target: str | None, params: dict[str, Any]) -> str:
    name = _target(world, target)
    changes = {k: float(v) for k, v in (("lateralFriction", params.get("friction")), ("mass", params.get("mass")))
               if v is not None}
    if changes:
        world.client.changeDynamics(world.body(name), -1, **changes)
    return f"'{name}': " + ", ".join(f"{k} {v}" for k, v in changes.items())


#: An object whose lowest point is within this height (m) of the table's top rests on it.
RESTING = 0.005


@register_world_fault("raise_support")
def raise_support(world: SimWorld, target: str | None, params: dict[str, Any]) -> str:
    height = float(params["height"])
    c = world.client
    top = float(c.getAABB(world.table_id)[1][2])
    held = set(held_objects(world))
    resting = [n for n in world.movable_names
               if n not in held and abs(float(c.getAABB(world.body(n))[0][2]) - top) < RESTING]
    pos, orn = c.getBasePositionAndOrientation(world.table_id)
    c.resetBasePositionAndOrientation(world.table_id, [pos[0], pos[1], pos[2] + height], orn)
    for n in resting:
        world.set_object_pose(n, world.object_pose(n).translated([0.0, 0.0, height]))
    return f"the table moved {height:+.3f} m" + (f" with {', '.join(resting)}" if resting else "")


def apply_world_fault(world: SimWorld, name: str, params: dict[str, Any], target: str | None) -> str:
    """Apply world fault ``name``; returns what was done.

    Raises:
        SimError: an unknown fault, or a target the world does not have.
    """
    fn = WORLD_FAULTS.get(name)
    if fn is None:
        raise SimError(f"no world fault '{name}'; world faults: {choices_text(WORLD_FAULTS)}")
    return fn(world, target, dict(params))


# --------------------------------------------------------------------------- ground truth
def held_objects(world: SimWorld) -> list[str]:
    """The movable objects touching both fingertip links (held between the fingers)."""
    tips = set(world.robot.hand.hand_fingertip_links)
    touching: dict[str, set[str]] = {}
    for c in world.robot_contacts():
        if c.link in tips and c.other in world.specs and not world.specs[c.other].static:
            touching.setdefault(c.other, set()).add(c.link)
    return sorted(n for n, links in touching.items() if links >= tips)


def arm_report(world: SimWorld, contact_force: float = 0.5) -> dict[str, Any]:
    """The arm's speed (max |qd|, rad/s) and its contacts beyond the hand's touch links (with more
    than ``contact_force`` N), as ``[link, other, force]``."""
    touch = set(world.robot.hand.hand_touch_links)
    base = world.link_names.get(-1, "")
    contacts = [[c.link, c.other, round(float(c.normal_force), 3)] for c in world.robot_contacts()
                if c.link not in touch and c.link != base and c.normal_force > contact_force]
    return {"arm_speed": float(np.abs(world.arm_velocities()).max()), "contacts": contacts}


def object_pose_or_none(world: SimWorld, name: str) -> Pose | None:
    """An object's pose, or None when it is gone."""
    return world.object_pose(name) if name in world.bodies else None
