"""Poses and rotations."""

from __future__ import annotations

import numpy as np

from bt_manip.geometry import Pose, interpolate_poses, matrix_to_quat, quat_angle, quat_from_rpy, quat_to_matrix


def test_compose_and_inverse() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = Pose.of(rng.normal(size=3), rng.normal(size=4))
        b = Pose.of(rng.normal(size=3), rng.normal(size=4))
        assert np.allclose((a @ b).matrix(), a.matrix() @ b.matrix())
        assert np.allclose((a @ a.inverse()).matrix(), np.eye(4), atol=1e-9)
        pts = rng.normal(size=(5, 3))
        assert np.allclose(a.apply(pts), (a.matrix() @ np.c_[pts, np.ones(5)].T).T[:, :3])


def test_quaternion_matrix_round_trip_and_angle() -> None:
    q = quat_from_rpy(0.3, -1.2, 2.5)
    assert np.allclose(quat_to_matrix(matrix_to_quat(quat_to_matrix(q))), quat_to_matrix(q))
    assert abs(quat_angle(quat_from_rpy(0, 0, 0), quat_from_rpy(0, 0, 0.5)) - 0.5) < 1e-9


def test_interpolation_midpoint() -> None:
    a, b = Pose.of([0, 0, 0]), Pose.of([1, 0, 0], quat_from_rpy(0, 0, 1.0))
    mid = interpolate_poses(a, b, 0.5)
    assert np.allclose(mid.p, [0.5, 0, 0]) and abs(quat_angle(mid.q, quat_from_rpy(0, 0, 0.5))) < 1e-9
