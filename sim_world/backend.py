"""The ``sim`` backend: a session of the pybullet world with the simulated robot's services.

The simulated world supplies the arm and hand controllers, the hand's sensors, perception (and the
scene's known object shapes for the recogniser) and the clock; the planning services are
bt_manip's defaults (:func:`bt_manip.services.defaults.build_services`).

Registered as the entry point ``sim = "sim_world.backend:open_session"`` (group
``bt_manip.backends``); ``bt_manip`` reaches it through :func:`bt_manip.backend.load_backend`.
"""

from __future__ import annotations

import functools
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
from bt_manip.services.base import Closeable, PerceptionResult, Services
from bt_manip.services.defaults import UnavailableService, build_database_planner, build_recogniser, build_services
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
        if s.world_model is not None:
            s.world_model.forget()
        if isinstance(s.database_planner, Closeable):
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
        s.recogniser = parts["recogniser"]
        s.rec.clear()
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

    @property
    def last_perception(self) -> PerceptionResult | None:
        """The last result of :meth:`refresh_planning_scene`."""
        return self.services.world_model.last_perception if self.services.world_model is not None else None

    def refresh_planning_scene(self) -> PerceptionResult:
        """Perceive and make the planning scene match what was seen (the services' world model,
        :class:`bt_manip.services.defaults.PerceptionSync`)."""
        if self.services.world_model is None:
            raise ServiceError("this session's services have no world model")
        return self.services.world_model.refresh()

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
        self.services.close()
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
    recogniser = build_recogniser(models.shapes(), database_planner)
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
    services: Services | None = None
    database_planner = None
    try:
        t0 = time.perf_counter()
        database_planner = build_database_planner(model, opts["grasp_db"], seed)
        startup["database_planner"] = time.perf_counter() - t0
        parts = _world_parts(sc, world, seed, opts, database_planner)
        services = build_services(model, arm=parts["arm"], hand=parts["hand"], perception=parts["perception"],
                                  clock=parts["clock"], sensors=parts["sensors"], rng=parts["rng"],
                                  database_planner=database_planner, recogniser=parts["recogniser"],
                                  check_budget=opts["planner_check_budget"], times=startup)
        session = SimSession(sc, model, world, services, parts["camera"], parts["models"])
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
        if services is not None:
            services.close()
        elif database_planner is not None:
            database_planner.close()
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
