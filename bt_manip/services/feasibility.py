"""Feasibility testing of grasps and place locations, cheapest checks first.

The original object_manipulator's grasp tester, in its order, each failure with its code:

1. floating hand at the grasp, open ........................ GRASP_IN_COLLISION
2. floating hand at the lift pose, closed ................... LIFT_IN_COLLISION
3. floating hand at the pregrasp, open, object not allowed .. PREGRASP_IN_COLLISION
4. IK at the grasp (and the arm there collision-free) ....... GRASP_OUT_OF_REACH / GRASP_IN_COLLISION
5. interpolated IK grasp -> pregrasp (reversed) ............. PREGRASP_{IN_COLLISION,OUT_OF_REACH,UNFEASIBLE}
6. interpolated IK grasp -> lift ............................ LIFT_{IN_COLLISION,OUT_OF_REACH,UNFEASIBLE}
7. the pregrasp configuration with default padding .......... PREGRASP_OUT_OF_REACH
8. the last lift configuration, closed ...................... LIFT_OUT_OF_REACH

Place locations mirror it (PLACE / PREPLACE / RETREAT codes). Every stage is batched over the
candidates still alive, so the cheap floating-hand checks prune before IK and Cartesian paths: IK
of every target in a few batched calls (cheap seeds first), the approach and lift lines of every
candidate in one ``CartesianPlanner.lines`` call each, the end configurations in one
``scene.valid`` query each.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bt_manip.geometry import FloatArray, Pose
from bt_manip.msgs import (
    ContactPair,
    FailureReason,
    Grasp,
    GraspResult,
    GraspResultCode,
    GripperTranslation,
    PickupGoal,
    PlaceGoal,
    PlaceLocationResult,
    PlaceLocationResultCode,
)
from bt_manip.robot import RobotModel
from bt_manip.services.base import (
    CartesianPlanner,
    CartesianResult,
    CollisionContext,
    Contact,
    Kinematics,
    PlanningScene,
    StopReason,
    translation_frame,
)
from bt_manip.services.contexts import stage_context

log = logging.getLogger(__name__)


def _moved(pose: Pose, offset: Sequence[float] | FloatArray, in_hand: bool) -> Pose:
    """``pose`` translated by ``offset`` (3,): in the pose's own frame (``in_hand``, post-multiplied)
    or in the parent frame; the orientation is kept. Pure Python (called per candidate)."""
    ox, oy, oz = float(offset[0]), float(offset[1]), float(offset[2])
    if in_hand:
        x, y, z, w = pose.orientation
        n = math.sqrt(x * x + y * y + z * z + w * w)
        x, y, z, w = x / n, y / n, z / n, w / n
        # v + w t + q x t with t = 2 q x v (q the vector part): v rotated by the unit quaternion
        tx, ty, tz = 2.0 * (y * oz - z * oy), 2.0 * (z * ox - x * oz), 2.0 * (x * oy - y * ox)
        ox, oy, oz = (ox + w * tx + y * tz - z * ty, oy + w * ty + z * tx - x * tz, oz + w * tz + x * ty - y * tx)
    px, py, pz = pose.position
    return Pose((px + ox, py + oy, pz + oz), pose.orientation)


def _unit(vector: Sequence[float] | FloatArray) -> tuple[float, float, float]:
    x, y, z = float(vector[0]), float(vector[1]), float(vector[2])
    n = math.sqrt(x * x + y * y + z * z)
    return x / n, y / n, z / n


def hand_offset(pose: Pose, vector: Sequence[float] | FloatArray, distance: float) -> Pose:
    """``pose`` moved by ``distance`` along ``vector`` given in the pose's own (hand) frame."""
    x, y, z = _unit(vector)
    return _moved(pose, (x * distance, y * distance, z * distance), True)


def translation_pose(robot: RobotModel, pose: Pose, translation: GripperTranslation, distance: float) -> Pose:
    """``pose`` moved along a GripperTranslation's direction: in the hand frame when its ``frame_id``
    is the hand frame (post-multiplied), else in the robot frame (pre-multiplied)."""
    x, y, z = _unit(translation.direction.vector)
    return _moved(pose, (x * distance, y * distance, z * distance),
                  translation.direction.frame_id == robot.hand.hand_frame)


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


@dataclass
class FeasibilityReport:
    """Per-candidate results in candidate order, the feasible plans in order, and stage timings (s)."""

    results: list[GraspResult | PlaceLocationResult] = field(default_factory=list)
    plans: list[GraspPlan | PlacePlan] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    #: Candidates whose IK solution at the grasp (place) collided (for the collision-aware pass).
    arm_blocked: list[int] = field(default_factory=list)

    def merged(self, second: FeasibilityReport, idx: Sequence[int]) -> FeasibilityReport:
        """This report (without plans) with candidates ``idx`` (ascending) re-tested by ``second``
        (its results in ``idx`` order): its plans, in candidate order; the timings summed."""
        results = list(self.results)
        for k, i in enumerate(idx):
            results[i] = second.results[k]
        timings = {k: self.timings.get(k, 0.0) + second.timings.get(k, 0.0) for k in {*self.timings, *second.timings}}
        plans = list(second.plans)
        return FeasibilityReport(results, plans, timings, [idx[k] for k in second.arm_blocked])


_REASON_SUFFIX = {StopReason.COLLISION: "IN_COLLISION", StopReason.OUT_OF_REACH: "OUT_OF_REACH",
                  StopReason.UNFEASIBLE: "UNFEASIBLE"}


class FeasibilityTester:
    """Tests grasps (pickup) and place locations (place) against the planning scene.

    Every stage is batched over the candidates still alive: the floating-hand checks (one
    candidate at a time, cheapest first), IK at every target (see :meth:`solve_ik`), the
    approach / lift (descent / retreat) lines of every candidate in one
    :meth:`~bt_manip.services.base.CartesianPlanner.lines` call each, and the end configurations
    in one ``scene.valid`` query each. A candidate's code is the first check it fails, in the
    original's order.

    Args:
        robot: The robot description.
        kinematics: IK/FK.
        scene: The planning scene (the robot's belief).
        cartesian: Interpolated-IK paths.
        num_seeds: IK seeds per target (the last round of :meth:`solve_ik`).
        collision_seeds, collision_rounds: Random seeds per round and rounds of
            :meth:`resolve_in_collision` for a target whose first IK solution collides (0 seeds:
            none, the first solution's collision is final).
        reasons: Give every rejected candidate its :class:`~bt_manip.msgs.FailureReason`,
            gathered after the batched pass for the rejected candidates only (see :func:`explain`).
    """

    def __init__(self, robot: RobotModel, kinematics: Kinematics, scene: PlanningScene,
                 cartesian: CartesianPlanner, num_seeds: int = 8, collision_seeds: int = 16,
                 collision_rounds: int = 2, reasons: bool = True) -> None:
        self.robot = robot
        self.kinematics = kinematics
        self.scene = scene
        self.cartesian = cartesian
        self.num_seeds = num_seeds
        self.collision_seeds = collision_seeds
        self.collision_rounds = collision_rounds
        self.reasons = reasons
        self.last_ik_residuals: tuple[FloatArray, FloatArray] = (np.zeros(0), np.zeros(0))

    # ------------------------------------------------------------------ IK
    def solve_ik(self, targets: Sequence[Pose], q_near: FloatArray | None,
                 rng: np.random.Generator | None = None) -> tuple[FloatArray, np.ndarray]:
        """IK of ``hand_frame`` targets (robot_frame) for the candidates, cheapest seeds first.

        With ``q_near`` (dof,): (1) one seed at ``q_near`` for every target; (2) for the targets
        left, one seed at the solution of the nearest solved target (position distance plus
        0.2 m per radian of rotation between the poses); (3) for the rest, the full
        ``num_seeds`` search around ``q_near``. Without ``q_near``, one ``num_seeds`` search.

        Returns:
            solutions (N, dof) and converged (N,) bool. :attr:`last_ik_residuals` holds the best
            (smallest position) residual of each target over the rounds: (N,) m and (N,) rad.
        """
        n, dof = len(targets), self.robot.dof
        sol = np.zeros((n, dof))
        conv = np.zeros(n, dtype=bool)
        pos_err = np.full(n, np.inf)
        ang_err = np.full(n, np.inf)
        self.last_ik_residuals = (pos_err, ang_err)
        if n == 0:
            return sol, conv

        def attempt(idx: np.ndarray, seeds: FloatArray | None, num_seeds: int) -> None:
            res = self.kinematics.ik([targets[i] for i in idx], q_near=seeds, num_seeds=num_seeds, rng=rng)
            ok = np.asarray(res.converged, dtype=bool).reshape(len(idx))
            sol[idx] = np.asarray(res.solutions, dtype=float).reshape(len(idx), dof)
            conv[idx] = ok
            pe = np.asarray(res.position_error, dtype=float).reshape(len(idx))
            better = pe < pos_err[idx]
            pos_err[idx[better]] = pe[better]
            ang_err[idx[better]] = np.asarray(res.orientation_error, dtype=float).reshape(len(idx))[better]

        if q_near is None:
            attempt(np.arange(n), None, self.num_seeds)
            return sol, conv
        near = np.asarray(q_near, dtype=float)

        attempt(np.arange(n), near, 1)
        left = np.flatnonzero(~conv)
        if len(left) and conv.any() and self.num_seeds > 1:
            done = np.flatnonzero(conv)
            pos = np.array([p.position for p in targets], dtype=float)
            quat = np.array([p.orientation for p in targets], dtype=float)
            quat /= np.linalg.norm(quat, axis=1, keepdims=True)
            dp = np.linalg.norm(pos[left][:, None] - pos[done][None], axis=2)
            angle = 2.0 * np.arccos(np.clip(np.abs(quat[left] @ quat[done].T), 0.0, 1.0))
            nearest = done[np.argmin(dp + 0.2 * angle, axis=1)]
            attempt(left, sol[nearest], 1)
            left = np.flatnonzero(~conv)
        if len(left) and self.num_seeds > 1:
            attempt(left, near, self.num_seeds)
        return sol, conv

    def resolve_in_collision(self, targets: Sequence[Pose], ctx: CollisionContext, fingers: Sequence[float],
                             q_near: FloatArray | None, rng: np.random.Generator | None = None
                             ) -> list[FloatArray | None]:
        """Collision-aware IK for targets whose first solution collides (the original's
        constraint-aware IK): ``collision_rounds`` rounds of ``collision_seeds`` uniform random
        seeds per target, solved in one batch per round; of the collision-free solutions, the one
        nearest ``q_near`` (L2). An arm at the grasp next to a wall or a taller neighbour needs
        its wrist turned away from it, which the seeds near ``q_near`` do not find.

        Returns:
            Per target a collision-free solution, or None.
        """
        n, dof = len(targets), self.robot.dof
        out: list[FloatArray | None] = [None] * n
        if n == 0 or self.collision_seeds < 1:
            return out
        rng = np.random.default_rng(0) if rng is None else rng
        lo, hi = np.asarray(self.robot.lower, dtype=float), np.asarray(self.robot.upper, dtype=float)
        near = np.asarray(self.robot.home if q_near is None else q_near, dtype=float)
        m = self.collision_seeds
        for _ in range(self.collision_rounds):
            left = [i for i in range(n) if out[i] is None]
            if not left:
                break
            seeds = rng.uniform(lo, hi, size=(len(left) * m, dof))
            res = self.kinematics.ik([targets[i] for i in left for _ in range(m)], q_near=seeds, num_seeds=1,
                                     rng=rng)
            sol = np.asarray(res.solutions, dtype=float).reshape(-1, dof)
            conv = np.asarray(res.converged, dtype=bool).reshape(-1)
            free = np.zeros(len(sol), dtype=bool)
            free[conv] = self._valid(sol[conv], ctx, fingers)
            for k, i in enumerate(left):
                rows = np.flatnonzero(free[k * m:(k + 1) * m]) + k * m
                if len(rows):
                    out[i] = sol[rows[np.argmin(np.linalg.norm(sol[rows] - near, axis=1))]]
        return out

    def _hand_stage(self, idx: list[int], poses: Sequence[Pose], fingers: Sequence[float], ctx: CollisionContext,
                    codes: list[Any], why: dict[int, _Evidence], code: Any, stage: str) -> None:
        """One floating-hand check of candidates ``idx`` (hand at ``poses``, in ``idx`` order) in one
        batched ``hand_valid_many`` query: the rejected get ``code`` and their evidence, with their
        contacts from the same pass when ``reasons`` is on."""
        if not idx:
            return
        found: dict[int, list[Contact]] | None = {} if self.reasons else None
        ok = self.scene.hand_valid_many(poses, fingers, ctx, found)
        for k in np.flatnonzero(~np.asarray(ok, dtype=bool)).tolist():
            i = idx[k]
            codes[i] = code
            why[i] = _Evidence(stage, poses[k], None, ctx, tuple(fingers),
                               contacts=None if found is None else tuple(found.get(k, ())))

    def _explain(self, why: dict[int, _Evidence]) -> dict[int, FailureReason]:
        """The reasons of the rejected candidates (none when ``reasons`` is off)."""
        if not self.reasons:
            return {}
        # the hand placed once for those whose contacts the batched pass did not keep
        hands = [i for i, ev in why.items() if ev.hand_pose is not None and ev.contacts is None]
        found = self.scene.hand_contacts_many([(why[i].hand_pose or Pose(), why[i].fingers, why[i].ctx) for i in hands])
        contacts = dict(zip(hands, found, strict=True))
        return {i: explain(self.scene, ev, contacts.get(i)) for i, ev in why.items()}

    def _valid(self, qs: FloatArray, ctx: CollisionContext, fingers: Sequence[float]) -> np.ndarray:
        """``scene.valid`` of (N, dof) configurations as an (N,) bool array (N may be 0)."""
        if not len(qs):
            return np.zeros(0, dtype=bool)
        return np.atleast_1d(np.asarray(self.scene.valid(np.asarray(qs, dtype=float), ctx, fingers), dtype=bool))

    def _end_checks(self, first: list[FloatArray], first_ctx: CollisionContext, first_fingers: Sequence[float],
                    second: list[FloatArray], second_ctx: CollisionContext,
                    second_fingers: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """The last stage of both tests: each candidate's two end configurations (pregrasp and lift,
        or preplace and retreat) checked in two batches, the second only where the first is valid."""
        first_ok = self._valid(np.stack(first), first_ctx, first_fingers)
        second_ok = np.zeros(len(first), dtype=bool)
        second_ok[first_ok] = self._valid(np.stack(second)[first_ok], second_ctx, second_fingers)
        return first_ok, second_ok

    # ------------------------------------------------------------------ pickup
    def test_grasps(self, goal: PickupGoal, grasps: Sequence[Grasp], q_near: FloatArray | None = None,
                    rng: np.random.Generator | None = None) -> FeasibilityReport:
        """Test every grasp; results[i] is grasp i's GraspResult, plans in candidate order.

        When no grasp is feasible, the ones whose IK solution at the grasp collided are tested
        again with collision-aware IK (:meth:`resolve_in_collision`): a second pass that costs
        nothing where a grasp is feasible at once.
        """
        report = self._test_grasps(goal, grasps, q_near, rng, False)
        idx = report.arm_blocked
        if report.plans or not idx or self.collision_seeds < 1:
            return report
        return report.merged(self._test_grasps(goal, [grasps[i] for i in idx], q_near, rng, True), idx)

    def _test_grasps(self, goal: PickupGoal, grasps: Sequence[Grasp], q_near: FloatArray | None,
                     rng: np.random.Generator | None, resolve: bool) -> FeasibilityReport:
        """One pass of :meth:`test_grasps` (``resolve``: with collision-aware IK).

        Feasibility failures are ``continuation_possible=True`` (the next grasp may work).
        ``report.timings`` holds the seconds of each stage: floating_hand, ik, cartesian,
        end_configurations.
        """
        r = self.robot
        n = len(grasps)
        codes: list[GraspResultCode | None] = [None] * n
        report = FeasibilityReport()
        opened, closed = r.hand_posture("open"), r.hand_posture("closed")
        approach = np.asarray(r.hand.hand_approach_direction, dtype=float)
        grasp_ctx = stage_context(r, goal, "grasp")
        lift_ctx = stage_context(r, goal, "lift")
        pre_ctx = stage_context(r, goal, "pregrasp")
        move_ctx = stage_context(r, goal, "move")
        t0 = time.perf_counter()

        def alive() -> list[int]:
            return [i for i in range(n) if codes[i] is None]

        why: dict[int, _Evidence] = {}
        poses = [g.grasp_pose for g in grasps]
        self._hand_stage(list(range(n)), poses, opened, grasp_ctx, codes, why, GraspResultCode.GRASP_IN_COLLISION,
                         "floating_hand_grasp")
        idx = alive()
        lift_poses = {i: translation_pose(r, poses[i], goal.lift, goal.lift.desired_distance) for i in idx}
        self._hand_stage(idx, [lift_poses[i] for i in idx], closed, lift_ctx, codes, why,
                         GraspResultCode.LIFT_IN_COLLISION, "floating_hand_lift")
        idx = alive()
        self._hand_stage(idx, [hand_offset(poses[i], -approach, grasps[i].desired_approach_distance) for i in idx],
                         opened, pre_ctx, codes, why, GraspResultCode.PREGRASP_IN_COLLISION, "floating_hand_pregrasp")
        t1 = time.perf_counter()
        report.timings["floating_hand"] = t1 - t0

        idx = alive()
        grasp_q: dict[int, FloatArray] = {}
        if idx:
            sol, conv = self.solve_ik([grasps[i].grasp_pose for i in idx], q_near, rng)
            pos_err, ang_err = self.last_ik_residuals
            free = np.zeros(len(idx), dtype=bool)
            free[conv] = self._valid(sol[conv], grasp_ctx, opened)
            first = sol.copy()
            hit = np.flatnonzero(conv & ~free) if resolve else np.zeros(0, dtype=int)
            for h, q in zip(hit.tolist(), self.resolve_in_collision([grasps[idx[h]].grasp_pose for h in hit],
                                                                     grasp_ctx, opened, q_near, rng), strict=True):
                if q is not None:
                    sol[h], free[h] = q, True
            for k, i in enumerate(idx):
                if not conv[k]:
                    codes[i] = GraspResultCode.GRASP_OUT_OF_REACH
                    why[i] = _Evidence("ik", residual=(float(pos_err[k]), float(ang_err[k])))
                elif not free[k]:
                    codes[i] = GraspResultCode.GRASP_IN_COLLISION
                    why[i] = _Evidence("arm_at_grasp", None, first[k], grasp_ctx, opened)
                    report.arm_blocked.append(i)
                else:
                    grasp_q[i] = sol[k]
        t2 = time.perf_counter()
        report.timings["ik"] = t2 - t1

        paths: dict[int, tuple[FloatArray, float, FloatArray, float]] = {}
        idx = alive()
        if idx:
            apps = self.cartesian.lines(np.stack([grasp_q[i] for i in idx]), -approach,
                                        np.array([grasps[i].desired_approach_distance for i in idx], dtype=float),
                                        frame="hand", reverse=True, ctx=grasp_ctx, fingers=opened)
            for i, app in zip(idx, apps, strict=True):
                if app.distance < grasps[i].min_approach_distance - 1e-6:
                    codes[i] = GraspResultCode[f"PREGRASP_{_REASON_SUFFIX.get(app.reason, 'UNFEASIBLE')}"]
                    why[i] = _Evidence("approach", path=app)
            approached = {i: app for i, app in zip(idx, apps, strict=True)}
            idx = alive()
            if idx:
                lifts = self.cartesian.lines(np.stack([grasp_q[i] for i in idx]), goal.lift.direction.vector,
                                             float(goal.lift.desired_distance), frame=translation_frame(r, goal.lift),
                                             ctx=lift_ctx, fingers=closed)
                for i, lift in zip(idx, lifts, strict=True):
                    if lift.distance < goal.lift.min_distance - 1e-6:
                        codes[i] = GraspResultCode[f"LIFT_{_REASON_SUFFIX.get(lift.reason, 'UNFEASIBLE')}"]
                        why[i] = _Evidence("lift", path=lift)
                        continue
                    app = approached[i]
                    paths[i] = (app.path[0], app.distance, lift.path[-1], lift.distance)
        t3 = time.perf_counter()
        report.timings["cartesian"] = t3 - t2

        idx = alive()
        if idx:
            pre_ok, lift_ok = self._end_checks([paths[i][0] for i in idx], move_ctx, opened,
                                               [paths[i][2] for i in idx], lift_ctx, closed)
            for k, i in enumerate(idx):
                pre_q, app_d, lift_q, lift_d = paths[i]
                if not pre_ok[k]:
                    codes[i] = GraspResultCode.PREGRASP_OUT_OF_REACH
                    why[i] = _Evidence("pregrasp_configuration", None, pre_q, move_ctx, opened)
                elif not lift_ok[k]:
                    codes[i] = GraspResultCode.LIFT_OUT_OF_REACH
                    why[i] = _Evidence("lift_configuration", None, lift_q, lift_ctx, closed)
                else:
                    report.plans.append(GraspPlan(grasps[i], grasp_q[i], pre_q, lift_q, app_d, lift_d))
        t4 = time.perf_counter()
        report.timings["end_configurations"] = t4 - t3
        reasons = self._explain(why)
        report.timings["reasons"] = time.perf_counter() - t4
        report.results = [GraspResult(c if c is not None else GraspResultCode.SUCCESS, True, reasons.get(i))
                          for i, c in enumerate(codes)]
        log.info("tested %d grasps: %d feasible in %.1f ms", n, len(report.plans),
                 1e3 * (time.perf_counter() - t0))
        return report

    # ------------------------------------------------------------------ place
    def test_places(self, goal: PlaceGoal, locations: Sequence[Pose], object_in_hand: Pose,
                    held: Sequence[float], q_near: FloatArray | None = None,
                    rng: np.random.Generator | None = None) -> FeasibilityReport:
        """Test place locations (object poses, robot frame); results[i] is location i's. As
        :meth:`test_grasps`, a second pass with collision-aware IK when none is feasible.
        """
        report = self._test_places(goal, locations, object_in_hand, held, q_near, rng, False)
        idx = report.arm_blocked
        if report.plans or not idx or self.collision_seeds < 1:
            return report
        second = self._test_places(goal, [locations[i] for i in idx], object_in_hand, held, q_near, rng, True)
        return report.merged(second, idx)

    def _test_places(self, goal: PlaceGoal, locations: Sequence[Pose], object_in_hand: Pose,
                     held: Sequence[float], q_near: FloatArray | None, rng: np.random.Generator | None,
                     resolve: bool) -> FeasibilityReport:
        """One pass of :meth:`test_places`.

        Args:
            goal: The place goal (approach, retreat distances, names, padding).
            locations: Object poses where it may go.
            object_in_hand: The object's pose in the hand frame (how it is held).
            held: The finger joint positions while holding it.
            q_near: Configuration to stay near (dof,).
            rng: Source of IK seeds.

        ``report.timings``: floating_hand, ik, cartesian, end_configurations (s).
        """
        r = self.robot
        n = len(locations)
        codes: list[PlaceLocationResultCode | None] = [None] * n
        report = FeasibilityReport()
        opened = r.hand_posture("open")
        held = tuple(held)
        approach = np.asarray(r.hand.hand_approach_direction, dtype=float)
        place_ctx = stage_context(r, goal, "place")
        move_ctx = stage_context(r, goal, "move")
        retreat_ctx = stage_context(r, goal, "retreat")
        hand_at = [loc @ object_in_hand.inverse() for loc in locations]
        t0 = time.perf_counter()

        def alive() -> list[int]:
            return [i for i in range(n) if codes[i] is None]

        why: dict[int, _Evidence] = {}
        self._hand_stage(list(range(n)), hand_at, held, place_ctx, codes, why,
                         PlaceLocationResultCode.PLACE_IN_COLLISION, "floating_hand_place")
        idx = alive()
        self._hand_stage(idx, [translation_pose(r, hand_at[i], goal.approach, -goal.approach.desired_distance)
                               for i in idx], held, move_ctx, codes, why,
                         PlaceLocationResultCode.PREPLACE_IN_COLLISION, "floating_hand_preplace")
        idx = alive()
        self._hand_stage(idx, [hand_offset(hand_at[i], -approach, goal.desired_retreat_distance) for i in idx],
                         opened, retreat_ctx, codes, why, PlaceLocationResultCode.RETREAT_IN_COLLISION,
                         "floating_hand_retreat")
        t1 = time.perf_counter()
        report.timings["floating_hand"] = t1 - t0

        idx = alive()
        place_q: dict[int, FloatArray] = {}
        if idx:
            sol, conv = self.solve_ik([hand_at[i] for i in idx], q_near, rng)
            pos_err, ang_err = self.last_ik_residuals
            free = np.zeros(len(idx), dtype=bool)
            free[conv] = self._valid(sol[conv], place_ctx, held)
            first = sol.copy()
            hit = np.flatnonzero(conv & ~free) if resolve else np.zeros(0, dtype=int)
            for h, q in zip(hit.tolist(), self.resolve_in_collision([hand_at[idx[h]] for h in hit], place_ctx,
                                                                     held, q_near, rng), strict=True):
                if q is not None:
                    sol[h], free[h] = q, True
            for k, i in enumerate(idx):
                if not conv[k]:
                    codes[i] = PlaceLocationResultCode.PLACE_OUT_OF_REACH
                    why[i] = _Evidence("ik", residual=(float(pos_err[k]), float(ang_err[k])))
                elif not free[k]:
                    codes[i] = PlaceLocationResultCode.PLACE_IN_COLLISION
                    why[i] = _Evidence("arm_at_place", None, first[k], place_ctx, held)
                    report.arm_blocked.append(i)
                else:
                    place_q[i] = sol[k]
        t2 = time.perf_counter()
        report.timings["ik"] = t2 - t1

        paths: dict[int, tuple[FloatArray, float, FloatArray, float]] = {}
        idx = alive()
        if idx:
            # The descent preplace -> place, computed from the place back up (against the approach
            # direction) and reversed: path[0] is the preplace.
            descents = self.cartesian.lines(np.stack([place_q[i] for i in idx]),
                                            -np.asarray(goal.approach.direction.vector, dtype=float),
                                            float(goal.approach.desired_distance),
                                            frame=translation_frame(r, goal.approach), reverse=True, ctx=place_ctx,
                                            fingers=held)
            for i, descent in zip(idx, descents, strict=True):
                if descent.distance < goal.approach.min_distance - 1e-6:
                    codes[i] = PlaceLocationResultCode.PLACE_UNFEASIBLE
                    why[i] = _Evidence("descent", path=descent)
            descended = {i: dsc for i, dsc in zip(idx, descents, strict=True)}
            idx = alive()
            if idx:
                retreats = self.cartesian.lines(np.stack([place_q[i] for i in idx]), -approach,
                                                float(goal.desired_retreat_distance), frame="hand", ctx=retreat_ctx,
                                                fingers=opened)
                for i, retreat in zip(idx, retreats, strict=True):
                    if retreat.distance < goal.min_retreat_distance - 1e-6:
                        codes[i] = PlaceLocationResultCode.RETREAT_UNFEASIBLE
                        why[i] = _Evidence("retreat", path=retreat)
                        continue
                    dsc = descended[i]
                    paths[i] = (dsc.path[0], dsc.distance, retreat.path[-1], retreat.distance)
        t3 = time.perf_counter()
        report.timings["cartesian"] = t3 - t2

        idx = alive()
        if idx:
            pre_ok, ret_ok = self._end_checks([paths[i][0] for i in idx], move_ctx, held,
                                              [paths[i][2] for i in idx], move_ctx, opened)
            for k, i in enumerate(idx):
                pre_q, dsc_d, ret_q, ret_d = paths[i]
                if not pre_ok[k]:
                    codes[i] = PlaceLocationResultCode.PREPLACE_OUT_OF_REACH
                    why[i] = _Evidence("preplace_configuration", None, pre_q, move_ctx, held)
                elif not ret_ok[k]:
                    codes[i] = PlaceLocationResultCode.RETREAT_OUT_OF_REACH
                    why[i] = _Evidence("retreat_configuration", None, ret_q, move_ctx, opened)
                else:
                    report.plans.append(PlacePlan(locations[i], hand_at[i], place_q[i], pre_q, ret_q, dsc_d, ret_d))
        t4 = time.perf_counter()
        report.timings["end_configurations"] = t4 - t3
        reasons = self._explain(why)
        report.timings["reasons"] = time.perf_counter() - t4
        report.results = [PlaceLocationResult(c if c is not None else PlaceLocationResultCode.SUCCESS, True,
                                              reasons.get(i)) for i, c in enumerate(codes)]
        log.info("tested %d place locations: %d feasible in %.1f ms", n, len(report.plans),
                 1e3 * (time.perf_counter() - t0))
        return report


# ---------------------------------------------------------------------- reasons
#: At most this many colliding pairs per reason (the deepest).
MAX_PAIRS = 4


@dataclass(frozen=True)
class _Evidence:
    """What a rejected candidate's reason is built from, kept during the batched pass (cheap
    references; the contacts are only computed in :func:`explain`)."""

    stage: str
    hand_pose: Pose | None = None        # floating-hand checks
    q: FloatArray | None = None          # arm checks
    ctx: CollisionContext | None = None
    fingers: tuple[float, ...] = ()
    residual: tuple[float, float] | None = None
    path: CartesianResult | None = None
    contacts: tuple[Contact, ...] | None = None  # kept by the batched pass (floating-hand checks)


def _pairs(contacts: Sequence[Contact]) -> tuple[ContactPair, ...]:
    return tuple(ContactPair(c.a, c.b, round(-1e3 * c.distance, 1)) for c in list(contacts)[:MAX_PAIRS])


def explain(scene: PlanningScene, ev: _Evidence, contacts: Sequence[Contact] | None = None) -> FailureReason:
    """The reason of one rejected candidate: its contacts (given, or computed now), IK residual or
    path stop."""
    if ev.path is not None:
        p = ev.path
        fraction = p.distance / p.requested if p.requested > 0 else 0.0
        return FailureReason(stage=ev.stage, contacts=_pairs(p.contacts), fraction=round(float(fraction), 3),
                             stop=p.stop or p.reason.value.lower(), message=p.message)
    if ev.residual is not None:
        return FailureReason(stage=ev.stage, ik_position_error_m=float(ev.residual[0]),
                             ik_angle_error_rad=float(ev.residual[1]))
    if contacts is not None:
        pass
    elif ev.contacts is not None:
        contacts = ev.contacts
    elif ev.hand_pose is not None:
        contacts = scene.hand_contacts(ev.hand_pose, ev.fingers, ev.ctx)
    elif ev.q is not None:
        contacts = scene.contacts(ev.q, ev.ctx, ev.fingers)
    else:
        contacts = ()
    return FailureReason(stage=ev.stage, contacts=_pairs(contacts),
                         message="" if contacts else "no contact found by the exact check")
