"""The grasp database (SQLite) of known object models, and the database grasp planner.

After the household_objects_database of the PR2: recognised objects carry a model id; grasps for
each model were computed offline for a hand (here by ``bt-manip grasp-db build``, which evaluates
candidates in physics) and are stored in the model's frame; the planner returns them transformed
by the recognised pose.

The store is an SQLite file (the standard library's :mod:`sqlite3`), named by a path or an
``sqlite:///path`` URL (other URL schemes are reported as unsupported by this build, so that a
server database can be added behind the same :class:`GraspDatabase` interface later).

The package: the schema, records and file (:mod:`~bt_manip.services.grasp_database.store`), the
builder (:mod:`~bt_manip.services.grasp_database.build`) and the planner
(:mod:`~bt_manip.services.grasp_database.planner`); their public names are importable from here.
"""

from __future__ import annotations

from bt_manip.services.grasp_database.build import (
    EVALUATOR_GROUP,
    GraspEvaluator,
    build,
    evaluate_job,
    evaluator_setup,
    load_evaluator,
    model_seed,
)
from bt_manip.services.grasp_database.planner import (
    SPREAD_ANGLE,
    SPREAD_DISTANCE,
    DatabaseGraspPlanner,
    clearance_bits,
    clutter_order,
    spread_order,
    symmetry_turns,
    twin_order,
    yaw_zeroed,
)
from bt_manip.services.grasp_database.store import (
    DEFAULT_DB,
    MIGRATIONS,
    SCHEMA_VERSION,
    GraspDatabase,
    GraspDatabaseError,
    GraspRecord,
    HandRecord,
    db_path,
    hand_record,
)
from bt_manip.services.object_model import ModelRecord

__all__ = [
    "DEFAULT_DB", "EVALUATOR_GROUP", "MIGRATIONS", "SCHEMA_VERSION", "SPREAD_ANGLE", "SPREAD_DISTANCE",
    "DatabaseGraspPlanner", "GraspDatabase", "GraspDatabaseError", "GraspEvaluator", "GraspRecord", "HandRecord",
    "ModelRecord", "build", "clearance_bits", "clutter_order", "db_path", "evaluate_job", "evaluator_setup",
    "hand_record", "load_evaluator", "model_seed", "spread_order", "symmetry_turns", "twin_order", "yaw_zeroed",
]
