"""TorchKinematics: FK against pybullet's link states, IK round trips, unreachable targets."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bt_manip.errors import ServiceError
from bt_manip.geometry import Pose, quat_to_matrix
from bt_manip.services.base import Kinematics
from bt_manip.services.kinematics import ORIENTATION_TOLERANCE, POSITION_TOLERANCE, TorchKinematics, rotation_angle


def random_configs(robot, n, seed):
    return np.random.default_rng(seed).uniform(robot.lower, robot.upper, size=(n, robot.dof))


def test_is_a_kinematics_service(kin):
    assert isinstance(kin, Kinematics)


def test_fk_matches_pybullet_link_states(robot, kin):
    import pybullet as pb

    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(robot.urdf_path), useFixedBase=True, physicsClientId=cid)
        joint_index, link_index = {}, {}
        for i in range(pb.getNumJoints(body, physicsClientId=cid)):
            info = pb.getJointInfo(body, i, physicsClientId=cid)
            joint_index[info[1].decode()] = i
            link_index[info[12].decode()] = i
        checked = 0
        for q in random_configs(robot, 5, seed=3):
            for name, value in zip(robot.arm_joints, q, strict=True):
                pb.resetJointState(body, joint_index[name], float(value), physicsClientId=cid)
            for link in kin.link_names:
                if link == robot.hand.robot_frame:
                    # The base's URDF frame is where loadURDF put it (pybullet reports the base's
                    # inertial frame, 5 cm above); the link poses below are relative to it.
                    pos, orn = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
                else:
                    state = pb.getLinkState(body, link_index[link], computeForwardKinematics=True,
                                            physicsClientId=cid)
                    pos, orn = state[4], state[5]  # URDF link frame (not the inertial frame)
                t = kin.fk(q, link)
                assert np.allclose(t[:3, 3], pos, atol=1e-6), link
                assert np.allclose(t[:3, :3], quat_to_matrix(orn), atol=1e-6), link
                checked += 1
        assert checked == 5 * len(kin.link_names) and "panda_grasptarget" in kin.link_names
    finally:
        pb.disconnect(cid)


def test_fk_shapes_and_default_link(robot, kin):
    q = random_configs(robot, 4, seed=1)
    assert kin.fk(q[0]).shape == (4, 4)
    batch = kin.fk(q)
    assert batch.shape == (4, 4, 4)
    assert np.allclose(batch[2], kin.fk(q[2], robot.hand.hand_frame))
    # hand_frame is 0.105 m along panda_hand's z
    hand = kin.fk(q[0], "panda_hand")
    assert np.allclose(kin.fk(q[0])[:3, 3], hand[:3, 3] + 0.105 * hand[:3, 2], atol=1e-12)


def test_fk_errors(robot, kin):
    with pytest.raises(ServiceError, match="'panda_leftfinger' is not on the arm chain; chain links: .*'panda_hand'"):
        kin.fk(robot.home, "panda_leftfinger")
    with pytest.raises(ServiceError, match=r"shape \(7,\) or \(N, 7\)"):
        kin.fk(np.zeros(6))


def test_ik_round_trips(robot, kin):
    q = random_configs(robot, 40, seed=7)
    targets = [Pose.from_matrix(t) for t in kin.fk(q)]
    res = kin.ik(targets)
    assert res.solutions.shape == (40, 7) and res.converged.shape == (40,)
    assert res.converged.mean() >= 0.95
    assert robot.within_limits(res.solutions)
    # The reported errors are the FK errors of the returned solutions.
    t = kin.fk(res.solutions)
    goal = np.stack([p.matrix() for p in targets])
    pe = np.linalg.norm(t[:, :3, 3] - goal[:, :3, 3], axis=1)
    re = rotation_angle(goal[:, :3, :3], t[:, :3, :3])
    assert np.allclose(pe, res.position_error, atol=1e-12)
    assert np.allclose(re, res.orientation_error, atol=1e-9)
    assert np.all(pe[res.converged] <= POSITION_TOLERANCE)
    assert np.all(re[res.converged] <= ORIENTATION_TOLERANCE)


def test_ik_is_deterministic(robot, kin):
    targets = [Pose.from_matrix(t) for t in kin.fk(random_configs(robot, 10, seed=11))]
    a, b = kin.ik(targets), kin.ik(targets)
    assert np.array_equal(a.solutions, b.solutions) and np.array_equal(a.converged, b.converged)
    c = kin.ik(targets, rng=np.random.default_rng(0))
    assert np.array_equal(a.solutions, c.solutions)
    d = kin.ik(np.stack([p.matrix() for p in targets]))  # (N, 4, 4) matrices work too
    assert np.allclose(a.solutions, d.solutions, atol=1e-9)


def test_ik_near_a_configuration_stays_near_it(robot, kin):
    q = random_configs(robot, 20, seed=5)
    q = np.clip(q, robot.lower + 0.1, robot.upper - 0.1)
    targets = [Pose.from_matrix(t) for t in kin.fk(q)]
    near = q + np.random.default_rng(2).normal(0.0, 0.02, q.shape)
    res = kin.ik(targets, q_near=near, num_seeds=4)
    assert res.converged.all()
    assert np.max(np.abs(res.solutions - q)) < 0.2
    one = kin.ik(targets[:1], q_near=near[0], num_seeds=1)  # (dof,) q_near broadcast
    assert one.converged[0] and np.max(np.abs(one.solutions[0] - q[0])) < 0.2


def test_unreachable_target_is_not_converged(robot, kin):
    reachable = Pose.from_matrix(kin.fk(robot.home))
    far = Pose.of([2.0, 0.0, 0.5])  # beyond the Panda's ~0.85 m reach
    res = kin.ik([far, reachable, Pose.of([0.0, 0.0, -1.5])])
    assert res.converged.tolist() == [False, True, False]
    assert res.position_error[0] > 0.5 and res.position_error[2] > 0.5
    assert robot.within_limits(res.solutions)


def test_ik_edge_cases(robot, kin):
    empty = kin.ik([])
    assert empty.solutions.shape == (0, 7) and empty.converged.shape == (0,)
    with pytest.raises(ServiceError, match="num_seeds must be >= 1"):
        kin.ik([Pose()], num_seeds=0)
    with pytest.raises(ServiceError, match=r"q_near must have shape \(7,\) or \(2, 7\)"):
        kin.ik([Pose(), Pose()], q_near=np.zeros((3, 7)))


def test_fk_matches_pytorch_kinematics_to_float32(robot, kin):
    """The compiled tables (float64 from the URDF) against pytorch-kinematics' chain, which keeps
    the joint origins in float32: every chain link equal to float32 rounding (~1e-7 m / rad)."""
    import torch

    q = random_configs(robot, 20, seed=8)
    frames = kin.chain.forward_kinematics(torch.as_tensor(q), end_only=False)
    assert set(kin.link_names) <= set(frames)
    worst = 0.0
    for link in kin.link_names:
        pk_t = frames[link].get_matrix().numpy()
        worst = max(worst, float(np.max(np.abs(kin.fk(q, link) - pk_t))))
    assert 0.0 < worst < 1e-6


def test_chain_mismatch_is_a_service_error(robot):
    other = dataclasses.replace(robot, hand=dataclasses.replace(robot.hand, arm_joints=robot.arm_joints[:6]))
    with pytest.raises(ServiceError, match="movable joints .* but the robot's arm_joints are"):
        TorchKinematics(other)
    bad = dataclasses.replace(robot, hand=dataclasses.replace(robot.hand, hand_frame="no_such_link"))
    with pytest.raises(ServiceError, match="cannot build the kinematic chain panda_link0 -> no_such_link"):
        TorchKinematics(bad)


def test_ik_from_a_seed_at_a_joint_limit_moves_the_other_joints(robot, kin):
    """Seeds with one joint at a limit, targets 3 cm away: a joint the step pushes further out is
    dropped from the step (active set) instead of stalling at the clip. Without that, 61% of
    these converge with the one seed; with it 73% (the rest need another IK branch)."""
    rng = np.random.default_rng(3)
    n = 300
    q = rng.uniform(robot.lower, robot.upper, size=(n, robot.dof))
    j = rng.integers(0, robot.dof, n)
    q[np.arange(n), j] = np.where(rng.integers(0, 2, n), robot.upper[j], robot.lower[j])
    d = rng.normal(size=(n, 3))
    t = kin.fk(q)
    t[:, :3, 3] += 0.03 * d / np.linalg.norm(d, axis=1, keepdims=True)
    res = kin.ik(t, q_near=q, num_seeds=1)
    assert res.converged.mean() >= 0.68
    assert robot.within_limits(res.solutions)
    ok = res.converged
    assert np.all(np.linalg.norm(kin.fk(res.solutions[ok])[:, :3, 3] - t[ok, :3, 3], axis=1) <= POSITION_TOLERANCE)


def test_compiled_ik_and_fk_agree_with_the_numpy_path(robot, kin):
    """The compiled IK iterations (ik_kernel) and the numpy reference path: the same solutions to
    rounding, on reachable and unreachable targets, with and without q_near, and seeds at joint
    limits (the active set); FK of every chain link the same."""
    ref = TorchKinematics(robot, compiled=False)
    assert kin.compiled and not ref.compiled
    rng = np.random.default_rng(4)
    q = random_configs(robot, 60, seed=21)
    t = kin.fk(q)
    assert np.allclose(t, ref.fk(q), atol=1e-12)
    for link in kin.link_names:
        assert np.allclose(kin.fk(q[:5], link), ref.fk(q[:5], link), atol=1e-12)
    t[:20, :3, 3] += rng.normal(0.0, 0.05, size=(20, 3))  # some perturbed, some out of reach
    t[-3:, :3, 3] += 1.5
    near = q + rng.normal(0.0, 0.3, size=q.shape)
    near[::7, 3] = robot.lower[3]
    for kwargs in ({}, {"q_near": near, "num_seeds": 4}, {"q_near": near, "num_seeds": 1}):
        a = kin.ik(t, rng=np.random.default_rng(1), **kwargs)
        b = ref.ik(t, rng=np.random.default_rng(1), **kwargs)
        assert np.array_equal(a.converged, b.converged)
        assert np.allclose(a.solutions, b.solutions, atol=1e-6)
        assert np.allclose(a.position_error, b.position_error, atol=1e-9)
        assert np.allclose(a.orientation_error, b.orientation_error, atol=1e-9)
