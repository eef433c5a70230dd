"""``bt-manip run TREE --scene SCENE --goal GOAL``: run a task tree in a world to the end."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from py_trees.common import Status


def register(sub: Any) -> None:
    p = sub.add_parser("run", help="run a tree in a scene with a goal file",
                       description="Validate the tree, open the scene's world, tick the tree to the end and write "
                                   "the result. Exit status: 0 SUCCESS, 1 FAILURE (the result is still written), "
                                   "2 bad input.")
    p.add_argument("tree", help="tree file (or a shipped tree's name: pickup, place, pick_and_place)")
    p.add_argument("--scene", required=True, help="scene file or a shipped scene's name")
    p.add_argument("--goal", required=True, help="goal file (YAML with pickup: / place: sections)")
    p.add_argument("--seed", type=int, default=0, help="seed of the world, perception and planners")
    p.add_argument("--json", metavar="OUT", help="write the result JSON here")
    p.add_argument("--log", metavar="LOG", help="write the tick log (JSON Lines) here, for bt-manip replay")
    p.add_argument("--max-ticks", type=int, default=None, help="stop after this many ticks")
    p.add_argument("--gui", action="store_true", help="open the pybullet window (needs a display)")
    p.add_argument("--grasp-db", metavar="PATH", default=None,
                   help="grasp database file or sqlite:/// URL for known objects (default: the shipped one)")
    p.add_argument("--faults", metavar="FILE", default=None,
                   help="fault table to inject (see docs/faults.md); the result lists faults_injected")
    p.add_argument("--view", nargs="?", const="127.0.0.1:8080", metavar="HOST:PORT",
                   help="show the run live in the browser viewer (default address 127.0.0.1:8080)")
    p.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                   help="print a line as each task-level node finishes (-vv: debug log too)")
    p.set_defaults(func=run)


def summary(result: dict[str, Any]) -> str:
    """A few lines for the terminal: status, result codes, attempts, times."""
    lines = [f"status: {result['status']}  ticks: {result['ticks']}  sim time: {result['sim_time_s']:.2f} s  "
             f"planning: {1e3 * result['planning_time_s']:.0f} ms  wall: {result['wall_time_s']:.1f} s"]
    for key in ("pickup", "place"):
        r = result.get(key)
        if r is None:
            continue
        attempts = r.get("attempted_grasp_results", r.get("attempted_location_results", []))
        codes = ", ".join(a["result_code"] for a in attempts) or "none"
        lines.append(f"{key}: {r['manipulation_result']}  ({len(attempts)} attempts: {codes})")
    for f in result.get("faults_injected", []):
        lines.append(f"fault at tick {f['tick']} ({f['node'] or 'no node'}): {f['fault']}  [{f['detail']}]")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from bt_manip.api import open_task

    options = {"grasp_db": args.grasp_db} if getattr(args, "grasp_db", None) is not None else None
    view = getattr(args, "view", None)
    with open_task(args.tree, args.scene, args.goal, seed=args.seed, gui=args.gui, log_path=args.log,
                   options=options, faults=getattr(args, "faults", None), keep_log=view is not None) as task:
        if getattr(args, "verbose", 0):
            from bt_manip.commands._progress import FinishPrinter

            task.executive.add_observer(FinishPrinter(task.executive))
        viewer = None
        if view is not None:
            from bt_manip.viewer.server import LiveSource, Viewer, parse_address

            viewer = Viewer(LiveSource(task.executive), *parse_address(view))
            print(f"viewer at {viewer.url}", flush=True)
        outcome = task.run(args.max_ticks)
    result = outcome.to_json()
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2) + "\n")
    if getattr(args, "verbose", 0):  # -v: why each candidate was rejected
        from bt_manip.reasons import summarise_outcome

        print(summarise_outcome(outcome.results))
    print(summary(result))
    if args.json:
        print(f"result written to {args.json}")
    sys.stdout.flush()
    if viewer is not None:  # the run is over; the page stays up for its replay
        from bt_manip.viewer.server import wait_for_interrupt

        wait_for_interrupt(viewer)
        viewer.close()
    return 0 if outcome.status is Status.SUCCESS else 1
