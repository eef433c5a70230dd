"""Backend services: protocols (:mod:`bt_manip.services.base`) and default implementations."""

from __future__ import annotations

from bt_manip.services.base import (
    ALL,
    ArmController,
    CartesianPlanner,
    CartesianResult,
    CollisionContext,
    Contact,
    ExecStatus,
    GraspPlanner,
    HandController,
    HandPosture,
    IKResult,
    Kinematics,
    MotionPlanner,
    Perception,
    PerceptionResult,
    PlanCode,
    PlanningScene,
    PlanResult,
    Retimer,
    Services,
    StopReason,
    Trajectory,
    WorldClock,
)

__all__ = [
    "ALL", "ArmController", "CartesianPlanner", "CartesianResult", "CollisionContext", "Contact", "ExecStatus",
    "GraspPlanner", "HandController", "HandPosture", "IKResult", "Kinematics", "MotionPlanner", "Perception",
    "PerceptionResult", "PlanCode", "PlanningScene", "PlanResult", "Retimer", "Services", "StopReason",
    "Trajectory", "WorldClock",
]
