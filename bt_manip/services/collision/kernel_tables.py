"""The compiled path: the tables of :func:`bt_manip.services.collision.kernel.classify` and the calls.

The tables depend on the context and the scene's objects (cached on the pair tables, rebuilt when
an attached object's attach pose differs); the static objects' boxes and shapes are read per
scene version. The kinematic tables are the body's
:meth:`~bt_manip.kinematic_tree.KinematicTree.kernel_tables`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bt_manip.geometry import FloatArray
from bt_manip.services.collision.broad_phase import BroadPhase
from bt_manip.services.collision.state import BROAD_PHASE_MARGIN, Frame, Pairs

#: A link's hull this much (m) beyond its padding outside a face of a box (or a cylinder's cap) is
#: apart from it (the compiled broad phase's last test; pybullet's shapes carry a margin of ~1 mm).
HULL_MARGIN = 2e-3


class KernelPath(BroadPhase):
    """Arm and floating-hand queries through the compiled kernel."""

    def _kernel_tables(self, fr: Frame, pairs: Pairs, kind: str = "arm") -> tuple[Any, ...]:
        """The arguments of :func:`kernel.classify` that depend on the context and the
        scene's objects (not on the static objects' poses), cached on ``pairs``. For the floating
        hand (``kind`` "hand") the base pose in the tables is a placeholder: each query sets it."""
        rel_key = tuple(self._objects[n].rel.tobytes() for n in fr.attached)  # type: ignore[union-attr]
        if pairs.kernel is not None and pairs.kernel_rel == rel_key:
            return pairs.kernel
        model = self._robot if kind == "arm" else self._hand
        cols = self._cols if kind == "arm" else self._hand_cols
        base = self._base if kind == "arm" else np.eye(4)
        kin = (np.ascontiguousarray(base, dtype=float), *model.tree.kernel_tables(), np.asarray(cols, dtype=np.int64),
               len(model.movable))
        # moving boxes and volumes: links' boxes (axis-aligned in their link), then attached objects'
        nb, nl = fr.n_link_boxes, len(fr.link_keys)
        k_att = model.by_name[self.robot.hand.attach_link]
        b_own, b_R, b_c = list(fr.box_owner[:nb]), [np.eye(3)] * nb, list(fr.box_cen[:nb])
        v_own, v_R, v_c, v_h = list(fr.vol_owner), [np.eye(3)] * nl, list(fr.vol_cen), list(fr.vol_half)
        for i, name in enumerate(fr.attached):
            o = self._objects[name]
            assert o.rel is not None
            R, c = o.rel[:3, :3] @ o.box.rot, o.rel[:3, :3] @ o.box.center + o.rel[:3, 3]
            b_own.append(k_att)
            b_R.append(R)
            b_c.append(c)
            v_own.append(k_att)
            v_R.append(R)
            v_c.append(c)
            v_h.append(fr.box_half[nb + i])
        moving = (np.array(b_own, dtype=np.int64), np.array(b_R, dtype=float).reshape(-1, 3, 3),
                  np.array(b_c, dtype=float).reshape(-1, 3), np.ascontiguousarray(fr.box_half, dtype=float),
                  np.array(v_own, dtype=np.int64), np.array(v_R, dtype=float).reshape(-1, 3, 3),
                  np.array(v_c, dtype=float).reshape(-1, 3), np.array(v_h, dtype=float).reshape(-1, 3))
        P = len(pairs.a)
        spheres = (fr.sph_owner.astype(np.int64), np.ascontiguousarray(fr.sph_cen, dtype=float).reshape(-1, 3))
        skip = np.zeros(P, dtype=bool)
        skip[pairs.hand_only] = True
        width = max([t[4].shape[1] for t in (pairs.mm, pairs.ms) if t] or [1])
        combo_a = np.zeros((P, width), dtype=np.int64)
        combo_b = np.zeros((P, width), dtype=np.int64)
        combo_n = np.zeros(P, dtype=np.int64)
        for table in (pairs.mm, pairs.ms):
            if not table:
                continue
            _, _, rows, _, bxa, bxb, bxv = table
            for r, p in enumerate(rows):
                m = int(bxv[r].sum())
                combo_n[p] = m
                combo_a[p, :m], combo_b[p, :m] = bxa[r, :m], bxb[r, :m]
        grid_of = np.full(P, -1, dtype=np.int64)
        if pairs.grid_flat:
            gp, gj, glo, gw, gdim, goff, flat = pairs.grid_flat
            grid_of[gp] = np.arange(len(gp))
            grids = (gj.astype(np.int64).reshape(-1, 2), glo.astype(float).reshape(-1, 2),
                     gw.astype(float).reshape(-1, 2), gdim.astype(np.int64).reshape(-1, 2), goff.astype(np.int64),
                     flat.astype(np.int8))
        else:
            grids = (np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2)), np.ones((0, 2)),
                     np.ones((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int8))
        sk, sa, sb, st = pairs.sure if pairs.sure else (np.full(P, -1), np.zeros((P, 1)), np.zeros((P, 1)),
                                                         np.full((P, 1), -1.0))
        pair_tables = (pairs.a.astype(np.int64), pairs.b.astype(np.int64), nl + len(fr.attached),
                       (pairs.thr + BROAD_PHASE_MARGIN).astype(float), skip, combo_a, combo_b, combo_n,
                       grid_of, *grids, fr.hull_off, fr.hull_pts, HULL_MARGIN - BROAD_PHASE_MARGIN,
                       np.asarray(sk, dtype=np.int64), np.asarray(sa, dtype=np.int64),
                       np.asarray(sb, dtype=np.int64), np.asarray(st, dtype=float))
        pairs.kernel = (kin, moving, spheres, pair_tables)
        pairs.kernel_rel = rel_key
        return pairs.kernel

    def _kernel_args(self, fr: Frame, pairs: Pairs, kind: str = "arm",
                     base: FloatArray | None = None) -> tuple[Any, ...]:
        """The arguments of :func:`kernel.classify` after ``Q, fingers, stop``: the
        cached tables of ``pairs`` and the static objects' current boxes and shapes; ``base``
        replaces the tables' base pose (the floating hand's, per query)."""
        kin, moving, spheres, pair_tables = self._kernel_tables(fr, pairs, kind)
        if base is not None:
            kin = (np.ascontiguousarray(base, dtype=float), *kin[1:])
        return (*kin, *moving, *self._static_boxes(fr), *self._static_shapes(fr), *spheres, *pair_tables)

    def _kernel_batch(self, Q: FloatArray, f: FloatArray, pairs: Pairs, fr: Frame, stop: bool) -> np.ndarray:
        """(N,) validity of arm configurations ``Q`` by :func:`kernel.classify`, then
        pybullet for the pairs it leaves undecided (hand-only pairs already decided free).
        ``stop``: return at the first contact (the rest of the answer is then meaningless)."""
        from bt_manip.services.collision import kernel as ck

        classify: Any = ck.classify
        status, cand, _ = classify(np.ascontiguousarray(Q, dtype=float), np.asarray(f, dtype=float), stop,
                                   *self._kernel_args(fr, pairs))
        out = status != ck.CONTACT
        if stop and not out.all():
            return out
        out[self._narrow(Q, f, pairs, fr, np.flatnonzero(status == ck.UNDECIDED), cand, stop)] = False
        return out
