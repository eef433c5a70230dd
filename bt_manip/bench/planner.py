"""``bt-manip bench planner``'s work: one planning scene and planner per process (or Ray actor), then
each MotionBenchMaker problem planned in it (:func:`plan_problem`) to a row of figures."""

from __future__ import annotations

import time
from typing import Any

from bt_manip.bench.mbm import MbmProblem


def planner_setup(robot: str, planner: str, options: dict[str, Any]) -> dict[str, Any]:
    """The state a process plans problems in: the robot, a planning scene (its compiled kernel
    loaded) and the OMPL planner, and the names of the objects the last problem added."""
    from bt_manip.robot import load_robot
    from bt_manip.services.motion_planner import OmplMotionPlanner
    from bt_manip.services.collision import PybulletPlanningScene

    model = load_robot(robot)
    scene = PybulletPlanningScene(model, warm_up=True)
    return {"robot": model, "scene": scene, "current": [],
            "planner": OmplMotionPlanner(model, scene, planner=planner, **options)}


def plan_problem(state: dict[str, Any], job: tuple[int, MbmProblem, int, float, str]) -> dict[str, Any]:
    """Plan problem ``job = (i, problem, seed, timeout, fingers)`` (seed ``seed + i``; fingers ``clip``
    or ``request``) with an unpadded robot; its row (code, validity, solved, times, length, checks)."""
    from bt_manip.services.base import CollisionContext, PlanCode
    from bt_manip.services.motion_planner import path_length

    i, prob, seed, timeout, fingers_mode = job
    scene = state["scene"]
    for name in state["current"]:
        scene.remove_object(name)
    for obj in prob.objects:
        scene.add_object(obj)
    state["current"] = [obj.name for obj in prob.objects]
    fingers = prob.fingers if fingers_mode == "clip" else prob.request_fingers
    cpu0 = time.process_time()
    result = state["planner"].plan(prob.start, prob.goal, CollisionContext(default_padding=0.0), time_budget=timeout,
                                   seed=seed + i, fingers=fingers)
    cpu = time.process_time() - cpu0
    valid = result.code not in (PlanCode.START_STATE_IN_COLLISION, PlanCode.GOAL_IN_COLLISION, PlanCode.INVALID_GOAL)
    return {"scenario": prob.scenario, "problem": prob.name, "code": result.code.value,
            "message": result.message, "valid": valid, "solved": result.success,
            "time_ms": 1e3 * (result.planning_time + result.simplification_time),
            "path_length": path_length(result.path) if result.success else None,
            "checks": result.validity_checks, "cpu_ms": 1e3 * cpu}
