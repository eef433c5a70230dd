"""Executive tick overhead on a task tree, with stub services that answer instantly.

``bt-manip bench tick`` measures what the executive adds to bare py_trees on a real task tree (by
default ``trees/pick_and_place.yaml``), with only tree overhead in the figures:

1. **Record.** The task runs once in a real world (the ``sim`` backend); every service call the
   tree's behaviours make (``kinematics``, ``scene``, ``motion_planner``, ``cartesian``,
   ``retimer``, ``arm``, ``hand``, ``perception``, the grasp planners and the feasibility tester)
   is recorded with its answer, per ``service.method`` in call order.
2. **Replay.** A :class:`~bt_manip.services.base.Services` bundle of stubs (:class:`Replayer`)
   answers each call with the recorded answer, instantly, whatever the arguments; the clock is a
   counter with the robot's control period. The tree is deterministic given the answers, so every
   replay makes the same calls and ends in the same status after the same number of ticks (checked).
3. **Measure.** Each variant runs the whole task from a freshly built root (building is not
   timed; the tape is copied before each run): bare ``py_trees.trees.BehaviourTree(root).tick()``
   (plus the clock step the executive makes), the root's own ``root.tick()`` generator drained
   (py_trees without the BehaviourTree's bookkeeping: the least a tick can cost), ``Executive.run()`` without a tick log, and with a
   tick log to a file. Runs of the variants are interleaved; the figure is the best run's time per
   tick (and the median over runs).

A tree of generic nodes (no services) is measured the same way without the recording step
(``services=None``).
"""

from __future__ import annotations

import argparse
import copy
import logging
import statistics
import sys
import tempfile
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from bt_manip.bench.console import progress_bar, write_json
from bt_manip.errors import BtManipError
from bt_manip.executive import Executive
from bt_manip.language import TreeSpec, build, load_tree

log = logging.getLogger(__name__)

#: The Services fields that are recorded and replayed.
SERVICE_FIELDS = ("kinematics", "scene", "motion_planner", "cartesian", "retimer", "arm", "hand", "perception",
                  "cluster_planner", "database_planner")
DONE = (Status.SUCCESS, Status.FAILURE)

Tape = dict[str, deque[tuple[str, Any]]]


class ReplayError(BtManipError):
    """A replayed run asked for something the recorded run did not."""


def _snapshot(value: Any) -> Any:
    try:
        return copy.deepcopy(value)
    except Exception:  # not copyable (handles, generators): kept as it is
        return value


class Recorder:
    """Forwards every attribute of ``target`` and records what it returned on ``tape``
    (key ``name.attribute``): ``("return", value)`` / ``("raise", exception)`` for calls,
    ``("value", value)`` for plain attributes."""

    def __init__(self, name: str, target: Any, tape: Tape) -> None:
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_target", target)
        object.__setattr__(self, "_tape", tape)

    def __getattr__(self, attr: str) -> Any:
        value = getattr(self._target, attr)
        queue = self._tape.setdefault(f"{self._name}.{attr}", deque())
        if not callable(value):
            queue.append(("value", _snapshot(value)))
            return value

        def call(*args: Any, **kwargs: Any) -> Any:
            try:
                out = value(*args, **kwargs)
            except Exception as exc:
                queue.append(("raise", exc))
                raise
            queue.append(("return", _snapshot(out)))
            return out

        return call


class Replayer:
    """Answers attribute reads and calls from a tape recorded by :class:`Recorder`, in order."""

    def __init__(self, name: str, tape: Tape) -> None:
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_tape", tape)

    def __getattr__(self, attr: str) -> Any:
        if attr.startswith("__"):
            raise AttributeError(attr)
        key = f"{self._name}.{attr}"
        queue = self._tape.get(key)
        if not queue:
            raise ReplayError(f"replay diverged: the tree asked for {key} more often than the recorded run did")
        kind, value = queue.popleft()
        if kind == "value":
            return value
        if kind == "raise":
            def fail(*args: Any, **kwargs: Any) -> Any:
                raise value
            return fail

        def answer(*args: Any, **kwargs: Any) -> Any:
            return value
        return answer


@dataclass
class StubClock:
    """A world clock that only counts: ``time = start + steps * period`` (s)."""

    period: float
    start: float = 0.0
    steps: int = 0

    @property
    def time(self) -> float:
        return self.start + self.steps * self.period

    def step(self) -> None:
        self.steps += 1


@dataclass
class Recording:
    """One recorded task run.

    Attributes:
        tape: Service answers per ``service.attribute``.
        inputs: The tree inputs of the run.
        status: The root's final status.
        ticks: Ticks to the end.
        robot: The robot model (real; plain data).
        period: Control period (s).
        start_time: World time at the first tick (s).
        seed: The services generator's seed.
        present: Which optional services existed (grasp planners).
    """

    tape: Tape
    inputs: dict[str, Any]
    status: Status
    ticks: int
    robot: Any
    period: float
    start_time: float
    seed: int
    present: dict[str, bool] = field(default_factory=dict)

    def calls(self) -> int:
        """Recorded service answers."""
        return sum(len(q) for q in self.tape.values())

    def services(self) -> Any:
        """A fresh Services bundle of stubs replaying a copy of the tape."""
        from bt_manip.services.base import Services
        from bt_manip.services.contexts import StageRules
        from bt_manip.services.place_locations import resolve_locations

        tape = copy.deepcopy(self.tape)
        stubs: dict[str, Any] = {f: Replayer(f, tape) if self.present.get(f, True) else None for f in SERVICE_FIELDS}
        return Services(robot=self.robot, clock=StubClock(self.period, self.start_time),
                        rng=np.random.default_rng(self.seed), feasibility=Replayer("feasibility_tester", tape),
                        collision_rules=StageRules(self.robot), place_locations=resolve_locations, **stubs)


def record(spec: TreeSpec, scene: str, goal: str | Path, seed: int = 0, backend: str = "sim",
           max_ticks: int = 100_000) -> Recording:
    """Run ``spec`` once in a real world and record every service answer.

    Raises:
        BtManipError: the run did not end within ``max_ticks``.
    """
    from dataclasses import replace

    from bt_manip.api import goal_inputs
    from bt_manip.backend import load_backend
    from bt_manip.goals import load_goal
    from bt_manip.services.defaults import default_feasibility
    from bt_manip.services.recorder import Recorder as Timings

    session = load_backend(backend)(scene, seed=seed, gui=False, options=None)
    try:
        real = session.services
        goal_file = load_goal(goal, real.robot.hand.robot_frame)
        inputs = goal_inputs(goal_file, session)
        if "seed" in spec.inputs and "seed" not in inputs:
            inputs["seed"] = seed
        tape: Tape = {}
        fields: dict[str, Any] = {f: Recorder(f, getattr(real, f), tape) if getattr(real, f) is not None else None
                                  for f in SERVICE_FIELDS}
        tester = Recorder("feasibility_tester", default_feasibility(real), tape)
        recording = replace(real, feasibility=tester, rec=Timings(), **fields)
        start_time = float(real.clock.time)
        ex = Executive(spec, services=recording, inputs=inputs)
        status = ex.run(max_ticks)
        if status not in DONE:
            raise BtManipError(f"the recorded run of '{spec.name}' did not end within {max_ticks} ticks")
        present = {f: getattr(real, f) is not None for f in SERVICE_FIELDS}
        return Recording(tape, copy.deepcopy(inputs), status, ex.tick_count, real.robot,
                         1.0 / real.robot.control_rate_hz, start_time, seed, present)
    finally:
        session.close()


@dataclass(frozen=True)
class TickFigures:
    """Per-tick times (s) of one variant: best and median run."""

    label: str
    best_s: float
    median_s: float


def _run_bare(spec: TreeSpec, services: Any, inputs: Mapping[str, Any] | None, max_ticks: int,
              whole_tree: bool = True) -> tuple[float, int, Status]:
    root = build(spec, services, inputs).root
    tick: Callable[[], Any]
    if whole_tree:
        tick = py_trees.trees.BehaviourTree(root).tick
    else:
        def tick() -> None:
            for _ in root.tick():
                pass
    clock = services.clock if services is not None else None
    n = 0
    t0 = time.perf_counter()
    while n < max_ticks:
        tick()
        if clock is not None:
            clock.step()
        n += 1
        if root.status in DONE:
            break
    return time.perf_counter() - t0, n, root.status


def _run_executive(spec: TreeSpec, services: Any, inputs: Mapping[str, Any] | None, max_ticks: int,
                   log_path: Path | None) -> tuple[float, int, Status]:
    ex = Executive(spec, services=services, inputs=inputs, log_path=log_path)
    try:
        t0 = time.perf_counter()
        status = ex.run(max_ticks)
        elapsed = time.perf_counter() - t0
    finally:
        ex.close()
    return elapsed, ex.tick_count, status


def measure(spec: TreeSpec, recording: Recording | None, runs: int = 10, max_ticks: int = 2000,
            progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Time the three variants over ``runs`` interleaved runs of the whole task (or ``max_ticks``
    ticks for a tree that does not end, e.g. generic nodes that keep running).

    Returns:
        ``{"ticks", "status", "runs", "variants": {name: {"us_per_tick_best", "us_per_tick_median",
        "ratio_best", "ratio_median", "us_per_tick_runs"}}}`` with names ``py_trees``,
        ``py_trees_root``, ``executive``, ``executive_log``; ratios are to ``py_trees``.

    Raises:
        ReplayError: a replay made other calls, or ended otherwise, than the recorded run.
    """
    inputs = recording.inputs if recording is not None else None

    def services() -> Any:
        return recording.services() if recording is not None else None

    names = ("py_trees", "py_trees_root", "executive", "executive_log")
    times: dict[str, list[float]] = {n: [] for n in names}
    ticks: int | None = None
    final: Status | None = None
    with tempfile.TemporaryDirectory() as tmp:
        log_path = Path(tmp) / "tick.jsonl"
        for k in range(runs + 1):  # run 0 warms up
            for name in names:
                svc = services()
                if name in ("py_trees", "py_trees_root"):
                    elapsed, n, status = _run_bare(spec, svc, copy.deepcopy(inputs), max_ticks, name == "py_trees")
                else:
                    elapsed, n, status = _run_executive(spec, svc, copy.deepcopy(inputs), max_ticks,
                                                        log_path if name == "executive_log" else None)
                if recording is not None and (n != recording.ticks or status != recording.status):
                    raise ReplayError(f"replay diverged: {name} ended {status.name} after {n} ticks, the recorded "
                                      f"run {recording.status.name} after {recording.ticks}")
                if ticks is None:
                    ticks, final = n, status
                elif n != ticks:
                    raise ReplayError(f"{name} ran {n} ticks, another variant {ticks}")
                if k > 0:
                    times[name].append(elapsed / n)
            if progress is not None:
                progress(k, runs)
    assert ticks is not None and final is not None
    bare_best, bare_med = min(times["py_trees"]), statistics.median(times["py_trees"])
    variants = {}
    for name in names:
        best, med = min(times[name]), statistics.median(times[name])
        variants[name] = {"us_per_tick_best": 1e6 * best, "us_per_tick_median": 1e6 * med,
                          "ratio_best": best / bare_best, "ratio_median": med / bare_med,
                          "us_per_tick_runs": [1e6 * t for t in times[name]]}
    return {"ticks": ticks, "status": final.name, "runs": runs, "variants": variants}


def load(tree: str | Path) -> TreeSpec:
    """The tree file or a shipped tree's name."""
    from bt_manip.api import tree_path

    return load_tree(str(tree_path(tree)))


# --------------------------------------------------------------------------- the command


LABELS = {"py_trees": "py_trees BehaviourTree.tick()", "py_trees_root": "py_trees root.tick() drained",
          "executive": "Executive.tick(), no tick log",
          "executive_log": "Executive.tick(), tick log to a file"}


def _relative(path: str) -> str:
    """``path`` relative to the working directory when it lies below it (results carry no machine paths)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return Path(path).name


def run_cli(args: argparse.Namespace) -> int:
    """Record (unless ``--services none``), then time the three variants; print a table."""
    from bt_manip.bench.report import command_from_args, machine_info

    if args.runs < 1 or args.max_ticks < 1:
        raise BtManipError("--runs and --max-ticks must be at least 1")
    spec = load(args.tree)
    recording = None
    t0 = time.perf_counter()
    if args.services == "recorded":
        print(f"recording one run of {spec.name} in {args.scene} ...", file=sys.stderr, flush=True)
        recording = record(spec, args.scene, args.goal, seed=args.seed)
        print(f"recorded {recording.calls()} service answers over {recording.ticks} ticks "
              f"({recording.status.name}) in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)

    with progress_bar(args.runs, "runs", "run") as bar:
        def progress(k: int, n: int) -> None:
            bar.update(k - bar.n)

        figures = measure(spec, recording, runs=args.runs, max_ticks=args.max_ticks, progress=progress)
    report: dict[str, Any] = {
        "tree": spec.name, "file": _relative(spec.file), "services": args.services,
        "scene": args.scene if recording else None, "goal": str(args.goal) if recording else None,
        "seed": args.seed, "recorded_calls": recording.calls() if recording else 0, **figures,
        "command": command_from_args(["bench", "tick"], args, {
            "tree": "--tree", "scene": "--scene", "goal": "--goal", "services": "--services", "seed": "--seed",
            "runs": "--runs", "max_ticks": "--max-ticks", "json": "--json"}, ("--tree", "--goal", "--scene", "--json")),
        "machine": machine_info(),
    }
    from bt_manip.language import build

    built = build(spec, recording.services() if recording else None,
                  recording.inputs if recording else None, strict_inputs=False)
    report["nodes"] = len(built.nodes)
    print(f"tree {spec.name}: {report['nodes']} nodes, {figures['ticks']} ticks per run ({figures['status']}), "
          f"{args.runs} runs per variant (interleaved); services: "
          f"{'stubs replaying ' + str(report['recorded_calls']) + ' recorded answers' if recording else 'none'}")
    print(f"{'variant':40s} {'us/tick best':>13s} {'median':>8s} {'ratio':>6s} {'(median)':>9s}")
    for name, v in figures["variants"].items():
        print(f"{LABELS[name]:40s} {v['us_per_tick_best']:13.1f} {v['us_per_tick_median']:8.1f} "
              f"{v['ratio_best']:6.2f} {v['ratio_median']:9.2f}")
    if args.json:
        write_json(args.json, report)
    return 0
