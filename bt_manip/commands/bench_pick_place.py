"""``bt-manip bench pick-place``: pick and place over randomised scenes (see :mod:`bt_manip.bench.scenes`)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from bt_manip.bench.pick_place import REACTIVE_MODES
from bt_manip.bench.scale_out import add_ray_argument
from bt_manip.bench.scenes import KINDS
from bt_manip.commands._progress import progress_bar
from bt_manip.commands.bench import add_bench
from bt_manip.errors import BtManipError


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenes", type=int, default=10, help="number of scenes (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene generator and the runs")
    p.add_argument("--first", type=int, default=0, metavar="I",
                   help="start at scene I (to rerun a failed scene of a campaign: --first I --scenes 1)")
    p.add_argument("--kind", choices=KINDS, default="single", help="scene distribution (default single)")
    p.add_argument("--known", action="store_true", help="the target is a known (recognised) object")
    p.add_argument("--workers", type=int, default=None,
                   help="scenes run in this many processes (default 1); with --ray: at most this many actors "
                        "(default one per CPU)")
    p.add_argument("--tree", default="pick_and_place", help="the pick-and-place tree (a shipped name or a file)")
    p.add_argument("--json", metavar="OUT", help="write the figures (and the per-scene rows) here; each row is "
                   "also appended to OUT.rows.jsonl as it completes")
    add_ray_argument(p)
    p.add_argument("--rows", metavar="ROWS", help="run nothing: summarise ROWS, the OUT.rows.jsonl that an interrupted "
                   "run left, with --json (give the options it was run with; --scenes: the scenes it planned)")
    p.add_argument("--faults", metavar="FILE", help="a fault table applied to every scene (see docs/benchmarks.md)")
    p.add_argument("--reactive", choices=REACTIVE_MODES, default="off",
                   help="off: the open-loop trees; on: every use_reactive_* flag set; both: each scene both ways "
                        "(the same seeds), reported side by side")


def _run(args: argparse.Namespace) -> int:
    from bt_manip.bench.pick_place import run_bench

    if args.scenes < 1 or (args.workers is not None and args.workers < 1) or args.first < 0:
        print("error: --scenes and --workers must be at least 1, --first at least 0", file=sys.stderr)
        return 2
    if args.faults:
        from bt_manip.faults import load_faults

        load_faults(args.faults)  # a bad table: every problem located, exit 2 (BtManipError)
    if args.rows:
        return _summarise_rows(args)

    partial = Path(f"{args.json}.rows.jsonl") if args.json else None
    if partial is not None:
        partial.parent.mkdir(parents=True, exist_ok=True)
        partial.write_text("")

    runs = args.scenes * (2 if args.reactive == "both" else 1)
    with progress_bar(runs, "scenes", "scene") as bar:
        def progress(done: int, total: int, row: dict[str, Any]) -> None:
            if partial is not None:  # each row as it comes: an interrupted run keeps what it measured
                with partial.open("a") as f:
                    f.write(json.dumps(row) + "\n")
            verdict = "ok" if row["success"] else row["failure"]
            mode = " reactive" if row.get("reactive") else ""
            if bar.disable:
                print(f"[{done}/{total}] scene {row['index']} ({row['shape']}{mode}): {verdict}  "
                      f"planning {row['planning_ms']:.0f} ms  wall {row['wall_s']:.1f} s", file=sys.stderr, flush=True)
            else:
                bar.set_postfix_str(f"scene {row['index']}{mode}: {verdict}", refresh=False)
                bar.update()

        from bt_manip.bench.report import machine_info

        machine = machine_info()  # the code measured: the commit at the start
        load_start = _load()
        t0 = time.perf_counter()
        rows = run_bench(args.scenes, args.seed, args.kind, args.known, args.workers, progress, ray=args.ray,
                         reactive=args.reactive, faults=args.faults, tree=args.tree, first=args.first)
        total = time.perf_counter() - t0
    _report(rows, args)
    n = args.workers or 1
    where = f"Ray {args.ray}" if args.ray else f"{n} process{'es' if n > 1 else ''}"
    print(f"  throughput: {len(rows)} runs in {total:.1f} s = {len(rows) / total:.3f} runs per "
          f"second ({where}, start-up included)")
    if args.json:
        # where and how it was measured: the machine, its load average (1, 5, 15 min) at the start
        # and the end, and the wall time of the whole run
        _write(rows, args, {"machine": machine, "load_average": {"start": load_start, "end": _load()},
                            "total_wall_s": total})
        if partial is not None:
            partial.unlink(missing_ok=True)
    return 0


def _summarise_rows(args: argparse.Namespace) -> int:
    """``--rows``: the figures of an interrupted run, from the rows it wrote as they completed."""
    path = Path(args.rows)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise BtManipError(f"cannot read {path}: {exc}") from None
    rows = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise BtManipError(f"{path}:{n}: not a JSON row of bench pick-place ({exc.msg})") from None
        if not isinstance(row, dict) or not {"index", "seed", "shape", "success", "failure", "stages"} <= set(row):
            raise BtManipError(f"{path}:{n}: not a row of bench pick-place (expected index, seed, shape, success, "
                               "failure, stages)")
        rows.append(row)
    if not rows:
        raise BtManipError(f"{path}: no rows")
    rows.sort(key=lambda r: (r["index"], bool(r.get("reactive"))))
    print(f"summarising {len(rows)} rows of an interrupted run ({path.name}) of {args.scenes} planned scenes")
    _report(rows, args)
    if args.json:
        from bt_manip.bench.report import machine_info

        machine = machine_info()
        # the rows do not say which commit measured them: this one only summarised them
        summarised_at, machine["commit"] = machine["commit"], None
        _write(rows, args, {"machine": machine, "summarised_from": path.name, "summarised_at": summarised_at},
               planned=args.scenes)
    return 0


def _report(rows: list[dict[str, Any]], args: argparse.Namespace) -> None:
    """The console summary: the figures of each mode run, then every failed scene with its rerun command."""
    from bt_manip.bench.pick_place import failed_scenes, summarise, summarise_modes

    modes = summarise_modes(rows)
    if args.reactive != "both":
        _print(summarise(rows), rows, args, "reactive" if args.reactive == "on" else "open loop")
    else:
        for key, label in (("open_loop", "open loop"), ("reactive", "reactive")):
            _print(modes[key], [r for r in rows if bool(r["reactive"]) is (key == "reactive")], args, label)
        ex = modes["extra_time"]
        if ex["scenes"]:
            print(f"reactive costs per scene (median over the {ex['scenes']} scenes both succeeded in): "
                  f"+{ex['motion_s_median']:.2f} s simulated (x{ex['motion_s_ratio']:.2f}), "
                  f"+{ex['wall_s_median']:.2f} s wall")
    failed = failed_scenes(rows, kind=args.kind, seed=args.seed, known=args.known, tree=args.tree, faults=args.faults)
    if failed:
        print(f"  failed scenes ({len(failed)}), each with the command that reruns it:")
        for f in failed:
            print(f"    scene {f['index']} (run seed {f['seed']}, {f['shape']}{', reactive' if f['reactive'] else ''}): "
                  f"{f['failure']}   {f['rerun']}")


def _write(rows: list[dict[str, Any]], args: argparse.Namespace, where: dict[str, Any],
           planned: int | None = None) -> None:
    """``--json``: the figures (of ``planned`` scenes, for an interrupted run), the command, where it
    was measured (``where``) and the rows."""
    from bt_manip.bench.pick_place import figures_json
    from bt_manip.bench.report import command_from_args

    record = figures_json(rows, kind=args.kind, seed=args.seed, known=args.known, faults=args.faults,
                          reactive=args.reactive, tree=args.tree, first=args.first, planned=planned)
    command = command_from_args(["bench", "pick-place"], args, {
        "scenes": "--scenes", **({"first": "--first"} if args.first else {}), "kind": "--kind", "seed": "--seed",
        "known": "--known", "workers": "--workers", "ray": "--ray", "faults": "--faults", "json": "--json"},
        path_options=tuple(o for o in ("--faults", "--json") if os.path.isabs(str(getattr(args, o[2:]) or ""))))
    record = {**{k: v for k, v in record.items() if k != "rows"}, "command": command, **where, "rows": record["rows"]}
    out = Path(args.json)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(record, indent=2) + "\n")
    except OSError as exc:
        raise BtManipError(f"cannot write {out}: {exc}") from None
    print(f"wrote {out}")


def _load() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def _print(figures: dict[str, Any], rows: list[dict[str, Any]], args: argparse.Namespace, mode: str) -> None:
    lo, hi = figures["ci95"]
    pick_ok = sum(1 for r in rows if r["pickup"] == "SUCCESS")
    faults = f", faults {args.faults}" if args.faults else ""
    print(f"pick and place, {mode}, {figures['scenes']} {args.kind} scenes (seed {args.seed}"
          f"{', known' if args.known else ''}{faults})")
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
    moved = figures["others_moved_m"]
    if moved["max"] is not None:
        print(f"  other objects moved: max {1e3 * moved['max']:.1f} mm; {moved['over_tolerance']} scenes over 10 mm")
    picked = sum(1 for r in rows if r["pickup"] == "SUCCESS")
    print(f"  lifted (ground truth) {figures['lifted']}/{figures['scenes']}; unreported drops "
          f"{figures['unreported_drops']} of {picked} pickups reported SUCCESS")
    rel, fall = figures["release_height_m"], figures["fall_m"]
    if rel["count"]:
        print(f"  release above the true surface: median {1e3 * rel['median']:.1f} mm, range "
              f"{1e3 * rel['min']:.1f} to {1e3 * rel['max']:.1f} mm; within 5 mm {figures['releases_within_5mm']}/"
              f"{rel['count']}; falls over 1 cm {figures['falls_over_1cm']} (max {1e3 * fall['max']:.1f} mm)")
    for name, st in figures["stages"].items():
        print(f"  stage {name:<16} median {st['median_ms']:7.1f} ms  p95 {st['p95_ms']:7.1f} ms  (n={st['count']})")


def register(subparsers: Any) -> None:
    """Adds ``bench pick-place`` to the bench group (this module has no command of its own)."""
    add_bench("pick-place", "pick and place over randomised scenes: success rate, failure codes, planning times",
              _configure, _run)
