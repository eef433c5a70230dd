"""Simulated perception: clusters on the objects' surfaces, segmentation, fitted boxes, known models, frames."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bt_manip.geometry import Pose, quat_angle
from bt_manip.msgs import CollisionObject
from bt_manip.robot import CONFIG_DIR, RobotModel, load_robot
from bt_manip.services.base import Perception, PerceptionResult
from sim_world.camera import Frame, SimCamera
from sim_world.perception import SimPerception, fit_box, fit_collision_object, model_id_of, model_key
from sim_world.scene import ObjectSpec, load_scene
from sim_world.world import SimWorld

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "scenes"


def surface_distance(spec: ObjectSpec, pose: Pose, points_world: np.ndarray) -> np.ndarray:
    """Signed distance (m) of world points to a primitive's surface (negative inside)."""
    p = pose.inverse().apply(points_world)
    if spec.shape == "sphere":
        return np.linalg.norm(p, axis=1) - spec.dimensions[0]
    if spec.shape == "cylinder":
        r, h = spec.dimensions
        q = np.stack([np.linalg.norm(p[:, :2], axis=1) - r, np.abs(p[:, 2]) - h / 2], -1)
    else:
        q = np.abs(p) - np.asarray(spec.dimensions) / 2
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def in_box(pose: Pose, dims: tuple[float, ...], points_world: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    p = pose.inverse().apply(points_world)
    return np.all(np.abs(p) <= np.asarray(dims) / 2 + tol, axis=1)


def in_shape(co: CollisionObject, points_world: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """Points inside a box or an upright cylinder collision object."""
    if co.shape == "box":
        return in_box(co.pose, co.dimensions, points_world, tol)
    p = co.pose.inverse().apply(points_world)
    r, h = co.dimensions
    return (np.hypot(p[:, 0], p[:, 1]) <= r + tol) & (np.abs(p[:, 2]) <= h / 2 + tol)


def by_name(result: PerceptionResult) -> tuple[dict, dict]:
    return ({o.collision_name: o for o in result.objects}, {c.name: c for c in result.collision_objects})


@pytest.fixture(scope="module")
def mixed(panda: RobotModel) -> Iterator[SimWorld]:
    with SimWorld(load_scene("tabletop_mixed"), panda) as world:
        yield world


@pytest.fixture(scope="module")
def clutter(panda: RobotModel) -> Iterator[SimWorld]:
    with SimWorld(load_scene("clutter"), panda) as world:
        yield world


def test_reports_every_object_with_its_cluster_in_the_robot_frame(mixed: SimWorld, panda: RobotModel) -> None:
    perception = SimPerception(mixed)
    assert isinstance(perception, Perception)
    result = perception.perceive()
    objects, shapes = by_name(result)
    assert set(objects) == {"box1", "can", "ball", "duck"}
    assert result.support_surface == "table"
    assert shapes["table"].is_support and shapes["table"].dimensions == mixed.scene.table.dimensions
    for o in objects.values():
        assert o.reference_frame_id == panda.hand.robot_frame == o.cluster.frame_id
        assert len(o.cluster.points) > 150, o.collision_name


@pytest.mark.parametrize("noise", [0.0, 0.002])
def test_cluster_points_lie_on_the_object_surface(mixed: SimWorld, noise: float) -> None:
    camera = SimCamera(mixed, replace(mixed.scene.camera, depth_noise=noise))
    result = SimPerception(mixed, camera, np.random.default_rng(7)).perceive()
    objects, _ = by_name(result)
    T_world_robot = mixed.robot_base_pose()
    for name in ("box1", "can", "ball"):
        pts = T_world_robot.apply(np.asarray(objects[name].cluster.points))
        d = np.abs(surface_distance(mixed.specs[name], mixed.object_pose(name), pts))
        # 2.5 mm: the renderer draws tessellated cylinders and spheres, inside the true surface
        assert np.quantile(d, 0.99) < 2.5e-3 + 4 * noise, (name, np.quantile(d, 0.99))
        if noise:
            assert np.mean(d) > 0.3 * noise  # the noise is there


def test_depth_noise_is_seeded(mixed: SimWorld) -> None:
    camera = SimCamera(mixed, replace(mixed.scene.camera, depth_noise=0.002, width=320, height=240))

    def points(seed: int) -> np.ndarray:
        objs, _ = by_name(SimPerception(mixed, camera, np.random.default_rng(seed)).perceive())
        return np.asarray(objs["box1"].cluster.points)

    assert np.array_equal(points(1), points(1))
    assert not np.array_equal(points(1), points(2))


def side_views(world: SimWorld, target: tuple[float, ...]) -> list[Frame]:
    """Ground-truth surface points of the whole scene seen from four sides (no noise)."""
    out = []
    for eye in ([target[0] + 0.5, target[1], 0.35], [target[0] - 0.5, target[1], 0.35],
                [target[0], target[1] + 0.5, 0.35], [target[0], target[1] - 0.5, 0.35]):
        spec = replace(world.scene.camera, eye=(eye[0], eye[1], eye[2]), target=(target[0], target[1], 0.03), width=160,
                       height=120, fov=20.0, depth_noise=0.0)
        out.append(SimCamera(world, spec).capture())
    return out


@pytest.mark.parametrize("scene", ["mixed", "clutter"])
def test_fitted_boxes_contain_the_unknown_objects(scene: str, request: pytest.FixtureRequest) -> None:
    world: SimWorld = request.getfixturevalue(scene)
    result = SimPerception(world).perceive()
    objects, shapes = by_name(result)
    unknown = [n for n in world.movable_names if not world.specs[n].known]
    assert unknown and set(unknown) <= set(objects)
    for name in unknown:
        co = shapes[name]
        spec = world.specs[name]
        # round footprints (a can, a ball) get an upright cylinder, boxes a box
        if spec.shape in ("box", "cylinder", "sphere"):
            assert co.shape == ("box" if spec.shape == "box" else "cylinder"), name
        assert abs(co.pose.rotation[2, 2] - 1.0) < 1e-9  # z up
        assert co.pose.p[2] - co.dimensions[-1] / 2 == pytest.approx(world.scene.table.top_z, abs=1e-6)
        pose = world.object_pose(name)
        frames = side_views(world, pose.position)
        body = world.body(name)
        pts = np.concatenate([f.points[f.segmentation == body] for f in frames])
        assert len(pts) > 100, name
        inside = in_shape(co, pts)
        assert inside.mean() > 0.995, (name, inside.mean())
        if spec.shape in ("cylinder", "sphere"):  # not much wider than the object
            assert co.dimensions[0] < spec.dimensions[0] + 0.01, name
        if spec.shape == "box":  # every corner inside, and the box not much larger than the object
            half = np.asarray(spec.dimensions) / 2
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
            assert in_box(co.pose, co.dimensions, pose.apply(corners)).all(), name
            assert np.prod(co.dimensions) < 1.6 * np.prod(spec.dimensions), name


def test_segmentation_separates_touching_objects(panda: RobotModel) -> None:
    with SimWorld(load_scene(FIXTURES / "touching.yaml"), panda) as world:
        result = SimPerception(world).perceive()
        objects, shapes = by_name(result)
        assert set(objects) == {"left", "right"}
        for name, other in (("left", "right"), ("right", "left")):
            pts = np.asarray(objects[name].cluster.points)
            own = surface_distance(world.specs[name], world.object_pose(name), pts)
            assert np.abs(own).max() < 2e-3, name
            assert len(pts) > 150
            # the fitted box holds its own object, and not the middle of its neighbour
            centre = world.object_pose(other).p[None, :]
            assert not in_box(shapes[name].pose, shapes[name].dimensions, centre, tol=0.0).any()


def test_known_objects_come_with_a_model_and_their_own_shape(mixed: SimWorld) -> None:
    objects, shapes = by_name(SimPerception(mixed).perceive())
    can = objects["can"]
    spec = mixed.specs["can"]
    assert len(can.potential_models) == 1
    model = can.potential_models[0]
    assert model.model_id == model_id_of(model_key(spec)) == model_id_of("cylinder r=0.0300 h=0.1200")
    truth = mixed.object_pose("can")
    seen = mixed.robot_base_pose() @ model.pose  # fitted to the cluster, not read from the world
    assert np.linalg.norm(seen.p - truth.p) < 2e-3 and quat_angle(seen.q, truth.q) < 0.01  # the can's yaw is free
    assert 0.9 < model.confidence <= 1.0
    assert shapes["can"].shape == "cylinder" and shapes["can"].dimensions == (0.03, 0.12)
    for name in ("box1", "ball", "duck"):
        assert objects[name].potential_models == ()


def test_pose_noise_is_seeded_and_bounded(mixed: SimWorld) -> None:
    def model_pose(seed: int) -> Pose:
        small = SimCamera(mixed, replace(mixed.scene.camera, width=160, height=120))
        p = SimPerception(mixed, small, rng=np.random.default_rng(seed), position_noise=0.005, yaw_noise=0.05)
        return by_name(p.perceive())[0]["can"].potential_models[0].pose

    a, b, c = model_pose(4), model_pose(4), model_pose(5)
    assert a == b and a != c
    truth = mixed.robot_base_pose().inverse() @ mixed.object_pose("can")
    assert 0 < np.linalg.norm(a.p - truth.p) < 0.03 and a.p[2] == pytest.approx(truth.p[2], abs=2e-3)


def test_obstacles_are_reported_as_they_are(clutter: SimWorld) -> None:
    _, shapes = by_name(SimPerception(clutter).perceive())
    wall = clutter.scene.obstacles[0]
    assert shapes["wall"].shape == "box" and shapes["wall"].dimensions == wall.dimensions
    assert shapes["wall"].pose.position == pytest.approx(wall.position)
    assert not shapes["wall"].is_support


def test_points_are_transformed_into_a_moved_robot_frame(tmp_path: Path) -> None:
    text = (CONFIG_DIR / "panda.yaml").read_text()
    text = text.replace("base_pose: {position: [0.0, 0.0, 0.0], orientation: [0.0, 0.0, 0.0, 1.0]}",
                        "base_pose: {position: [0.0, 0.1, 0.02], orientation: [0.0, 0.0, 0.14943813, 0.98877108]}")
    assert "0.14943813" in text
    robot_file = tmp_path / "moved.yaml"
    robot_file.write_text(text)
    robot = load_robot(robot_file)
    with SimWorld(load_scene("tabletop_mixed"), robot) as world:
        T_world_robot = world.robot_base_pose()
        assert T_world_robot.position == pytest.approx((0.0, 0.1, 0.02))
        objects, _ = by_name(SimPerception(world).perceive())
        pts_world = T_world_robot.apply(np.asarray(objects["box1"].cluster.points))
        d = surface_distance(world.specs["box1"], world.object_pose("box1"), pts_world)
        assert np.abs(d).max() < 2e-3
        seen = T_world_robot @ objects["can"].potential_models[0].pose
        assert np.linalg.norm(seen.p - world.object_pose("can").p) < 2e-3


def test_fit_box_is_tight_for_a_rotated_rectangle() -> None:
    rng = np.random.default_rng(0)
    local = rng.uniform([-0.04, -0.01, 0.0], [0.04, 0.01, 0.05], size=(500, 3))
    yaw = 0.7
    c, s = np.cos(yaw), np.sin(yaw)
    pts = local @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [0.5, 0.1, 0.0]
    pose, dims = fit_box(pts, floor_z=0.0, padding=0.0)
    assert dims == pytest.approx((0.08, 0.02, 0.05), abs=2e-3)
    assert pose.position == pytest.approx((0.5, 0.1, 0.025), abs=2e-3)
    assert quat_angle(pose.q, [0, 0, np.sin(yaw / 2), np.cos(yaw / 2)]) < 0.02


def test_a_round_cluster_gets_a_cylinder_and_a_square_one_its_box() -> None:
    rng = np.random.default_rng(0)
    # a can's visible surface: the top disc and the near half of its side (r 3 cm, 8 cm tall)
    t = rng.uniform(0.0, 2 * np.pi, 400)
    rr = 0.03 * np.sqrt(rng.uniform(0.0, 1.0, 400))
    top = np.c_[rr * np.cos(t), rr * np.sin(t), np.full(400, 0.08)]
    a, z = rng.uniform(-np.pi / 2, np.pi / 2, 300), rng.uniform(0.0, 0.08, 300)
    side = np.c_[0.03 * np.cos(a), 0.03 * np.sin(a), z]
    can = np.concatenate([top, side]) + [0.5, 0.1, 0.0]
    co = fit_collision_object("can", can, floor_z=0.0, padding=0.005)
    assert co.shape == "cylinder"
    assert co.dimensions == pytest.approx((0.035, 0.085), abs=1.5e-3)
    assert co.pose.position == pytest.approx((0.5, 0.1, 0.0425), abs=2e-3)
    assert in_shape(co, can).all()
    # its box would reach 2 cm further out at the corners
    box_pose, dims = fit_box(can, floor_z=0.0, padding=0.005)
    assert np.hypot(dims[0], dims[1]) / 2 > co.dimensions[0] + 0.01
    # a square block's enclosing circle is larger than its box: the box
    block = rng.uniform([-0.025, -0.025, 0.0], [0.025, 0.025, 0.05], size=(500, 3)) + [0.5, 0.1, 0.0]
    co = fit_collision_object("block", block, floor_z=0.0, padding=0.005)
    assert co.shape == "box" and co.dimensions == pytest.approx((0.06, 0.06, 0.055), abs=2e-3)
