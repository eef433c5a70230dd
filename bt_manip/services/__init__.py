"""Backend services: protocols (:mod:`bt_manip.services.base`) and default implementations."""

from __future__ import annotations

import os

# One BLAS thread unless the user asks for more. The services' linear algebra is small (3 x 3 to
# 100 x 7); with OpenBLAS's default of one thread per core, scipy.linalg.solve of a 3 x 3 system
# (a 3-waypoint path's spline) took 16 ms instead of 0.07 ms on a loaded 2-core machine: the
# threads' wake-up, not the arithmetic. Read when scipy's (and numpy's) BLAS is loaded.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from bt_manip.services.base import (  # noqa: E402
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
