"""The grasp database (SQLite) of known object models, and the database grasp planner.

After the household_objects_database of the PR2: recognised objects carry a model id; grasps for
each model were computed offline for a hand (here by ``bt-manip grasp-db build``, which evaluates
candidates in physics) and are stored in the model's frame; the planner returns them transformed
by the recognised pose.

The store is an SQLite file (the standard library's :mod:`sqlite3`), named by a path or an
``sqlite:///path`` URL (other URL schemes are reported as unsupported by this build, so that a
server database can be added behind the same :class:`GraspDatabase` interface later).

Schema (version :data:`SCHEMA_VERSION`, in ``PRAGMA user_version``; :data:`MIGRATIONS` bring an
older file up to date when it is opened for writing):

- ``models``: ``id`` (the recogniser's model id), ``key`` (canonical shape description, unique),
  ``name``, ``shape`` (``box``, ``cylinder``, ``sphere``, ``mesh``), ``dimensions`` (JSON list, m),
  ``mesh`` (a URDF file name, for meshes), ``scale``, ``tags`` (JSON list), ``resting`` (JSON
  ``[roll, pitch]``: the model's orientation when it rests on a support, for the evaluation);
- ``hands``: ``name`` (a robot's ``hand_database_name``), ``joints`` (JSON list), ``opening`` (m);
- ``grasps``: ``model_id``, ``hand_id``, the hand_frame pose in the model frame (``px..pz`` m,
  ``qx..qw``), ``pre_grasp`` and ``grasp`` postures (JSON lists, in the hand's joint order),
  ``quality`` in [0, 1], ``cluster_rep`` (0/1), ``evaluation`` (JSON: how it was evaluated, with
  its measurements), ``build_id``;
- ``builds``: one row per build (time, arguments, counts), for provenance.

Writes happen inside :meth:`GraspDatabase.transaction` (``BEGIN IMMEDIATE`` ... ``COMMIT``, rolled
back on any exception, ``KeyboardInterrupt`` included): an interrupted build leaves the previous
contents intact.

Frames: a grasp's pose is ``T_model_hand`` (hand_frame in the model frame); a recognised object's
``ObjectModelPose.pose`` is ``T_robot_model``; the planner returns ``T_robot_model @ T_model_hand``.

Symmetry: a model with a rotational symmetry about its resting vertical (period ``p``, as the
recogniser has it: :func:`bt_manip.services.recognition.symmetry_of`) looks the same at yaws ``y``
and ``y + k p``, and the recogniser may report any of them. The planner offers each grasp with its
symmetric twins (``T_robot_model @ S_k @ T_model_hand``, ``S_k`` the turn by ``k p`` about the resting
vertical; :func:`symmetry_turns`), and a model of any yaw (period 0) is turned to yaw 0, so that
the grasps in the robot frame do not depend on which of the equivalent yaws was recognised, their
order neither (:func:`twin_order`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import sqlite3
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from bt_manip.errors import BtManipError, choices_text
from bt_manip.geometry import FloatArray, Pose, matrix_to_quat, rot_x, rot_y, rot_z
from bt_manip.msgs import Grasp, GraspableObject, JointState
from bt_manip.robot import RobotModel

log = logging.getLogger(__name__)

#: The schema version this code reads and writes.
SCHEMA_VERSION = 2

#: The database shipped with the package (built by ``bt-manip grasp-db build`` for the known
#: objects of the shipped scenes).
DEFAULT_DB = Path(__file__).resolve().parent.parent / "data" / "grasps.sqlite"

#: Entry-point group of grasp evaluators (the physics that scores candidate grasps for the builder).
EVALUATOR_GROUP = "bt_manip.grasp_evaluators"

_V1 = (
    """CREATE TABLE models (
        id INTEGER PRIMARY KEY,
        key TEXT NOT NULL UNIQUE,
        name TEXT NOT NULL,
        shape TEXT NOT NULL CHECK (shape IN ('box', 'cylinder', 'sphere', 'mesh')),
        dimensions TEXT NOT NULL,
        mesh TEXT NOT NULL DEFAULT '',
        scale REAL NOT NULL DEFAULT 1.0,
        tags TEXT NOT NULL DEFAULT '[]')""",
    """CREATE TABLE hands (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        name TEXT NOT NULL UNIQUE,
        joints TEXT NOT NULL,
        opening REAL NOT NULL)""",
    """CREATE TABLE grasps (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        model_id INTEGER NOT NULL REFERENCES models(id) ON DELETE CASCADE,
        hand_id INTEGER NOT NULL REFERENCES hands(id) ON DELETE CASCADE,
        px REAL NOT NULL, py REAL NOT NULL, pz REAL NOT NULL,
        qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL, qw REAL NOT NULL,
        pre_grasp TEXT NOT NULL,
        grasp TEXT NOT NULL,
        quality REAL NOT NULL CHECK (quality >= 0 AND quality <= 1),
        cluster_rep INTEGER NOT NULL DEFAULT 0,
        method TEXT NOT NULL DEFAULT '')""",
    "CREATE INDEX grasps_by_model ON grasps (model_id, hand_id, quality DESC)",
)

_V2 = (
    # the resting orientation the grasps were evaluated in
    "ALTER TABLE models ADD COLUMN resting TEXT NOT NULL DEFAULT '[0.0, 0.0]'",
    # provenance: one row per build, and the full evaluation record of each grasp
    """CREATE TABLE builds (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        started REAL NOT NULL,
        finished REAL NOT NULL,
        arguments TEXT NOT NULL,
        models INTEGER NOT NULL,
        grasps INTEGER NOT NULL)""",
    "ALTER TABLE grasps ADD COLUMN evaluation TEXT NOT NULL DEFAULT '{}'",
    "ALTER TABLE grasps ADD COLUMN build_id INTEGER REFERENCES builds(id) ON DELETE SET NULL",
    # version 1 kept only the method's name; keep it as the evaluation record's method
    "UPDATE grasps SET evaluation = json_object('method', method) WHERE method != ''",
)

#: ``MIGRATIONS[k]`` takes a database from version ``k`` to ``k + 1`` (version 0 is an empty file).
MIGRATIONS: dict[int, tuple[str, ...]] = {0: _V1, 1: _V2}


class GraspDatabaseError(BtManipError):
    """The grasp database cannot be opened or used (missing, corrupt, wrong version, bad request)."""


# --------------------------------------------------------------------------- records
@dataclass(frozen=True)
class ModelRecord:
    """A row of ``models`` (see the module docstring).

    Attributes:
        model_id: The recogniser's model id.
        key: Canonical shape description (unique), e.g. ``cylinder r=0.0300 h=0.1200``.
        name: A human name (the scene object's name it was first built for).
        shape: ``box``, ``cylinder``, ``sphere`` or ``mesh``.
        dimensions: As :class:`~bt_manip.msgs.CollisionObject` (m).
        mesh: URDF file name for meshes (resolved against pybullet_data by the evaluator).
        scale: Mesh scale.
        tags: Free labels.
        resting: (roll, pitch) (rad) of the model resting on a support.
    """

    model_id: int
    key: str
    name: str
    shape: str
    dimensions: tuple[float, ...] = ()
    mesh: str = ""
    scale: float = 1.0
    tags: tuple[str, ...] = ()
    resting: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class HandRecord:
    """A row of ``hands``: the database name of a hand, its joints and opening (m)."""

    name: str
    joints: tuple[str, ...]
    opening: float


@dataclass(frozen=True)
class GraspRecord:
    """A grasp of a model for a hand (a row of ``grasps``).

    Attributes:
        pose: hand_frame in the model frame (``T_model_hand``).
        pre_grasp: Pre-grasp finger joint positions (m), the hand's joint order.
        grasp: Grasp finger joint positions (m) (the closed target; effort from the robot's gripper).
        quality: In [0, 1], higher is better.
        cluster_rep: Whether it represents a cluster of near-duplicates.
        evaluation: How it was evaluated (``method`` and measurements), JSON-serialisable.
    """

    pose: Pose
    pre_grasp: tuple[float, ...]
    grasp: tuple[float, ...]
    quality: float
    cluster_rep: bool = True
    evaluation: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------- the database
def db_path(path_or_url: str | Path) -> Path:
    """The file of a path or ``sqlite:///`` URL.

    Raises:
        GraspDatabaseError: a URL of another scheme.
    """
    text = str(path_or_url)
    if "://" in text:
        scheme, rest = text.split("://", 1)
        if scheme != "sqlite":
            raise GraspDatabaseError(f"grasp database URL '{text}': scheme '{scheme}' is not supported by this "
                                     "build; use a file path or an sqlite:///path URL")
        # sqlite:///relative/path and sqlite:////absolute/path, as SQLAlchemy spells them
        return Path(rest[1:] if rest.startswith("/") else rest)
    return Path(text)


class GraspDatabase:
    """A grasp database file (see the module docstring). Use :meth:`open`.

    Args:
        path: The file.
        conn: An open connection.
        writable: Whether writes are allowed.
    """

    def __init__(self, path: Path, conn: sqlite3.Connection, writable: bool) -> None:
        self.path = path
        self.conn = conn
        self.writable = writable
        self._in_tx = False

    # ------------------------------------------------------------------ opening
    @staticmethod
    def open(path_or_url: str | Path, *, writable: bool = False, create: bool = False) -> GraspDatabase:
        """Open a database file (``create`` makes a new one; opening for writing migrates an old one).

        Raises:
            GraspDatabaseError: the file is missing (and not ``create``), not an SQLite database, of an
                unknown or newer schema version, or of an older one opened read-only.
        """
        path = db_path(path_or_url)
        if not path.exists():
            if not create:
                raise GraspDatabaseError(f"grasp database '{path}' does not exist; build one with "
                                         f"'bt-manip grasp-db build --db {path}'")
            path.parent.mkdir(parents=True, exist_ok=True)
            writable = True
        elif path.is_dir():
            raise GraspDatabaseError(f"grasp database '{path}' is a directory, not a database file")
        try:
            if writable:
                conn = sqlite3.connect(str(path), isolation_level=None)
            else:
                conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, isolation_level=None)
            conn.execute("PRAGMA foreign_keys = ON")
            version = int(conn.execute("PRAGMA user_version").fetchone()[0])
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        except sqlite3.DatabaseError as exc:
            raise GraspDatabaseError(f"grasp database '{path}' is not a readable SQLite database ({exc}); "
                                     f"rebuild it with 'bt-manip grasp-db build --db {path}'") from None
        db = GraspDatabase(path, conn, writable)
        if version == 0 and tables:
            conn.close()
            raise GraspDatabaseError(f"grasp database '{path}' is an SQLite file without a grasp database schema "
                                     f"(tables: {', '.join(sorted(tables))})")
        if version > SCHEMA_VERSION:
            conn.close()
            raise GraspDatabaseError(f"grasp database '{path}' has schema version {version}, newer than this "
                                     f"build's {SCHEMA_VERSION}; update bt_manip")
        if version < SCHEMA_VERSION:
            if not writable:
                conn.close()
                raise GraspDatabaseError(f"grasp database '{path}' has schema version {version} (this build uses "
                                         f"{SCHEMA_VERSION}); migrate it with 'bt-manip grasp-db migrate --db {path}'")
            db.migrate()
        else:
            db._check_tables()
        return db

    def _check_tables(self) -> None:
        tables = {r[0] for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        missing = {"models", "hands", "grasps", "builds"} - tables
        if missing:
            raise GraspDatabaseError(f"grasp database '{self.path}' is corrupt: tables {', '.join(sorted(missing))} "
                                     "are missing")

    @property
    def version(self) -> int:
        """The file's schema version."""
        return int(self.conn.execute("PRAGMA user_version").fetchone()[0])

    def migrate(self, target: int = SCHEMA_VERSION) -> list[int]:
        """Apply the migrations up to ``target``, each in its own transaction; returns the versions reached."""
        reached = []
        while self.version < target:
            v = self.version
            with self.transaction():
                for stmt in MIGRATIONS[v]:
                    self.conn.execute(stmt)
                self.conn.execute(f"PRAGMA user_version = {v + 1}")
            log.info("grasp database %s: migrated from schema version %d to %d", self.path, v, v + 1)
            reached.append(v + 1)
        return reached

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()

    def __enter__(self) -> GraspDatabase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """A write transaction: committed at the end of the block, rolled back on any exception.

        Raises:
            GraspDatabaseError: the database was opened read-only.
        """
        if not self.writable:
            raise GraspDatabaseError(f"grasp database '{self.path}' is open read-only")
        if self._in_tx:
            yield self.conn
            return
        self.conn.execute("BEGIN IMMEDIATE")
        self._in_tx = True
        try:
            yield self.conn
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        else:
            self.conn.execute("COMMIT")
        finally:
            self._in_tx = False

    def _query(self, sql: str, args: Sequence[Any] = ()) -> list[sqlite3.Row]:
        try:
            self.conn.row_factory = sqlite3.Row
            return list(self.conn.execute(sql, args))
        except sqlite3.DatabaseError as exc:
            raise GraspDatabaseError(f"grasp database '{self.path}' cannot be read ({exc})") from None

    # ------------------------------------------------------------------ models and hands
    def models(self) -> list[ModelRecord]:
        """Every model, by id."""
        return [self._model(r) for r in self._query("SELECT * FROM models ORDER BY id")]

    @staticmethod
    def _model(r: sqlite3.Row) -> ModelRecord:
        return ModelRecord(int(r["id"]), r["key"], r["name"], r["shape"], tuple(json.loads(r["dimensions"])),
                           r["mesh"], float(r["scale"]), tuple(json.loads(r["tags"])),
                           tuple(json.loads(r["resting"])))  # type: ignore[arg-type]

    def model(self, ref: int | str) -> ModelRecord:
        """A model by id, name or key.

        Raises:
            GraspDatabaseError: no such model (the message lists the models).
        """
        rows = self._query("SELECT * FROM models WHERE id = ? OR name = ? OR key = ? ORDER BY id",
                           (int(ref) if str(ref).isdigit() else -1, str(ref), str(ref)))
        if not rows:
            names = [f"{m.model_id} ({m.name})" for m in self.models()]
            raise GraspDatabaseError(f"no model '{ref}' in grasp database '{self.path}'; models: "
                                     f"{', '.join(names) or 'none'}")
        return self._model(rows[0])

    def has_model(self, model_id: int) -> bool:
        """Whether a model id is stored."""
        return bool(self._query("SELECT 1 FROM models WHERE id = ?", (int(model_id),)))

    def hands(self) -> list[HandRecord]:
        """Every hand."""
        return [HandRecord(r["name"], tuple(json.loads(r["joints"])), float(r["opening"]))
                for r in self._query("SELECT * FROM hands ORDER BY name")]

    def hand(self, name: str) -> HandRecord | None:
        """A hand by its database name, or None."""
        for h in self.hands():
            if h.name == name:
                return h
        return None

    def put_model(self, model: ModelRecord) -> None:
        """Insert or update a model (its grasps are kept)."""
        with self.transaction() as c:
            c.execute("INSERT INTO models (id, key, name, shape, dimensions, mesh, scale, tags, resting) "
                      "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT (id) DO UPDATE SET key = excluded.key, "
                      "name = excluded.name, shape = excluded.shape, dimensions = excluded.dimensions, "
                      "mesh = excluded.mesh, scale = excluded.scale, tags = excluded.tags, resting = excluded.resting",
                      (model.model_id, model.key, model.name, model.shape, json.dumps(list(model.dimensions)),
                       model.mesh, model.scale, json.dumps(list(model.tags)), json.dumps(list(model.resting))))

    def put_hand(self, hand: HandRecord) -> int:
        """Insert or update a hand; returns its row id."""
        with self.transaction() as c:
            c.execute("INSERT INTO hands (name, joints, opening) VALUES (?, ?, ?) ON CONFLICT (name) DO UPDATE "
                      "SET joints = excluded.joints, opening = excluded.opening",
                      (hand.name, json.dumps(list(hand.joints)), hand.opening))
            return int(c.execute("SELECT id FROM hands WHERE name = ?", (hand.name,)).fetchone()[0])

    # ------------------------------------------------------------------ grasps
    def replace_grasps(self, model: ModelRecord, hand: HandRecord, grasps: Iterable[GraspRecord],
                       build_id: int | None = None) -> int:
        """Store a model's grasps for a hand, replacing the previous ones, in one transaction.

        Returns:
            The number of grasps written.
        """
        n = 0
        with self.transaction() as c:
            self.put_model(model)
            hand_id = self.put_hand(hand)
            c.execute("DELETE FROM grasps WHERE model_id = ? AND hand_id = ?", (model.model_id, hand_id))
            for g in grasps:
                if len(g.pre_grasp) != len(hand.joints) or len(g.grasp) != len(hand.joints):
                    raise GraspDatabaseError(f"grasp postures of model {model.model_id} have {len(g.grasp)} "
                                             f"positions; hand '{hand.name}' has {len(hand.joints)} joints")
                p, q = g.pose.p, g.pose.q
                ev = dict(g.evaluation)
                c.execute("INSERT INTO grasps (model_id, hand_id, px, py, pz, qx, qy, qz, qw, pre_grasp, grasp, "
                          "quality, cluster_rep, method, evaluation, build_id) "
                          "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                          (model.model_id, hand_id, *(float(v) for v in p), *(float(v) for v in q),
                           json.dumps(list(g.pre_grasp)), json.dumps(list(g.grasp)), float(g.quality),
                           int(bool(g.cluster_rep)), str(ev.get("method", "")), json.dumps(ev), build_id))
                n += 1
        return n

    def grasps(self, model_id: int, hand: str, *, cluster_reps_only: bool = False, min_quality: float = 0.0,
               max_quality: float = 1.0) -> list[GraspRecord]:
        """A model's grasps for a hand, best quality first (ties by row order)."""
        sql = ("SELECT g.* FROM grasps g JOIN hands h ON g.hand_id = h.id WHERE g.model_id = ? AND h.name = ? "
               "AND g.quality >= ? AND g.quality <= ?")
        if cluster_reps_only:
            sql += " AND g.cluster_rep = 1"
        rows = self._query(sql + " ORDER BY g.quality DESC, g.id", (int(model_id), hand, min_quality, max_quality))
        out = []
        for r in rows:
            out.append(GraspRecord(Pose.of([r["px"], r["py"], r["pz"]], [r["qx"], r["qy"], r["qz"], r["qw"]]),
                                   tuple(json.loads(r["pre_grasp"])), tuple(json.loads(r["grasp"])),
                                   float(r["quality"]), bool(r["cluster_rep"]), json.loads(r["evaluation"])))
        return out

    def counts(self) -> dict[int, dict[str, tuple[int, int]]]:
        """Per model id, per hand name: (grasps, cluster representatives)."""
        out: dict[int, dict[str, tuple[int, int]]] = {}
        for r in self._query("SELECT g.model_id AS m, h.name AS h, COUNT(*) AS n, SUM(g.cluster_rep) AS reps "
                             "FROM grasps g JOIN hands h ON g.hand_id = h.id GROUP BY g.model_id, h.name"):
            out.setdefault(int(r["m"]), {})[r["h"]] = (int(r["n"]), int(r["reps"] or 0))
        return out

    def record_build(self, started: float, arguments: dict[str, Any], models: int, grasps: int) -> int:
        """Add a ``builds`` row; returns its id."""
        with self.transaction() as c:
            cur = c.execute("INSERT INTO builds (started, finished, arguments, models, grasps) VALUES (?, ?, ?, ?, ?)",
                            (started, time.time(), json.dumps(arguments, sort_keys=True), models, grasps))
            return int(cur.lastrowid or 0)

    def finish_build(self, build_id: int, grasps: int) -> None:
        """Set a ``builds`` row's finishing time and grasp count (a build written model by model)."""
        with self.transaction() as c:
            c.execute("UPDATE builds SET finished = ?, grasps = ? WHERE id = ?", (time.time(), grasps, build_id))


# --------------------------------------------------------------------------- the builder
@runtime_checkable
class GraspEvaluator(Protocol):
    """The physics behind ``bt-manip grasp-db build`` (found by entry point, group :data:`EVALUATOR_GROUP`)."""

    def default_scenes(self) -> list[str]:
        """The scenes built when none is named (the backend's shipped scenes)."""
        ...

    def models_of_scene(self, scene: str) -> list[ModelRecord]:
        """The models of a scene's known objects (scene file or shipped scene name)."""
        ...

    def model_from_text(self, text: str) -> ModelRecord:
        """A model from a description such as ``cylinder:0.03x0.12`` or ``urdf:duck_vhacd.urdf@0.7``."""
        ...

    def evaluate(self, model: ModelRecord, robot: RobotModel, samples: int, seed: int,
                 progress: Callable[[int, int], None] | None = None) -> list[GraspRecord]:
        """Sample ``samples`` candidates, evaluate each in physics; the held ones, clustered, best first."""
        ...


def load_evaluator(name: str = "sim") -> GraspEvaluator:
    """The grasp evaluator registered as ``name`` (the factory of the entry point is called).

    Raises:
        GraspDatabaseError: none of that name (the message lists the installed ones).
    """
    eps = list(entry_points(group=EVALUATOR_GROUP))
    for ep in eps:
        if ep.name == name:
            return ep.load()()  # type: ignore[no-any-return]
    raise GraspDatabaseError(f"no grasp evaluator '{name}' (entry-point group {EVALUATOR_GROUP}); installed: "
                             f"{choices_text(ep.name for ep in eps) or 'none (reinstall the package: make setup)'}")


def hand_record(robot: RobotModel) -> HandRecord:
    """The database's description of a robot's hand."""
    return HandRecord(robot.hand.hand_database_name, tuple(robot.hand.hand_joints), robot.gripper.max_opening)


def model_seed(seed: int, index: int) -> int:
    """The evaluation seed of model ``index`` of a build with ``seed``."""
    return seed * 1000 + index


def evaluator_setup(name: str, robot: str) -> tuple[GraspEvaluator, RobotModel]:
    """A scale-out worker's state for :func:`evaluate_job`: the evaluator and the robot."""
    from bt_manip.robot import load_robot

    return load_evaluator(name), load_robot(robot)


def evaluate_job(state: tuple[GraspEvaluator, RobotModel], job: tuple[ModelRecord, int, int]) -> list[GraspRecord]:
    """One model's grasps, ``job = (model, samples, model seed)``, in a worker's state."""
    evaluator, robot = state
    model, samples, seed = job
    return evaluator.evaluate(model, robot, samples, seed)


def build(db: GraspDatabase, models: Sequence[ModelRecord], robot: RobotModel, evaluator: GraspEvaluator | None,
          samples: int, seed: int, progress: Callable[[str], None] | None = None,
          arguments: dict[str, Any] | None = None,
          on_candidate: Callable[[int, int, int], None] | None = None,
          evaluated: Iterable[tuple[int, list[GraspRecord]]] | None = None) -> dict[int, int]:
    """Evaluate ``models`` and store their grasps for the robot's hand, all in one transaction.

    Evaluation (slow) happens first, then everything is written at once: an interruption at any
    point leaves the database as it was.

    With ``evaluated`` (``(index into models, grasps)`` pairs as workers elsewhere finish them, e.g.
    :func:`evaluate_job` on Ray), nothing is evaluated here: the ``builds`` row is written first,
    then each model in a transaction of its own as it arrives (an interruption keeps the models
    written so far), then the row's grasp count.

    Args:
        db: Open for writing.
        models: The models to add or refresh.
        robot: Whose hand (``hand_database_name``, joints, gripper) the grasps are for.
        evaluator: The physics.
        samples: Candidates per model.
        seed: Model ``i`` is evaluated with seed ``[seed, i]``-derived integer ``seed * 1000 + i``.
        progress: Called with a line of text per step.
        arguments: Recorded in the ``builds`` row.
        on_candidate: Called as ``(model index, candidates done, candidates of the model)`` after
            each evaluated candidate (for a progress bar).

    Returns:
        Grasps written per model id.
    """
    started = time.time()
    hand = hand_record(robot)
    if evaluated is not None:
        return _write_as_evaluated(db, models, hand, evaluated, started, dict(arguments or {}, samples=samples,
                                                                               seed=seed), progress, on_candidate)
    assert evaluator is not None, "build() evaluates with an evaluator unless given the evaluated grasps"
    results: list[tuple[ModelRecord, list[GraspRecord]]] = []
    for i, m in enumerate(models):
        t0 = time.perf_counter()

        def step(done: int, total: int, m: ModelRecord = m, i: int = i) -> None:
            if on_candidate is not None:
                on_candidate(i, done, total)
            if progress is not None and (done == total or done % max(1, total // 10) == 0):
                progress(f"[{i + 1}/{len(models)}] {m.name} ({m.key}): {done}/{total} candidates evaluated")

        grasps = evaluator.evaluate(m, robot, samples, model_seed(seed, i), step)
        reps = sum(1 for g in grasps if g.cluster_rep)
        if progress is not None:
            progress(f"[{i + 1}/{len(models)}] {m.name}: {len(grasps)} grasps held ({reps} cluster representatives) "
                     f"in {time.perf_counter() - t0:.1f} s")
        results.append((m, grasps))
    written: dict[int, int] = {}
    with db.transaction():
        build_id = db.record_build(started, dict(arguments or {}, samples=samples, seed=seed), len(models),
                                   sum(len(g) for _, g in results))
        for m, grasps in results:
            written[m.model_id] = db.replace_grasps(m, hand, grasps, build_id)
    return written


def _write_as_evaluated(db: GraspDatabase, models: Sequence[ModelRecord], hand: HandRecord,
                        evaluated: Iterable[tuple[int, list[GraspRecord]]], started: float,
                        arguments: dict[str, Any], progress: Callable[[str], None] | None,
                        on_candidate: Callable[[int, int, int], None] | None) -> dict[int, int]:
    build_id = db.record_build(started, arguments, len(models), 0)
    written: dict[int, int] = {}
    for n, (i, grasps) in enumerate(evaluated, 1):
        m = models[i]
        written[m.model_id] = db.replace_grasps(m, hand, grasps, build_id)  # one transaction per model
        if progress is not None:
            reps = sum(1 for g in grasps if g.cluster_rep)
            progress(f"[{n}/{len(models)}] {m.name}: {len(grasps)} grasps held ({reps} cluster representatives), "
                     f"written")
        if on_candidate is not None:  # the n models arrived so far count as done
            on_candidate(n - 1, 1, 1)
    db.finish_build(build_id, sum(written.values()))
    return {m.model_id: written[m.model_id] for m in models if m.model_id in written}


# --------------------------------------------------------------------------- the planner
#: Grasps this close (m, rad) in hand pose, up to a half-turn about the approach axis, are
#: equivalent for :func:`spread_order`.
SPREAD_DISTANCE = 0.02
SPREAD_ANGLE = np.radians(45.0)


def spread_order(poses: Sequence[Pose], distance: float = SPREAD_DISTANCE, angle: float = SPREAD_ANGLE) -> list[int]:
    """An order of grasps (``hand_frame`` poses, best first) that puts equivalent hand poses apart.

    The grasps are taken in rounds, each in the given order: a grasp equivalent to one already
    taken in the round (the hand within ``distance``, its approach axis and its closing axis, up to
    sign, within ``angle``: the same hand pose or the same turned half a turn about its approach,
    the fingers swapped) waits for the next round. Among neighbours the floating hand of such a
    pair collides or not alike, so when the best grasp is blocked the next one tried is another
    hand pose; its twin (another wrist configuration) still follows.

    Returns:
        Indices into ``poses``.
    """
    n = len(poses)
    pos = np.array([p.position for p in poses], dtype=float).reshape(n, 3)
    rot = np.array([p.rotation for p in poses], dtype=float).reshape(n, 3, 3)
    cos = np.cos(angle)
    close = np.linalg.norm(pos[:, None] - pos[None], axis=2) <= distance
    same_approach = np.einsum("ik,jk->ij", rot[:, :, 2], rot[:, :, 2]) >= cos
    same_closing = np.abs(np.einsum("ik,jk->ij", rot[:, :, 1], rot[:, :, 1])) >= cos
    equivalent = close & same_approach & same_closing
    left = list(range(n))
    out: list[int] = []
    while left:
        taken: list[int] = []
        for i in left:
            if not any(equivalent[i, j] for j in taken):
                taken.append(i)
        out += taken
        left = [i for i in left if i not in set(taken)]
    return out


def clearance_bits(record: GraspRecord) -> tuple[int, int] | None:
    """A grasp's clearance among neighbours from its evaluation (builder step 6, see
    :mod:`sim_world.grasp_eval`): (bit set of the layouts it clears, number of layouts), or None
    for a grasp built without it."""
    c = record.evaluation.get("clutter")
    return (int(c["clear"], 16), int(c["layouts"])) if c else None


def clutter_order(records: Sequence[GraspRecord]) -> list[int]:
    """An order of grasps (best quality first) that tries next the grasp most likely to be clear
    where the ones before it were blocked.

    The builder stores, per grasp, the bit set of the random neighbour layouts in which the hand
    and the wrist stay clear of the neighbours along the approach (:func:`clearance_bits`).
    Greedily, the next grasp maximises its quality times the number of layouts that it clears and
    that no grasp taken so far clears; when none clears such a layout, a new round starts over all
    layouts. Grasps that clear no layout at all follow in their order. This is the greedy order for
    the fewest tries until a clear grasp, with the layouts standing for the clutter a grasp meets.

    Records without that evaluation (a database built before it): :func:`spread_order`.

    Returns:
        Indices into ``records``.
    """
    known = [b for b in map(clearance_bits, records) if b is not None]
    if not records or len(known) < len(records) or len({n for _, n in known}) != 1:
        if records:
            log.info("grasp database: some grasps have no clearance among neighbours (an older build); spread order")
        return spread_order([r.pose for r in records])
    masks = [m for m, _ in known]
    full = (1 << known[0][1]) - 1
    left = list(range(len(records)))
    out: list[int] = []
    uncovered = full
    while left:
        cover = [records[i].quality * (masks[i] & uncovered).bit_count() for i in left]
        best = int(np.argmax(cover))  # the first of equals: the better quality
        if cover[best] <= 0:
            if uncovered == full:
                out += left
                break
            uncovered = full
            continue
        i = left.pop(best)
        out.append(i)
        uncovered &= ~masks[i]
    return out


def symmetry_turns(period: float, resting: Sequence[float] = (0.0, 0.0)) -> list[FloatArray]:
    """The rotations ``S_k`` (model frame) that map a model of symmetry ``period`` (rad about its
    resting vertical; 0 any angle, 2 pi or more none) onto itself: ``R_rest^T Rz(k p) R_rest`` for
    k = 0 .. 2 pi / p - 1 (the identity alone for periods 0 and 2 pi)."""
    n = round(2 * math.pi / period) if period > 1e-6 else 1
    if n <= 1:
        return [np.eye(3)]
    rest = rot_y(float(resting[1])) @ rot_x(float(resting[0]))
    return [rest.T @ rot_z(2 * math.pi * k / n) @ rest for k in range(n)]


def yaw_zeroed(pose: Pose, resting: Sequence[float] = (0.0, 0.0)) -> Pose:
    """A model pose ``T_robot_model`` turned about the vertical through its origin to yaw 0 (the
    recogniser's representative of a model that looks the same at every yaw)."""
    rest = rot_y(float(resting[1])) @ rot_x(float(resting[0]))
    upright = pose.rotation @ rest.T  # the turn about (nearly) the vertical
    yaw = math.atan2(upright[1, 0] - upright[0, 1], upright[0, 0] + upright[1, 1])
    return Pose.of(pose.position, matrix_to_quat(rot_z(-yaw) @ pose.rotation))


def twin_order(poses: Sequence[Pose], base: Sequence[float] = (0.0, 0.0, 0.0)) -> list[int]:
    """An order of a grasp's symmetric twins (``hand_frame`` poses in the robot frame) that depends
    on the poses alone: the wrist the cluster planner prefers first (the hand's x axis and its
    approach pointing away from the robot ``base``: nearer the arm's home posture), ties broken by
    the azimuth of the hand's x axis about the vertical from that direction.

    Returns:
        Indices into ``poses``.
    """
    keys = []
    for i, p in enumerate(poses):
        radial = p.p[:2] - np.asarray(base, dtype=float)[:2]
        radial = radial / max(float(np.linalg.norm(radial)), 1e-9)
        rot = p.rotation
        score = float(rot[:2, 0] @ radial + rot[:2, 2] @ radial)
        azimuth = (math.atan2(rot[1, 0], rot[0, 0]) - math.atan2(radial[1], radial[0])) % (2 * math.pi)
        keys.append((-round(score, 6), round(azimuth, 6), i))
    return [k[2] for k in sorted(keys)]


class DatabaseGraspPlanner:
    """Grasps of a recognised model from the database (a :class:`~bt_manip.services.base.GraspPlanner`).

    Args:
        robot: The robot (its ``hand_database_name``, hand joints, gripper effort).
        db: An open database, or a path / URL (opened read-only).
        desired_approach_distance, min_approach_distance: Written into every grasp (m).
        cluster_reps_only: Only cluster representatives.
        min_quality, max_quality: The quality range kept.
        order: ``"quality"`` (best first), ``"spread"`` (best first in rounds, see :func:`spread_order`),
            ``"clutter"`` (the grasp most likely clear where the ones before were blocked, see
            :func:`clutter_order`) or ``"shuffle"`` (seeded by ``seed``).
        seed: Seed of the shuffle.
        max_grasps: At most this many database grasps (None: all), each then offered with its
            symmetric twins.
        symmetry: ``symmetry(model_id)``: a model's symmetry period (rad about its resting vertical;
            0 any angle; 2 pi none), e.g. the session recogniser's; default
            :func:`bt_manip.services.recognition.symmetry_of` of the database's model (cached).

    Raises:
        GraspDatabaseError: the database is missing or corrupt (the file is named), or a bad option.
    """

    ORDERS = ("quality", "spread", "clutter", "shuffle")

    def __init__(self, robot: RobotModel, db: GraspDatabase | str | Path, *, desired_approach_distance: float = 0.10,
                 min_approach_distance: float = 0.05, cluster_reps_only: bool = True, min_quality: float = 0.0,
                 max_quality: float = 1.0, order: str = "quality", seed: int = 0, max_grasps: int | None = None,
                 symmetry: Callable[[int], float] | None = None) -> None:
        if order not in self.ORDERS:
            raise GraspDatabaseError(f"unknown grasp order '{order}'; valid: {choices_text(self.ORDERS)}")
        if not 0 < min_approach_distance <= desired_approach_distance:
            raise GraspDatabaseError(f"need 0 < min_approach_distance ({min_approach_distance}) <= "
                                     f"desired_approach_distance ({desired_approach_distance})")
        if not 0.0 <= min_quality <= max_quality <= 1.0:
            raise GraspDatabaseError(f"need 0 <= min_quality ({min_quality}) <= max_quality ({max_quality}) <= 1")
        self.robot = robot
        self._owns_db = not isinstance(db, GraspDatabase)
        self.db = db if isinstance(db, GraspDatabase) else GraspDatabase.open(db)
        self.hand_name = robot.hand.hand_database_name
        self.desired_approach_distance = float(desired_approach_distance)
        self.min_approach_distance = float(min_approach_distance)
        self.cluster_reps_only = cluster_reps_only
        self.min_quality, self.max_quality = float(min_quality), float(max_quality)
        self.order = order
        self.rng = np.random.default_rng(seed)
        self.max_grasps = max_grasps
        self.symmetry = symmetry
        self._symmetry: dict[int, float] = {}
        hand = self.db.hand(self.hand_name)
        if hand is None:
            log.warning("grasp database %s has no grasps for hand '%s' (hands: %s)", self.db.path, self.hand_name,
                        ", ".join(h.name for h in self.db.hands()) or "none")
        elif tuple(hand.joints) != tuple(robot.hand.hand_joints):
            raise GraspDatabaseError(f"grasp database '{self.db.path}': hand '{self.hand_name}' has joints "
                                     f"{list(hand.joints)}, the robot's hand has {list(robot.hand.hand_joints)}")

    def close(self) -> None:
        """Close the database if the planner opened it."""
        if self._owns_db:
            self.db.close()

    def symmetry_period(self, model_id: int) -> float:
        """A model's symmetry period (rad; see the ``symmetry`` argument)."""
        if model_id not in self._symmetry:
            if self.symmetry is not None:
                self._symmetry[model_id] = float(self.symmetry(model_id))
            else:
                from bt_manip.services.recognition import ModelShape, symmetry_of

                self._symmetry[model_id] = symmetry_of(ModelShape.of(self.db.model(model_id)))
        return self._symmetry[model_id]

    def plan(self, target: GraspableObject, support_z: float | None = None,
             surroundings: FloatArray | None = None) -> list[Grasp]:
        """The grasps of the target's first potential model that has any, in ``robot_frame``
        (``support_z`` and ``surroundings`` are not needed: the model's pose says where it stands, and the
        database ranks its grasps itself).

        Each database grasp comes with its symmetric twins under the model's symmetry, in
        :func:`twin_order` (a model of any yaw is turned to yaw 0 instead): the grasps are the same
        whichever of the model's equivalent yaws was recognised.

        Returns:
            Grasps (hand_frame poses ``T_robot_model @ S_k @ T_model_hand``), the database grasps
            ordered as configured, each followed by its twins; empty when no potential model has
            grasps for this hand (the caller may fall back).
        """
        frame = target.reference_frame_id
        if frame and frame != self.robot.hand.robot_frame:
            raise GraspDatabaseError(f"recognised object '{target.collision_name}' is in frame '{frame}'; the "
                                     f"database planner needs poses in '{self.robot.hand.robot_frame}'")
        effort = tuple(self.robot.gripper.max_effort for _ in self.robot.hand.hand_joints)
        joints = tuple(self.robot.hand.hand_joints)
        for mp in target.potential_models:
            records = self.db.grasps(mp.model_id, self.hand_name, cluster_reps_only=self.cluster_reps_only,
                                     min_quality=self.min_quality, max_quality=self.max_quality)
            if not records:
                log.info("grasp database %s: no grasps of model %d for hand '%s'", self.db.path.name, mp.model_id,
                         self.hand_name)
                continue
            if self.order == "shuffle":
                records = [records[i] for i in self.rng.permutation(len(records))]
            elif self.order == "spread":
                records = [records[i] for i in spread_order([r.pose for r in records])]
            elif self.order == "clutter":
                records = [records[i] for i in clutter_order(records)]
            if self.max_grasps is not None:
                records = records[: self.max_grasps]
            period = self.symmetry_period(mp.model_id)
            resting = self.db.model(mp.model_id).resting
            model_pose = yaw_zeroed(mp.pose, resting) if period <= 1e-6 else mp.pose
            turns = [Pose.of((0.0, 0.0, 0.0), matrix_to_quat(t)) for t in symmetry_turns(period, resting)]
            out = []
            for r in records:
                twins = [model_pose @ t @ r.pose for t in turns]
                out += [Grasp(pre_grasp_posture=JointState(joints, r.pre_grasp),
                              grasp_posture=JointState(joints, r.grasp, effort), grasp_pose=twins[k],
                              success_probability=r.quality, cluster_rep=r.cluster_rep,
                              desired_approach_distance=self.desired_approach_distance,
                              min_approach_distance=self.min_approach_distance)
                        for k in twin_order(twins)]
            log.info("database planner: %d grasps of model %d for '%s' (%d from the database, %d turns of its "
                     "symmetry)", len(out), mp.model_id, target.collision_name, len(records), len(turns))
            return out
        return []
