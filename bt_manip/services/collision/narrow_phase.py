"""The narrow phase: pybullet's ``getClosestPoints`` about exactly the pairs the broad phase left.

The robot's joints are set in one ``resetJointStatesMultiDof`` call, attached objects are moved,
and each remaining pair is asked with ``distance=padding``, stopping at the first contact. Self
pairs whose relative pose depends on the hand joints alone are decided once per finger vector.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from bt_manip.geometry import FloatArray
from bt_manip.services.base import Contact
from bt_manip.services.collision.state import Frame, Pairs, SceneState


class NarrowPhase(SceneState):
    """pybullet queries of candidate pairs, and the parked floating hand."""

    def _park_hand(self) -> None:
        self._set_base(self._hand_body, self._hand.inertial, np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -100.0],
                                                                        [0, 0, 0, 1]]))

    @contextmanager
    def _hand_placed(self) -> Iterator[None]:
        """Park the floating hand far away again after a hand query."""
        try:
            yield
        finally:
            self._park_hand()

    def _hand_only_contact(self, pairs: Pairs, q: FloatArray, f: FloatArray) -> bool:
        """Whether a self pair set by the hand joints alone is in contact with fingers ``f``.

        Exact (pybullet, at arm configuration ``q``: any gives the same answer), memoised per
        finger vector on ``pairs``. Leaves the robot at ``(q, f)``.
        """
        key = tuple(float(v) for v in f)
        hit = pairs.hand_memo.get(key)
        if hit is None:
            self._set_robot(q, f)
            cand = np.zeros(len(pairs.a), dtype=bool)
            cand[pairs.hand_only] = True
            hit = self._first_contact(pairs, cand) >= 0
            pairs.hand_memo[key] = hit
        return hit

    def _first_contact(self, pairs: Pairs, cand: np.ndarray) -> int:
        """Index of the first candidate pair in contact, or -1."""
        gcp = self._pb.getClosestPoints
        cid = self.cid
        for p in np.flatnonzero(cand):
            ba, bb, thr, kw = pairs.calls[p]
            pts = gcp(ba, bb, thr, physicsClientId=cid, **kw)
            if pts and any(pt[8] < thr for pt in pts):
                return int(p)
        return -1

    def _pair_contacts(self, pairs: Pairs, cand: np.ndarray) -> list[Contact]:
        """pybullet's contacts of the candidate pairs ``cand`` (P,) as the bodies stand: one per
        pair below its padding, with its closest distance (m), closest first."""
        gcp = self._pb.getClosestPoints
        found: list[Contact] = []
        for p in np.flatnonzero(cand).tolist():
            ba, bb, thr, kw = pairs.calls[p]
            ds = [pt[8] for pt in gcp(ba, bb, thr, physicsClientId=self.cid, **kw) or () if pt[8] < thr]
            if ds:
                found.append(Contact(pairs.names[p][0], pairs.names[p][1], float(min(ds))))
        found.sort(key=lambda c: c.distance)
        return found

    def _narrow(self, Q: FloatArray, f: FloatArray, pairs: Pairs, fr: Frame, rows: np.ndarray,
                cand: np.ndarray, stop: bool, att_T: FloatArray | None = None) -> list[int]:
        """The narrow phase: pybullet asked about the candidate pairs ``cand[i]`` of the arm
        configurations ``Q[i]``, i in ``rows``; returns the rows in contact (with ``stop``: the
        first one only). ``att_T`` (N, 4, 4): attach_link frames of ``Q`` (else computed when an
        attached object's pair is asked about)."""
        kat = self._robot.by_name[self.robot.hand.attach_link]
        hits: list[int] = []
        for i in rows:
            self._set_robot(Q[i], f)
            if fr.attached and pairs.uses_attached[cand[i]].any():
                if att_T is None:
                    rot, pos = self._robot_fk(Q[i:i + 1], f)
                    T = np.eye(4)
                    T[:3, :3], T[:3, 3] = rot[0, kat], pos[0, kat]
                else:
                    T = att_T[i]
                self._place_attached(T)
            if self._first_contact(pairs, cand[i]) >= 0:
                hits.append(int(i))
                if stop:
                    break
        return hits
