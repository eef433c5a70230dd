"""The simulated hand sensors: pressure cells against hand-computed contacts, slip, palm contact."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bt_manip.behaviours.reactive_held import face_normal
from bt_manip.geometry import Pose, quat_from_axis_angle, quat_to_matrix
from bt_manip.robot import RobotModel
from bt_manip.services.base import ExecStatus, HandPosture, HandSensors, Trajectory
from sim_world.controllers import SimArmController, SimClock, SimHandController
from sim_world.sensors import LocalContact, SimHandSensors, cell_of, pressure_array
from sim_world.world import SimError, SimWorld
from tests.sim_world.test_sim_controllers import cosine_blend, run, top_grasp_configuration


def test_cells_of_hand_computed_contacts(panda: RobotModel) -> None:
    cfg = panda.hand.sensors
    assert cfg is not None
    pad = (0.0, -1.0, 0.0)
    # pad 18 mm across (3 columns of 6 mm), 54 mm long (5 rows of 10.8 mm, row 0 at the tip z = 54 mm)
    assert cell_of(LocalContact((-0.008, 0.0, 0.053), pad, 1.0), cfg) == 7        # row 0, column 0
    assert cell_of(LocalContact((0.0, 0.0, 0.053), pad, 1.0), cfg) == 8          # row 0, column 1
    assert cell_of(LocalContact((0.008, 0.0, 0.030), pad, 1.0), cfg) == 7 + 3 * 2 + 2  # row 2 (21.6-32.4 mm)
    assert cell_of(LocalContact((0.001, 0.001, 0.002), pad, 1.0), cfg) == 7 + 3 * 4 + 1  # row 4, column 1
    assert cell_of(LocalContact((0.0, 0.02, 0.03), (0.0, 1.0, 0.0), 1.0), cfg) == 0    # the back
    assert cell_of(LocalContact((0.0, 0.01, 0.03), pad, 1.0), cfg) == 0        # deeper than face_depth: back
    assert cell_of(LocalContact((-0.009, 0.005, 0.010), (-1.0, 0.0, 0.0), 1.0), cfg) == 1   # -x side, proximal
    assert cell_of(LocalContact((-0.009, 0.005, 0.050), (-1.0, 0.1, 0.0), 1.0), cfg) == 2   # -x side, distal
    assert cell_of(LocalContact((0.009, 0.005, 0.050), (1.0, 0.0, 0.2), 1.0), cfg) == 4     # +x side, distal
    assert cell_of(LocalContact((-0.004, 0.005, 0.054), (0.0, 0.0, 1.0), 1.0), cfg) == 5    # tip, -x half
    assert cell_of(LocalContact((0.004, 0.005, 0.054), (0.1, 0.0, 1.0), 1.0), cfg) == 6     # tip, +x half
    contacts = [LocalContact((0.0, 0.0, 0.053), pad, 3.0), LocalContact((0.0, 0.0, 0.052), pad, 1.0),
                LocalContact((0.004, 0.005, 0.054), (0.0, 0.0, 1.0), 2.0)]
    arr = pressure_array(contacts, cfg)
    expected = np.zeros(22)
    expected[8], expected[6] = 4.0, 2.0
    assert arr == pytest.approx(expected)
    # a contact patch over rows 0-1 spreads the pad's 4 N evenly over its 6 cells; the tip keeps its own
    covered = np.zeros(15, dtype=bool)
    covered[:6] = True
    arr = pressure_array(contacts, cfg, covered)
    assert arr[7:13] == pytest.approx([4.0 / 6] * 6)
    assert arr[13:] == pytest.approx([0.0] * 9)
    assert arr[6] == pytest.approx(2.0)


def grasp_box(world: SimWorld, panda: RobotModel, height: float, effort: float
              ) -> tuple[SimArmController, SimHandController, SimClock, SimHandSensors, np.ndarray]:
    """Hand frame ``height`` above box1's centre, top down, fingers closed on it with ``effort``."""
    arm, hand, clock = SimArmController(world), SimHandController(world), SimClock(world)
    sensors = SimHandSensors(world, np.random.default_rng(0))
    box = world.object_pose("box1")
    q = top_grasp_configuration(world, [box.position[0], box.position[1], box.position[2] + height])
    arm.execute(Trajectory(np.zeros(1), q[None, :], np.zeros((1, 7)), np.zeros((1, 7))))
    run(clock, arm)
    assert not sensors.sample().touching(0) and not sensors.sample().touching(1)
    hand.set_posture(HandPosture.GRASP, max_effort=effort)
    run(clock, hand)
    assert hand.status()[0] is ExecStatus.SUCCEEDED
    for _ in range(10):
        clock.step()
    return arm, hand, clock, sensors, q


def test_pad_cells_of_a_grasped_box_match_its_top(tabletop_world: SimWorld, panda: RobotModel) -> None:
    world = tabletop_world
    cfg = panda.hand.sensors
    assert cfg is not None
    *_, sensors, _ = grasp_box(world, panda, 0.025, 40.0)
    assert isinstance(sensors, HandSensors)
    sample = sensors.sample()
    top = world.object_pose("box1").position[2] + 0.05  # the 10 cm box's top face
    for f, link in enumerate(panda.hand.hand_fingertip_links):
        # the finger points down: a pad row's centre is (its z in the finger's frame) below the frame
        z_frame = world.link_pose(link).position[2]
        rows = [z_frame - (cfg.pad_z[1] - (r + 0.5) * (cfg.pad_z[1] - cfg.pad_z[0]) / 5) for r in range(5)]
        expected = [z < top for z in rows]
        pad = sample.pressure[f, 7:].reshape(5, 3)
        assert [bool(np.all(pad[r] > cfg.contact_threshold)) for r in range(5)] == expected, (f, rows, pad)
        assert not np.any(pad[~np.array(expected)] > cfg.contact_threshold)
        # the pad carries the grip force; nothing on the back, sides or tip
        assert sample.pad_force(f) == pytest.approx(40.0, rel=0.15)
        assert sample.pressure[f, :7].max() < cfg.contact_threshold
        assert sample.finger_efforts[f] == pytest.approx(40.0, rel=0.1)
    assert expected.count(True) == 3   # rows 0-2: the case this test was written for
    assert sample.finger_positions == pytest.approx((0.025, 0.025), abs=2e-3)
    assert not sample.palm_contact


@pytest.mark.parametrize("yaw", [0.0, 0.08, -0.05])
def test_the_pads_loads_show_how_a_turned_box_leans_on_them(tabletop_world: SimWorld, panda: RobotModel,
                                                           yaw: float) -> None:
    # box1 turned and fixed (mass 0: the squeeze cannot square it), so each pad meets a face at an angle
    world = tabletop_world
    cfg = panda.hand.sensors
    assert cfg is not None
    box = world.object_pose("box1")
    world.set_object_pose("box1", Pose.of(box.position, quat_from_axis_angle([0, 0, 1], yaw)))
    world.client.changeDynamics(world.body("box1"), -1, mass=0)
    *_, sensors, _ = grasp_box(world, panda, 0.025, 20.0)
    sample = sensors.sample()
    held = world.link_pose(panda.hand.hand_frame).inverse() @ world.object_pose("box1")
    truth = quat_to_matrix(held.q)[:, 1]          # the box's y faces are across the pads
    for f in range(2):
        side = np.asarray(sensors.finger_side(f))
        n = face_normal(sample, f, side, np.array([0.0, 0.0, 1.0]), cfg.pad_x, cfg.pad_z, cfg.skin_depth, 2)
        assert n is not None
        angle = float(np.arccos(abs(n @ truth)))
        assert angle < 0.01, (f, yaw, n, truth)
    if yaw:
        # unevenly loaded across the pad: more where the face is nearer
        pad = sample.pressure[0, 7:].reshape(5, 3)[:3]
        assert abs(pad[:, 0].mean() - pad[:, 2].mean()) > 0.5


def test_slip_is_detected_when_a_slippery_heavy_box_slides(tabletop_world: SimWorld, panda: RobotModel) -> None:
    world = tabletop_world
    world.client.changeDynamics(world.body("box1"), -1, lateralFriction=0.3, mass=0.8)
    arm, hand, clock, sensors, q = grasp_box(world, panda, 0.025, 8.0)  # 2 x 0.3 x 8 N < 7.8 N: it slides
    held = []
    for _ in range(30):   # still on the table: no slip
        clock.step()
        held.append(sensors.sample().slip)
    assert not any(held)
    q_up = top_grasp_configuration(world, list(np.add(world.link_pose(panda.hand.hand_frame).position, [0, 0, 0.06])))
    world.set_arm_positions(q)
    arm.execute(cosine_blend(q, q_up, 1.0, panda.control_period))
    detected, truth = [], []
    while arm.status()[0] is ExecStatus.RUNNING:
        clock.step()
        detected.append(sensors.sample().slip)
        truth.append(sensors.sample().true_slip_speed)
    assert max(truth) > 0.02                       # the box slid in the fingers
    first = detected.index(True)
    assert truth[first] > 0.002                    # detected while it truly slid, not before
    assert world.object_pose("box1").position[2] < 0.06  # and it stayed on the table


def test_no_slip_while_a_box_is_lifted_firmly(tabletop_world: SimWorld, panda: RobotModel) -> None:
    world = tabletop_world
    arm, hand, clock, sensors, q = grasp_box(world, panda, 0.025, 40.0)
    q_up = top_grasp_configuration(world, list(np.add(world.link_pose(panda.hand.hand_frame).position, [0, 0, 0.06])))
    world.set_arm_positions(q)
    arm.execute(cosine_blend(q, q_up, 1.5, panda.control_period))
    slips = []
    while arm.status()[0] is ExecStatus.RUNNING:
        clock.step()
        slips.append(sensors.sample().slip)
    assert world.object_pose("box1").position[2] > 0.1   # lifted
    assert sum(slips) <= 3, slips                        # the load transfer at most, never a slide


def test_palm_contact(tabletop_world: SimWorld, panda: RobotModel) -> None:
    world = tabletop_world
    arm, clock = SimArmController(world), SimClock(world)
    sensors = SimHandSensors(world, np.random.default_rng(0))
    box = world.object_pose("box1")
    # fingers open around the box, the palm (its collision mesh reaches 6.6 cm from the hand's origin, the
    # hand frame is 10.5 cm from it: the palm is 3.9 cm above the hand frame) 3 mm into the box's top
    q = top_grasp_configuration(world, [box.position[0], box.position[1], box.position[2] + 0.05 - 0.039 - 0.003])
    arm.execute(Trajectory(np.zeros(1), q[None, :], np.zeros((1, 7)), np.zeros((1, 7))))
    for _ in range(20):
        clock.step()
    assert sensors.sample().palm_contact


def test_a_hand_without_sensors_is_refused(tabletop_world: SimWorld, panda: RobotModel) -> None:
    bare = replace(panda, hand=replace(panda.hand, sensors=None, reactive=None))
    world = tabletop_world
    world.robot = bare
    with pytest.raises(SimError, match="has no 'sensors' section"):
        SimHandSensors(world, np.random.default_rng(0))
