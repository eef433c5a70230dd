"""``bt-manip bench tick`` (executive overhead against bare py_trees) and ``bt-manip bench report``
(docs/benchmarks.md from the benches' JSON outputs)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from bt_manip.commands._common import write_json
from bt_manip.commands._progress import progress_bar
from bt_manip.commands.bench import add_bench
from bt_manip.errors import BtManipError

LABELS = {"py_trees": "py_trees BehaviourTree.tick()", "py_trees_root": "py_trees root.tick() drained",
          "executive": "Executive.tick(), no tick log",
          "executive_log": "Executive.tick(), tick log to a file"}


# --------------------------------------------------------------------------- bench tick
def _configure_tick(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tree", default="pick_and_place", help="tree file or shipped tree name (default pick_and_place)")
    p.add_argument("--scene", default="tabletop", help="scene of the recorded run (default tabletop)")
    p.add_argument("--goal", default="config/goals/pick_and_place_box1.yaml",
                   help="goal file of the recorded run (default config/goals/pick_and_place_box1.yaml)")
    p.add_argument("--services", choices=("recorded", "none"), default="recorded",
                   help="recorded: stubs replaying one real run's service answers (default); none: a tree of "
                        "generic nodes, no services")
    p.add_argument("--seed", type=int, default=0, help="seed of the recorded run")
    p.add_argument("--runs", type=int, default=30, help="timed runs of the whole task per variant (default 30)")
    p.add_argument("--max-ticks", type=int, default=2000, help="ticks per run for a tree that does not end")
    p.add_argument("--json", metavar="OUT", help="also write the figures to this JSON file")


def _relative(path: str) -> str:
    """``path`` relative to the working directory when it lies below it (results carry no machine paths)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return Path(path).name


def run_tick_bench(args: argparse.Namespace) -> int:
    """Record (unless ``--services none``), then time the three variants; print a table."""
    from bt_manip.bench.report import command_from_args, machine_info
    from bt_manip.bench.tick import load, measure, record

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


# --------------------------------------------------------------------------- bench report
def _configure_report(p: argparse.ArgumentParser) -> None:
    p.add_argument("--inputs", default="benchmarks/results", metavar="DIR",
                   help="directory of planner.json, pick_place.json, tick.json (default benchmarks/results)")
    p.add_argument("--out", default="docs/benchmarks.md", metavar="MD", help="the report (default docs/benchmarks.md)")
    p.add_argument("--plot", default=None, metavar="PNG",
                   help="the time-distribution plot (default: benchmarks_times.png next to --out)")


def run_report(args: argparse.Namespace) -> int:
    """Write the report from whichever JSON outputs exist (at least one)."""
    from bt_manip.bench.report import write_report

    out = Path(args.out)
    plot = Path(args.plot) if args.plot else out.with_name(f"{out.stem}_times.png")
    written = write_report(Path(args.inputs), out, plot)
    print(f"wrote {out} ({', '.join(written)})")
    if plot.exists():
        print(f"wrote {plot}")
    return 0


def register(subparsers: Any) -> None:
    """Adds ``bench tick`` and ``bench report`` to the bench group (no command of its own)."""
    add_bench("tick", "executive tick overhead against bare py_trees on a task tree (stub services)",
              _configure_tick, run_tick_bench)
    add_bench("report", "write docs/benchmarks.md from the benches' JSON outputs", _configure_report, run_report)
