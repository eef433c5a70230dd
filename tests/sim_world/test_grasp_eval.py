"""The grasp database builder's physics (sim_world.grasp_eval) and its grasps in the simulated world."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from py_trees.common import Status

from bt_manip.api import open_task
from bt_manip.geometry import Pose, matrix_to_quat, quat_from_rpy, quat_to_matrix
from bt_manip.robot import load_robot
from bt_manip.services.defaults import DATABASE_ORDER
from bt_manip.services.grasp_database import (
    GraspDatabase,
    build,
    clutter_order,
    hand_record,
    load_evaluator,
    symmetry_turns,
    twin_order,
)
from sim_world.grasp_eval import (
    CLUTTER_LAYOUTS,
    GraspEvalError,
    HandWorld,
    SimGraspEvaluator,
    evaluate,
    hand_urdf,
    model_from_text,
    models_of_scene,
)
from sim_world.perception import ModelRegistry
from sim_world.scene import load_scene

ROBOT = load_robot("panda")
LIFT = {"direction": [0, 0, 1], "desired_distance": 0.10, "min_distance": 0.05}


def test_the_entry_point_finds_the_sim_evaluator() -> None:
    assert isinstance(load_evaluator("sim"), SimGraspEvaluator)


def test_the_hand_alone_is_the_urdf_below_the_attach_link(tmp_path: Path) -> None:
    root = ET.parse(hand_urdf(ROBOT, tmp_path)).getroot()
    links = {e.get("name") for e in root.findall("link")}
    assert links == {"panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_grasptarget"}
    meshes = [m.get("filename", "") for m in root.iter("mesh")]
    assert meshes and all(Path(m).is_absolute() and Path(m).is_file() for m in meshes)


def test_model_ids_are_those_perception_reports() -> None:
    scene = load_scene("clutter")
    registry = ModelRegistry.from_scene(scene)
    models = models_of_scene("clutter")
    assert {m.name for m in models} == {"can", "block"}
    assert {m.model_id for m in models} == set(registry.models)
    assert model_from_text("cylinder:0.03x0.12").model_id == next(m.model_id for m in models if m.name == "can")
    duck = model_from_text("urdf:duck_vhacd.urdf@0.7@1.5708,0")
    assert duck.shape == "mesh" and duck.mesh == "duck_vhacd.urdf" and duck.resting == (1.5708, 0.0)
    with pytest.raises(GraspEvalError, match="bad model 'cone:0.1'"):
        model_from_text("cone:0.1")
    with pytest.raises(GraspEvalError, match="box takes 3 positive dimensions"):
        model_from_text("box:0.05x0.05")


def test_an_object_wider_than_the_hand_gets_no_grasps() -> None:
    assert evaluate(model_from_text("box:0.10x0.10x0.10"), ROBOT, 20, seed=0) == []


@pytest.fixture(scope="module")
def small_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The clutter scene's block, 12 samples, in a fresh database."""
    path = tmp_path_factory.mktemp("gdb") / "small.sqlite"
    block = next(m for m in models_of_scene("clutter") if m.name == "block")
    with GraspDatabase.open(path, create=True) as db:
        build(db, [block], ROBOT, SimGraspEvaluator(), samples=12, seed=5)
    return path


def test_a_small_build_is_reproducible_and_scored(small_db: Path) -> None:
    with GraspDatabase.open(small_db) as db:
        (block,) = db.models()
        stored = db.grasps(block.model_id, ROBOT.hand.hand_database_name)
    assert len(stored) >= 3, "12 samples of a 6 x 3 x 5 cm block should give a few grasps"
    assert [g.quality for g in stored] == sorted((g.quality for g in stored), reverse=True)
    assert any(g.cluster_rep for g in stored)
    for g in stored:
        assert 0 < g.quality <= 1 and g.evaluation["slip_m"] < 0.02 and g.pre_grasp == (0.04, 0.04)
        approach = g.pose.rotation[:, 2]
        assert approach[2] < 0.5, "nothing approaches from under the support"
        clutter = g.evaluation["clutter"]
        assert clutter["layouts"] == CLUTTER_LAYOUTS and 0 < int(clutter["clear"], 16) < 1 << CLUTTER_LAYOUTS
    again = evaluate(block, ROBOT, 12, seed=5 * 1000)  # build() seeds model i with seed * 1000 + i
    assert [g.pose.p.tolist() for g in again] == [g.pose.p.tolist() for g in stored]
    assert [g.evaluation["clutter"] for g in again] == [g.evaluation["clutter"] for g in stored]
    assert [g.quality for g in again] == pytest.approx([g.quality for g in stored])


def test_the_built_grasps_pick_up_the_block_in_the_simulation(small_db: Path, tmp_path: Path) -> None:
    scene = tmp_path / "block_alone.yaml"
    scene.write_text("robot: panda\ntable: {center: [0.55, 0.0], size: [0.8, 1.2], top_z: 0.0}\nobjects:\n"
                     "  - {name: block, shape: box, size: [0.06, 0.03, 0.05], xy: [0.5, 0.05], yaw: 0.4, mass: 0.08, "
                     "known: true}\n")
    goal = {"pickup": {"target": "block", "lift": LIFT, "allow_gripper_support_collision": True}}
    with open_task("pickup", scene, goal, seed=0, grasp_db=small_db) as task:
        start = task.session.object_poses()["block"]
        out = task.run()
        grasps = task.executive.blackboard.get("grasps")
        target = task.executive.blackboard.get("pickup").target
    assert out.status is Status.SUCCESS
    with GraspDatabase.open(small_db) as db:
        records = db.grasps(target.potential_models[0].model_id, ROBOT.hand.hand_database_name,
                            cluster_reps_only=True)
    model_pose = target.potential_models[0].pose
    assert DATABASE_ORDER == "clutter"
    records = [records[i] for i in clutter_order(records)]
    # the database's grasps, moved to the block, in the sim's order, each followed by its twin turned
    # half a turn about the block's vertical (its symmetry)
    turns = [Pose.of((0, 0, 0), matrix_to_quat(t)) for t in symmetry_turns(math.pi)]
    expected = []
    for r in records:
        twins = [model_pose @ t @ r.pose for t in turns]
        expected += [twins[k] for k in twin_order(twins)]
    assert len(grasps) == 2 * len(records)
    for g, e in zip(grasps, expected, strict=True):
        np.testing.assert_allclose(g.grasp_pose.matrix(), e.matrix(), atol=1e-9)
    result = out.results["pickup"]
    assert result.grasp in grasps
    rise = out.objects["block"].position[2] - start.position[2]
    assert rise >= LIFT["min_distance"] - 1e-3
    assert math.isfinite(rise)
    assert hand_record(ROBOT).name == "franka_hand"


def test_the_clearance_among_neighbours_tells_hand_poses_apart() -> None:
    """Bit sets of the random neighbour layouts where the open hand and the wrist stay clear."""
    def jaccard(a: int, b: int) -> float:
        return (a & b).bit_count() / max(1, (a | b).bit_count())

    down = [Pose.of([0.0, 0.0, -0.005], quat_from_rpy(math.pi, 0.0, yaw)) for yaw in (0.0, math.pi, math.pi / 2)]
    side = Pose.of([0.0, 0.0, 0.0], quat_from_rpy(0.0, math.pi / 2, 0.0))  # from -x, horizontal, wrist low
    with HandWorld(ROBOT, model_from_text("box:0.06x0.03x0.05")) as w:
        masks = w.clutter_clearance([*down, side], 128, np.random.default_rng(0))
        assert masks == w.clutter_clearance([*down, side], 128, np.random.default_rng(0))
    share = [m.bit_count() / 128 for m in masks]
    assert 0.5 < share[0] < 0.95, "from above, the hand is blocked by some neighbours, not by most"
    assert jaccard(masks[0], masks[1]) > 0.9, "turned half a turn, the hand meets the same neighbours"
    assert jaccard(masks[0], masks[2]) < 0.8, "the fingers across the other side meet other neighbours"
    assert share[3] < share[0] - 0.2, "the wrist low beside the block meets more neighbours"


def test_a_mesh_model_resting_on_its_side_gets_grasps() -> None:
    duck = model_from_text("urdf:duck_vhacd.urdf@0.7@1.5708,0")
    grasps = evaluate(duck, ROBOT, 16, seed=0)
    assert len(grasps) >= 3
    rest = quat_to_matrix(quat_from_rpy(1.5708, 0.0, 0.0))  # the model frame as it rests on the table
    for g in grasps:
        assert g.evaluation["slip_m"] < 0.02
        assert (rest @ g.pose.rotation[:, 2])[2] < 0.5, "nothing approaches from under the support"
