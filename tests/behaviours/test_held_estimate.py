"""The held object's pose re-estimated from the pads and the opening (no simulation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bt_manip.behaviours.reactive_held import estimate_held, face_normal
from bt_manip.geometry import Pose, quat_from_axis_angle, quat_to_matrix
from bt_manip.services.base import PAD_CELLS, PRESSURE_CELLS, HandSample

Y = np.array([0.0, 1.0, 0.0])   # the closing axis (toward finger 0), hand frame
Z = np.array([0.0, 0.0, 1.0])   # the approach
PAD_X, PAD_Z, SKIN = (-0.009, 0.009), (0.0, 0.054), 0.002


def yawed(angle: float, position: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Pose:
    return Pose.of(position, quat_from_axis_angle([0, 0, 1], angle))


def yaw_of(pose: Pose) -> float:
    r = quat_to_matrix(pose.q)
    return math.atan2(r[1, 0], r[0, 0])


def face_of(yaw: float) -> np.ndarray:
    """The normal (toward finger 0) of a box face turned by ``yaw`` about the approach."""
    return np.array([-math.sin(yaw), math.cos(yaw), 0.0])


def test_a_box_believed_turned_is_turned_onto_the_felt_faces_and_centred_between_the_pads() -> None:
    believed = yawed(0.1, (0.004, 0.012, 0.01))
    est = estimate_held(believed, "box", Y, centre=0.002, face=face_of(-0.03), max_turn=0.3)
    assert yaw_of(est.pose) == pytest.approx(-0.03, abs=1e-6)
    assert est.turn == pytest.approx(0.13, abs=1e-6)
    # along the closing axis between the pads; across the pads and in depth as believed
    assert est.pose.position == pytest.approx((0.004, 0.002, 0.01), abs=1e-9)
    assert est.shift == pytest.approx(0.010, abs=1e-9)


def test_the_nearest_face_is_turned_whichever_axis_it_is() -> None:
    # believed turned by a quarter turn and a bit: its x face is across the pads
    est = estimate_held(yawed(math.pi / 2 - 0.08), "box", Y, centre=0.0, face=Y, max_turn=0.3)
    assert est.turn == pytest.approx(0.08, abs=1e-6)
    assert abs(quat_to_matrix(est.pose.q)[:, 0] @ Y) == pytest.approx(1.0, abs=1e-9)


def test_without_a_face_felt_or_beyond_the_limit_the_orientation_is_kept() -> None:
    for face, why in ((None, "no face felt"), (face_of(0.5), "more than 0.30")):
        est = estimate_held(yawed(0.1), "box", Y, centre=0.0, face=face, max_turn=0.3)
        assert est.turn == 0.0 and yaw_of(est.pose) == pytest.approx(0.1, abs=1e-9)
        assert why in est.why


def test_a_cylinder_keeps_its_axis_in_the_faces_and_a_sphere_only_moves() -> None:
    tilt = Pose.of((0.0, 0.0, 0.0), quat_from_axis_angle([1, 0, 0], 0.05))   # axis leaning toward a pad
    est = estimate_held(tilt, "cylinder", Y, centre=-0.003, face=Y, max_turn=0.3)
    assert quat_to_matrix(est.pose.q)[:, 2] @ Y == pytest.approx(0.0, abs=1e-9)
    assert est.turn == pytest.approx(0.05, abs=1e-6) and est.pose.position[1] == pytest.approx(-0.003)
    est = estimate_held(yawed(0.3), "sphere", Y, centre=0.004, face=Y, max_turn=0.3)
    assert est.turn == 0.0 and est.pose.position[1] == pytest.approx(0.004)


def sample_with_pad(loads: np.ndarray) -> HandSample:
    pressure = np.zeros((2, PRESSURE_CELLS))
    pressure[0, list(PAD_CELLS)] = loads.reshape(-1)
    return HandSample(0.0, pressure, (0.02, 0.02), (10.0, 10.0), 0.0, np.zeros(3), False, 0.0, 0.0)


def test_the_face_normal_from_the_cells_loads() -> None:
    # a face leaning by slope 0.05 across the pad (gap 0 at column 0, +0.3 mm per column of 6 mm), rows 0-2:
    # a cell's load is the skin's compression there (x 1000 N/m)
    gaps = np.array([0.0, 0.0003, 0.0006])
    loads = np.zeros((5, 3))
    loads[0:3] = 1000.0 * (SKIN - gaps)
    n = face_normal(sample_with_pad(loads), 0, Y, Z, PAD_X, PAD_Z, SKIN, 2)
    assert n is not None
    assert n == pytest.approx(np.array([0.05, 1.0, 0.0]) / math.hypot(0.05, 1.0), abs=1e-9)
    # evenly loaded: flat on the pad
    loads[0:3] = 1.5
    assert face_normal(sample_with_pad(loads), 0, Y, Z, PAD_X, PAD_Z, SKIN, 2) == pytest.approx(Y)
    # one column (an edge along the finger) or one row is not a face; nor an untouched pad
    edge = np.zeros((5, 3))
    edge[0:3, 1] = 2.0
    assert face_normal(sample_with_pad(edge), 0, Y, Z, PAD_X, PAD_Z, SKIN, 2) is None
    assert face_normal(sample_with_pad(edge), 1, -Y, Z, PAD_X, PAD_Z, SKIN, 2) is None   # finger 1: untouched
