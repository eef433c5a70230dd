"""The grasp database's builder (``bt-manip grasp-db build``): the grasp evaluator found by entry
point, and :func:`build`, which evaluates models' candidate grasps in physics and stores the held
ones in one transaction (or model by model as scale-out workers finish them).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from importlib.metadata import entry_points
from typing import Any, Protocol, runtime_checkable

from bt_manip.errors import choices_text
from bt_manip.robot import RobotModel
from bt_manip.services.grasp_database.store import (
    GraspDatabase,
    GraspDatabaseError,
    GraspRecord,
    HandRecord,
    hand_record,
)
from bt_manip.services.object_model import ModelRecord

#: Entry-point group of grasp evaluators (the physics that scores candidate grasps for the builder).
EVALUATOR_GROUP = "bt_manip.grasp_evaluators"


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
