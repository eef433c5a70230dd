"""The start-up benchmark: from process start to a task's first tick, against bare library imports.

Each measured run is a fresh interpreter (``sys.executable``, the caller's environment) that
imports bt_manip, opens the task (world, services, perception, goal, tree) and ticks it once,
reporting when each step ended; the reference is a fresh interpreter running
``import numpy, pybullet, ompl, toppra, py_trees`` (:data:`REFERENCE`). Both are timed by this
process from spawning to the end, alternately, so that the machine's load falls on both alike.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bt_manip.errors import BtManipError

#: The libraries whose bare import is the reference.
REFERENCE = "import numpy, pybullet, ompl, toppra, py_trees"

#: The steps of the split, in order (the child's step names, then the labels printed).
STEPS = (("imports", "imports (bt_manip, the backend)"), ("world", "world (scene, robot, physics)"),
         ("scene", "planning scene"), ("kinematics", "kinematics"),
         ("services", "other services (planners, retimer, databases)"), ("perception", "first perception"),
         ("task", "goal and tree"), ("tick", "first tick"))

#: The child: prints one JSON line of step durations (s) and the wall clock at its first line and end.
_CHILD = r"""
import json, sys, time
t_start = time.time(); t0 = time.perf_counter()
from bt_manip.api import open_task
from bt_manip.backend import load_backend
load_backend("sim")
t1 = time.perf_counter()
task = open_task(sys.argv[1], sys.argv[2], sys.argv[3] or None, seed=int(sys.argv[4]))
t2 = time.perf_counter()
task.executive.tick()
t3 = time.perf_counter()
s = dict(getattr(task.session, "startup", {}))
known = ("world", "scene", "kinematics", "perception")
steps = {"imports": t1 - t0, **{k: s.get(k, 0.0) for k in known}}
steps["services"] = sum(v for k, v in s.items() if k not in known and k != "warm_up")
steps["task"] = (t2 - t1) - sum(s.values())
steps["tick"] = t3 - t2
heavy = sorted(m for m in ("torch", "pytorch_kinematics", "toppra", "numba", "matplotlib", "scipy") if m in sys.modules)
print(json.dumps({"start": t_start, "end": time.time(), "steps": steps, "modules": heavy}), flush=True)
task.close()
"""


@dataclass
class StartupRun:
    """One measured run of the task's start-up.

    Attributes:
        first_tick_s: Spawning the interpreter to the end of the first tick (s), timed by the parent.
        interpreter_s: Spawning to the child's first line (s).
        steps: The child's step durations (s), by :data:`STEPS` name.
        modules: The heavy modules loaded by the end of the first tick.
    """

    first_tick_s: float
    interpreter_s: float
    steps: dict[str, float]
    modules: list[str] = field(default_factory=list)


def _env(cache: bool) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)  # the same bt_manip as the caller's
    if not cache:
        env["BT_MANIP_NO_CACHE"] = "1"
    return env


def reference_run(env: dict[str, str] | None = None) -> float:
    """Seconds from spawning ``python -c REFERENCE`` to its exit."""
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-c", REFERENCE], env=env, capture_output=True, text=True)
    if proc.returncode:
        raise BtManipError(f"the reference import failed: {proc.stderr.strip().splitlines()[-1:]}")
    return time.time() - t0


def task_run(tree: str, scene: str, goal: str | None, seed: int = 0, cache: bool = True) -> StartupRun:
    """One fresh process up to its task's first tick.

    Raises:
        BtManipError: the child failed (its last error line is quoted).
    """
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-c", _CHILD, tree, scene, goal or "", str(seed)], env=_env(cache),
                          capture_output=True, text=True)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode or not lines:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise BtManipError(f"the start-up run of {tree} in {scene} failed: {last}")
    out = json.loads(lines[-1])
    return StartupRun(out["end"] - t0, out["start"] - t0, out["steps"], out["modules"])


@dataclass
class StartupFigures:
    """Medians over the repeats (s) and their ratio."""

    reference_s: float
    first_tick_s: float
    interpreter_s: float
    steps: dict[str, float]
    modules: list[str]
    runs: list[StartupRun]
    references: list[float]

    @property
    def ratio(self) -> float:
        return self.first_tick_s / self.reference_s

    def to_json(self) -> dict[str, Any]:
        return {"reference": REFERENCE, "reference_s": self.reference_s, "first_tick_s": self.first_tick_s,
                "ratio": self.ratio, "interpreter_s": self.interpreter_s, "steps": self.steps,
                "modules_at_first_tick": self.modules, "references_s": self.references,
                "first_ticks_s": [r.first_tick_s for r in self.runs]}


def measure(tree: str, scene: str, goal: str | None, *, repeats: int = 3, seed: int = 0, cache: bool = True,
            prime: bool = True) -> StartupFigures:
    """``repeats`` alternating reference and task runs (after one unmeasured task run that fills the
    caches when ``prime``); medians."""
    if repeats < 1:
        raise BtManipError("repeats must be at least 1")
    if prime:
        task_run(tree, scene, goal, seed, cache)
    refs, runs = [], []
    for _ in range(repeats):
        refs.append(reference_run())
        runs.append(task_run(tree, scene, goal, seed, cache))
    med = statistics.median
    steps = {name: med(r.steps.get(name, 0.0) for r in runs) for name, _ in STEPS}
    return StartupFigures(med(refs), med(r.first_tick_s for r in runs), med(r.interpreter_s for r in runs), steps,
                          runs[-1].modules, runs, refs)


def report(fig: StartupFigures) -> str:
    """The split and the ratio, for the terminal."""
    lines = [f"reference `python -c \"{REFERENCE}\"`: {fig.reference_s:.2f} s",
             f"process start to first tick: {fig.first_tick_s:.2f} s = {fig.ratio:.2f} x the reference",
             f"  {'interpreter start':<46} {fig.interpreter_s:6.3f} s"]
    for name, label in STEPS:
        lines.append(f"  {label:<46} {fig.steps[name]:6.3f} s")
    lines.append(f"heavy modules loaded by the first tick: {', '.join(fig.modules) or 'none'}")
    return "\n".join(lines)


def default_goal() -> str:
    """The shipped pickup goal (``config/goals/pickup_box1.yaml``)."""
    from bt_manip.api import TREES_DIR

    return str(Path(TREES_DIR).parent / "config" / "goals" / "pickup_box1.yaml")


# --------------------------------------------------------------------------- the command


def run_cli(args: argparse.Namespace) -> int:
    from bt_manip.bench.report import machine_info

    if args.repeats < 1:
        raise BtManipError("--repeats must be at least 1")
    fig = measure(args.tree, args.scene, args.goal or default_goal(), repeats=args.repeats, seed=args.seed,
                  cache=not args.no_cache)
    print(report(fig))
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        data: dict[str, Any] = {**fig.to_json(), "tree": args.tree, "scene": args.scene, "cache": not args.no_cache,
                                "machine": machine_info()}
        out.write_text(json.dumps(data, indent=2) + "\n")
        print(f"wrote {out}")
    return 0
