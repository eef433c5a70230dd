"""The numpy reference broad phase and contact proofs (``compiled=False``; the kernel is tested against it).

Vectorised over a batch of configurations: the forward kinematics, the grids of the self pairs,
the volumes' world AABBs, the slab boxes' AABBs and the separating-axis test, the inner-sphere
proofs; for one configuration a leaner path (pybullet's AABBs of the links). Both are exact: a
pair left is asked of the narrow phase.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bt_manip.geometry import FloatArray, Pose
from bt_manip.services.collision.bodies import BodyModel
from bt_manip.services.collision.pair_tables import PairTables
from bt_manip.services.collision.state import BROAD_PHASE_MARGIN, Frame, Pairs

#: Configurations per vectorised chunk of a batched query (bounds the temporary arrays).
CHUNK = 1024


def mv(M: FloatArray, v: FloatArray) -> FloatArray:
    """``M @ v`` for stacks of 3x3 matrices (..., 3, 3) and vectors (..., 3), elementwise (numpy's
    stacked matmul is slow for 3x3 blocks)."""
    return M[..., 0] * v[..., 0:1] + M[..., 1] * v[..., 1:2] + M[..., 2] * v[..., 2:3]


def mtv(M: FloatArray, v: FloatArray) -> FloatArray:
    """``M.T @ v`` for stacks of 3x3 matrices (..., 3, 3) and vectors (..., 3), elementwise."""
    return M[..., 0, :] * v[..., 0:1] + M[..., 1, :] * v[..., 1:2] + M[..., 2, :] * v[..., 2:3]


class BroadPhase(PairTables):
    """The numpy broad phase and proofs of arm and hand queries."""

    @staticmethod
    def _apply_grids(pairs: Pairs, q: FloatArray | None, cand: np.ndarray) -> np.ndarray:
        """Grid verdicts: sets ``cand`` (N, P) for the gridded pairs; returns (N,) proven contacts.

        ``q`` is (N, dof + fingers): arm joints then finger joints (None: every gridded pair is a
        candidate). Outside a grid's range the pair is a candidate and nothing is proven.
        """
        n = cand.shape[0]
        if not pairs.grid_flat:
            return np.zeros(n, dtype=bool)
        gp, gj, glo, gw, gdim, goff, flat = pairs.grid_flat
        if q is None:
            cand[:, gp] = True
            return np.zeros(n, dtype=bool)
        x = (q[:, gj] - glo) / gw  # (N, K, 2) in cells
        inside = ((x >= -1e-9) & (x <= gdim + 1e-9)).all(-1)
        i = np.minimum(np.maximum(x.astype(int), 0), gdim - 1)
        st = flat[goff + i[..., 0] * gdim[:, 1] + i[..., 1]]
        cand[:, gp] = (st > 0) | ~inside
        return np.asarray(((st == 2) & inside).any(-1))

    def _moving_boxes(self, model: BodyModel, fr: Frame, rot: FloatArray, pos: FloatArray,
                      att_T: FloatArray | None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """World boxes (N, B, ...) of the moving volumes' boxes (links, then attached objects)."""
        n = rot.shape[0]
        nb = fr.n_link_boxes
        lr = rot[:, fr.box_owner]  # (N, B, 3, 3); link boxes are axis-aligned in their link frame
        R = lr
        C = pos[:, fr.box_owner] + mv(lr, fr.box_cen[:nb])
        H = np.broadcast_to(fr.box_half[:nb], (n, nb, 3))
        if fr.attached and att_T is not None:
            Rs, Cs, Hs = [R], [C], [H]
            for i, name in enumerate(fr.attached):
                o = self._objects[name]
                assert o.rel is not None
                Tw = att_T @ o.rel  # (N, 4, 4)
                Rs.append((Tw[:, :3, :3] @ o.box.rot)[:, None])
                Cs.append((Tw[:, :3, :3] @ o.box.center + Tw[:, :3, 3])[:, None])
                Hs.append(np.broadcast_to(fr.box_half[nb + i], (n, 1, 3)))
            R, C, H = np.concatenate(Rs, 1), np.concatenate(Cs, 1), np.concatenate(Hs, 1)
        return R, C, H

    @staticmethod
    def _overlap(Ra: FloatArray, Ca: FloatArray, Ha: FloatArray, Rb: FloatArray, Cb: FloatArray,
                 Hb: FloatArray) -> np.ndarray:
        """Separating-axis test on the 6 face axes of box pairs (K, ...); True = may overlap."""
        Rab = np.swapaxes(Ra, -1, -2) @ Rb  # b's axes in a's frame (K, 3, 3)
        A = np.abs(Rab) + 1e-9
        d = Cb - Ca
        t = mtv(Ra, d)
        sep_a = np.abs(t) > Ha + mv(A, Hb)
        tb = mtv(Rb, d)
        sep_b = np.abs(tb) > Hb + mtv(A, Ha)
        return np.asarray(~(sep_a.any(-1) | sep_b.any(-1)))

    def _candidates(self, model: BodyModel, fr: Frame, pairs: Pairs, rot: FloatArray, pos: FloatArray,
                    att_T: FloatArray | None, q: FloatArray | None = None,
                    prove: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Broad phase: (N, P) bool pairs it cannot separate, and (N,) bool configurations proven
        in contact (by a self-pair grid; with ``prove`` also by the inner spheres).

        Level 1 compares the volumes' world AABBs; with ``prove``, the configurations with level-1
        survivors are tried with the inner spheres (a proof ends a configuration); level 2
        compares the survivors' slab boxes' AABBs, then runs the separating-axis test.
        """
        n = rot.shape[0]
        cand = np.zeros((n, len(pairs.a)), dtype=bool)
        sure = np.zeros(n, dtype=bool)
        if len(pairs.a) == 0:
            return cand, sure
        if pairs.grids:
            sure = self._apply_grids(pairs, q, cand)
        R, C, H = self._moving_boxes(model, fr, rot, pos, att_T)
        E = mv(np.abs(R), H)  # boxes' world AABB half extents (N, B, 3)
        # level 1: the volumes' world AABBs (links: their overall box; attached objects: their box)
        lr = rot[:, fr.vol_owner]
        Cv = pos[:, fr.vol_owner] + mv(lr, fr.vol_cen)
        Ev = mv(np.abs(lr), fr.vol_half)
        nb = fr.n_link_boxes
        if fr.attached:
            Cv = np.concatenate([Cv, C[:, nb:]], 1)
            Ev = np.concatenate([Ev, E[:, nb:]], 1)
        Rs, Cs, Hs, Es = self._static_boxes(fr)
        level1 = []
        for table, static in ((pairs.mm, False), (pairs.ms, True)):
            va, vb = table[0], table[1]
            if not len(va):
                level1.append((np.zeros(0, dtype=int), np.zeros(0, dtype=int)))
                continue
            if static:
                gap = np.abs(Cv[:, va] - Cs[vb]) - Ev[:, va] - Es[vb]
            else:
                gap = np.abs(Cv[:, va] - Cv[:, vb]) - Ev[:, va] - Ev[:, vb]
            ni_, ki_ = np.nonzero((gap <= table[3][:, None]).all(-1))
            level1.append((ni_, ki_))
        if prove:
            c1 = cand.copy()
            for (ni, ki), table in zip(level1, (pairs.mm, pairs.ms), strict=True):
                c1[ni, table[2][ki]] = True
            rows = np.flatnonzero(c1.any(axis=1) & ~sure)
            if len(rows):
                sure[rows] = self._sure_contact(fr, pairs, rot[rows], pos[rows], c1[rows])
            if sure.any():
                level1 = [(ni[~sure[ni]], ki[~sure[ni]]) for ni, ki in level1]
        for (ni, ki), table, static in zip(level1, (pairs.mm, pairs.ms), (False, True), strict=True):
            if not len(ni):
                continue
            va, vb, pp, g, bxa, bxb, bxv = table
            ia, ib = bxa[ki], bxb[ki]  # (M, K)
            nn = ni[:, None]
            gk = g[ki][:, None, None]
            if static:
                gap2 = np.abs(C[nn, ia] - Cs[ib]) - E[nn, ia] - Es[ib]
            else:
                gap2 = np.abs(C[nn, ia] - C[nn, ib]) - E[nn, ia] - E[nn, ib]
            mi, ci = np.nonzero((gap2 <= gk).all(-1) & bxv[ki])
            if not len(mi):
                continue
            n2, a2, b2 = ni[mi], ia[mi, ci], ib[mi, ci]
            if static:
                ok = self._overlap(R[n2, a2], C[n2, a2], H[n2, a2] + g[ki[mi]][:, None], Rs[b2], Cs[b2], Hs[b2])
            else:
                ok = self._overlap(R[n2, a2], C[n2, a2], H[n2, a2] + g[ki[mi]][:, None],
                                   R[n2, b2], C[n2, b2], H[n2, b2])
            cand[n2[ok], pp[ki[mi[ok]]]] = True
        return cand, sure

    def _contact_proof(self, fr: Frame, pairs: Pairs, rot: FloatArray, pos: FloatArray) -> np.ndarray:
        """(N,) bool: configurations (link frames ``rot``/``pos``) proven in contact, without
        pybullet, by a link's inner sphere closer than the pair's padding to a static box,
        cylinder or sphere (:data:`SURE_MARGIN` to spare: exact point-primitive distances).

        Cheaper than the broad phase (it runs before it): it settles most colliding states of a
        motion check at once.
        """
        pf = pairs.proof
        assert pf is not None
        n = rot.shape[0]
        kinds, Rs, ps, dims = self._static_shapes(fr)
        # world centres (N, S, 3) and centres in every object's frame (N, S, 3 n_obj): elementwise
        # products (BLAS products of these shapes slow down badly on a loaded machine)
        ro = rot[:, pf.owner]  # (N, S, 3, 3)
        cen = pf.cen
        c = pos[:, pf.owner] + ro[..., 0] * cen[:, 0:1] + ro[..., 1] * cen[:, 1:2] + ro[..., 2] * cen[:, 2:3]
        key = id(ps)
        cached = self._qframe_cache
        if cached is None or cached[0] != key:
            Rx = np.concatenate([Rs[:, :, 0], Rs[:, :, 1], Rs[:, :, 2]], axis=0).T  # (3, 3 n_obj)
            off = np.concatenate([np.einsum("oi,oi->o", ps, Rs[:, :, k]) for k in range(3)])
            cached = (key, Rx, off, ps)  # ps kept alive: its id stays unique
            self._qframe_cache = cached
        _, Rx, off = cached[:3]
        n_obj = len(kinds)
        S = len(pf.owner)
        loc = c[..., 0:1] * Rx[0] + c[..., 1:2] * Rx[1] + c[..., 2:3] * Rx[2] - off
        loc = loc.reshape(n, S, 3, n_obj)
        d2 = np.full((n, S, n_obj), np.inf)
        gb, gc, gs = pf.groups
        if len(gb):
            q = np.abs(loc[..., gb] if len(gb) < n_obj else loc)
            q -= dims[gb].T  # half extents (3, B)
            np.maximum(q, 0.0, out=q)
            q *= q
            d2[..., gb] = q[:, :, 0] + q[:, :, 1] + q[:, :, 2]
        if len(gc):
            lc = loc[..., gc]
            radial = np.maximum(np.sqrt(lc[:, :, 0] ** 2 + lc[:, :, 1] ** 2) - dims[gc, 0], 0.0)
            axial = np.maximum(np.abs(lc[:, :, 2]) - dims[gc, 2], 0.0)
            d2[..., gc] = radial * radial + axial * axial
        if len(gs):
            ls = loc[..., gs]
            d2[..., gs] = np.maximum(np.sqrt((ls * ls).sum(2)) - dims[gs, 0], 0.0) ** 2
        return np.asarray((d2 < pf.coll_t2).any(axis=(1, 2)))

    def _sure_contact(self, fr: Frame, pairs: Pairs, rot: FloatArray, pos: FloatArray,
                      cand: np.ndarray) -> np.ndarray:
        """(N,) bool: configurations proven in contact by the inner spheres (no pybullet call).

        Only the broad phase's candidate pairs ``cand`` (N, P) are examined.
        """
        n = rot.shape[0]
        sure = np.zeros(n, dtype=bool)
        if len(fr.sph_owner) == 0 or not pairs.sure:
            return sure
        sk, sa, sb, st = pairs.sure
        ni, pi = np.nonzero(cand & (sk >= 0))
        if len(ni) == 0:
            return sure
        lr = rot[:, fr.sph_owner]
        c = pos[:, fr.sph_owner] + mv(lr, fr.sph_cen)  # (N, S, 3) world centres
        kinds = sk[pi]
        hit = np.zeros(len(ni), dtype=bool)
        m = kinds == 3
        if m.any():
            nn, pp = ni[m][:, None], pi[m]
            dv = c[nn, sa[pp]] - c[nn, sb[pp]]
            t = st[pp]
            hit[m] = (((dv * dv).sum(-1) < t * t) & (t > 0)).any(-1)
        if (kinds < 3).any():
            _, Rs, ps, dims = self._static_shapes(fr)
            for kind in (0, 1, 2):
                m = kinds == kind
                if not m.any():
                    continue
                nn, pp = ni[m][:, None], pi[m]
                j = sb[pp][:, 0]
                local = np.einsum("mwi,mij->mwj", c[nn, sa[pp]] - ps[j][:, None], Rs[j])  # object frame
                dm = dims[j][:, None]
                if kind == 0:
                    qd = np.maximum(np.abs(local) - dm, 0.0)
                    d2 = (qd * qd).sum(-1)
                elif kind == 1:
                    radial = np.maximum(np.sqrt(local[..., 0] ** 2 + local[..., 1] ** 2) - dm[..., 0], 0.0)
                    axial = np.maximum(np.abs(local[..., 2]) - dm[..., 2], 0.0)
                    d2 = radial * radial + axial * axial
                else:
                    d2 = np.maximum(np.sqrt((local * local).sum(-1)) - dm[..., 0], 0.0) ** 2
                t = st[pp]
                hit[m] = ((d2 < t * t) & (t > 0)).any(-1)
        sure[ni[hit]] = True
        return sure

    def _batch(self, Qc: FloatArray, rot: FloatArray, pos: FloatArray, f: FloatArray, pairs: Pairs, fr: Frame,
               proof: bool, stop: bool) -> np.ndarray:
        """(N,) validity of configurations ``Qc`` with link frames ``rot``/``pos`` (hand-only
        pairs already decided free). ``proof``: try :meth:`_contact_proof` first; ``stop``: return
        at the first contact (the rest of the answer is then meaningless)."""
        out = np.ones(len(Qc), dtype=bool)
        rows = np.arange(len(Qc))
        qf = np.concatenate([Qc, np.broadcast_to(f, (len(Qc), len(f)))], axis=1)
        if proof and pairs.proof is not None:
            coll = self._contact_proof(fr, pairs, rot, pos)
            if coll.any():
                out[coll] = False
                if stop:
                    return out
                rest = ~coll
                if not rest.any():
                    return out
                Qc, rot, pos, qf, rows = Qc[rest], rot[rest], pos[rest], qf[rest], rows[rest]
        att_T = None
        if fr.attached:
            kat = self._robot.by_name[self.robot.hand.attach_link]
            att_T = np.zeros((len(Qc), 4, 4))
            att_T[:, :3, :3], att_T[:, :3, 3], att_T[:, 3, 3] = rot[:, kat], pos[:, kat], 1.0
        # with ``stop`` the first contact ends the query: proving contacts of the other rows is wasted
        cand, surely = self._candidates(self._robot, fr, pairs, rot, pos, att_T, qf, prove=not stop)
        ho = pairs.hand_only
        if len(ho):  # decided by the caller for these fingers: free
            cand[:, ho] = False
        out[rows[surely]] = False
        if stop and surely.any():
            return out
        need = np.flatnonzero(cand.any(axis=1) & ~surely)
        out[rows[self._narrow(Qc, f, pairs, fr, need, cand, stop, att_T)]] = False
        return out

    def _valid_one(self, q: FloatArray, f: FloatArray, pairs: Pairs, fr: Frame) -> bool:
        """One configuration, with pybullet doing the kinematics (numpy's per-call overhead
        dominates for one configuration): set the joints, read the links' world AABBs, keep the
        pairs whose padded AABBs overlap (grid pairs: the grid's verdict), ask pybullet about those.
        The same answer as the batched path (both exact; tested).
        """
        if len(pairs.a) == 0:
            return True
        pb, cid = self._pb, self.cid
        cand = np.zeros(len(pairs.a), dtype=bool)
        if pairs.grids:
            c1 = cand[None]
            if self._apply_grids(pairs, np.concatenate([q, f])[None], c1)[0]:
                return False
            cand = c1[0]
        self._set_robot(q, f)
        body = self._robot.body
        model = self._robot
        boxes = [pb.getAABB(body, model.links[k].index, physicsClientId=cid) for k in fr.link_keys]
        if fr.attached:
            st_ = pb.getLinkState(body, model.links[model.by_name[self.robot.hand.attach_link]].index,
                                  computeForwardKinematics=1, physicsClientId=cid)
            T = Pose.of(st_[4], st_[5]).matrix()
            self._place_attached(T)
            boxes += [pb.getAABB(self._objects[n].body, -1, physicsClientId=cid) for n in fr.attached]
        boxes += self._static_aabbs(fr)
        lohi = np.array(boxes)  # (V, 2, 3)
        lo, hi = lohi[:, 0], lohi[:, 1]
        a, b = pairs.a, pairs.b
        g = (pairs.thr + BROAD_PHASE_MARGIN)[:, None]
        over = ((lo[a] - g <= hi[b]) & (lo[b] - g <= hi[a])).all(-1)
        for p_, _ in pairs.grids:
            over[p_] = False
        cand |= over
        if len(pairs.hand_only):  # decided by valid() for these fingers: free
            cand[pairs.hand_only] = False
        return self._first_contact(pairs, cand) < 0

    def _static_aabbs(self, fr: Frame) -> list[Any]:
        """pybullet's world AABBs of the static objects (cached per scene version and move)."""
        c = self._aabb_cache
        if c is not None and c[0] == self._version:
            return c[1]
        out = []
        for name in fr.static:
            body = self._objects[name].body
            n = self._pb.getNumJoints(body, physicsClientId=self.cid)
            los, his = [], []
            for li in range(-1, n):
                lo_, hi_ = self._pb.getAABB(body, li, physicsClientId=self.cid)
                los.append(lo_)
                his.append(hi_)
            out.append((tuple(np.min(los, axis=0)), tuple(np.max(his, axis=0))))
        self._aabb_cache = (self._version, out)
        return out
