"""The grasp database's storage: its schema, records and the :class:`GraspDatabase` file.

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
"""

from __future__ import annotations

import contextlib
import json
import logging
import sqlite3
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bt_manip.errors import BtManipError
from bt_manip.geometry import Pose
from bt_manip.robot import RobotModel
from bt_manip.services.object_model import ModelRecord

log = logging.getLogger(__name__)

#: The schema version this code reads and writes.
SCHEMA_VERSION = 2

#: The database shipped with the package (built by ``bt-manip grasp-db build`` for the known
#: objects of the shipped scenes).
DEFAULT_DB = Path(__file__).resolve().parents[2] / "data" / "grasps.sqlite"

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


def hand_record(robot: RobotModel) -> HandRecord:
    """The database's description of a robot's hand."""
    return HandRecord(robot.hand.hand_database_name, tuple(robot.hand.hand_joints), robot.gripper.max_opening)
