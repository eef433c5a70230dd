"""Planning time of a full pick and place in tabletop.yaml (median over seeded runs), per stage,
and the executed motion's duration (simulated seconds).

Target (issue 6): at most 150 ms of planning in total (median over 10 runs) and at most 10 s of
executed motion. Run: ``.venv/bin/python benchmarks/bench_pick_place.py [--runs 10] [--scene tabletop]``.
"""

from __future__ import annotations

import argparse
import collections
import logging
import statistics
import time

from bt_manip.api import TREES_DIR, open_task

GOAL = TREES_DIR.parent / "config" / "goals" / "pick_and_place_box1.yaml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--scene", default="tabletop")
    ap.add_argument("--goal", default=str(GOAL))
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    totals, motions, walls, ok = [], [], [], 0
    stages: dict[str, list[float]] = collections.defaultdict(list)
    for seed in range(args.runs + 1):
        t0 = time.perf_counter()
        with open_task("pick_and_place", args.scene, args.goal, seed=seed) as task:
            out = task.run()
            executed = sum(t.duration for _, t in task.session.services.executed)
        if seed == 0:
            continue  # the first run in a process pays one-off costs (imports, caches): not counted
        ok += out.status.name == "SUCCESS"
        totals.append(1e3 * out.planning_time_s)
        motions.append(executed)
        walls.append(time.perf_counter() - t0)
        per: dict[str, float] = collections.defaultdict(float)
        for stage, s in out.timings:
            per[stage] += 1e3 * s
        for stage, ms in per.items():
            stages[stage].append(ms)
        print(f"seed {seed}: {out.status.name:8s} planning {totals[-1]:6.1f} ms  motion {executed:5.2f} s  "
              + "  ".join(f"{k} {v:.1f}" for k, v in per.items()), flush=True)
    print(f"\n{args.scene}: {ok}/{args.runs} succeeded")
    print(f"planning per pick and place: median {statistics.median(totals):.1f} ms, "
          f"min {min(totals):.1f}, max {max(totals):.1f} (target <= 150 ms)")
    print(f"executed motion: median {statistics.median(motions):.2f} s (target <= 10 s); "
          f"wall per task median {statistics.median(walls):.2f} s")
    for stage, v in stages.items():
        print(f"  {stage:<16} median {statistics.median(v):6.1f} ms per task")


if __name__ == "__main__":
    main()
