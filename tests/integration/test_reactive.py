"""The reactive grasp, lift and place in scripted scenes (the goal's use_reactive_* flags)."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from py_trees.common import Status

from bt_manip.api import TaskOutcome, open_task
from bt_manip.behaviours.reactive_place import ContactWatch
from bt_manip.bench.pick_place import reactive_goal
from bt_manip.bench.scenes import goal_for, random_scene
from bt_manip.geometry import Pose, quat_from_axis_angle, quat_to_matrix
from bt_manip.msgs import ManipulationResult as M
from bt_manip.robot import CONFIG_DIR, load_robot
from sim_world.scene import load_scene
from tests.integration.conftest import LIFT

PLACE = {"locations": [{"xy": [0.45, -0.25], "yaw": 0.0}],
         "approach": {"direction": [0, 0, -1], "desired_distance": 0.10, "min_distance": 0.05},
         "desired_retreat_distance": 0.10, "min_retreat_distance": 0.05}


def overhead_goal(reactive: bool, **extra: Any) -> dict[str, Any]:
    """box1 of the tabletop scene, grasped from above at its believed centre (0.5, 0)."""
    return {"pickup": {"target": "box1", "lift": LIFT, "allow_gripper_support_collision": True,
                       "use_reactive_execution": reactive, "use_reactive_lift": reactive,
                       "desired_grasps": [{"grasp_pose": {"position": [0.5, 0.0, 0.065], "orientation": [1, 0, 0, 0]},
                                           "desired_approach_distance": 0.10, "min_approach_distance": 0.05}],
                       **extra}}


def feedback(task: Any, name: str) -> str:
    return str(task.executive.find(name)[-1].behaviour.feedback_message)


def run_with_box_moved(goal: dict[str, Any], dy: float, friction: float | None = None,
                       mass: float | None = None, yaw: float = 0.0) -> tuple[TaskOutcome, Any, Any]:
    """Pick box1 after moving it ``dy`` sideways (and turning it by ``yaw``) in the world once
    perception has seen it (the planning scene keeps the old pose: a perception error); returns the
    outcome, the task's blackboard and the node feedback by name."""
    with open_task("pickup", "tabletop", goal, seed=1) as task:
        w = task.session.world
        if friction is not None or mass is not None:
            w.client.changeDynamics(w.body("box1"), -1, **({"lateralFriction": friction} if friction else {}),
                                    **({"mass": mass} if mass else {}))
        task.executive.add_breakpoint("move_to_pregrasp")
        task.executive.run()
        task.executive.remove_breakpoint("move_to_pregrasp")
        moved = w.object_pose("box1").translated([0.0, dy, 0.0])
        turn = Pose.of((0.0, 0.0, 0.0), quat_from_axis_angle([0, 0, 1], yaw))
        w.set_object_pose("box1", Pose.of(moved.position, (turn @ Pose.of((0.0, 0.0, 0.0), moved.q)).q))
        start = w.object_pose("box1")
        task.executive.add_breakpoint("attach")
        task.executive.run()
        task.executive.remove_breakpoint("attach")
        task.executive.add_breakpoint("lift_open_loop_or_reactive")
        task.executive.run()
        task.executive.remove_breakpoint("lift_open_loop_or_reactive")
        hand = w.link_pose(task.session.robot.hand.hand_frame)
        held_truth = hand.inverse() @ w.object_pose("box1")
        held_belief = hand.inverse() @ task.executive.services.scene.object_pose("box1")
        out = task.run()
        names = ("reactive_approach", "compliant_close", "adjust_grasp", "reactive_lift_servo", "approach",
                 "estimate_held_pose")
        fb = {n: feedback(task, n) for n in names}
        bb = dict(task.executive.blackboard.items())
        for n in names:
            bb.update(getattr(task.executive.find(n)[-1].behaviour, "outputs", {}))
        bb["start"] = start
        bb["held_truth"], bb["held_belief"] = held_truth, held_belief
        bb["sensors"] = task.session.services.sensors
        return out, bb, fb


def test_a_one_finger_touch_side_steps_toward_that_finger() -> None:
    # 2.5 cm off: the right finger (finger 1, world +y for this hand) lands on the box's top
    out, bb, fb = run_with_box_moved(overhead_goal(True), 0.025)
    assert out.status is Status.SUCCESS, fb
    assert "2 approaches, 1 side steps" in fb["reactive_approach"], fb
    side = np.asarray(bb["sensors"].finger_side(1))
    step = np.asarray(bb["side_steps"][0])
    assert float(step @ side) == pytest.approx(0.015, abs=0.003), "1.5 cm toward the touching finger"
    assert out.objects["box1"].position[2] > bb["start"].position[2] + LIFT["min_distance"]
    # the same scene open loop: the finger stubs on the box's top
    out, _, _ = run_with_box_moved(overhead_goal(False), 0.025)
    assert out.results["pickup"].manipulation_result is M.FAILED
    assert out.results["pickup"].attempted_grasp_results[-1].result_code.name == "MOVE_ARM_FAILED"


def yaw_between(a: Pose, b: Pose) -> float:
    """The turn (rad) about the hand's approach between two held poses, modulo a box's quarter turns."""
    ra, rb = quat_to_matrix(a.q), quat_to_matrix(b.q)
    rel = ra.T @ rb
    angle = math.atan2(rel[1, 0], rel[0, 0])
    return abs((angle + math.pi / 4) % (math.pi / 2) - math.pi / 4)


def test_the_held_pose_is_re_estimated_from_the_pads() -> None:
    # perception saw box1 0.1 rad off: the hand closes square to the belief and the box stays turned
    # between the pads (a face leaning on each); the pads' loads show by how much, and the planning
    # scene's attached box follows (the place is planned with it)
    out, bb, fb = run_with_box_moved(overhead_goal(True), 0.0, yaw=0.1)
    assert out.status is Status.SUCCESS, fb
    truth, belief = bb["held_truth"], bb["held_belief"]
    assert yaw_between(truth, bb["estimate"]) < 0.015, (fb["estimate_held_pose"], truth, bb["estimate"])
    assert yaw_between(belief, bb["estimate"]) < 1e-6, "the planning scene holds the estimate"
    assert bb["correction"]["turn_rad"] > 0.05 and bb["correction"]["faces_felt"] == 2, fb["estimate_held_pose"]
    assert "turned" in fb["estimate_held_pose"]
    # open loop: the attach keeps perception's belief (no estimate)
    out, bb, fb = run_with_box_moved(overhead_goal(False), 0.0, yaw=0.1)
    assert "estimate" not in bb
    assert yaw_between(bb["held_belief"], bb["held_truth"]) > 0.05


@pytest.mark.slow
def test_compliant_close_does_not_push_the_object() -> None:
    # 1.2 cm off: both fingers pass beside the box; one touches first when closing
    out, bb, fb = run_with_box_moved(overhead_goal(True), 0.012)
    assert out.status is Status.SUCCESS, fb
    assert "touched first; the arm followed it" in fb["compliant_close"], fb
    # the box was not shoved sideways toward the hand's centre before it was held
    lifted = out.objects["box1"]
    assert abs(lifted.position[1] - bb["start"].position[1]) < 0.004, (lifted.position, bb["start"].position)
    out, bb, _ = run_with_box_moved(overhead_goal(False), 0.012)
    assert abs(out.objects["box1"].position[1] - bb["start"].position[1]) > 0.008, "open loop pushes it"


def test_slip_raises_the_grip_force_and_the_heavy_slippery_box_is_lifted() -> None:
    out, bb, fb = run_with_box_moved(overhead_goal(True), 0.0, friction=0.3, mass=0.8)
    assert out.status is Status.SUCCESS, fb
    # the reactive grasp closes gently (hand.reactive.grasp_force, 10 N: 2 x 0.3 x 10 N < 7.8 N)
    assert bb["slips"] > 0 and bb["grip_force"] > 13.0, fb["reactive_lift_servo"]
    assert out.objects["box1"].position[2] > bb["start"].position[2] + LIFT["min_distance"]
    # open loop with the same 10 N grip: the box stays on the table (the tree's check after the lift
    # reports it, LIFT_FAILED)
    out, bb, _ = run_with_box_moved(overhead_goal(False, max_contact_force=10.0), 0.0, friction=0.3, mass=0.8)
    assert out.results["pickup"].manipulation_result is M.LIFT_FAILED
    assert out.objects["box1"].position[2] < bb["start"].position[2] + 0.02


@pytest.mark.slow
def test_a_drop_while_lifting_is_lift_failed() -> None:
    # far too heavy for the hand's 70 N at this friction: the servo cannot hold it
    out, bb, fb = run_with_box_moved(overhead_goal(True), 0.0, friction=0.05, mass=3.0)
    result = out.results["pickup"]
    assert result.manipulation_result is M.LIFT_FAILED, fb
    assert result.attempted_grasp_results[-1].result_code.name == "LIFT_FAILED"
    assert "dropped the object while lifting" in fb["reactive_lift_servo"]
    assert bb["slips"] > 0 and bb["grip_force"] > 10.0, "the servo raised the grip before the drop"


@pytest.mark.slow
def test_a_forward_adjustment_blocked_by_the_table_stops_and_closes_there(tmp_path: Path) -> None:
    # bench scene 33 (single, seed 0): the cylinder is first touched on the pads' distal rows only, so
    # the hand opens and moves forward, its fingertips already on the table: the move stops on the tip
    # contact (before, the arm was driven into the table until it failed: GRASP_FAILED), is not tried
    # again, and the close there holds the cylinder
    scene = random_scene(np.random.default_rng([0, 33]), "single", 33)
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(scene.data, sort_keys=False))
    with open_task("pick_and_place", path, reactive_goal(goal_for(scene), True), seed=33,
                   options={"warm_up": True}) as task:
        out = task.run()
        adjust = task.executive.find("adjust_grasp")[-1].behaviour
        assert out.status is Status.SUCCESS, feedback(task, "adjust_grasp")
        assert adjust.outputs["adjustments"] == ["forward (stopped: the fingertips or the palm touched)"], adjust.outputs


class GlitchySensors:
    """The hand's sensors with a scripted glitch: while armed, samples ``start`` to ``start + length - 1``
    (counted from arming) report slip, a finger effort jump and a wrist force jump that nothing caused."""

    def __init__(self, sensors: Any, start: int, length: int) -> None:
        self.sensors, self.start, self.length = sensors, start, length
        self.armed = False
        self.count = 0

    def finger_side(self, finger: int) -> Any:
        return self.sensors.finger_side(finger)

    def sample(self) -> Any:
        smp = self.sensors.sample()
        if not self.armed:
            return smp
        self.count += 1
        if self.start <= self.count < self.start + self.length:
            return dataclasses.replace(smp, slip=True, finger_efforts=tuple(e + 20.0 for e in smp.finger_efforts),
                                       wrist_force=np.asarray(smp.wrist_force) + [0.0, 0.0, 10.0])
        return smp


def place_on_raised_table(reactive: bool, raise_by: float,
                          glitch: tuple[int, int] | None = None) -> tuple[TaskOutcome, float, str, dict[str, Any]]:
    """Pick and place box1 with the world's table raised by ``raise_by`` after the pickup (the
    planning scene keeps the old top); returns the outcome, the box's bottom above the true top at
    the release, the descent's feedback and (reactive) its outputs. ``glitch``: (first sample, samples) of a spurious contact
    signal during the descent (see :class:`GlitchySensors`)."""
    goal = {"pickup": {"target": "box1", "lift": LIFT, "allow_gripper_support_collision": True},
            "place": {**PLACE, "use_reactive_place": reactive}}
    with open_task("pick_and_place", "tabletop", goal, seed=1) as task:
        ex, w = task.executive, task.session.world
        ex.add_breakpoint("move_to_preplace")
        ex.run()
        ex.remove_breakpoint("move_to_preplace")
        pos, orn = w.client.getBasePositionAndOrientation(w.table_id)
        w.client.resetBasePositionAndOrientation(w.table_id, [pos[0], pos[1], pos[2] + raise_by], orn)
        top = w.scene.table.top_z + raise_by
        if glitch is not None:
            services = ex.services  # the nodes' services (with the fault proxies, when any)
            services.sensors = fake = GlitchySensors(services.sensors, *glitch)
            fake.armed = True
        ex.add_breakpoint("release")  # the hand is about to open: the height it lets go from
        ex.run()
        height = w.object_pose("box1").position[2] - 0.05 - top
        out = task.run()
        name = "reactive_descend_guarded" if reactive else "descend"
        node = task.executive.find(name)[-1].behaviour
        return out, height, feedback(task, name), dict(getattr(node, "outputs", {}))


def test_an_early_contact_stops_the_descent() -> None:
    out, height, fb, outputs = place_on_raised_table(True, 0.01)
    assert out.status is Status.SUCCESS, fb
    assert "stopped by contact" in fb
    assert abs(height) < 0.005, height
    # the stop pressed the box onto the table (the wrist force far from the held baseline); the hand
    # opened only once the force was back near it: after the stopped arm settled, or after rising off
    # the table by at most place_back_off (how far depends on how the arm settled)
    reactive = load_robot(CONFIG_DIR / "panda.yaml").hand.reactive
    assert reactive is not None
    pressed = re.search(r"wrist force change ([0-9.]+) -> ([0-9.]+) N", fb)
    assert pressed is not None, fb
    assert float(pressed[1]) > reactive.release_wrist_force, fb
    assert 0.0 <= outputs["back_off"] <= reactive.place_back_off + 1e-3, outputs
    assert outputs["wrist_force_change"] <= reactive.release_wrist_force, outputs
    assert out.objects["box1"].position[2] == pytest.approx(0.06, abs=0.003), "resting on the raised table"


def test_a_spurious_contact_signal_does_not_stop_the_descent() -> None:
    # two cycles of slip, effort and wrist force that nothing caused, well after the start transient:
    # shorter than the confirmation (hand.reactive.contact_confirm_ticks, 3), ignored; the descent goes
    # on to the raised table
    out, height, fb, _ = place_on_raised_table(True, 0.01, glitch=(60, 2))
    assert out.status is Status.SUCCESS, fb
    assert "stopped by contact" in fb and "1 unconfirmed signals ignored" in fb, fb
    assert abs(height) < 0.005, height
    # the same signal lasting the confirmation stops the descent there, high above the table
    out, height, fb, _ = place_on_raised_table(True, 0.01, glitch=(60, 3))
    assert "stopped by contact: slip" in fb, fb
    assert height > 0.02, height


def test_contact_watch_confirms_over_consecutive_cycles_after_the_start() -> None:
    watch = ContactWatch(ignore=2, confirm=3)
    assert not watch.started
    assert not watch.update("") and not watch.update("")
    assert watch.started
    # a two-cycle blip is ignored (counted), a three-cycle signal stops, with its first reason
    assert not watch.update("slip") and not watch.update("slip") and not watch.update("")
    assert watch.ignored == 1
    assert not watch.update("wrist force changed by 5.0 N") and not watch.update("slip")
    assert watch.update("slip") and watch.why == "wrist force changed by 5.0 N"


def bare_robot_scene(tmp_path: Path) -> Path:
    """The tabletop scene with a Panda whose hand has no sensors."""
    text = (CONFIG_DIR / "panda.yaml").read_text()
    start, end = text.index("  # Simulated fingertip sensing"), text.index("gripper:")
    robot = tmp_path / "panda_bare.yaml"
    robot.write_text(text[:start] + "\n" + text[end:])
    scene = load_scene("tabletop")
    data = yaml.safe_load(Path(scene.file).read_text())
    data["robot"] = str(robot)
    path = tmp_path / "tabletop_bare.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize("flag", ["use_reactive_execution", "use_reactive_lift"])
def test_a_hand_without_sensors_is_refused_for_reactive_pickup(tmp_path: Path, flag: str) -> None:
    goal = {"pickup": {"target": "box1", "lift": LIFT, flag: True}}
    with open_task("pickup", bare_robot_scene(tmp_path), goal, seed=0) as task:
        out = task.run()
        error = task.executive.get("error")
    assert out.results["pickup"].manipulation_result is M.ERROR
    assert f"{flag} requested" in error and "panda_bare.yaml" in error and "has no sensors" in error


def test_a_hand_without_sensors_is_refused_for_reactive_place(tmp_path: Path) -> None:
    goal = {"pickup": {"target": "box1", "lift": LIFT, "allow_gripper_support_collision": True},
            "place": {**PLACE, "use_reactive_place": True}}
    with open_task("pick_and_place", bare_robot_scene(tmp_path), goal, seed=0) as task:
        out = task.run()
    assert out.results["pickup"].manipulation_result is M.SUCCESS
    assert out.results["place"].manipulation_result is M.ERROR
