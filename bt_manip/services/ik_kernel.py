"""Compiled (numba) Levenberg-Marquardt IK iterations of :class:`~bt_manip.services.kinematics.TorchKinematics`.

The same iterations as the numpy path (:meth:`TorchKinematics._solve_numpy`): forward kinematics
from the compiled chain tables (each joint a static transform then a rotation about z), the
geometric Jacobian, the rotation-vector error, damped least squares with damping
``0.1 E + 1e-3`` (a 6 x 6 Cholesky solve), the joint-limit active set, the step scaled to at most
1 rad per joint, clipping; problems leave when they converge (a group with its first converged
member) or stall. The numpy path's per-call overhead, which dominated IK of a few hundred problems
(tens of numpy calls per iteration), is gone; the answers agree to rounding (the tests compare).

All arrays are float64 / int64, C-contiguous.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _frames(q: np.ndarray, p: int, static: np.ndarray, L: np.ndarray, F: np.ndarray) -> None:  # pragma: no cover
    """F (dof, 3, 4): each joint's frame' (z along its axis, after its rotation) for q[p]; L (3, 4)
    scratch. Joint i's local transform is ``static[i] @ Rz(q[p, i])`` (rigid)."""
    dof = static.shape[0]
    for i in range(dof):
        s, c = math.sin(q[p, i]), math.cos(q[p, i])
        for r in range(3):
            L[r, 0] = c * static[i, r, 0] + s * static[i, r, 1]
            L[r, 1] = c * static[i, r, 1] - s * static[i, r, 0]
            L[r, 2] = static[i, r, 2]
            L[r, 3] = static[i, r, 3]
        if i == 0:
            for r in range(3):
                for col in range(4):
                    F[0, r, col] = L[r, col]
            continue
        for r in range(3):
            a0, a1, a2 = F[i - 1, r, 0], F[i - 1, r, 1], F[i - 1, r, 2]
            for col in range(4):
                F[i, r, col] = a0 * L[0, col] + a1 * L[1, col] + a2 * L[2, col]
            F[i, r, 3] += F[i - 1, r, 3]


@njit(cache=True, inline="always")
def _tip(F: np.ndarray, tip_joint: int, tail: np.ndarray, tip: np.ndarray) -> None:  # pragma: no cover
    """tip (3, 4) = F[tip_joint] @ tail."""
    for r in range(3):
        a0, a1, a2 = F[tip_joint, r, 0], F[tip_joint, r, 1], F[tip_joint, r, 2]
        for col in range(4):
            tip[r, col] = a0 * tail[0, col] + a1 * tail[1, col] + a2 * tail[2, col]
        tip[r, 3] += F[tip_joint, r, 3]


@njit(cache=True, inline="always")
def _error(tg: np.ndarray, p: int, tip: np.ndarray, e: np.ndarray, re: np.ndarray) -> tuple[float, float]:  # pragma: no cover
    """e (6,): position error and rotation vector of ``tg[p]_R @ tip_R^T`` (re (3, 3) scratch);
    returns their norms."""
    for r in range(3):
        e[r] = tg[p, r, 3] - tip[r, 3]
    for r in range(3):
        for col in range(3):
            re[r, col] = tg[p, r, 0] * tip[col, 0] + tg[p, r, 1] * tip[col, 1] + tg[p, r, 2] * tip[col, 2]
    v0 = 0.5 * (re[2, 1] - re[1, 2])
    v1 = 0.5 * (re[0, 2] - re[2, 0])
    v2 = 0.5 * (re[1, 0] - re[0, 1])
    s = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    c = 0.5 * (re[0, 0] + re[1, 1] + re[2, 2] - 1.0)
    angle = math.atan2(s, c)
    scale = angle / s if s > 1e-9 else 1.0
    e[3], e[4], e[5] = v0 * scale, v1 * scale, v2 * scale
    if s <= 1e-6 and c < 0.0:  # angle ~ pi: the axis from (R + I) / 2, its largest column
        best, bn = 0, -1.0
        for col in range(3):
            n2 = 0.0
            for r in range(3):
                b = 0.5 * (re[r, col] + (1.0 if r == col else 0.0))
                n2 += b * b
            if n2 > bn:
                best, bn = col, n2
        nrm = math.sqrt(bn)
        for r in range(3):
            e[3 + r] = 0.5 * (re[r, best] + (1.0 if r == best else 0.0)) / nrm * angle
    ep = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    er = math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
    return ep, er


@njit(cache=True, inline="always")
def _jacobian(F: np.ndarray, tip: np.ndarray, J: np.ndarray) -> None:  # pragma: no cover - compiled
    """J (6, dof): geometric Jacobian (z_i x (tip - o_i); z_i)."""
    for i in range(F.shape[0]):
        zx, zy, zz = F[i, 0, 2], F[i, 1, 2], F[i, 2, 2]
        rx, ry, rz = tip[0, 3] - F[i, 0, 3], tip[1, 3] - F[i, 1, 3], tip[2, 3] - F[i, 2, 3]
        J[0, i] = zy * rz - zz * ry
        J[1, i] = zz * rx - zx * rz
        J[2, i] = zx * ry - zy * rx
        J[3, i] = zx
        J[4, i] = zy
        J[5, i] = zz


@njit(cache=True, inline="always")
def _lm_step(J: np.ndarray, e: np.ndarray, lam: float, mask: np.ndarray, A: np.ndarray, x: np.ndarray,
             dq: np.ndarray) -> None:  # pragma: no cover - compiled
    """dq = Jm^T (Jm Jm^T + lam I)^-1 e, Jm = J with the columns where ``mask`` is 0 zeroed."""
    dof = J.shape[1]
    for r in range(6):
        for col in range(r + 1):
            acc = 0.0
            for k in range(dof):
                if mask[k]:
                    acc += J[r, k] * J[col, k]
            A[r, col] = acc
        A[r, r] += lam
    # Cholesky A = L L^T in place (lower triangle), then forward / back substitution
    for j in range(6):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        d = math.sqrt(d)
        A[j, j] = d
        for r in range(j + 1, 6):
            acc = A[r, j]
            for k in range(j):
                acc -= A[r, k] * A[j, k]
            A[r, j] = acc / d
    for r in range(6):
        acc = e[r]
        for k in range(r):
            acc -= A[r, k] * x[k]
        x[r] = acc / A[r, r]
    for r in range(5, -1, -1):
        acc = x[r]
        for k in range(r + 1, 6):
            acc -= A[k, r] * x[k]
        x[r] = acc / A[r, r]
    for k in range(dof):
        acc = 0.0
        if mask[k]:
            for r in range(6):
                acc += J[r, k] * x[r]
        dq[k] = acc


@njit(cache=True)
def solve(target: np.ndarray, q0: np.ndarray, group: np.ndarray, use_group: bool, max_iterations: int,
          static: np.ndarray, tip_joint: int, tail: np.ndarray, lower: np.ndarray, upper: np.ndarray,
          tol_p: float, tol_r: float, stall_window: int) -> np.ndarray:  # pragma: no cover - compiled
    """LM iterations for P problems (target (P, 4, 4), seeds q0 (P, dof)); returns q (P, dof).

    ``group`` (P,) ints in [0, G) (``use_group``): the problems of a group stop as soon as one of
    them converges. A problem whose error has not dropped by 5% over the last ``stall_window``
    iterations stops. The iterations run in lockstep over the problems, as the numpy path's.
    """
    P, dof = q0.shape
    q = q0.copy()
    active = np.ones(P, dtype=np.bool_)
    snapshot = np.full(P, np.inf)
    G = 0
    if use_group:
        for p in range(P):
            G = max(G, group[p] + 1)
    finished = np.zeros(max(G, 1), dtype=np.bool_)
    done = np.zeros(P, dtype=np.bool_)
    E = np.empty((P, 6))
    Jall = np.empty((P, 6, dof))
    F = np.empty((dof, 3, 4))
    L = np.empty((3, 4))
    R = np.empty((3, 3))
    tip = np.empty((3, 4))
    A = np.empty((6, 6))
    x = np.empty(6)
    dq = np.empty(dof)
    ones = np.ones(dof, dtype=np.bool_)
    mask = np.empty(dof, dtype=np.bool_)
    n_active = P
    for it in range(max_iterations):
        if n_active == 0:
            break
        any_done = False
        for p in range(P):
            if not active[p]:
                continue
            _frames(q, p, static, L, F)
            _tip(F, tip_joint, tail, tip)
            _jacobian(F, tip, Jall[p])
            ep, er = _error(target, p, tip, E[p], R)
            done[p] = ep <= tol_p and er <= tol_r
            if done[p]:
                any_done = True
                if use_group:
                    finished[group[p]] = True
        if any_done:
            for p in range(P):
                if active[p] and (done[p] or (use_group and finished[group[p]])):
                    active[p] = False
                    n_active -= 1
            if n_active == 0:
                break
        stall = it > 0 and it % stall_window == 0
        for p in range(P):
            if not active[p]:
                continue
            e = E[p]
            energy = 0.0
            for r in range(6):
                energy += e[r] * e[r]
            energy *= 0.5
            if stall:
                if not energy < 0.95 * snapshot[p]:
                    active[p] = False
                    n_active -= 1
                    continue
                snapshot[p] = energy
            lam = 0.1 * energy + 1e-3
            J = Jall[p]
            _lm_step(J, e, lam, ones, A, x, dq)
            blocked = False
            for k in range(dof):
                b = (q[p, k] <= lower[k] + 1e-9 and dq[k] < 0.0) or (q[p, k] >= upper[k] - 1e-9 and dq[k] > 0.0)
                mask[k] = not b
                blocked = blocked or b
            if blocked:
                _lm_step(J, e, lam, mask, A, x, dq)
            big = 0.0
            for k in range(dof):
                big = max(big, abs(dq[k]))
            f = min(1.0, 1.0 / max(big, 1e-12))
            for k in range(dof):
                q[p, k] = min(max(q[p, k] + dq[k] * f, lower[k]), upper[k])
    return q


@njit(cache=True)
def errors(target: np.ndarray, q: np.ndarray, static: np.ndarray, tip_joint: int,
           tail: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Position (m) and angle (rad) errors (P,) of q (P, dof) against target (P, 4, 4)."""
    P, dof = q.shape
    pe = np.empty(P)
    re = np.empty(P)
    F = np.empty((dof, 3, 4))
    L = np.empty((3, 4))
    R = np.empty((3, 3))
    tip = np.empty((3, 4))
    e = np.empty(6)
    for p in range(P):
        _frames(q, p, static, L, F)
        _tip(F, tip_joint, tail, tip)
        pe[p], re[p] = _error(target, p, tip, e, R)
    return pe, re


@njit(cache=True)
def tips(q: np.ndarray, static: np.ndarray, joint: int, tail: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Poses (P, 4, 4) of the link at (``joint``, ``tail``) for q (P, dof)."""
    P, dof = q.shape
    out = np.zeros((P, 4, 4))
    F = np.empty((dof, 3, 4))
    L = np.empty((3, 4))
    tip = np.empty((3, 4))
    for p in range(P):
        _frames(q, p, static, L, F)
        _tip(F, joint, tail, tip)
        for r in range(3):
            for col in range(4):
                out[p, r, col] = tip[r, col]
        out[p, 3, 3] = 1.0
    return out
