"""What the viewer's 3D scene needs, recorded in the tick log beside the tree's statuses.

:func:`attach` (called by :func:`bt_manip.api.open_task` whenever a log is written or kept) adds:

- one ``scene`` record when the task opens: the robot's chain link names, the hand's approach
  direction (hand frame), the collision objects
  perception reported (shape, dimensions, pose; the support surface flagged) and each perceived
  object's point cluster (at most :data:`MAX_POINTS` points);
- a ``world`` field in every tick record: arm joints ``q``, finger positions, the chain's link
  positions (world frame), the hand's pose, every movable object's pose, and, when the tick
  produced them, ``candidates`` (each tested or attempted grasp or place location: position,
  code, reason) and ``paths`` (the hand's path along each newly executed trajectory).

Values are rounded to 0.1 mm / 1e-4 so that a log stays small (a few hundred bytes per tick).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from bt_manip import msgs
from bt_manip.geometry import Pose

if TYPE_CHECKING:
    from bt_manip.backend import Session
    from bt_manip.executive import Executive

MAX_POINTS = 400
RESULTS = (msgs.GraspResult, msgs.PlaceLocationResult)


def _r(values: Any) -> list[Any]:
    return np.round(np.asarray(values, dtype=float), 4).tolist()  # type: ignore[no-any-return]


def _pose(p: Pose) -> list[float]:
    return _r([*p.position, *p.orientation])


def candidate_pose(item: Any) -> Pose | None:
    """Where a candidate is: a Grasp's grasp pose, a place location, or the same inside a plan."""
    for attr in ("grasp", "location"):  # GraspPlan / PlacePlan
        if hasattr(item, attr) and not isinstance(item, msgs.Grasp):
            item = getattr(item, attr)
    if isinstance(item, msgs.Grasp):
        return item.grasp_pose
    return item if isinstance(item, Pose) else None


def is_result_list(value: Any) -> bool:
    """Whether a blackboard value is a list of (candidate, GraspResult | PlaceLocationResult)."""
    return (isinstance(value, (list, tuple)) and bool(value)
            and all(isinstance(v, tuple) and len(v) == 2 and isinstance(v[1], RESULTS) for v in value))


class SceneRecorder:
    """Per-tick world state for the log (an :attr:`Executive.recorders` entry)."""

    def __init__(self, executive: Executive, session: Session) -> None:
        self.ex = executive
        self.session = session
        s = session.services
        self.base: Pose = s.robot.base_pose
        self.links: list[str] = list(getattr(s.kinematics, "link_names", []))
        self._executed = 0

    def scene(self) -> dict[str, Any]:
        """The ``scene`` record: links, collision objects, clusters."""
        world_model = self.session.services.world_model
        seen = world_model.last_perception if world_model is not None else None
        objects, clusters, support = [], [], ""
        if seen is not None:
            support = seen.support_surface
            for co in seen.collision_objects:
                objects.append({"name": co.name, "shape": co.shape, "dimensions": _r(co.dimensions),
                                "pose": _pose(co.pose), "support": co.is_support or co.name == support})
            for obj in seen.objects:
                pts = np.asarray(obj.cluster.points, dtype=float).reshape(-1, 3)
                if len(pts) > MAX_POINTS:
                    pts = pts[np.linspace(0, len(pts) - 1, MAX_POINTS).astype(int)]
                clusters.append({"name": obj.collision_name, "points": _r(pts)})
        approach = _r(self.session.services.robot.hand.hand_approach_direction)
        return {"type": "scene", "links": self.links, "objects": objects, "clusters": clusters,
                "support": support, "approach": approach}

    def __call__(self) -> dict[str, Any]:
        s = self.session.services
        q = np.asarray(s.arm.joint_positions(), dtype=float)
        world: dict[str, Any] = {"q": _r(q), "fingers": _r(s.hand.finger_positions())}
        if self.links:
            pts = [s.kinematics.fk(q, link)[:3, 3] for link in self.links]
            world["links"] = _r(self.base.apply(np.array(pts)))
        world["hand"] = _pose(self.base @ Pose.from_matrix(s.kinematics.fk(q)))
        world["objects"] = {name: _pose(p) for name, p in self.session.object_poses().items()}
        candidates = self._candidates()
        if candidates:
            world["candidates"] = candidates
        paths = self._paths()
        if paths:
            world["paths"] = paths
        return {"world": world}

    def _candidates(self) -> list[dict[str, Any]]:
        out = []
        reasons = [n.behaviour.feedback_message for n in self.ex.nodes
                   if n.type == "Attempt" and n.behaviour.feedback_message]
        for key, value in self.ex.blackboard.writes:
            if not is_result_list(value):
                continue
            stage = "attempt" if key.split("/")[-1].startswith("attempt") else "test"
            items = []
            for i, (item, result) in enumerate(value):
                pose = candidate_pose(item)
                if pose is None:
                    continue
                code = result.result_code.name
                reason = ""
                if stage == "attempt" and i == len(value) - 1 and code != "SUCCESS" and reasons:
                    reason = reasons[0]
                items.append({"i": i, "pose": _pose(self.base @ pose), "code": code, "reason": reason,
                              "kind": "place" if isinstance(result, msgs.PlaceLocationResult) else "grasp"})
            out.append({"key": key, "stage": stage, "items": items})
        return out

    def _paths(self) -> list[dict[str, Any]]:
        s = self.session.services
        out = []
        for name, traj in s.rec.executed[self._executed:]:
            hand = s.kinematics.fk(np.asarray(traj.positions, dtype=float))[:, :3, 3]
            keep = np.unique(np.r_[np.arange(0, len(hand), max(1, len(hand) // 60)), len(hand) - 1])
            out.append({"node": name, "points": _r(self.base.apply(hand[keep]))})
        self._executed = len(s.rec.executed)
        return out


def attach(executive: Executive, session: Session) -> SceneRecorder:
    """Record the scene once and the world at every tick in ``executive``'s log."""
    rec = SceneRecorder(executive, session)
    executive.add_record(rec.scene())
    executive.recorders.append(rec)
    return rec
