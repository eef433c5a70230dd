"""Pair tables: the pairs a :class:`~bt_manip.services.base.CollisionContext` checks, in a vectorised layout.

Per query kind (the arm, or the floating hand) a :class:`~bt_manip.services.collision.state.Frame`
lays out the moving volumes (links with collision geometry, then attached objects) and their boxes
and inner spheres; per context a :class:`~bt_manip.services.collision.state.Pairs` lists the pairs
(link-object, attached-object, self), their thresholds and pybullet arguments, the box pairs of the
broad phase, the grids and the inner-sphere proofs. Both are cached per scene composition.
"""

from __future__ import annotations

import numpy as np

from bt_manip.services.base import CollisionContext
from bt_manip.services.collision.bodies import BodyModel
from bt_manip.services.collision.objects import SceneObjects
from bt_manip.services.collision.state import BROAD_PHASE_MARGIN, Frame, Grid, Pairs, Proof

#: Inner-sphere contact proofs must beat the threshold by this much (m): Bullet's own tolerance.
SURE_MARGIN = 1e-3


class PairTables(SceneObjects):
    """Frames and pair tables, cached per object composition and context."""

    def _frame(self, kind: str) -> Frame:
        fr = self._frames.get(kind)
        if fr is None:
            keys = self._link_keys if kind == "arm" else self._hand_keys
            fr = Frame(keys, list(self._attached), [n for n in self._objects if n not in self._attached])
            self._box_layout(self._robot if kind == "arm" else self._hand, fr)
            self._frames[kind] = fr
        return fr

    def _pairs(self, kind: str, ctx: CollisionContext) -> Pairs:
        fr = self._frame(kind)
        cached = fr.cache.get(ctx)
        if cached is not None:
            return cached
        model = self._robot if kind == "arm" else self._hand
        body = model.body
        hd = self.robot.hand
        nl, na = len(fr.link_keys), len(fr.attached)
        a: list[int] = []
        b: list[int] = []
        thr: list[float] = []
        calls: list[tuple[int, int, float, dict[str, int]]] = []
        names: list[tuple[str, str]] = []
        uses: list[bool] = []
        default = self.robot.default_padding

        def add(ia: int, ib: int, t: float, call: tuple[int, int, float, dict[str, int]], nm: tuple[str, str],
                att: bool) -> None:
            if ctx.allows(*nm):
                return
            a.append(ia)
            b.append(ib)
            thr.append(t)
            calls.append(call)
            names.append(nm)
            uses.append(att)

        for i, k in enumerate(fr.link_keys):
            lk = model.links[k]
            pad = ctx.padding_of(lk.name, default)
            for j, oname in enumerate(fr.static):
                o = self._objects[oname]
                add(i, nl + na + j, pad, (body, o.body, pad, {"linkIndexA": lk.index}), (lk.name, oname), False)
        exempt = {hd.attach_link, *hd.hand_touch_links}
        for i, aname in enumerate(fr.attached):
            o = self._objects[aname]
            pad = ctx.attached_padding
            for j, oname in enumerate(fr.static):
                add(nl + i, nl + na + j, pad, (o.body, self._objects[oname].body, pad, {}), (aname, oname), True)
            for li, k in enumerate(fr.link_keys):
                lk = model.links[k]
                if lk.name in exempt:
                    continue
                add(nl + i, li, pad, (o.body, body, pad, {"linkIndexB": lk.index}), (aname, lk.name), True)
        gridded: list[tuple[int, Grid]] = []
        hand_only: list[int] = []
        if kind == "arm":
            pos = {k: i for i, k in enumerate(fr.link_keys)}
            for ka, kb in self._self_pairs:
                la, lb = model.links[ka], model.links[kb]
                if (ka, kb) in self._hand_only_pairs and not ctx.allows(la.name, lb.name):
                    hand_only.append(len(a))
                if (ka, kb) in self._grids and not ctx.allows(la.name, lb.name):
                    gridded.append((len(a), self._grids[(ka, kb)]))
                add(pos[ka], pos[kb], 0.0, (body, body, 0.0, {"linkIndexA": la.index, "linkIndexB": lb.index}),
                    (la.name, lb.name), False)
        pairs = Pairs(np.array(a, dtype=int), np.array(b, dtype=int), np.array(thr, dtype=float), calls, names,
                       np.array(uses, dtype=bool))
        pairs.hand_only = np.array(hand_only, dtype=int)
        # grids replace the boxes of some self pairs
        skip = {p for p, _ in gridded}
        pairs.grids = gridded
        if gridded:  # every grid flattened into one array: cell (i1, i2) of grid k at off[k] + i1 * G2[k] + i2
            dims, lo_, w_, js, offs, flat = [], [], [], [], [], []
            off = 0
            for _, g in gridded:
                if g.maybe.ndim == 1:  # one joint: a second axis of one cell spanning its range
                    G1 = g.maybe.shape[0]
                    dims.append((G1, 1))
                    lo_.append((g.lo[0], g.lo[0]))
                    w_.append((g.width[0], g.width[0] * G1))
                else:
                    dims.append(g.maybe.shape)
                    lo_.append(tuple(g.lo))
                    w_.append(tuple(g.width))
                js.append((g.j1, g.j2))
                offs.append(off)
                flat.append(g.maybe.reshape(-1))
                off += g.maybe.size
            pairs.grid_flat = (np.array([p for p, _ in gridded]), np.array(js), np.array(lo_), np.array(w_),
                               np.array(dims), np.array(offs), np.concatenate(flat))
        # volume pairs (level 1) with, per pair, its box pairs (level 2), padded to a fixed width
        boxes_of: dict[int, list[int]] = {}
        for bi, v in enumerate(fr.box_vol):
            boxes_of.setdefault(int(v), []).append(bi)
        nv = nl + na
        for kind_static in (False, True):
            rows = [p for p in range(len(a)) if p not in skip and (b[p] >= nv) == kind_static]
            width = max([len(boxes_of.get(a[p], [])) * (1 if kind_static else len(boxes_of.get(b[p], [])))
                         for p in rows] or [1])
            bxa = np.zeros((len(rows), width), dtype=int)
            bxb = np.zeros((len(rows), width), dtype=int)
            bxv = np.zeros((len(rows), width), dtype=bool)
            for r, p in enumerate(rows):
                if kind_static:
                    combos = [(x, b[p] - nv) for x in boxes_of.get(a[p], [])]
                else:
                    combos = [(x, y) for x in boxes_of.get(a[p], []) for y in boxes_of.get(b[p], [])]
                for c, (x, y) in enumerate(combos):
                    bxa[r, c], bxb[r, c], bxv[r, c] = x, y, True
            rows_ = np.array(rows, dtype=int)
            va = np.array([a[p] for p in rows], dtype=int)
            vb = np.array([b[p] - (nv if kind_static else 0) for p in rows], dtype=int)
            grow = np.array([thr[p] + BROAD_PHASE_MARGIN for p in rows], dtype=float)
            table = (va, vb, rows_, grow, bxa, bxb, bxv)
            if kind_static:
                pairs.ms = table
            else:
                pairs.mm = table
        # inner-sphere proofs, per pair: a sphere inside a link closer than the padding to an object,
        # or two spheres of a self pair overlapping, is a contact pybullet would report
        sph_of: dict[int, list[int]] = {}
        for si, vi in enumerate(fr.sph_vol):
            sph_of.setdefault(int(vi), []).append(si)
        kind_code = {"box": 0, "cylinder": 1, "sphere": 2}
        rows_sure: list[tuple[int, list[tuple[int, int, float]]]] = []
        for p in range(len(a)):
            va_, vb_ = int(a[p]), int(b[p])
            if vb_ >= nv:  # link vs static object
                oname = fr.static[vb_ - nv]
                code = kind_code.get(self._objects[oname].msg.shape, -1)
                items = [(si, vb_ - nv, thr[p] + float(fr.sph_rad[si]) - SURE_MARGIN) for si in sph_of.get(va_, [])]
            else:  # link vs link (attached volumes have no spheres)
                code = 3
                items = [(si, sj, thr[p] + float(fr.sph_rad[si] + fr.sph_rad[sj]) - SURE_MARGIN)
                         for si in sph_of.get(va_, []) for sj in sph_of.get(vb_, [])]
            rows_sure.append((code if items else -1, items))
        width = max([len(it) for _, it in rows_sure] or [1]) or 1
        sk = np.array([c for c, _ in rows_sure], dtype=int)
        sa = np.zeros((len(a), width), dtype=int)
        sb = np.zeros((len(a), width), dtype=int)
        st = np.full((len(a), width), -1.0)
        for p, (_, items) in enumerate(rows_sure):
            for w, (x, y, t) in enumerate(items):
                sa[p, w], sb[p, w], st[p, w] = x, y, t
        pairs.sure = (sk, sa, sb, st)
        if kind == "arm":
            pairs.proof = self._proof_tables(fr, pairs)
        fr.cache[ctx] = pairs
        return pairs

    def _proof_tables(self, fr: Frame, pairs: Pairs) -> Proof | None:
        """Tables of :meth:`_contact_proof`, or None without inner spheres or primitive objects."""
        kinds, _, _, _ = self._static_shapes(fr)
        if not len(fr.sph_owner) or not np.any(kinds <= 2):
            return None
        nv = len(fr.link_keys) + len(fr.attached)
        thr = np.full((len(fr.link_keys), len(fr.static)), -1.0)  # link volume x object, -1: unchecked
        for p in range(len(pairs.a)):
            a_, b_ = int(pairs.a[p]), int(pairs.b[p])
            if b_ >= nv and a_ < len(fr.link_keys):
                thr[a_, b_ - nv] = pairs.thr[p]
        thr[:, kinds > 2] = -1.0
        t_in = thr[fr.sph_vol]  # (S, O)
        t = np.where(t_in >= 0, fr.sph_rad[:, None] + t_in - SURE_MARGIN, -1.0)
        t2 = np.where(t > 0, t * t, -1.0)[:, None, :]
        if not np.any(t2 > 0):
            return None
        groups = tuple(np.flatnonzero(kinds == k) for k in (0, 1, 2))
        return Proof(fr.sph_owner.astype(int), fr.sph_cen.reshape(-1, 3).copy(), t2[:, 0][None], groups)

    def _box_layout(self, model: BodyModel, fr: Frame) -> None:
        """Flatten the moving volumes' boxes: owner link position, local rot/centre/half."""
        owner, rots, cens, halfs, vol = [], [], [], [], []
        for i, k in enumerate(fr.link_keys):
            for bx in model.links[k].boxes:
                owner.append(k)
                vol.append(i)
                rots.append(bx.rot)
                cens.append(bx.center)
                halfs.append(bx.half)
        fr.n_link_boxes = len(owner)
        for i, name in enumerate(fr.attached):
            bx = self._objects[name].box
            vol.append(len(fr.link_keys) + i)
            rots.append(bx.rot)
            cens.append(bx.center)
            halfs.append(bx.half)
        sph = [(i, k, c, r) for i, k in enumerate(fr.link_keys) for c, r in model.links[k].spheres]
        fr.sph_vol = np.array([x[0] for x in sph], dtype=int)
        fr.sph_owner = np.array([x[1] for x in sph], dtype=int)
        fr.sph_cen = np.array([x[2] for x in sph]).reshape(-1, 3)
        fr.sph_rad = np.array([x[3] for x in sph], dtype=float)
        fr.vol_owner = np.array(fr.link_keys, dtype=int)
        fr.vol_cen = np.array([model.links[k].box.center for k in fr.link_keys]).reshape(-1, 3)  # type: ignore[union-attr]
        fr.vol_half = np.array([model.links[k].box.half for k in fr.link_keys]).reshape(-1, 3)  # type: ignore[union-attr]
        hulls = [model.links[k].hull for k in fr.link_keys] + [np.zeros((0, 3))] * len(fr.attached)
        fr.hull_off = np.concatenate([[0], np.cumsum([len(h) for h in hulls])]).astype(np.int64)
        fr.hull_pts = np.ascontiguousarray(np.concatenate(hulls).reshape(-1, 3), dtype=float)
        fr.box_owner = np.array(owner, dtype=int)
        fr.box_vol = np.array(vol, dtype=int)
        fr.box_rot = np.array(rots).reshape(-1, 3, 3)
        fr.box_cen = np.array(cens).reshape(-1, 3)
        fr.box_half = np.array(halfs).reshape(-1, 3)
