"""``bt-manip bench pick-place``: pick and place over randomised scenes (see :mod:`bt_manip.bench.scenes`)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from bt_manip.bench.scale_out import add_ray_argument
from bt_manip.bench.scenes import KINDS
from bt_manip.commands._progress import progress_bar
from bt_manip.commands.bench import add_bench


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenes", type=int, default=10, help="number of scenes (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene generator and the runs")
    p.add_argument("--kind", choices=KINDS, default="single", help="scene distribution (default single)")
    p.add_argument("--known", action="store_true", help="the target is a known (recognised) object")
    p.add_argument("--workers", type=int, default=None,
                   help="scenes run in this many processes (default 1); with --ray: at most this many actors "
                        "(default one per CPU)")
    p.add_argument("--tree", default="pick_and_place", help="the pick-and-place tree (a shipped name or a file)")
    p.add_argument("--json", metavar="OUT", help="write the figures (and the per-scene rows) here")
    add_ray_argument(p)
    p.add_argument("--faults", metavar="FILE", default=None,
                   help="fault table injected into every scene (see docs/faults.md)")


def _run(args: argparse.Namespace) -> int:
    from bt_manip.bench.pick_place import run_bench, summarise

    if args.scenes < 1 or (args.workers is not None and args.workers < 1):
        print("error: --scenes and --workers must be at least 1", file=sys.stderr)
        return 2

    faults = getattr(args, "faults", None)
    if faults is not None:
        from bt_manip.faults import load_faults

        load_faults(faults)  # bad input exits 2 before any scene runs (node names: at the first scene)
    with progress_bar(args.scenes, "scenes", "scene") as bar:
        def progress(done: int, total: int, row: dict[str, Any]) -> None:
            verdict = "ok" if row["success"] else row["failure"]
            if bar.disable:
                print(f"[{done}/{total}] scene {row['index']} ({row['shape']}): {verdict}  "
                      f"planning {row['planning_ms']:.0f} ms  wall {row['wall_s']:.1f} s", file=sys.stderr, flush=True)
            else:
                bar.set_postfix_str(f"scene {row['index']}: {verdict}", refresh=False)
                bar.update()

        t0 = time.perf_counter()
        rows = run_bench(args.scenes, args.seed, args.kind, args.known, args.workers, progress, ray=args.ray,
                         faults=faults, tree=args.tree)
        total = time.perf_counter() - t0
    figures = summarise(rows)
    lo, hi = figures["ci95"]
    pick_ok = sum(1 for r in rows if r["pickup"] == "SUCCESS")
    print(f"pick and place, {figures['scenes']} {args.kind} scenes (seed {args.seed}{', known' if args.known else ''})")
    print(f"  succeeded {figures['succeeded']}/{figures['scenes']} = {100 * figures['success_rate']:.1f}% "
          f"(95% CI {100 * lo:.1f}-{100 * hi:.1f}%); pickups succeeded {pick_ok}/{figures['scenes']}")
    print(f"  failures: {figures['failures'] or 'none'}; pickups whose place was then unfeasible: "
          f"{figures['picked_but_place_unfeasible']}")
    print(f"  planning per task: median {figures['planning_ms']['median']:.0f} ms, p95 {figures['planning_ms']['p95']:.0f} ms")
    print(f"  simulated time per task: median {figures['motion_s']['median']:.2f} s; wall per task: median "
          f"{figures['wall_s']['median']:.2f} s; ticks median {figures['ticks']['median']:.0f}; "
          f"grasp attempts mean {figures['attempts']['mean']:.2f}")
    err = figures["place_error_m"]
    if err["median"] is not None:
        print(f"  placement error: median {1e3 * err['median']:.1f} mm, max {1e3 * err['max']:.1f} mm")
    n = args.workers or 1
    where = f"Ray {args.ray}" if args.ray else f"{n} process{'es' if n > 1 else ''}"
    print(f"  throughput: {figures['scenes']} scenes in {total:.1f} s = {figures['scenes'] / total:.3f} scenes per "
          f"second ({where}, start-up included)")
    moved = figures["others_moved_m"]
    if moved["max"] is not None:
        print(f"  other objects moved: max {1e3 * moved['max']:.1f} mm; {moved['over_tolerance']} scenes over 10 mm")
    for name, st in figures["stages"].items():
        print(f"  stage {name:<16} median {st['median_ms']:7.1f} ms  p95 {st['p95_ms']:7.1f} ms  (n={st['count']})")
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({**figures, "kind": args.kind, "seed": args.seed, "known": args.known,
                                   **({"faults": faults} if faults else {}), "rows": rows}, indent=2) + "\n")
        print(f"wrote {out}")
    return 0


def register(subparsers: Any) -> None:
    """Adds ``bench pick-place`` to the bench group (this module has no command of its own)."""
    add_bench("pick-place", "pick and place over randomised scenes: success rate, failure codes, planning times",
              _configure, _run)
