"""The default planning services of a robot, and the perception -> planning-scene sync.

A backend supplies the arm, the hand, its sensors, perception and the clock; everything that plans
is built here (:func:`build_services`), the same for every backend: kinematics, the planning
scene, the motion and Cartesian planners, the retimer, the grasp planners, the feasibility tester,
the place locations, the collision rules and the world model (:class:`PerceptionSync`).
"""

from __future__ import annotations

import importlib
import logging
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.services.base import (
    ArmController,
    HandController,
    HandSensors,
    Perception,
    PerceptionResult,
    Services,
    WorldClock,
)
from bt_manip.services.contexts import StageRules
from bt_manip.services.place_locations import resolve_locations

if TYPE_CHECKING:
    from bt_manip.robot import RobotModel
    from bt_manip.services.feasibility import FeasibilityTester
    from bt_manip.services.grasp_database import DatabaseGraspPlanner
    from bt_manip.services.object_model import ModelRecord
    from bt_manip.services.recognition import ModelFitRecogniser

log = logging.getLogger(__name__)

#: The default service implementations: (Services field, module, class, constructor arguments).
DEFAULT_SERVICES = (
    ("kinematics", "bt_manip.services.kinematics", "TorchKinematics", ("robot",)),
    ("scene", "bt_manip.services.collision", "PybulletPlanningScene", ("robot",)),
    ("motion_planner", "bt_manip.services.motion_planner", "OmplMotionPlanner", ("robot", "scene")),
    ("cartesian", "bt_manip.services.cartesian", "InterpolatedIK", ("robot", "kinematics", "scene")),
    ("retimer", "bt_manip.services.retimer", "ToppraRetimer", ("robot",)),
    ("cluster_planner", "bt_manip.services.grasp_planning", "ClusterGraspPlanner", ("robot",)),
)

#: The database planner returns at most this many grasps (the best cluster representatives): in the
#: shipped scenes the first feasible database grasp is nearly always among them, and every further
#: candidate that fails its feasibility test is one more entry in ``PickupResult.attempted_grasps``.
DATABASE_MAX_GRASPS = 10

#: The database planner's order: the grasp most likely clear among neighbours where the ones before
#: it were blocked, by the builder's clearance bit sets
#: (:func:`bt_manip.services.grasp_database.clutter_order`).
DATABASE_ORDER = "clutter"


class UnavailableService:
    """Stands in for a service whose module is not installed: any use raises :class:`ServiceError`."""

    def __init__(self, field: str, module: str) -> None:
        self._field = field
        self._module = module

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        raise ServiceError(f"the {self._field} service is not available: module '{self._module}' is not installed")

    def close(self) -> None:
        """Nothing to release."""

    def __repr__(self) -> str:
        return f"UnavailableService({self._field!r}, {self._module!r})"


def missing_services(services: Services) -> list[str]:
    """Names of the :class:`Services` fields that are :class:`UnavailableService` stand-ins."""
    return [name for name, *_ in DEFAULT_SERVICES if isinstance(getattr(services, name), UnavailableService)]


def build_default_services(robot: RobotModel, times: dict[str, float] | None = None,
                           check_budget: int | None = None) -> dict[str, Any]:
    """The default planning services, by :class:`Services` field; a module not installed yet gives an
    :class:`UnavailableService` (logged), any other import or construction error propagates. ``times``
    receives the seconds each one took (its module's import included); ``check_budget`` bounds every
    motion plan by checked states instead of its time budget (deterministic runs)."""
    built: dict[str, Any] = {"robot": robot}
    for field, module_name, cls_name, args in DEFAULT_SERVICES:
        t0 = time.perf_counter()
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            log.warning("service %s unavailable: module %s is not installed", field, module_name)
            built[field] = UnavailableService(field, module_name)
            continue
        if any(isinstance(built.get(a), UnavailableService) for a in args):
            dep = next(a for a in args if isinstance(built.get(a), UnavailableService))
            built[field] = UnavailableService(field, f"{module_name} (needs {dep})")
            continue
        extra = {"check_budget": int(check_budget)} if field == "motion_planner" and check_budget is not None else {}
        built[field] = getattr(module, cls_name)(*(built[a] for a in args), **extra)
        if times is not None:
            times[field] = time.perf_counter() - t0
    del built["robot"]
    return built


def build_database_planner(robot: RobotModel, grasp_db: Any, seed: int = 0) -> DatabaseGraspPlanner | None:
    """The database grasp planner of the ``grasp_db`` option, or None.

    ``"default"`` is the shipped database (``bt_manip/data/grasps.sqlite``; a warning and no planner
    when it is absent); ``None``, ``""`` or ``"none"`` means no database; anything else is a path or URL that
    must open (a missing or corrupt file raises :class:`~bt_manip.services.grasp_database.GraspDatabaseError`
    naming it). The planner returns the best :data:`DATABASE_MAX_GRASPS` cluster representatives in the
    :data:`DATABASE_ORDER` order.
    """
    if grasp_db is None or str(grasp_db) in ("", "none"):
        return None
    from bt_manip.services.grasp_database import DEFAULT_DB, DatabaseGraspPlanner

    if grasp_db == "default":
        if not DEFAULT_DB.exists():
            log.warning("the shipped grasp database %s is missing: known objects use the cluster planner", DEFAULT_DB)
            return None
        grasp_db = DEFAULT_DB
    return DatabaseGraspPlanner(robot, grasp_db, seed=seed, order=DATABASE_ORDER, max_grasps=DATABASE_MAX_GRASPS)


def build_recogniser(known: Sequence[ModelRecord], database_planner: DatabaseGraspPlanner | None) -> ModelFitRecogniser:
    """The recogniser of a robot: the grasp database's models (when one is open), then the ``known``
    shapes not in it (a backend's stand-in object database; shapes only, never poses)."""
    from bt_manip.services.recognition import ModelFitRecogniser

    shapes: list[ModelRecord] = []
    if database_planner is not None:
        shapes += database_planner.db.models()
    recogniser = ModelFitRecogniser([*shapes, *known])
    if database_planner is not None:  # the planner offers symmetric twins by the periods the recogniser reduces yaws by
        database_planner.symmetry = recogniser.symmetry
    return recogniser


class PerceptionSync:
    """The default :class:`~bt_manip.services.base.WorldModel`: perceives with the bundle's
    ``perception`` and makes its planning scene match what was seen (the services are looked up at
    each call, so that a fault injector's wrapped perception is the one asked)."""

    def __init__(self, services: Services) -> None:
        self.services = services
        self.last_perception: PerceptionResult | None = None
        self._perceived: set[str] = set()

    def refresh(self) -> PerceptionResult:
        """Perceive and make the planning scene match what was seen.

        Every collision object perception reports is added or replaced; objects added by an earlier
        refresh and no longer seen are removed, unless attached to the hand.
        """
        result = self.services.perception.perceive()
        self.last_perception = result
        scene = self.services.scene
        if isinstance(scene, UnavailableService):
            log.warning("no planning scene service: perception results are not stored")
            return result
        seen = {co.name for co in result.collision_objects}
        attached = set(scene.attached_objects())
        for name in sorted(self._perceived - seen - attached):
            if name in scene.object_names():
                scene.remove_object(name)
        for co in result.collision_objects:
            if co.name in attached:
                continue
            scene.add_object(co)
        self._perceived = seen
        return result

    def forget(self) -> None:
        """Empty the planning scene (objects detached and removed, the fingers open) and forget what
        was perceived."""
        s = self.services
        if not isinstance(s.scene, UnavailableService):
            for name in list(s.scene.attached_objects()):
                s.scene.detach(name, s.robot.home)
            for name in list(s.scene.object_names()):
                s.scene.remove_object(name)
            s.scene.set_fingers(s.robot.hand_posture("open"))
        self.last_perception = None
        self._perceived = set()


#: The services the default feasibility tester is built on.
FEASIBILITY_NEEDS = ("kinematics", "scene", "cartesian")


def default_feasibility(services: Services) -> FeasibilityTester | UnavailableService:
    """The default feasibility tester on the bundle's kinematics, scene and Cartesian planner (an
    :class:`UnavailableService` when one of those is)."""
    for need in FEASIBILITY_NEEDS:
        if isinstance(getattr(services, need), UnavailableService):
            return UnavailableService("feasibility", f"bt_manip.services.feasibility (needs {need})")
    from bt_manip.services.feasibility import FeasibilityTester

    return FeasibilityTester(services.robot, services.kinematics, services.scene, services.cartesian)


def build_services(robot: RobotModel, *, arm: ArmController, hand: HandController, perception: Perception,
                   clock: WorldClock, sensors: HandSensors | None = None, rng: np.random.Generator | None = None,
                   database_planner: DatabaseGraspPlanner | None = None, recogniser: Any = None,
                   check_budget: int | None = None, times: dict[str, float] | None = None) -> Services:
    """A robot's :class:`Services`: the backend's arm, hand, sensors, perception and clock with the
    default planning services (see :func:`build_default_services` for ``times`` and ``check_budget``)."""
    planning = build_default_services(robot, times, check_budget)
    services = Services(robot=robot, arm=arm, hand=hand, perception=perception, clock=clock, sensors=sensors,
                        rng=rng if rng is not None else np.random.default_rng(0), database_planner=database_planner,
                        recogniser=recogniser, collision_rules=StageRules(robot), place_locations=resolve_locations,
                        **planning)
    services.feasibility = default_feasibility(services)
    services.world_model = PerceptionSync(services)
    return services
