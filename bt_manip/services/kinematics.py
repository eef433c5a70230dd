"""Forward and inverse kinematics of the arm (compiled joint tables from the URDF, batched numpy kernels).

The kinematic chain ``robot_frame -> hand_frame`` is taken from the URDF's kinematic tree
(:class:`bt_manip.kinematic_tree.KinematicTree`: joint origins and axes in float64, exactly as the
URDF gives them) and compiled into a compact batched float64 kernel (one static transform and one
axis per arm joint) that evaluates FK, the geometric Jacobian and the IK iterations. Compiling
needs neither torch nor pytorch-kinematics. pytorch-kinematics' own batched FK/Jacobian costs ~20 ms
per call for 800 configurations on this machine (torch overhead per frame); the compiled kernel
costs ~0.5 ms, which is what makes batched IK of ~100 targets with 8 seeds take tens of
milliseconds. The pytorch-kinematics chain stays available as :attr:`TorchKinematics.chain` for
torch users (autograd, GPU), built (and torch imported) only when asked for.

IK is Levenberg-Marquardt (damping ``0.1 E + 1e-3``, after Sugihara 2011) on the geometric
Jacobian, with joint-limit projection after every step (a joint at a limit that the step pushes
further out is dropped from that step's Jacobian, so the other joints move instead of the clipped
step stalling), vectorised over every (target, seed)
problem; problems leave the batch as soon as they converge (or stall: unreachable targets). Seeds
come in two rounds (a cheap first one, then the rest for the targets it left unsolved).
Frames: every pose is ``hand_frame`` (or the given link) in ``robot_frame``; positions in metres,
angles in radians; joint vectors in ``RobotModel.arm_joints`` order.
"""

from __future__ import annotations

import contextlib
import io
import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from bt_manip.errors import ServiceError, choices_text
from bt_manip.geometry import FloatArray, Pose, quat_to_matrix
from bt_manip.kinematic_tree import FIXED, REVOLUTE, KinematicTree
from bt_manip.robot import RobotModel
from bt_manip.services.base import IKResult
from bt_manip.urdf import read_urdf

log = logging.getLogger(__name__)

#: Convergence thresholds of an IK answer (checked by FK).
POSITION_TOLERANCE = 1e-3  # m
ORIENTATION_TOLERANCE = 1e-2  # rad
#: IK iterations over which a problem must make progress (5% less error) to keep iterating.
STALL_WINDOW = 8


def _align_z(axis: FloatArray) -> FloatArray:
    """A rotation (3, 3) whose z column is the unit ``axis``."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    if np.allclose(z, [0.0, 0.0, 1.0]):
        return np.eye(3)
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def rotation_error(r_target: FloatArray, r: FloatArray) -> FloatArray:
    """Rotation vectors (..., 3) of ``r_target @ r.T`` (robot_frame), angle in [0, pi].

    Args:
        r_target: (..., 3, 3) target rotations.
        r: (..., 3, 3) current rotations.
    """
    re = r_target @ np.swapaxes(r, -1, -2)
    v = 0.5 * np.stack([re[..., 2, 1] - re[..., 1, 2], re[..., 0, 2] - re[..., 2, 0],
                        re[..., 1, 0] - re[..., 0, 1]], -1)
    s = np.linalg.norm(v, axis=-1)
    c = 0.5 * (re[..., 0, 0] + re[..., 1, 1] + re[..., 2, 2] - 1.0)
    angle = np.arctan2(s, c)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(s > 1e-9, angle / np.maximum(s, 1e-300), 1.0)
    out = v * scale[..., None]
    flip = (s <= 1e-6) & (c < 0)  # angle ~ pi: the axis from R + I
    if np.any(flip):
        b = (re[flip] + np.eye(3)) * 0.5
        idx = np.argmax(np.linalg.norm(b, axis=-2), axis=-1)
        axis = b[np.arange(len(idx)), :, idx]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        out[flip] = axis * angle[flip][..., None]
    return out


def rotation_angle(r_target: FloatArray, r: FloatArray) -> FloatArray:
    """Angles (...) in [0, pi] of the rotations between ``r_target`` and ``r`` (..., 3, 3)."""
    re = r_target @ np.swapaxes(r, -1, -2)
    s = 0.5 * np.linalg.norm(np.stack([re[..., 2, 1] - re[..., 1, 2], re[..., 0, 2] - re[..., 2, 0],
                                       re[..., 1, 0] - re[..., 0, 1]], -1), axis=-1)
    c = 0.5 * (re[..., 0, 0] + re[..., 1, 1] + re[..., 2, 2] - 1.0)
    return np.arctan2(s, c)


class TorchKinematics:
    """FK of any chain link and batched, seeded IK of ``hand_frame`` poses in ``robot_frame``.

    Args:
        robot: The robot model; its URDF must contain a serial chain from ``hand.robot_frame`` to
            ``hand.hand_frame`` whose movable joints are exactly ``robot.arm_joints`` in order.
        max_iterations: LM iterations of the second round of seeds.
        first_round_iterations: LM iterations of the first round (most targets converge there).
        first_round_seeds: Seeds of the first round without ``q_near`` (home + random ones).
        compiled: Run the IK iterations, the IK errors and FK in the compiled loops of
            :mod:`bt_manip.services.ik_kernel` (numba, loaded at the first call); False: the
            numpy reference path (the same iterations; the tests compare the two).

    Raises:
        ServiceError: the URDF's chain does not match the robot model.
    """

    def __init__(self, robot: RobotModel, max_iterations: int = 60, first_round_iterations: int = 30,
                 first_round_seeds: int = 2, compiled: bool = True) -> None:
        self.robot = robot
        self.compiled = compiled
        self.max_iterations = max_iterations
        self.first_round_iterations = first_round_iterations
        self.first_round_seeds = max(1, first_round_seeds)
        self.dof = len(robot.arm_joints)
        self.lower = np.asarray(robot.lower, dtype=float)
        self.upper = np.asarray(robot.upper, dtype=float)
        self._chain: Any = None
        self._compile()
        self._tip_joint, tail = self._tails[robot.hand.hand_frame]
        self._tip_tail = np.ascontiguousarray(tail, dtype=float)

    # ------------------------------------------------------------------ the chain and its tables
    @property
    def chain(self) -> Any:
        """The pytorch-kinematics chain ``robot_frame -> hand_frame`` (float64, CPU), built (and torch
        imported) on first use: the kernels here run on the compiled tables alone. The tests hold its
        FK equal to :meth:`fk` to float32 rounding (pytorch-kinematics keeps the origins in float32)."""
        if self._chain is None:
            self._chain = self._build_chain()
        return self._chain

    def _build_chain(self) -> Any:
        import pytorch_kinematics as pk
        import torch

        robot = self.robot
        root, tip = robot.hand.robot_frame, robot.hand.hand_frame
        noise = io.StringIO()
        try:
            with contextlib.redirect_stderr(noise), contextlib.redirect_stdout(noise):
                chain = pk.build_serial_chain_from_urdf(robot.urdf_path.read_bytes(), tip, root)
        except Exception as exc:  # pk raises bare ValueError/KeyError for unknown frames
            raise ServiceError(f"cannot build the kinematic chain {root} -> {tip} from "
                               f"{robot.urdf_path.name}: {exc}") from exc
        if noise.getvalue():
            log.debug("URDF parser output: %s", noise.getvalue().strip())
        chain = chain.to(dtype=torch.float64, device="cpu")
        names = tuple(chain.get_joint_parameter_names())
        if names != tuple(robot.arm_joints):
            raise ServiceError(f"the chain {root} -> {tip} of {robot.urdf_path.name} has the movable "
                               f"joints {list(names)}, but the robot's arm_joints are {list(robot.arm_joints)}")
        return chain

    def _compile(self) -> None:
        """Compile the chain ``robot_frame -> hand_frame`` of the URDF's kinematic tree
        (:class:`~bt_manip.kinematic_tree.KinematicTree`, float64 from the URDF) into the kernels' tables.

        Each joint frame is re-expressed with its z along the joint axis (frame' = frame @ align),
        so a joint is a static transform S[i] followed by a rotation about z; every fixed frame is
        composed into S. A link is (index of the last joint before it, or -1, and a tail transform
        from that joint's frame').
        """
        robot = self.robot
        root, tip = robot.hand.robot_frame, robot.hand.hand_frame
        tree = KinematicTree.from_urdf(read_urdf(robot.urdf_path))
        pos = {n: k for k, n in enumerate(tree.links)}
        path = [pos[tip]] if tip in pos else []
        while path and path[-1] != pos.get(root, -2) and tree.parent[path[-1]] >= 0:
            path.append(int(tree.parent[path[-1]]))
        if root not in pos or not path or path[-1] != pos[root]:
            missing = [f for f in (root, tip) if f not in pos]
            why = (f"no link {choices_text(missing)}; links: {choices_text(tree.links)}" if missing
                   else f"'{root}' is not an ancestor of '{tip}'")
            raise ServiceError(f"cannot build the kinematic chain {root} -> {tip} from {robot.urdf_path.name}: {why}")
        path.reverse()
        names = [tree.joints[k] for k in path[1:] if tree.jtype[k] != FIXED]
        if names != list(robot.arm_joints):
            raise ServiceError(f"the chain {root} -> {tip} of {robot.urdf_path.name} has the movable "
                               f"joints {names}, but the robot's arm_joints are {list(robot.arm_joints)}")
        static: list[FloatArray] = []
        tails: dict[str, tuple[int, FloatArray]] = {root: (-1, np.eye(4))}
        acc = np.eye(4)
        prev_align_t = np.eye(4)
        joint = -1
        for k in path[1:]:
            acc = acc @ tree.const[k]
            if tree.jtype[k] == REVOLUTE:
                align = np.eye(4)
                align[:3, :3] = _align_z(tree.axis[k])
                static.append(prev_align_t @ acc @ align)
                prev_align_t = align.T.copy()
                acc = np.eye(4)
                joint += 1
            elif tree.jtype[k] != FIXED:
                raise ServiceError(f"joint '{tree.joints[k]}' of the arm chain is prismatic; only revolute "
                                   "and fixed joints are supported")
            tails[tree.links[k]] = (joint, prev_align_t @ acc if joint >= 0 else acc.copy())
        self._static = np.ascontiguousarray(np.stack(static), dtype=float)  # (dof, 4, 4)
        self._tails = tails

    # ------------------------------------------------------------------ kernels
    @property
    def link_names(self) -> list[str]:
        """The links of the chain, root first."""
        return list(self._tails)

    def _joint_frames(self, q: FloatArray) -> FloatArray:
        """(B, dof, 4, 4): each joint's frame' (z along its axis, after its rotation), for q (B, dof)."""
        s, c = np.sin(q)[..., None], np.cos(q)[..., None]
        st = self._static
        local = np.empty((q.shape[0], self.dof, 4, 4))
        local[..., 0] = c * st[:, :, 0] + s * st[:, :, 1]
        local[..., 1] = c * st[:, :, 1] - s * st[:, :, 0]
        local[..., 2:] = st[:, :, 2:]
        out = np.empty_like(local)
        t = local[:, 0]
        out[:, 0] = t
        for i in range(1, self.dof):
            t = t @ local[:, i]
            out[:, i] = t
        return out

    def _tip_and_jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """hand_frame poses (B, 4, 4) and geometric Jacobians (B, 6, dof) in robot_frame."""
        frames = self._joint_frames(q)
        tip = frames[:, self._tip_joint] @ self._tip_tail
        z = frames[:, :, :3, 2]  # (B, dof, 3)
        r = tip[:, None, :3, 3] - frames[:, :, :3, 3]
        jac = np.empty((q.shape[0], 6, self.dof))
        zx, zy, zz = z[..., 0], z[..., 1], z[..., 2]
        rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
        jac[:, 0] = zy * rz - zz * ry  # z x r, written out (np.cross costs more than the FK here)
        jac[:, 1] = zz * rx - zx * rz
        jac[:, 2] = zx * ry - zy * rx
        jac[:, 3] = zx
        jac[:, 4] = zy
        jac[:, 5] = zz
        return tip, jac

    def _tip(self, q: FloatArray) -> FloatArray:
        frames = self._joint_frames(q)
        return frames[:, self._tip_joint] @ self._tip_tail

    # ------------------------------------------------------------------ FK
    def fk(self, q: FloatArray, link: str | None = None) -> FloatArray:
        """Pose of a chain link in robot_frame.

        Args:
            q: (dof,) or (N, dof) joint positions (rad).
            link: A link of the chain ``robot_frame -> hand_frame``; ``None`` is ``hand_frame``.

        Returns:
            (4, 4) for q (dof,), (N, 4, 4) for q (N, dof).

        Raises:
            ServiceError: an unknown link or a wrong shape.
        """
        name = self.robot.hand.hand_frame if link is None else link
        if name not in self._tails:
            raise ServiceError(f"link '{name}' is not on the arm chain; chain links: {choices_text(self._tails)}")
        qa = np.asarray(q, dtype=float)
        single = qa.ndim == 1
        qa = np.atleast_2d(qa)
        if qa.ndim != 2 or qa.shape[1] != self.dof:
            raise ServiceError(f"q must have shape ({self.dof},) or (N, {self.dof}), got {np.shape(q)}")
        j, tail = self._tails[name]
        if j < 0:
            out = np.broadcast_to(tail, (qa.shape[0], 4, 4)).copy()
        elif self.compiled:
            from bt_manip.services import ik_kernel

            out = ik_kernel.tips(np.ascontiguousarray(qa), self._static, j, tail)
        else:
            out = self._joint_frames(qa)[:, j] @ tail
        return out[0] if single else out

    # ------------------------------------------------------------------ IK
    def _targets(self, targets: Sequence[Pose] | FloatArray) -> FloatArray:
        if isinstance(targets, np.ndarray):
            t = np.asarray(targets, dtype=float)
            t = t[None] if t.ndim == 2 else t
            if t.ndim != 3 or t.shape[1:] != (4, 4):
                raise ServiceError(f"targets must be Poses or (N, 4, 4) matrices, got shape {t.shape}")
            return t
        if isinstance(targets, Pose):
            targets = [targets]
        if not len(targets):
            return np.zeros((0, 4, 4))
        out = np.zeros((len(targets), 4, 4))
        out[:, :3, :3] = quat_to_matrix(np.array([p.orientation for p in targets], dtype=float))
        out[:, :3, 3] = np.array([p.position for p in targets], dtype=float)
        out[:, 3, 3] = 1.0
        return out

    def _solve(self, target: FloatArray, q0: FloatArray, group: np.ndarray | None,
               max_iterations: int) -> FloatArray:
        """LM iterations for P problems (target (P, 4, 4), seeds q0 (P, dof)); returns q (P, dof).
        See :meth:`_solve_numpy`; with ``compiled``, :func:`ik_kernel.solve` (the same iterations)."""
        if not self.compiled:
            return self._solve_numpy(target, q0, group, max_iterations)
        from bt_manip.services import ik_kernel

        g = np.zeros(len(q0), dtype=np.int64) if group is None else np.ascontiguousarray(group, dtype=np.int64)
        return ik_kernel.solve(np.ascontiguousarray(target, dtype=float), np.ascontiguousarray(q0, dtype=float), g,
                               group is not None, int(max_iterations), self._static, self._tip_joint,
                               self._tip_tail, self.lower, self.upper, 0.1 * POSITION_TOLERANCE,
                               0.1 * ORIENTATION_TOLERANCE, STALL_WINDOW)

    def _solve_numpy(self, target: FloatArray, q0: FloatArray, group: np.ndarray | None,
                     max_iterations: int) -> FloatArray:
        """LM iterations for P problems (target (P, 4, 4), seeds q0 (P, dof)); returns q (P, dof).

        ``group`` (P,) ints: problems of one group stop as soon as one of them converges.
        A problem whose error has not dropped by 5% over the last ``STALL_WINDOW`` iterations is
        stuck (an unreachable target, a joint limit, a local minimum) and stops too.
        """
        q = q0.copy()
        active = np.arange(len(q))
        snapshot = np.full(len(q), np.inf)
        tol_p, tol_r = 0.1 * POSITION_TOLERANCE, 0.1 * ORIENTATION_TOLERANCE
        for it in range(max_iterations):
            if not len(active):
                break
            qa = q[active]
            tip, jac = self._tip_and_jacobian(qa)
            tg = target[active]
            ep = tg[:, :3, 3] - tip[:, :3, 3]
            er = rotation_error(tg[:, :3, :3], tip[:, :3, :3])
            done = (np.linalg.norm(ep, axis=1) <= tol_p) & (np.linalg.norm(er, axis=1) <= tol_r)
            if np.any(done):
                if group is not None:
                    finished = np.isin(group[active], group[active[done]])
                else:
                    finished = done
                keep = ~finished
                active, qa, jac, ep, er = active[keep], qa[keep], jac[keep], ep[keep], er[keep]
                if not len(active):
                    break
            e = np.concatenate([ep, er], axis=1)  # (B, 6)
            energy = 0.5 * np.einsum("bi,bi->b", e, e)
            if it and it % STALL_WINDOW == 0:
                moving = energy < 0.95 * snapshot[active]
                if not moving.all():
                    active, qa, jac, e, energy = active[moving], qa[moving], jac[moving], e[moving], energy[moving]
                    if not len(active):
                        break
                snapshot[active] = energy
            # (J^T J + l I)^-1 J^T e  ==  J^T (J J^T + l I)^-1 e: a 6x6 solve per problem
            damping = (0.1 * energy + 1e-3)[:, None, None] * np.eye(6)
            dq = self._lm_step(jac, e, damping)
            # A joint at a limit that the step pushes further out is dropped from the Jacobian and
            # the step is recomputed without it (active set): the other joints take over instead
            # of the clipped step stalling at the limit.
            blocked = ((qa <= self.lower + 1e-9) & (dq < 0.0)) | ((qa >= self.upper - 1e-9) & (dq > 0.0))
            rows = np.flatnonzero(blocked.any(axis=1))
            if len(rows):
                jb = jac[rows] * ~blocked[rows][:, None, :]
                dq[rows] = self._lm_step(jb, e[rows], damping[rows])
            big = np.max(np.abs(dq), axis=1)
            dq *= np.minimum(1.0, 1.0 / np.maximum(big, 1e-12))[:, None]
            q[active] = np.clip(qa + dq, self.lower, self.upper)
        return q

    @staticmethod
    def _lm_step(jac: FloatArray, e: FloatArray, damping: FloatArray) -> FloatArray:
        """Damped least-squares steps (B, dof): ``J^T (J J^T + D)^-1 e`` for J (B, 6, dof), e (B, 6)."""
        jt = jac.transpose(0, 2, 1)
        return (jt @ np.linalg.solve(jac @ jt + damping, e[..., None]))[..., 0]

    def _errors(self, target: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.compiled:
            from bt_manip.services import ik_kernel

            return ik_kernel.errors(np.ascontiguousarray(target, dtype=float), np.ascontiguousarray(q, dtype=float),
                                    self._static, self._tip_joint, self._tip_tail)
        tip = self._tip(q)
        return (np.linalg.norm(target[:, :3, 3] - tip[:, :3, 3], axis=1),
                rotation_angle(target[:, :3, :3], tip[:, :3, :3]))

    def ik(self, targets: Sequence[Pose] | FloatArray, q_near: FloatArray | None = None, num_seeds: int = 8,
           rng: np.random.Generator | None = None) -> IKResult:
        """Batched IK of ``hand_frame`` poses in robot_frame, within the joint limits.

        Seeds: without ``q_near``, the robot's home configuration and ``num_seeds - 1`` uniform
        random configurations per target, solved together; a target stops at its first converged
        seed. With ``q_near`` (dof,) or (N, dof), the seed at ``q_near`` is solved first; the
        targets it does not solve get ``num_seeds - 1`` seeds perturbed around ``q_near``
        (normal, 0.4 rad), and the converged one closest to ``q_near`` (L2) is kept.

        Args:
            targets: N target poses (or an (N, 4, 4) / (4, 4) array of matrices).
            q_near: Configuration(s) to stay near.
            num_seeds: Seeds per target (>= 1).
            rng: Source of the random seeds; ``None`` means ``default_rng(0)`` (deterministic).

        Returns:
            The :class:`IKResult`; unreachable targets have ``converged`` False (no exception).
        """
        target = self._targets(targets)
        n = target.shape[0]
        if num_seeds < 1:
            raise ServiceError(f"num_seeds must be >= 1, got {num_seeds}")
        rng = np.random.default_rng(0) if rng is None else rng
        dof = self.dof
        if n == 0:
            z = np.zeros(0)
            return IKResult(np.zeros((0, dof)), np.zeros(0, dtype=bool), z, z.copy())
        seeds = np.empty((n, num_seeds, dof))
        if q_near is None:
            near = None
            seeds[:, 0] = np.clip(self.robot.home, self.lower, self.upper)
            seeds[:, 1:] = rng.uniform(self.lower, self.upper, size=(n, num_seeds - 1, dof))
            rounds = [range(0, min(self.first_round_seeds, num_seeds)), range(self.first_round_seeds, num_seeds)]
        else:
            near = np.asarray(q_near, dtype=float)
            near = np.broadcast_to(near, (n, dof)) if near.ndim == 1 else near
            if near.shape != (n, dof):
                raise ServiceError(f"q_near must have shape ({dof},) or ({n}, {dof}), got {np.shape(q_near)}")
            seeds[:, 0] = near
            seeds[:, 1:] = near[:, None] + rng.normal(0.0, 0.4, size=(n, num_seeds - 1, dof))
            seeds = np.clip(seeds, self.lower, self.upper)
            rounds = [range(0, 1), range(1, num_seeds)]
        sol = seeds.copy()
        pe, re = np.full((n, num_seeds), np.inf), np.full((n, num_seeds), np.inf)
        solved = np.zeros(n, dtype=bool)
        for i, r in enumerate(rounds):
            todo = np.flatnonzero(~solved)
            if not len(r) or not len(todo):
                continue
            cols = np.asarray(r)
            k = len(cols)
            tgt = np.repeat(target[todo], k, axis=0)
            # Without q_near any converged seed will do: a target stops at its first one.
            group = np.repeat(todo, k) if near is None else None
            iters = self.first_round_iterations if i == 0 else self.max_iterations
            out = self._solve(tgt, seeds[todo][:, cols].reshape(-1, dof), group, iters)
            p2, r2 = self._errors(tgt, out)
            sol[todo[:, None], cols] = out.reshape(len(todo), k, dof)
            pe[todo[:, None], cols] = p2.reshape(len(todo), k)
            re[todo[:, None], cols] = r2.reshape(len(todo), k)
            conv_r = (pe <= POSITION_TOLERANCE) & (re <= ORIENTATION_TOLERANCE)
            solved = np.any(conv_r, axis=1)
        conv = (pe <= POSITION_TOLERANCE) & (re <= ORIENTATION_TOLERANCE)
        miss = 1e6 + pe + 0.1 * re
        if near is None:
            score = np.where(conv, pe + 0.1 * re, miss)
        else:
            score = np.where(conv, np.linalg.norm(sol - near[:, None], axis=2), miss)
        best = np.argmin(score, axis=1)
        idx = np.arange(n)
        return IKResult(solutions=sol[idx, best].copy(), converged=conv[idx, best].copy(),
                        position_error=pe[idx, best].copy(), orientation_error=re[idx, best].copy())

    def __repr__(self) -> str:
        return f"TorchKinematics({self.robot.name}: {self.robot.hand.robot_frame} -> {self.robot.hand.hand_frame})"

