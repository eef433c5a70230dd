"""A peer planner for ``bt-manip bench planner --peer pybullet-planning``.

The peer is the PyPI package ``pybullet-planning`` (``pip install 'bt_manip[bench]'``): its
``plan_joint_motion`` (bidirectional RRT with random restarts and shortcut smoothing, in Python,
collision checks by pybullet's ``getClosestPoints``) solves the same MotionBenchMaker problems
against the same collision geometry as the OMPL planner:

* the same robot URDF, loaded at the origin (MBM's world is the robot's base frame) with a fixed
  base, the fingers at the problem's (clipped) positions, no padding (distance 0);
* the same primitives (boxes, cylinders, spheres) as static pybullet bodies;
* the same self-collision exclusions (the planning scene's ``excluded_self_pairs``, by link name);
* the same joint limits (``RobotModel.lower`` / ``upper``);
* the same time budget (``max_time``; the iteration cap is lifted so that the budget is the only
  limit), smoothing within the budget (the package's default of 20 iterations).

Differences that remain (stated in the report): pybullet-planning checks motions at its default
per-joint step of 0.05 rad (max-norm) where the OMPL planner uses a joint-space L2 step, and it
checks only the moving links against obstacles (the fixed base link never moves).

pybullet-planning keeps its pybullet client id in a module constant (0), so the peer runs in a
process of its own (:class:`PeerProcess`, spawned), where its client is the first one. Times are
measured inside that process (wall clock around ``plan_joint_motion``), so the inter-process
exchange is not counted.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import multiprocessing as mp
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.errors import BtManipError
from bt_manip.msgs import CollisionObject

log = logging.getLogger(__name__)

PEERS = ("pybullet-planning",)
PACKAGE = "pybullet_planning"


class PeerError(BtManipError):
    """The peer planner cannot run (package missing, worker died, bad robot description)."""


def peer_unavailable(name: str = "pybullet-planning") -> str | None:
    """Why the peer cannot run here (``None`` when it can)."""
    if name not in PEERS:
        return f"unknown peer '{name}'; peers: {', '.join(PEERS)}"
    if importlib.util.find_spec(PACKAGE) is None:
        return ("the peer needs the 'pybullet-planning' package, which is not installed "
                "(pip install 'bt_manip[bench]')")
    return None


@dataclass(frozen=True)
class PeerSetup:
    """What the peer process needs to know about the robot (plain data, picklable).

    Attributes:
        urdf: The robot URDF (absolute path).
        arm_joints: Arm joint names, planning order.
        hand_joints: Finger joint names.
        lower: (dof,) lower joint limits (rad).
        upper: (dof,) upper joint limits (rad).
        excluded_self_pairs: Link-name pairs never checked against each other.
    """

    urdf: str
    arm_joints: tuple[str, ...]
    hand_joints: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    excluded_self_pairs: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class PeerResult:
    """One problem solved by the peer.

    Attributes:
        code: ``SUCCESS``, ``TIMED_OUT`` (no path within the budget), ``START_STATE_IN_COLLISION``
            or ``GOAL_IN_COLLISION`` (in collision or outside the joint limits).
        time_ms: Wall time of ``plan_joint_motion`` (ms), smoothing included.
        path_length: Joint-space length of the returned path (rad, sum of segment L2 norms), or None.
        waypoints: Number of configurations in the returned (dense) path.
        cpu_ms: Process CPU time of ``plan_joint_motion`` (ms; less sensitive to other load).
    """

    code: str
    time_ms: float
    path_length: float | None
    waypoints: int
    cpu_ms: float = 0.0

    @property
    def valid(self) -> bool:
        """Whether start and goal are collision-free (the problem counts in the statistics)."""
        return self.code in ("SUCCESS", "TIMED_OUT")

    @property
    def solved(self) -> bool:
        """Whether a path was found."""
        return self.code == "SUCCESS"


def _length(path: Sequence[Sequence[float]]) -> float:
    p = np.asarray(path, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


class PybulletPlanningPeer:
    """pybullet-planning in this process. Only one may exist per process, and it must own
    pybullet client 0 (pybullet-planning's); use :class:`PeerProcess` from a process that already
    uses pybullet.

    Raises:
        PeerError: the package is missing, client 0 is taken, or a joint or link is unknown.
    """

    def __init__(self, setup: PeerSetup) -> None:
        why = peer_unavailable()
        if why:
            raise PeerError(why)
        from bt_manip.services.native import pybullet_module, quiet

        pb = pybullet_module()
        with quiet(stderr=True):
            import pybullet_planning as pp
        from pybullet_planning.utils import CLIENT

        self._pb, self._pp = pb, pp
        self.cid = pb.connect(pb.DIRECT)
        if self.cid != CLIENT:
            pb.disconnect(self.cid)
            raise PeerError(f"pybullet-planning works on pybullet client {CLIENT} but this process already "
                            f"uses it (got client {self.cid}); run the peer in a process of its own (PeerProcess)")
        self.body = pb.loadURDF(setup.urdf, [0, 0, 0], [0, 0, 0, 1], useFixedBase=True,
                                flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self.cid)
        joints: dict[str, int] = {}
        links: dict[str, int] = {pb.getBodyInfo(self.body, physicsClientId=self.cid)[0].decode(): -1}
        for i in range(pb.getNumJoints(self.body, physicsClientId=self.cid)):
            info = pb.getJointInfo(self.body, i, physicsClientId=self.cid)
            joints[info[1].decode()] = i
            links[info[12].decode()] = i
        missing = [j for j in (*setup.arm_joints, *setup.hand_joints) if j not in joints]
        if missing:
            raise PeerError(f"joint(s) {', '.join(missing)} not in {setup.urdf}")
        self.arm = [joints[j] for j in setup.arm_joints]
        self.hand = [joints[j] for j in setup.hand_joints]
        self.limits = {j: (lo, hi) for j, lo, hi in zip(self.arm, setup.lower, setup.upper, strict=True)}
        self.disabled: set[tuple[int, int]] = set()
        for a, b in setup.excluded_self_pairs:
            if a in links and b in links:
                self.disabled.add((links[a], links[b]))
                self.disabled.add((links[b], links[a]))
        self.obstacles: list[int] = []

    def set_objects(self, objects: Sequence[CollisionObject]) -> None:
        """Replace the obstacles by ``objects`` (poses in the robot base frame; dimensions in m:
        a box's full extents, a cylinder's (radius, height), a sphere's (radius,))."""
        pb, cid = self._pb, self.cid
        for body in self.obstacles:
            pb.removeBody(body, physicsClientId=cid)
        self.obstacles = []
        for obj in objects:
            d = obj.dimensions
            if obj.shape == "box":
                shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.5 * x for x in d], physicsClientId=cid)
            elif obj.shape == "cylinder":
                shape = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=d[0], height=d[1], physicsClientId=cid)
            elif obj.shape == "sphere":
                shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=d[0], physicsClientId=cid)
            else:
                raise PeerError(f"object '{obj.name}': the peer supports box, cylinder and sphere, not {obj.shape}")
            self.obstacles.append(pb.createMultiBody(0.0, shape, -1, list(obj.pose.position),
                                                     list(obj.pose.orientation), physicsClientId=cid))

    def solve(self, start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
              fingers: Sequence[float], time_budget: float, seed: int,
              max_iterations: float = math.inf) -> PeerResult:
        """Plan from ``start`` to ``goal`` ((dof,) rad) among the current obstacles.

        Args:
            start: Start configuration.
            goal: Joint goal.
            fingers: Finger positions (m), held fixed.
            time_budget: Seconds (``max_time``; smoothing included).
            seed: Seeds Python's and numpy's global generators, which pybullet-planning samples from.
            max_iterations: The RRT-Connect iteration cap per restart (none by default: the benchmark
                gives the peer the same time budget as ours). With a cap and a budget that does not
                bind, the answer depends on the seed only, not on the machine's speed (the tests).
        """
        import random

        pb, pp, cid = self._pb, self._pp, self.cid
        for j, f in zip(self.hand, fingers, strict=True):
            pb.resetJointState(self.body, j, float(f), physicsClientId=cid)
        collision_fn = pp.get_collision_fn(self.body, self.arm, obstacles=self.obstacles, self_collisions=True,
                                           disabled_collisions=self.disabled, custom_limits=self.limits)
        if collision_fn(list(start)):
            return PeerResult("START_STATE_IN_COLLISION", 0.0, None, 0)
        if collision_fn(list(goal)):
            return PeerResult("GOAL_IN_COLLISION", 0.0, None, 0)
        pp.set_joint_positions(self.body, self.arm, list(start))
        random.seed(seed)
        np.random.seed(seed % (2**32))  # pybullet-planning samples from numpy's global generator
        cpu0 = time.process_time()
        t0 = time.perf_counter()
        path = pp.plan_joint_motion(self.body, self.arm, list(goal), obstacles=self.obstacles,
                                    self_collisions=True, disabled_collisions=self.disabled,
                                    custom_limits=self.limits, max_time=time_budget, max_iterations=max_iterations)
        elapsed = 1e3 * (time.perf_counter() - t0)
        cpu = 1e3 * (time.process_time() - cpu0)
        if path is None:
            return PeerResult("TIMED_OUT", elapsed, None, 0, cpu)
        return PeerResult("SUCCESS", elapsed, _length([list(start), *path]), len(path), cpu)

    def close(self) -> None:
        """Disconnect the pybullet client."""
        try:
            self._pb.disconnect(self.cid)
        except Exception:  # already gone
            pass


def _serve(conn: Any, setup: PeerSetup) -> None:
    """The peer process: build the peer, then answer ``(objects, start, goal, fingers, budget, seed,
    max_iterations)``
    requests (``objects`` None keeps the current ones) until ``None``."""
    logging.getLogger("pybullet_planning").setLevel(logging.ERROR)
    try:
        peer = PybulletPlanningPeer(setup)
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", None))
    try:
        while True:
            msg = conn.recv()
            if msg is None:
                break
            objects, start, goal, fingers, budget, seed, iterations = msg
            try:
                if objects is not None:
                    peer.set_objects(objects)
                conn.send(("ok", peer.solve(start, goal, fingers, budget, seed, iterations)))
            except Exception as exc:
                conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        peer.close()


class PeerProcess:
    """:class:`PybulletPlanningPeer` in a spawned process of its own (a context manager).

    Args:
        setup: The robot description for the peer.
        timeout: Seconds to wait for any answer beyond the problem's budget.

    Raises:
        PeerError: the package is missing or the peer failed to start.
    """

    def __init__(self, setup: PeerSetup, timeout: float = 60.0) -> None:
        why = peer_unavailable()
        if why:
            raise PeerError(why)
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, setup), daemon=True, name="bench-peer")
        self._proc.start()
        child.close()
        self._timeout = timeout
        self._objects: tuple[CollisionObject, ...] | None = None
        kind, value = self._recv(timeout)
        if kind != "ready":
            self.close()
            raise PeerError(f"the pybullet-planning peer did not start: {value}")

    def _recv(self, timeout: float) -> tuple[str, Any]:
        if not self._conn.poll(timeout):
            raise PeerError(f"the pybullet-planning peer did not answer within {timeout:g} s")
        try:
            return self._conn.recv()  # type: ignore[no-any-return]
        except EOFError:
            raise PeerError("the pybullet-planning peer process died") from None

    def solve(self, objects: Sequence[CollisionObject], start: Sequence[float] | np.ndarray,
              goal: Sequence[float] | np.ndarray, fingers: Sequence[float], time_budget: float, seed: int,
              max_iterations: float = math.inf) -> PeerResult:
        """Solve one problem (see :meth:`PybulletPlanningPeer.solve`); ``objects`` replace the
        obstacles when they differ from the previous call's."""
        objs = tuple(objects)
        send = None if objs == self._objects else objs
        self._conn.send((send, [float(x) for x in start], [float(x) for x in goal],
                         [float(x) for x in fingers], float(time_budget), int(seed), max_iterations))
        self._objects = objs
        kind, value = self._recv(time_budget + self._timeout)
        if kind != "ok":
            raise PeerError(f"the pybullet-planning peer failed: {value}")
        return value  # type: ignore[no-any-return]

    def close(self) -> None:
        """Stop the process."""
        try:
            self._conn.send(None)
        except (OSError, BrokenPipeError):
            pass
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(5.0)
        self._conn.close()

    def __enter__(self) -> PeerProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def peer_setup(robot: Any, excluded_self_pairs: Sequence[tuple[str, str]]) -> PeerSetup:
    """The :class:`PeerSetup` of a :class:`~bt_manip.robot.RobotModel` and a planning scene's
    self-collision exclusions."""
    return PeerSetup(str(Path(robot.urdf_path)), tuple(robot.arm_joints), tuple(robot.hand.hand_joints),
                     tuple(float(x) for x in robot.lower), tuple(float(x) for x in robot.upper),
                     tuple((str(a), str(b)) for a, b in excluded_self_pairs))
