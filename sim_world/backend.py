"""The ``sim`` backend: a session of the pybullet world with the simulated robot's services.

Registered as the entry point ``sim = "sim_world.backend:open_session"`` (group
``bt_manip.backends``); ``bt_manip`` reaches it through :func:`bt_manip.backend.load_backend`.
"""

from __future__ import annotations

import functools
import importlib
import logging
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.errors import ServiceError, choices_text
from bt_manip.geometry import Pose
from bt_manip.goals import SceneInfo
from bt_manip.robot import RobotModel, load_robot
from bt_manip.services.base import PerceptionResult, Services
from bt_manip.services.object_model import ModelRecord
from bt_manip.services.recognition import ModelFitRecogniser
from sim_world.camera import SimCamera
from sim_world.controllers import SimArmController, SimClock, SimHandController
from sim_world.perception import ModelRegistry, SimPerception
from sim_world.scene import Scene, load_scene
from sim_world.sensors import SimHandSensors
from sim_world.world import SimWorld

log = logging.getLogger(__name__)

#: ``options`` of :func:`open_session` and their defaults.
OPTIONS: dict[str, Any] = {
    "depth_noise": None,          # m; None: the scene camera's own depth_noise
    "position_noise": 0.0,        # m, recognised objects' x, y
    "yaw_noise": 0.0,             # rad, recognised objects' yaw
    "box_padding": 0.005,         # m, fitted boxes of unknown objects
    "tracking_tolerance": 0.05,   # rad, arm controller
    "perceive": True,             # perceive once and fill the planning scene on opening
    "grasp_db": "default",        # grasp database path or sqlite:/// URL; "default": the shipped one; None: none
    "warm_up": False,             # pay the one-off first-call costs (toppra, the collision kernel) on opening
    "planner_check_budget": None,  # checked states per motion plan instead of its time budget (deterministic)
}

#: Environment variable with a default ``planner_check_budget`` (the test suite sets it, so that
#: worlds in the processes it starts plan deterministically too).
CHECK_BUDGET_ENV = "BT_MANIP_PLANNER_CHECK_BUDGET"

#: The default service implementations: (Services field, module, class, constructor arguments).
DEFAULT_SERVICES = (
    ("kinematics", "bt_manip.services.kinematics", "TorchKinematics", ("robot",)),
    ("scene", "bt_manip.services.collision", "PybulletPlanningScene", ("robot",)),
    ("motion_planner", "bt_manip.services.motion_planner", "OmplMotionPlanner", ("robot", "scene")),
    ("cartesian", "bt_manip.services.cartesian", "InterpolatedIK", ("robot", "kinematics", "scene")),
    ("retimer", "bt_manip.services.retimer", "ToppraRetimer", ("robot",)),
    ("cluster_planner", "bt_manip.services.grasp_planning", "ClusterGraspPlanner", ("robot",)),
)


class UnavailableService:
    """Stands in for a service whose module is not installed: any use raises :class:`ServiceError`."""

    def __init__(self, field: str, module: str) -> None:
        self._field = field
        self._module = module

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        raise ServiceError(f"the {self._field} service is not available: module '{self._module}' is not installed")

    def __repr__(self) -> str:
        return f"UnavailableService({self._field!r}, {self._module!r})"


def missing_services(services: Services) -> list[str]:
    """Names of the :class:`Services` fields that are :class:`UnavailableService` stand-ins."""
    return [name for name, *_ in DEFAULT_SERVICES if isinstance(getattr(services, name), UnavailableService)]


class SimSession:
    """A running simulated world (implements :class:`bt_manip.backend.Session`).

    Attributes:
        services: The services behaviours call (planning on the robot's belief, control on the world).
        scene_name: The scene file's stem.
        scene: The validated scene.
        robot: The robot model.
        world: The physics world (ground truth; for tests, results and pictures only).
        camera: The scene camera.
        models: Known object models (stand-in object database).
        last_perception: The last result of :meth:`refresh_planning_scene`.
        startup: Seconds each step of opening took (``world``, each service by its field,
            ``database_planner``, ``perception``, ``warm_up``), for ``bt-manip bench startup``.
    """

    def __init__(self, scene: Scene, robot: RobotModel, world: SimWorld, services: Services, camera: SimCamera,
                 models: ModelRegistry) -> None:
        self.scene = scene
        self.scene_name = scene.name
        self.robot = robot
        self.world = world
        self.services = services
        self.camera = camera
        self.models = models
        self.last_perception: PerceptionResult | None = None
        self._perceived: set[str] = set()
        self.startup: dict[str, float] = {}
        self._opened: tuple[int, bool, dict[str, Any]] = (0, False, dict(OPTIONS))

    def reset(self) -> None:
        """Put everything back as :func:`open_session` left it, in this process and without rebuilding
        the planning services: a new physics world of the same scene (settled), new controllers,
        camera, perception and generators of the same seeds, the planning scene emptied (objects
        detached and removed, the fingers open) and filled again from a new perception, the database
        planner re-seeded, the timings and executed trajectories cleared."""
        seed, gui, opts = self._opened
        s = self.services
        scene = s.scene
        if not isinstance(scene, UnavailableService):
            for name in list(scene.attached_objects()):
                scene.detach(name, self.robot.home)
            for name in list(scene.object_names()):
                scene.remove_object(name)
            if hasattr(scene, "set_fingers"):
                scene.set_fingers(self.robot.hand_posture("open"))
        if s.database_planner is not None and hasattr(s.database_planner, "close"):
            s.database_planner.close()
        s.database_planner = None
        self.world.close()
        self.world = SimWorld(self.scene, self.robot, seed=seed, gui=gui)
        s.database_planner = build_database_planner(self.robot, opts["grasp_db"], seed)
        parts = _world_parts(self.scene, self.world, seed, opts, s.database_planner)
        self.camera, self.models = parts["camera"], parts["models"]
        s.perception, s.arm, s.hand, s.clock, s.rng = (parts["perception"], parts["arm"], parts["hand"],
                                                       parts["clock"], parts["rng"])
        s.sensors = parts["sensors"]
        s.extras["models"] = self.models
        s.extras["recogniser"] = parts["recogniser"]
        s.timings.clear()
        s.executed.clear()
        self.last_perception = None
        self._perceived = set()
        if opts["perceive"]:
            self.refresh_planning_scene()

    def warm_up(self) -> None:
        """Pay the services' one-off first-call costs now (toppra's imports and first solve, the
        collision kernel's load), so that they do not fall into the first task's planning time."""
        robot = self.robot
        if not isinstance(self.services.scene, UnavailableService):
            self.services.scene.valid(robot.home)
        if not isinstance(self.services.retimer, UnavailableService):
            self.services.retimer.retime(np.stack([robot.home, robot.home + 0.1 * (robot.upper - robot.home)]))

    def refresh_planning_scene(self) -> PerceptionResult:
        """Perceive and make the planning scene match what was seen (the robot's belief).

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

    def object_poses(self) -> dict[str, Pose]:
        """Ground-truth world poses of the movable objects (for results, never for planning)."""
        return self.world.object_poses()

    def world_faults(self) -> list[str]:
        """Names of the world faults this world offers (``sim_world/faults.py``)."""
        from sim_world.faults import WORLD_FAULTS

        return sorted(WORLD_FAULTS)

    def apply_world_fault(self, name: str, params: dict[str, Any], target: str | None) -> str:
        """Change the physics world behind the robot's back (a fault); returns what was done."""
        from sim_world.faults import apply_world_fault

        return apply_world_fault(self.world, name, params, target)

    def ground_truth(self) -> dict[str, Any]:
        """What the world really is, for checks (never for planning): ``held`` (objects between the
        fingers), ``arm_speed`` (rad/s) and ``contacts`` (of arm links beyond the hand's touch links)."""
        from sim_world.faults import arm_report, held_objects

        return {"held": held_objects(self.world), **arm_report(self.world)}

    def render(self, width: int = 640, height: int = 480) -> np.ndarray:
        """(height, width, 3) uint8 RGB image from the scene camera."""
        return self.camera.with_size(width, height).render_rgb()

    def project(self, points: np.ndarray, width: int = 640, height: int = 480) -> np.ndarray:
        """Pixel coordinates (N, 2) (column, row) of world points (N, 3) in :meth:`render`'s image of that size
        (optional for a backend: the demo marks its pictures with it)."""
        return self.camera.with_size(width, height).project(points)

    def close(self) -> None:
        """Release the planning scene's and the world's pybullet clients."""
        scene = self.services.scene
        if not isinstance(scene, UnavailableService) and hasattr(scene, "close"):
            scene.close()
        db_planner = self.services.database_planner
        if db_planner is not None and hasattr(db_planner, "close"):
            db_planner.close()
        self.world.close()

    def __enter__(self) -> SimSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _world_parts(sc: Scene, world: SimWorld, seed: int, opts: dict[str, Any],
                 database_planner: Any = None) -> dict[str, Any]:
    """What a session builds on its physics world: camera, models, the recogniser (of the database
    planner's models and the scene's), perception, controllers, clock, rng."""
    spec = sc.camera
    if opts["depth_noise"] is not None:
        from dataclasses import replace

        spec = replace(spec, depth_noise=float(opts["depth_noise"]))
    camera = SimCamera(world, spec)
    models = ModelRegistry.from_scene(sc)
    recogniser = build_recogniser(models, database_planner)
    perception = SimPerception(world, camera, np.random.default_rng([seed, 1]),
                               position_noise=float(opts["position_noise"]), yaw_noise=float(opts["yaw_noise"]),
                               box_padding=float(opts["box_padding"]), registry=models, recogniser=recogniser)
    arm = SimArmController(world, tracking_tolerance=float(opts["tracking_tolerance"]))
    hand = SimHandController(world)
    # after the controllers: the sensors sample what a control period did
    sensors = SimHandSensors(world, np.random.default_rng([seed, 2])) if world.robot.hand.sensors is not None else None
    return {"camera": camera, "models": models, "perception": perception, "recogniser": recogniser, "arm": arm,
            "hand": hand, "sensors": sensors, "clock": SimClock(world), "rng": np.random.default_rng(seed)}


def _check_options(options: dict[str, Any] | None) -> dict[str, Any]:
    opts = dict(OPTIONS)
    for key, value in (options or {}).items():
        if key not in OPTIONS:
            raise ServiceError(f"unknown sim backend option '{key}'; valid options: {choices_text(OPTIONS)}")
        opts[key] = value
    env = os.environ.get(CHECK_BUDGET_ENV)
    if opts["planner_check_budget"] is None and env:
        opts["planner_check_budget"] = int(env) if env.isdigit() and int(env) > 0 else env
    budget = opts["planner_check_budget"]
    if budget is not None and (isinstance(budget, bool) or not isinstance(budget, int) or budget < 1):
        raise ServiceError(f"planner_check_budget (or {CHECK_BUDGET_ENV}): expected a positive integer, got {budget!r}")
    return opts


def build_default_services(robot: RobotModel, times: dict[str, float] | None = None) -> dict[str, Any]:
    """The default planning services, by :class:`Services` field; a module not installed yet gives an
    :class:`UnavailableService` (logged), any other import or construction error propagates. ``times``
    receives the seconds each one took (its module's import included)."""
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
        built[field] = getattr(module, cls_name)(*(built[a] for a in args))
        if times is not None:
            times[field] = time.perf_counter() - t0
    del built["robot"]
    return built


#: The database planner returns at most this many grasps (the best cluster representatives): in the
#: shipped scenes the first feasible database grasp is nearly always among them, and every further
#: candidate that fails its feasibility test is one more entry in ``PickupResult.attempted_grasps``.
DATABASE_MAX_GRASPS = 10

#: The database planner's order: the grasp most likely clear among neighbours where the ones before
#: it were blocked, by the builder's clearance bit sets
#: (:func:`bt_manip.services.grasp_database.clutter_order`).
DATABASE_ORDER = "clutter"


def build_database_planner(robot: RobotModel, grasp_db: Any, seed: int = 0) -> Any:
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


def build_recogniser(models: ModelRegistry, database_planner: Any) -> ModelFitRecogniser:
    """The recogniser of a session: the grasp database's models (when one is open), then the scene's
    declared known shapes not in it (the stand-in object database; shapes only, never poses)."""
    shapes: list[ModelRecord] = []
    db = getattr(database_planner, "db", None)
    if db is not None:
        shapes += db.models()
    recogniser = ModelFitRecogniser([*shapes, *models.shapes()])
    if db is not None:  # the planner offers symmetric twins by the periods the recogniser reduces yaws by
        database_planner.symmetry = recogniser.symmetry
    return recogniser


def open_session(scene: str | Path | Scene, *, robot: str | Path | RobotModel | None = None, seed: int = 0,
                 gui: bool = False, options: dict[str, Any] | None = None) -> SimSession:
    """Open the simulated world of a scene with the simulated robot's services.

    Args:
        scene: A scene file path, the name of a shipped scene (``sim_world/scenes/``), or a Scene.
        robot: Override of the scene's robot: a name, a robot file, or a RobotModel.
        seed: Seeds the services' generator (``Services.rng``) and perception noise.
        gui: Open a pybullet window (needs a display).
        options: See :data:`OPTIONS`.

    Raises:
        SceneError: a bad scene file (every problem, located).
        ConfigError: a bad robot file.
        ServiceError: an unknown option.
        SimError: ``gui`` without a display.
    """
    opts = _check_options(options)
    t0 = time.perf_counter()
    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    model = robot if isinstance(robot, RobotModel) else load_robot(robot if robot is not None else sc.robot)
    world = SimWorld(sc, model, seed=seed, gui=gui)
    startup = {"world": time.perf_counter() - t0}
    planning: dict[str, Any] = {}
    database_planner = None
    try:
        t0 = time.perf_counter()
        database_planner = build_database_planner(model, opts["grasp_db"], seed)
        startup["database_planner"] = time.perf_counter() - t0
        parts = _world_parts(sc, world, seed, opts, database_planner)
        camera, models, perception = parts["camera"], parts["models"], parts["perception"]
        arm, hand, clock, rng = parts["arm"], parts["hand"], parts["clock"], parts["rng"]
        sensors = parts["sensors"]
        planning = build_default_services(model, startup)
        if opts["planner_check_budget"] is not None and hasattr(planning["motion_planner"], "check_budget"):
            planning["motion_planner"].check_budget = int(opts["planner_check_budget"])
        services = Services(robot=model, kinematics=planning["kinematics"], scene=planning["scene"],
                            motion_planner=planning["motion_planner"], cartesian=planning["cartesian"],
                            retimer=planning["retimer"], arm=arm, hand=hand, perception=perception, clock=clock,
                            cluster_planner=planning["cluster_planner"], database_planner=database_planner,
                            sensors=sensors, rng=rng,
                            extras={"models": models, "recogniser": parts["recogniser"]})
        session = SimSession(sc, model, world, services, camera, models)
        session.startup = startup
        session._opened = (seed, gui, opts)
        if opts["perceive"]:
            t0 = time.perf_counter()
            session.refresh_planning_scene()
            startup["perception"] = time.perf_counter() - t0
        if opts["warm_up"]:
            t0 = time.perf_counter()
            session.warm_up()
            startup["warm_up"] = time.perf_counter() - t0
    except BaseException:
        if database_planner is not None and hasattr(database_planner, "close"):
            database_planner.close()
        ps = planning.get("scene")
        if ps is not None and not isinstance(ps, UnavailableService) and hasattr(ps, "close"):
            ps.close()
        world.close()
        raise
    return session


def describe_scene(scene: str | Path | Scene) -> SceneInfo:
    """The names a goal is checked against, from the scene and robot files alone (no physics).

    Raises:
        SceneError: a bad scene file. ConfigError: a bad robot file.
    """
    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    objects = tuple(o.name for o in sc.objects)
    surfaces = ("table", *(o.name for o in sc.obstacles), *objects)
    return SceneInfo(sc.name, sc.file, objects, surfaces, _robot_frame(sc.robot, *_stamp(sc.robot)))


def _stamp(robot: str) -> tuple[str, float]:
    """The robot file a scene names, and its modification time (for :func:`_robot_frame`'s cache)."""
    from bt_manip.robot import CONFIG_DIR

    p = Path(robot) if Path(robot).suffix in (".yaml", ".yml") else CONFIG_DIR / f"{robot}.yaml"
    try:
        return str(p.resolve()), p.stat().st_mtime
    except OSError:
        return str(p), 0.0


@functools.lru_cache(maxsize=16)
def _robot_frame(robot: str, file: str, mtime: float) -> str:
    """The robot's planning frame (its file validated once per version of the file)."""
    return load_robot(robot).hand.robot_frame


open_session.describe = describe_scene  # type: ignore[attr-defined] # see bt_manip.backend.describe
