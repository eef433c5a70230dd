"""ToppraRetimer: limits within 1%, the path followed, degenerate paths, bad scales."""

from __future__ import annotations

import numpy as np
import pytest

from bt_manip.errors import ServiceError
from bt_manip.services.base import Retimer
from bt_manip.services.retimer import RetimeError, ToppraRetimer


@pytest.fixture(scope="module")
def retimer(robot):
    return ToppraRetimer(robot)


def planner_like_path(robot, n, seed):
    rng = np.random.default_rng(seed)
    q = [robot.home.copy()]
    for _ in range(n - 1):
        q.append(np.clip(q[-1] + rng.normal(0.0, 0.35, robot.dof), robot.lower, robot.upper))
    return np.array(q)


def polyline_distance(points, path):
    """Max over ``points`` (K, dof) of the max-norm distance to the polyline ``path`` (M, dof)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.einsum("kmd,md->km", points[:, None] - a[None], ab) / np.maximum(np.einsum("md,md->m", ab, ab), 1e-12)
    proj = a[None] + np.clip(t, 0, 1)[..., None] * ab[None]
    return float(np.max(np.min(np.max(np.abs(points[:, None] - proj), axis=2), axis=1)))


def check(robot, traj, path, vscale=1.0, ascale=1.0):
    dt = robot.control_period
    k = len(traj.times)
    assert traj.positions.shape == traj.velocities.shape == traj.accelerations.shape == (k, robot.dof)
    assert np.allclose(traj.times, np.arange(k) * dt)
    assert np.all(np.abs(traj.velocities) <= robot.velocity * vscale * 1.01)
    assert np.all(np.abs(traj.accelerations) <= robot.acceleration * ascale * 1.01)
    assert np.allclose(traj.positions[0], path[0]) and np.allclose(traj.positions[-1], path[-1])
    assert np.allclose(traj.velocities[[0, -1]], 0.0, atol=1e-9)
    # velocities integrate to the positions (the samples are one consistent motion)
    mid = 0.5 * (traj.velocities[1:] + traj.velocities[:-1])
    assert np.max(np.abs(traj.positions[1:] - traj.positions[:-1] - mid * dt)) < 2e-3


def test_is_a_retimer(retimer):
    assert isinstance(retimer, Retimer)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planner_path_limits_and_path_followed(robot, retimer, seed):
    path = planner_like_path(robot, 7, seed)
    traj = retimer.retime(path)
    check(robot, traj, path)
    assert polyline_distance(traj.positions, path) <= retimer.max_deviation + 1e-6
    # it passes through every waypoint (within what one control period moves)
    for w in path:
        assert np.min(np.max(np.abs(traj.positions - w), axis=1)) <= robot.velocity.max() * robot.control_period
    # time-optimal: some joint is near a limit somewhere
    near = max(np.max(np.abs(traj.velocities) / robot.velocity), np.max(np.abs(traj.accelerations) / robot.acceleration))
    assert near > 0.9


def test_scales(robot, retimer):
    path = planner_like_path(robot, 5, 3)
    full = retimer.retime(path)
    slow = retimer.retime(path, velocity_scale=0.5, acceleration_scale=0.3)
    check(robot, slow, path, 0.5, 0.3)
    assert slow.duration > 1.5 * full.duration


def test_dense_cartesian_like_path(robot, retimer):
    s = np.linspace(0.0, 1.0, 11)[:, None]
    path = robot.home + s * np.array([0.0, 0.1, 0.0, 0.12, 0.0, -0.05, 0.0])
    traj = retimer.retime(path)
    check(robot, traj, path)
    assert polyline_distance(traj.positions, path) < 1e-6  # collinear waypoints: a straight line


def test_single_point_and_repeated_waypoints(robot, retimer):
    one = retimer.retime(robot.home[None])
    assert one.times.tolist() == [0.0] and np.array_equal(one.positions[0], robot.home)
    assert one.duration == 0.0 and not one.velocities.any() and not one.accelerations.any()
    assert len(retimer.retime(np.repeat(robot.home[None], 4, axis=0)).times) == 1
    assert len(retimer.retime(robot.home).times) == 1  # a (dof,) point
    path = planner_like_path(robot, 4, 5)
    repeated = np.vstack([path[:1], path[:1], path[1:3], path[2:3], path[3:], path[3:]])
    a, b = retimer.retime(path), retimer.retime(repeated)
    assert np.allclose(a.positions, b.positions) and a.duration == b.duration
    two = retimer.retime(path[:2])
    check(robot, two, path[:2])
    assert polyline_distance(two.positions, path[:2]) < 1e-9


@pytest.mark.parametrize("v, a", [(0.0, 1.0), (1.5, 1.0), (1.0, -0.2), (float("nan"), 1.0), (1.0, 2)])
def test_bad_scales_raise_value_error(robot, retimer, v, a):
    with pytest.raises(ValueError, match=r"_scale must be in \(0, 1\]"):
        retimer.retime(planner_like_path(robot, 3, 0), velocity_scale=v, acceleration_scale=a)


def test_bad_paths(robot, retimer):
    with pytest.raises(RetimeError, match=r"shape \(M, 7\)"):
        retimer.retime(np.zeros((3, 6)))
    with pytest.raises(RetimeError, match="non-finite"):
        retimer.retime(np.full((2, 7), np.nan))
    assert issubclass(RetimeError, ServiceError)
