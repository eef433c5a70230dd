"""Poses, rotations and transforms (numpy only).

Conventions: positions in metres, quaternions ``[x, y, z, w]`` (pybullet's order), unit norm.
A :class:`Pose` ``T_a_b`` maps points of frame ``b`` into frame ``a``; ``T_a_b @ T_b_c`` is
``T_a_c``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def quat_normalize(q: ArrayLike) -> FloatArray:
    """Unit quaternion ``[x, y, z, w]``; raises ValueError for a zero quaternion."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError("zero quaternion")
    return q / n


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) ``[x, y, z, w]``."""
    x, y, z, w = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat(m: ArrayLike) -> FloatArray:
    """Quaternion ``[x, y, z, w]`` (w >= 0) of a 3x3 rotation matrix (scalar Python: called per pose)."""
    return np.array(quat_of_rows(np.asarray(m, dtype=float).tolist()))


def quat_of_rows(m: Sequence[Sequence[float]]) -> tuple[float, float, float, float]:
    """:func:`matrix_to_quat` of a matrix given as rows of floats (its upper-left 3 x 3 is read), as a tuple."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = (row[:3] for row in m[:3])
    tr = m00 + m11 + m22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    x, y, z, w = _unit_quat(q)
    return (-x, -y, -z, -w) if w < 0 else (x, y, z, w)


def _unit_quat(q: Sequence[float]) -> tuple[float, float, float, float]:
    """``q`` (4 floats) normalised, in scalar Python; ValueError for a zero (or non-finite) quaternion."""
    x, y, z, w = q
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n >= 1e-12:
        raise ValueError("zero quaternion")
    return float(x / n), float(y / n), float(z / n), float(w / n)


def quat_from_axis_angle(axis: ArrayLike, angle: float) -> FloatArray:
    """Quaternion of a rotation by ``angle`` (rad) about ``axis``."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    return np.array([*(a * np.sin(angle / 2)), np.cos(angle / 2)])


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> FloatArray:
    """Quaternion of fixed-axis roll (x), pitch (y), yaw (z), applied in that order."""
    return matrix_to_quat(rot_z(yaw) @ rot_y(pitch) @ rot_x(roll))


def rot_x(a: float) -> FloatArray:
    """Rotation matrix about x by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> FloatArray:
    """Rotation matrix about y by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> FloatArray:
    """Rotation matrix about z by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def quat_angle(q1: ArrayLike, q2: ArrayLike) -> float:
    """Angle (rad, in [0, pi]) of the rotation between two orientations."""
    d = abs(float(np.dot(quat_normalize(q1), quat_normalize(q2))))
    return float(2 * np.arccos(min(1.0, d)))


def slerp(q1: ArrayLike, q2: ArrayLike, t: float) -> FloatArray:
    """Spherical interpolation between unit quaternions, ``t`` in [0, 1]."""
    a, b = quat_normalize(q1), quat_normalize(q2)
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        return quat_normalize(a + t * (b - a))
    th = np.arccos(d)
    return (np.sin((1 - t) * th) * a + np.sin(t * th) * b) / np.sin(th)


@dataclass(frozen=True)
class Pose:
    """A rigid transform: ``position`` (3,) in metres and ``orientation`` (4,) ``[x, y, z, w]``."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    @staticmethod
    def of(position: ArrayLike = (0, 0, 0), orientation: ArrayLike = (0, 0, 0, 1)) -> Pose:
        """A pose from array-likes (the quaternion is normalised)."""
        p = np.asarray(position, dtype=float).reshape(3).tolist()
        return Pose((p[0], p[1], p[2]), _unit_quat(np.asarray(orientation, dtype=float).reshape(4).tolist()))

    @staticmethod
    def from_matrix(m: ArrayLike) -> Pose:
        """A pose from a 4x4 homogeneous matrix."""
        m = np.asarray(m, dtype=float)
        return Pose.of(m[:3, 3], matrix_to_quat(m[:3, :3]))

    @property
    def p(self) -> FloatArray:
        """Position as an array (3,)."""
        return np.array(self.position)

    @property
    def q(self) -> FloatArray:
        """Orientation as an array (4,)."""
        return np.array(self.orientation)

    @property
    def rotation(self) -> FloatArray:
        """Rotation matrix (3, 3)."""
        return quat_to_matrix(self.q)

    def matrix(self) -> FloatArray:
        """Homogeneous matrix (4, 4) (scalar Python: called per pose)."""
        x, y, z, w = _unit_quat(self.orientation)
        px, py, pz = self.position
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w), px],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w), py],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y), pz],
                         [0.0, 0.0, 0.0, 1.0]], dtype=float)

    def __matmul__(self, other: Pose) -> Pose:
        return Pose.from_matrix(self.matrix() @ other.matrix())

    def inverse(self) -> Pose:
        """The inverse transform."""
        r = self.rotation.T
        return Pose.of(-r @ self.p, matrix_to_quat(r))

    def apply(self, points: ArrayLike) -> FloatArray:
        """Transform points (..., 3) from this pose's child frame into its parent frame."""
        pts = np.asarray(points, dtype=float)
        return pts @ self.rotation.T + self.p

    def translated(self, offset: ArrayLike) -> Pose:
        """This pose moved by ``offset`` (3,) in the parent frame."""
        return Pose.of(self.p + np.asarray(offset, dtype=float), self.q)

    def to_dict(self) -> dict[str, list[float]]:
        """``{"position": [x, y, z], "orientation": [x, y, z, w]}``."""
        return {"position": list(self.position), "orientation": list(self.orientation)}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Pose:
        """The inverse of :meth:`to_dict`; ``orientation`` defaults to identity."""
        return Pose.of(d.get("position", (0, 0, 0)), d.get("orientation", (0, 0, 0, 1)))


def interpolate_poses(a: Pose, b: Pose, t: float) -> Pose:
    """Linear position and spherical orientation interpolation, ``t`` in [0, 1]."""
    return Pose.of((1 - t) * a.p + t * b.p, slerp(a.q, b.q, t))


def pose_distance(a: Pose, b: Pose) -> tuple[float, float]:
    """(translation distance in m, rotation angle in rad) between two poses."""
    return float(np.linalg.norm(a.p - b.p)), quat_angle(a.q, b.q)


def as_points(points: Sequence[Sequence[float]] | ArrayLike) -> FloatArray:
    """An (N, 3) float array; raises ValueError for another shape."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"expected points of shape (N, 3), got {arr.shape}")
    return arr
