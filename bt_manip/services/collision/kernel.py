"""Compiled (numba) broad phase and contact proofs of the planning scene.

One call classifies a batch of arm configurations, each as *free* (every checked pair proven
apart), *in contact* (a proof: a grid cell in contact, or an inner sphere of a link closer than
the padding to a primitive object or to an inner sphere of the other link of a self pair) or
*undecided* (some pairs may touch: the caller asks pybullet about exactly those pairs).

The tests are the ones :class:`~bt_manip.services.collision.PybulletPlanningScene` runs in
numpy (forward kinematics from the URDF's joint origins, the self-pair grids, the volumes' world
AABBs, the slab boxes' AABBs and separating-axis test, the inner-sphere proofs), per
configuration in a compiled loop: the per-call overhead of numpy, which dominated the cost of a
motion check (a few tens of states), is gone. Every verdict is a proof, so answers are the same
as the numpy path's; the tests compare the two.

All arrays are float64 / int64 / bool, C-contiguous; shapes are given in :func:`classify`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: ``classify`` verdicts per configuration.
FREE = 0
CONTACT = 1
UNDECIDED = 2
UNCHECKED = 3  # with ``stop``: not looked at after the first contact


@njit(cache=True, inline="always")
def _mul(T: np.ndarray, a: int, B: np.ndarray, out: int) -> None:  # pragma: no cover - compiled
    """T[out] = T[a] @ B for 4 x 4 rigid transforms (last row 0 0 0 1). Indices, not views:
    a view costs a reference count in the compiled loop."""
    for i in range(3):
        t0, t1, t2 = T[a, i, 0], T[a, i, 1], T[a, i, 2]
        for j in range(4):
            T[out, i, j] = t0 * B[0, j] + t1 * B[1, j] + t2 * B[2, j]
        T[out, i, 3] += T[a, i, 3]
    T[out, 3, 0] = 0.0
    T[out, 3, 1] = 0.0
    T[out, 3, 2] = 0.0
    T[out, 3, 3] = 1.0


@njit(cache=True, inline="always")
def fk(qj: np.ndarray, base: np.ndarray, parent: np.ndarray, const: np.ndarray, jtype: np.ndarray,
        slot: np.ndarray, axis: np.ndarray, T: np.ndarray, local: np.ndarray) -> None:  # pragma: no cover
    """Link frames T (L, 4, 4) in the world for movable-joint values ``qj``: the compiled form of
    :meth:`bt_manip.kinematic_tree.KinematicTree.fk` on its tables (``KinematicTree.kernel_tables``).

    ``jtype``: 0 fixed, 1 revolute (rotation by ``qj[slot]`` about ``axis``, in the joint frame),
    2 prismatic (translation by ``qj[slot]`` along ``axis``, expressed in the parent frame).
    """
    L = parent.shape[0]
    for i in range(4):
        for j in range(4):
            T[0, i, j] = base[i, j]
    for k in range(1, L):
        for i in range(4):
            for j in range(4):
                local[i, j] = const[k, i, j]
        jt = jtype[k]
        if jt == 1:
            th = qj[slot[k]]
            s, c = math.sin(th), 1.0 - math.cos(th)
            x, y, z = axis[k, 0], axis[k, 1], axis[k, 2]
            # Rodrigues: I + s K + c K^2 with K = [axis]x
            R00, R01, R02 = 1.0 - c * (y * y + z * z), -s * z + c * x * y, s * y + c * x * z
            R10, R11, R12 = s * z + c * x * y, 1.0 - c * (x * x + z * z), -s * x + c * y * z
            R20, R21, R22 = -s * y + c * x * z, s * x + c * y * z, 1.0 - c * (x * x + y * y)
            for i in range(3):
                a0, a1, a2 = const[k, i, 0], const[k, i, 1], const[k, i, 2]
                local[i, 0] = a0 * R00 + a1 * R10 + a2 * R20
                local[i, 1] = a0 * R01 + a1 * R11 + a2 * R21
                local[i, 2] = a0 * R02 + a1 * R12 + a2 * R22
        elif jt == 2:
            d = qj[slot[k]]
            for i in range(3):
                local[i, 3] += axis[k, i] * d
        _mul(T, parent[k], local, k)


@njit(cache=True, inline="always")
def _place(T: np.ndarray, k: int, Rl: np.ndarray, cl: np.ndarray, b: int, R: np.ndarray,
           C: np.ndarray) -> None:  # pragma: no cover - compiled
    """World rotation R[b] = T[k]_R @ Rl[b] and centre C[b] = T[k]_p + T[k]_R @ cl[b] of a box
    fixed in link frame T[k]."""
    for i in range(3):
        t0, t1, t2 = T[k, i, 0], T[k, i, 1], T[k, i, 2]
        for j in range(3):
            R[b, i, j] = t0 * Rl[b, 0, j] + t1 * Rl[b, 1, j] + t2 * Rl[b, 2, j]
        C[b, i] = T[k, i, 3] + t0 * cl[b, 0] + t1 * cl[b, 1] + t2 * cl[b, 2]


@njit(cache=True, inline="always")
def _point_d2(kind: int, R: np.ndarray, p: np.ndarray, dims: np.ndarray, o: int, c: np.ndarray,
              s: int) -> float:  # pragma: no cover - compiled
    """Squared distance from world point c[s] to primitive o (0 box, 1 cylinder along z, 2 sphere)."""
    x0, x1, x2 = c[s, 0] - p[o, 0], c[s, 1] - p[o, 1], c[s, 2] - p[o, 2]
    lx = R[o, 0, 0] * x0 + R[o, 1, 0] * x1 + R[o, 2, 0] * x2
    ly = R[o, 0, 1] * x0 + R[o, 1, 1] * x1 + R[o, 2, 1] * x2
    lz = R[o, 0, 2] * x0 + R[o, 1, 2] * x1 + R[o, 2, 2] * x2
    if kind == 0:
        qx = max(abs(lx) - dims[o, 0], 0.0)
        qy = max(abs(ly) - dims[o, 1], 0.0)
        qz = max(abs(lz) - dims[o, 2], 0.0)
        return qx * qx + qy * qy + qz * qz
    if kind == 1:
        radial = max(math.sqrt(lx * lx + ly * ly) - dims[o, 0], 0.0)
        axial = max(abs(lz) - dims[o, 2], 0.0)
        return radial * radial + axial * axial
    r = max(math.sqrt(lx * lx + ly * ly + lz * lz) - dims[o, 0], 0.0)
    return r * r


@njit(cache=True, inline="always")
def _apart(Ca: np.ndarray, Ea: np.ndarray, a: int, Cb: np.ndarray, Eb: np.ndarray, b: int,
           grow: float) -> bool:  # pragma: no cover - compiled
    """Whether world AABBs a and b (centres, half extents) are more than ``grow`` apart on an axis."""
    for i in range(3):
        if abs(Ca[a, i] - Cb[b, i]) - Ea[a, i] - Eb[b, i] > grow:
            return True
    return False


@njit(cache=True, inline="always")
def _overlap(Ra: np.ndarray, Ca: np.ndarray, Ha: np.ndarray, a: int, grow: float, Rb: np.ndarray,
             Cb: np.ndarray, Hb: np.ndarray, b: int, A: np.ndarray, d: np.ndarray) -> bool:  # pragma: no cover
    """Separating-axis test on the 6 face axes of boxes a and b; a grown by ``grow``. True = may
    overlap. ``A`` (3, 3) and ``d`` (3,) are scratch."""
    for i in range(3):
        d[i] = Cb[b, i] - Ca[a, i]
        for j in range(3):
            A[i, j] = abs(Ra[a, 0, i] * Rb[b, 0, j] + Ra[a, 1, i] * Rb[b, 1, j] + Ra[a, 2, i] * Rb[b, 2, j]) + 1e-9
    for i in range(3):  # a's axes
        t = Ra[a, 0, i] * d[0] + Ra[a, 1, i] * d[1] + Ra[a, 2, i] * d[2]
        if abs(t) > Ha[a, i] + grow + A[i, 0] * Hb[b, 0] + A[i, 1] * Hb[b, 1] + A[i, 2] * Hb[b, 2]:
            return False
    for j in range(3):  # b's axes
        t = Rb[b, 0, j] * d[0] + Rb[b, 1, j] * d[1] + Rb[b, 2, j] * d[2]
        r = Hb[b, j] + A[0, j] * (Ha[a, 0] + grow) + A[1, j] * (Ha[a, 1] + grow) + A[2, j] * (Ha[a, 2] + grow)
        if abs(t) > r:
            return False
    return True


@njit(cache=True, inline="always")
def _hull_apart(T: np.ndarray, k: int, pts: np.ndarray, h0: int, h1: int, R: np.ndarray, p: np.ndarray,
                dims: np.ndarray, o: int, grow: float, axial_only: bool) -> bool:  # pragma: no cover - compiled
    """Whether the points ``pts[h0:h1]`` (the link's hull, link frame ``T[k]``) lie more than
    ``grow`` outside a face of primitive ``o`` (a box; ``axial_only``: a cylinder's caps), on one of
    its face axes: a proof that the link and the primitive are apart."""
    for j in range(2 if axial_only else 0, 3):
        ax, ay, az = R[o, 0, j], R[o, 1, j], R[o, 2, j]
        ux = T[k, 0, 0] * ax + T[k, 1, 0] * ay + T[k, 2, 0] * az
        uy = T[k, 0, 1] * ax + T[k, 1, 1] * ay + T[k, 2, 1] * az
        uz = T[k, 0, 2] * ax + T[k, 1, 2] * ay + T[k, 2, 2] * az
        off = ax * (T[k, 0, 3] - p[o, 0]) + ay * (T[k, 1, 3] - p[o, 1]) + az * (T[k, 2, 3] - p[o, 2])
        lo, hi = math.inf, -math.inf
        for i in range(h0, h1):
            t = ux * pts[i, 0] + uy * pts[i, 1] + uz * pts[i, 2]
            if t < lo:
                lo = t
            if t > hi:
                hi = t
        d = dims[o, j] + grow
        if lo + off > d or hi + off < -d:
            return True
    return False


@njit(cache=True, inline="always")
def _sphere(T: np.ndarray, s: int, n: int, sph_at: np.ndarray, sph_owner: np.ndarray, sph_cen: np.ndarray,
            sc: np.ndarray) -> None:  # pragma: no cover - compiled
    """World centre sc[s] of inner sphere s, computed once per configuration ``n`` (when first needed)."""
    if sph_at[s] == n:
        return
    k = sph_owner[s]
    for i in range(3):
        sc[s, i] = T[k, i, 3] + T[k, i, 0] * sph_cen[s, 0] + T[k, i, 1] * sph_cen[s, 1] + T[k, i, 2] * sph_cen[s, 2]
    sph_at[s] = n


@njit(cache=True, inline="always")
def _box(T: np.ndarray, b: int, n: int, box_at: np.ndarray, box_owner: np.ndarray, box_R: np.ndarray,
         box_c: np.ndarray, box_h: np.ndarray, bR: np.ndarray, bC: np.ndarray,
         bE: np.ndarray) -> None:  # pragma: no cover - compiled
    """World rotation, centre and AABB half extents of moving box b, once per configuration ``n``."""
    if box_at[b] == n:
        return
    _place(T, box_owner[b], box_R, box_c, b, bR, bC)
    for i in range(3):
        bE[b, i] = abs(bR[b, i, 0]) * box_h[b, 0] + abs(bR[b, i, 1]) * box_h[b, 1] + abs(bR[b, i, 2]) * box_h[b, 2]
    box_at[b] = n


@njit(cache=True, inline="always")
def _sure(p: int, sure_kind: np.ndarray, sure_a: np.ndarray, sure_b: np.ndarray, sure_t: np.ndarray,
          sc: np.ndarray, sh_R: np.ndarray, sh_p: np.ndarray, sh_dims: np.ndarray, T: np.ndarray, n: int,
          sph_at: np.ndarray, sph_owner: np.ndarray, sph_cen: np.ndarray) -> bool:  # pragma: no cover
    """Whether pair p is proven in contact by its inner spheres (world centres ``sc``, placed for
    configuration ``n`` as needed)."""
    sk = sure_kind[p]
    if sk < 0:
        return False
    j = sure_b[p, 0]
    for w in range(sure_a.shape[1]):
        t = sure_t[p, w]
        if t <= 0.0:
            continue
        x = sure_a[p, w]
        _sphere(T, x, n, sph_at, sph_owner, sph_cen, sc)
        if sk == 3:
            y = sure_b[p, w]
            _sphere(T, y, n, sph_at, sph_owner, sph_cen, sc)
            d0, d1, d2 = sc[x, 0] - sc[y, 0], sc[x, 1] - sc[y, 1], sc[x, 2] - sc[y, 2]
            d2s = d0 * d0 + d1 * d1 + d2 * d2
        else:
            d2s = _point_d2(sk, sh_R, sh_p, sh_dims, j, sc, x)
        if d2s < t * t:
            return True
    return False


@njit(cache=True)
def classify(Q: np.ndarray, qf_extra: np.ndarray, stop: bool,
             base: np.ndarray, parent: np.ndarray, const: np.ndarray, jtype: np.ndarray, slot: np.ndarray,
             axis: np.ndarray, cols: np.ndarray, n_movable: int,
             box_owner: np.ndarray, box_R: np.ndarray, box_c: np.ndarray, box_h: np.ndarray,
             vol_owner: np.ndarray, vol_R: np.ndarray, vol_c: np.ndarray, vol_h: np.ndarray,
             st_R: np.ndarray, st_C: np.ndarray, st_H: np.ndarray, st_E: np.ndarray,
             sh_kind: np.ndarray, sh_R: np.ndarray, sh_p: np.ndarray, sh_dims: np.ndarray,
             sph_owner: np.ndarray, sph_cen: np.ndarray,
             pa: np.ndarray, pb: np.ndarray, n_moving: int, grow: np.ndarray, skip: np.ndarray,
             combo_a: np.ndarray, combo_b: np.ndarray, combo_n: np.ndarray,
             grid_of: np.ndarray, g_j: np.ndarray, g_lo: np.ndarray, g_w: np.ndarray, g_dim: np.ndarray,
             g_off: np.ndarray, g_flat: np.ndarray,
             hull_off: np.ndarray, hull_pts: np.ndarray, hull_delta: float,
             sure_kind: np.ndarray, sure_a: np.ndarray, sure_b: np.ndarray, sure_t: np.ndarray,
             ) -> tuple[np.ndarray, np.ndarray, int]:  # pragma: no cover - compiled
    """Classify configurations; returns verdicts (N,) int8, candidate pairs (N, P) bool and the
    summary of the verdicts: ``CONTACT`` if any, else ``UNDECIDED`` if any, else ``FREE``.

    Per configuration and pair: a gridded pair takes its grid's verdict; any other pair is apart
    when the volumes' world AABBs (grown by ``grow``) are, or the volumes' boxes themselves (the
    separating-axis test); a pair that may touch is tried with
    its inner-sphere proof, then (non-gridded) with its box pairs: their AABBs, then the
    separating-axis test. Pairs left are the candidates of an ``UNDECIDED`` configuration.

    Args:
        Q: (N, dof) arm configurations; ``qf_extra`` (F,) the finger values. The grids index the
            vector ``[q, fingers]``; ``cols`` (dof + F,) maps it into the movable joints (``n_movable``).
        stop: Return at the first configuration in contact (the later ones are ``UNCHECKED``).
        base, parent, const, jtype, slot, axis: The kinematic tree (L links, parents first); see
            :func:`fk`.
        box_*: Moving boxes (B): owner link, rotation and centre in the owner's frame, half extents.
        vol_*: Moving volumes (M = ``n_moving``) the same way: each volume's overall box.
        st_*: Static boxes (S): world rotation, centre, half extents, world-AABB half extents.
        sh_*: Static primitives (S): kind (0 box, 1 cylinder, 2 sphere, 3 other), world rotation,
            position, dims (box: half extents; cylinder: radius, -, half height; sphere: radius).
        sph_owner, sph_cen: Inner spheres (owner link, centre in its frame).
        pa, pb: (P,) the pairs' volumes (``pb >= n_moving``: static object ``pb - n_moving``).
        grow: (P,) padding + broad-phase margin; ``skip`` (P,) pairs decided elsewhere.
        combo_a, combo_b, combo_n: (P, W) box pairs of each pair (b: static index for static
            pairs) and their number.
        grid_of: (P,) grid index of a gridded pair, else -1; ``g_*`` the flattened grids.
        hull_off, hull_pts: (M + 1,) offsets into (H, 3) points of each moving volume's hull
            (owner link frame; none for attached objects); a static pair with a box (or a
            cylinder's caps) that its boxes leave undecided is apart when the hull lies more than
            ``grow + hull_delta`` outside a face of it (:func:`_hull_apart`).
        sure_kind, sure_a, sure_b, sure_t: (P,) / (P, W2) inner-sphere proofs per pair (kind
            0-2: sphere vs static primitive ``sure_b[p, 0]``, 3: sphere pairs, -1: none).
    """
    N = Q.shape[0]
    P = pa.shape[0]
    L = parent.shape[0]
    dof = Q.shape[1]
    nf = qf_extra.shape[0]
    status = np.full(N, UNCHECKED, dtype=np.int8)
    worst = FREE
    cand = np.zeros((N, P), dtype=np.bool_)
    qf = np.empty(dof + nf)
    qj = np.zeros(n_movable)
    T = np.empty((L, 4, 4))
    local = np.empty((4, 4))
    B = box_owner.shape[0]
    bR = np.empty((B, 3, 3))
    bC = np.empty((B, 3))
    bE = np.empty((B, 3))
    M = vol_owner.shape[0]
    vC = np.empty((M, 3))
    vE = np.empty((M, 3))
    Ns = sph_owner.shape[0]
    sc = np.empty((Ns, 3))
    vRs = np.empty((M, 3, 3))
    box_at = np.full(B, -1, dtype=np.int64)  # the configuration each box / sphere was last placed for
    sph_at = np.full(Ns, -1, dtype=np.int64)
    A = np.empty((3, 3))
    dv = np.empty(3)
    for n in range(N):
        for i in range(dof):
            qf[i] = Q[n, i]
        for i in range(nf):
            qf[dof + i] = qf_extra[i]
        for i in range(dof + nf):
            qj[cols[i]] = qf[i]
        fk(qj, base, parent, const, jtype, slot, axis, T, local)
        # the moving boxes and the inner spheres are placed when a pair first needs them (_box, _sphere)
        for v in range(M):  # moving volumes in the world
            _place(T, vol_owner[v], vol_R, vol_c, v, vRs, vC)
            for i in range(3):
                vE[v, i] = (abs(vRs[v, i, 0]) * vol_h[v, 0] + abs(vRs[v, i, 1]) * vol_h[v, 1]
                            + abs(vRs[v, i, 2]) * vol_h[v, 2])
        verdict = FREE
        for p in range(P):
            if skip[p]:
                continue
            k = grid_of[p]
            va, vb = pa[p], pb[p]
            static = vb >= n_moving
            g = grow[p]
            if k >= 0:
                inside = True
                i0 = 0
                i1 = 0
                for a in range(2):
                    x = (qf[g_j[k, a]] - g_lo[k, a]) / g_w[k, a]
                    if x < -1e-9 or x > g_dim[k, a] + 1e-9:
                        inside = False
                    ix = min(max(int(x), 0), g_dim[k, a] - 1)
                    if a == 0:
                        i0 = ix
                    else:
                        i1 = ix
                st = g_flat[g_off[k] + i0 * g_dim[k, 1] + i1]
                if inside and st == 2:
                    verdict = CONTACT
                    break
                if inside and st == 0:
                    continue
                if _sure(p, sure_kind, sure_a, sure_b, sure_t, sc, sh_R, sh_p, sh_dims, T, n, sph_at, sph_owner,
                         sph_cen):
                    verdict = CONTACT
                    break
            else:
                if static:
                    apart = _apart(vC, vE, va, st_C, st_E, vb - n_moving, g) or not _overlap(
                        vRs, vC, vol_h, va, g, st_R, st_C, st_H, vb - n_moving, A, dv)
                else:
                    apart = _apart(vC, vE, va, vC, vE, vb, g) or not _overlap(
                        vRs, vC, vol_h, va, g, vRs, vC, vol_h, vb, A, dv)
                if apart:
                    continue
                if _sure(p, sure_kind, sure_a, sure_b, sure_t, sc, sh_R, sh_p, sh_dims, T, n, sph_at, sph_owner,
                         sph_cen):
                    verdict = CONTACT
                    break
                maybe = False
                for c in range(combo_n[p]):
                    ia, ib = combo_a[p, c], combo_b[p, c]
                    _box(T, ia, n, box_at, box_owner, box_R, box_c, box_h, bR, bC, bE)
                    if not static:
                        _box(T, ib, n, box_at, box_owner, box_R, box_c, box_h, bR, bC, bE)
                    if static:
                        far = _apart(bC, bE, ia, st_C, st_E, ib, g)
                    else:
                        far = _apart(bC, bE, ia, bC, bE, ib, g)
                    if far:
                        continue
                    if static:
                        hit = _overlap(bR, bC, box_h, ia, g, st_R, st_C, st_H, ib, A, dv)
                    else:
                        hit = _overlap(bR, bC, box_h, ia, g, bR, bC, box_h, ib, A, dv)
                    if hit:
                        maybe = True
                        break
                if not maybe:
                    continue
                if static and hull_off[va + 1] > hull_off[va] and sh_kind[vb - n_moving] <= 1 and _hull_apart(
                        T, vol_owner[va], hull_pts, hull_off[va], hull_off[va + 1], sh_R, sh_p, sh_dims,
                        vb - n_moving, g + hull_delta, sh_kind[vb - n_moving] == 1):
                    continue
            cand[n, p] = True
            verdict = UNDECIDED
        status[n] = verdict
        if verdict == UNDECIDED and worst == FREE:
            worst = UNDECIDED
        if verdict == CONTACT:
            worst = CONTACT
            for p in range(P):
                cand[n, p] = False
            if stop:
                break
    return status, cand, worst


@njit(cache=True)
def classify_bases(bases: np.ndarray, qf_extra: np.ndarray, *tables: np.ndarray,
                   ) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """:func:`classify` of a floating body (no arm joints: ``Q`` is (1, 0)) at N base poses
    ``bases`` (N, 4, 4), in one call: verdicts (N,) int8 and candidate pairs (N, P) bool.
    ``tables`` are :func:`classify`'s arguments after ``base``."""
    N = bases.shape[0]
    Q = np.zeros((1, 0))
    status = np.empty(N, dtype=np.int8)
    cand = np.zeros((N, 0), dtype=np.bool_)
    for n in range(N):
        s, c, _ = classify(Q, qf_extra, False, bases[n], *tables)  # type: ignore[arg-type]
        if n == 0:
            cand = np.zeros((N, c.shape[1]), dtype=np.bool_)
        status[n] = s[0]
        cand[n] = c[0]
    return status, cand
