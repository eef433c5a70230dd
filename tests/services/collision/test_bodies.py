"""The body models: the scene's FK against pybullet's link states."""

from __future__ import annotations

import numpy as np


def test_fk_matches_pybullet(scene, robot):
    import pybullet as pb

    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper)
        scene.valid_reference(q)  # sets the joints in the scene's client
        poses = scene.link_poses(q)
        body = scene._robot.body
        for i in range(pb.getNumJoints(body, physicsClientId=scene.cid)):
            name = pb.getJointInfo(body, i, physicsClientId=scene.cid)[12].decode()
            st = pb.getLinkState(body, i, computeForwardKinematics=1, physicsClientId=scene.cid)
            assert np.allclose(st[4], poses[name].p, atol=1e-5), name
