"""Interpolated IK: straight-line motions of the hand (the original's interpolated IK service).

The ``hand_frame`` moves from its pose at the anchor configuration along a straight line, its
orientation fixed, in steps of at most ``step`` metres. Waypoints are solved in chunks of
``batch`` by one batched IK call seeded at the last accepted solution (for 1 cm steps this is the
same as seeding each from its predecessor, and costs one call instead of ten); a waypoint of a
chunk that fails (not converged, or a joint moving more than ``max_joint_step`` from its
predecessor) is redone alone, seeded from the previous solution (extrapolated), then with a few
seeds around it, which decides the stop reason. The chain of solutions is collision-checked in one
batched query of the planning scene. The result is the longest valid part of the line that starts
at the anchor, and why it stopped.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.geometry import FloatArray, Pose, matrix_to_quat
from bt_manip.robot import RobotModel
from bt_manip.services.base import CartesianResult, CollisionContext, Kinematics, PlanningScene, StopReason

log = logging.getLogger(__name__)

FRAMES = ("robot", "hand")


def _poses(t: FloatArray) -> list[Pose]:
    """Poses of homogeneous matrices (N, 4, 4), quaternions computed for all at once (w >= 0)."""
    r = t[:, :3, :3]
    w = 0.5 * np.sqrt(np.maximum(1.0 + r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2], 0.0))
    quats = np.empty((len(t), 4))
    good = w > 0.1  # the trace formula is accurate away from 180 degree rotations
    wg = w[good]
    quats[good] = np.stack([(r[good, 2, 1] - r[good, 1, 2]) / (4 * wg), (r[good, 0, 2] - r[good, 2, 0]) / (4 * wg),
                            (r[good, 1, 0] - r[good, 0, 1]) / (4 * wg), wg], axis=1)
    for i in np.flatnonzero(~good):
        quats[i] = matrix_to_quat(r[i])
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    return [Pose((float(p[0]), float(p[1]), float(p[2])), (float(q[0]), float(q[1]), float(q[2]), float(q[3])))
            for p, q in zip(t[:, :3, 3], quats, strict=True)]


class InterpolatedIK:
    """Straight-line hand paths by interpolated IK (implements ``CartesianPlanner``).

    Args:
        robot: The robot model (joint limits, hand_frame).
        kinematics: FK/IK of the arm.
        scene: The planning scene for the collision checks.
        step: Largest translation between consecutive waypoints (m).
        rot_step: Largest rotation between consecutive waypoints (rad); a line keeps the
            orientation, so it only matters to subclasses that also rotate.
        max_joint_step: Consistency limit: largest move of any joint between waypoints (rad).
        retry_seeds: Seeds of the second IK attempt at a step whose first attempt (one seed, at
            the extrapolated previous solution) failed.
        limit_margin: A joint within this (rad) of a limit after a failed IK is "at its limit".
        batch: Waypoints solved per batched IK call (all seeded at the last accepted solution).
    """

    def __init__(self, robot: RobotModel, kinematics: Kinematics, scene: PlanningScene, step: float = 0.01,
                 rot_step: float = 0.1, max_joint_step: float = math.pi / 6, retry_seeds: int = 4,
                 limit_margin: float = 1e-3, batch: int = 10) -> None:
        if not step > 0 or not rot_step > 0 or not max_joint_step > 0:
            raise ServiceError(f"step ({step}), rot_step ({rot_step}) and max_joint_step ({max_joint_step}) "
                               "must be positive")
        self.robot = robot
        self.kinematics = kinematics
        self.scene = scene
        self.step = step
        self.rot_step = rot_step
        self.max_joint_step = max_joint_step
        self.retry_seeds = retry_seeds
        self.limit_margin = limit_margin
        self.batch = max(1, batch)

    def _at_limit(self, q: FloatArray) -> list[str]:
        lo = q <= self.robot.lower + self.limit_margin
        hi = q >= self.robot.upper - self.limit_margin
        return [self.robot.arm_joints[i] for i in np.flatnonzero(lo | hi)]

    def _step(self, pose: Pose, qs: list[FloatArray], here: str,
              k: int) -> tuple[FloatArray | None, StopReason, str]:
        """One waypoint by IK seeded at the extrapolated previous solution, then (if that fails)
        ``retry_seeds`` seeds around the previous one; returns (q or None, reason, message)."""
        robot = self.robot
        prev = qs[-1]
        guess = np.clip(2.0 * prev - qs[-2], robot.lower, robot.upper) if len(qs) > 1 else prev
        res = self.kinematics.ik([pose], q_near=guess, num_seeds=1)
        at_limit = self._at_limit(np.asarray(res.solutions[0])) if not bool(res.converged[0]) else []
        if not bool(res.converged[0]) and self.retry_seeds > 1:
            res = self.kinematics.ik([pose], q_near=prev, num_seeds=self.retry_seeds, rng=np.random.default_rng(k))
        if not bool(res.converged[0]):
            if at_limit:
                return None, StopReason.OUT_OF_REACH, f"joint limit of {', '.join(at_limit)} reached {here}"
            return None, StopReason.UNFEASIBLE, (
                f"no IK solution {here} (position error {1e3 * float(res.position_error[0]):.1f} mm, "
                f"orientation error {float(res.orientation_error[0]):.3f} rad)")
        q = np.asarray(res.solutions[0], dtype=float)
        jump = np.abs(q - prev)
        if float(jump.max()) > self.max_joint_step:
            if at_limit:
                return None, StopReason.OUT_OF_REACH, f"joint limit of {', '.join(at_limit)} reached {here}"
            j = int(np.argmax(jump))
            return None, StopReason.UNFEASIBLE, (f"joint '{robot.arm_joints[j]}' would jump {jump[j]:.3f} rad "
                                                 f"(limit {self.max_joint_step:.3f}) {here}")
        return q, StopReason.COMPLETE, ""

    def line(self, anchor_q: FloatArray, direction: Sequence[float], distance: float, *, frame: str = "robot",
             reverse: bool = False, ctx: CollisionContext | None = None,
             fingers: Sequence[float] | None = None) -> CartesianResult:
        """Move the hand from its pose at ``anchor_q`` along ``direction`` by ``distance``.

        Args:
            anchor_q: (dof,) the configuration the line starts from (rad).
            direction: (3,) direction, normalised here; in robot_frame (``frame="robot"``,
                pre-multiplied) or in hand_frame (``frame="hand"``, post-multiplied).
            distance: Length of the line (m, >= 0).
            frame: ``"robot"`` or ``"hand"``.
            reverse: Return the path (and poses) in reverse order, ending at the anchor: the
                approach computed from the grasp back to the pregrasp.
            ctx: Allowed collisions and padding of the stage, for every waypoint.
            fingers: Finger joint positions for the collision checks.

        Returns:
            The longest valid part from the anchor: ``path`` (M, dof) with M >= 1 when the anchor
            is valid (M = 0 and reason COLLISION or OUT_OF_REACH when it is not), ``distance``
            achieved (m), the reason it stopped and a message.

        Raises:
            ServiceError: malformed arguments (shape, zero direction, negative distance, frame).
        """
        robot = self.robot
        dof = robot.dof
        q0 = np.asarray(anchor_q, dtype=float)
        if q0.shape != (dof,) or not np.all(np.isfinite(q0)):
            raise ServiceError(f"anchor_q must be a finite ({dof},) joint vector, got shape {np.shape(anchor_q)}")
        d = np.asarray(direction, dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-12:
            raise ServiceError(f"direction must be a non-zero 3-vector, got {list(np.ravel(direction))}")
        if not (math.isfinite(distance) and distance >= 0):
            raise ServiceError(f"distance must be a finite number >= 0, got {distance}")
        if frame not in FRAMES:
            raise ServiceError(f"frame must be one of 'robot', 'hand', got {frame!r}")
        d = d / np.linalg.norm(d)
        t0 = np.asarray(self.kinematics.fk(q0), dtype=float)
        if frame == "hand":
            d = t0[:3, :3] @ d

        def result(path: FloatArray, reason: StopReason, message: str, n_steps: int) -> CartesianResult:
            m = len(path)
            achieved = distance * (m - 1) / n_steps if m and n_steps else 0.0
            if reason is StopReason.COMPLETE:
                achieved = distance
            poses = _poses(np.asarray(self.kinematics.fk(path))) if m else []
            if reverse:
                path, poses = path[::-1].copy(), poses[::-1]
            if reason is not StopReason.COMPLETE:
                log.debug("interpolated IK stopped after %.3f of %.3f m: %s (%s)", achieved, distance,
                          reason.value, message)
            return CartesianResult(path=path, poses=poses, distance=float(achieved), requested=float(distance),
                                   reason=reason, message=message)

        if not robot.within_limits(q0, tol=1e-9):
            bad = [robot.arm_joints[i] for i in np.flatnonzero((q0 < robot.lower - 1e-9) | (q0 > robot.upper + 1e-9))]
            return result(np.zeros((0, dof)), StopReason.OUT_OF_REACH,
                          f"the anchor configuration is outside the joint limits of {', '.join(bad)}", 1)

        n = int(math.ceil(distance / self.step - 1e-9)) if distance > 0 else 0
        targets = np.repeat(t0[None], n + 1, axis=0)
        targets[:, :3, 3] = t0[:3, 3] + np.outer(np.linspace(0.0, distance, n + 1), d)
        quat = tuple(float(x) for x in matrix_to_quat(t0[:3, :3]))
        poses = [Pose((float(x), float(y), float(z)), quat) for x, y, z in targets[:, :3, 3]]  # type: ignore[arg-type]
        qs = [q0]
        reason, message = StopReason.COMPLETE, ""
        k = 1
        while k <= n:
            # A chunk of waypoints in one batched IK call, every one seeded at the last solution;
            # the first that fails or jumps is redone alone, stepwise, to find why it stops.
            chunk = min(self.batch, n + 1 - k)
            if chunk > 1:
                res = self.kinematics.ik(poses[k:k + chunk], q_near=qs[-1], num_seeds=1)
                sol = np.asarray(res.solutions, dtype=float)
                prev = np.vstack([qs[-1][None], sol[:-1]])
                good = np.asarray(res.converged, dtype=bool) & (np.abs(sol - prev).max(axis=1) <= self.max_joint_step)
                m = chunk if good.all() else int(np.argmin(good))
                qs.extend(sol[:m])
                k += m
                if m == chunk:
                    continue
            q, reason, message = self._step(poses[k], qs, f"at {distance * k / n:.3f} m of {distance:.3f} m", k)
            if q is None:
                break
            qs.append(q)
            k += 1
        path = np.asarray(qs)
        ok = np.atleast_1d(np.asarray(self.scene.valid(path, ctx, fingers), dtype=bool))
        if ok.shape != (len(path),):
            raise ServiceError(f"scene.valid returned shape {ok.shape} for {len(path)} configurations")
        if not ok.all():
            first = int(np.argmin(ok))
            contacts = self.scene.contacts(path[first], ctx, fingers)
            pairs = ", ".join(f"{c.a}-{c.b} ({c.distance * 1e3:.1f} mm)" for c in contacts[:5]) or "unknown contact"
            where = "the anchor" if first == 0 else f"{distance * first / max(n, 1):.3f} m of {distance:.3f} m"
            return result(path[:first], StopReason.COLLISION, f"collision at {where}: {pairs}", max(n, 1))
        return result(path, reason, message, max(n, 1))
