"""``bt-manip bench startup``: process start to a task's first tick, against bare library imports
(:mod:`bt_manip.bench.startup`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from bt_manip.commands.bench import add_bench
from bt_manip.errors import BtManipError


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tree", default="pickup", help="tree file or shipped tree name (default pickup)")
    p.add_argument("--scene", default="tabletop", help="scene file or shipped scene name (default tabletop)")
    p.add_argument("--goal", default=None, help="goal file (default config/goals/pickup_box1.yaml)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=3, help="alternating reference and task runs (default 3); medians")
    p.add_argument("--no-cache", action="store_true",
                   help="measure with the disk cache off (BT_MANIP_NO_CACHE=1): every table rebuilt")
    p.add_argument("--json", metavar="OUT", help="also write the figures to this JSON file")


def _run(args: argparse.Namespace) -> int:
    from bt_manip.bench.report import machine_info
    from bt_manip.bench.startup import default_goal, measure, report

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


def register(subparsers: Any) -> None:
    """Adds ``bench startup`` to the bench group (this module has no command of its own)."""
    add_bench("startup", "process start to a task's first tick, split by step, against importing the libraries",
              _configure, _run)
