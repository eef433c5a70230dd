"""``bt-manip bench <name>``: benchmarks of the backend services; they print figures.

The group is a registry: a module adds a benchmark with :func:`add_bench` (before or after the
command line is built); ``planner`` (the MotionBenchMaker problems through the OMPL planner) is
registered here.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_manip.bench.scale_out import add_ray_argument
from bt_manip.commands._common import write_json
from bt_manip.commands._progress import is_terminal, progress_bar
from bt_manip.errors import BtManipError

Configure = Callable[[argparse.ArgumentParser], None]
Run = Callable[[argparse.Namespace], int]


@dataclass(frozen=True)
class _Bench:
    name: str
    help: str
    configure: Configure
    run: Run


_benches: dict[str, _Bench] = {}
_groups: list[Any] = []  # the live ``bench`` sub-parser groups (one per built command line)


def add_bench(name: str, help: str, configure: Configure, run: Run) -> None:
    """Register ``bt-manip bench NAME``.

    Args:
        name: Sub-command name.
        help: One line for ``--help``.
        configure: Adds the sub-command's arguments to its parser.
        run: ``args -> exit status``.
    """
    bench = _Bench(name, help, configure, run)
    _benches[name] = bench
    for group in _groups:
        if name not in group.choices:
            _add(group, bench)


def _add(group: Any, bench: _Bench) -> None:
    parser = group.add_parser(bench.name, help=bench.help, description=bench.help)
    bench.configure(parser)
    parser.set_defaults(func=bench.run)


def register(subparsers: Any) -> None:
    """Add the ``bench`` group to the ``bt-manip`` command line."""
    parser = subparsers.add_parser("bench", help="run a benchmark and print its figures",
                                   description="Benchmarks of the backend services.")
    group = parser.add_subparsers(dest="bench", metavar="BENCH")
    _groups[:] = [group]
    for bench in _benches.values():
        _add(group, bench)

    def no_bench(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    parser.set_defaults(func=no_bench)


# --------------------------------------------------------------------------- bench planner
def _configure_planner(p: argparse.ArgumentParser) -> None:
    p.add_argument("--problems", required=True, metavar="PATH",
                   help="the MotionBenchMaker problems.tar.bz2 archive or the directory it unpacks to")
    p.add_argument("--scenario", metavar="NAME", help="only this scenario (e.g. box, cage)")
    p.add_argument("--limit", type=int, metavar="N", help="at most N problems per scenario")
    p.add_argument("--timeout", type=float, default=1.0, metavar="S", help="planning time budget per problem (s)")
    p.add_argument("--json", metavar="OUT", help="also write the figures to this JSON file")
    p.add_argument("--seed", type=int, default=0, help="base seed (problem i is planned with seed + i)")
    p.add_argument("--planner", default="RRTConnect", help="OMPL planner name")
    p.add_argument("--robot", default="panda", help="robot name or configuration file")
    p.add_argument("--simplify-time", type=float, default=None, metavar="S",
                   help="path simplification time cap (s); default: the planner's")
    p.add_argument("--resolution", type=float, default=None, metavar="RAD",
                   help="motion checking step (rad, joint-space L2); default: the planner's")
    p.add_argument("--range", type=float, default=None, metavar="RAD", dest="planner_range",
                   help="RRT extension length (rad); default: the planner's")
    p.add_argument("--fingers", choices=("clip", "request"), default="clip",
                   help="finger positions: the request's clipped to the URDF's limits (default), or the "
                        "request's as they are (MBM's Panda opens wider than the stock hand)")
    p.add_argument("--peer", choices=("pybullet-planning",), default=None,
                   help="also solve every problem with this peer planner in the same run (same geometry and "
                        "budget; needs the 'bench' extra); figures under \"peer\" in --json")
    add_ray_argument(p)


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Figures of a group of problem outcomes. Times are over the valid problems (an unsolved one
    counts with the time it used); path lengths over the solved ones. ``median_ms`` and ``p95_ms``
    are wall-clock planning + simplification; ``cpu_median_ms`` is the process CPU time of the
    whole request (less sensitive to other load on the machine)."""
    valid = [r for r in rows if r["valid"]]
    solved = [r for r in valid if r["solved"]]
    times = np.array([r["time_ms"] for r in valid])
    cpu = [r["cpu_ms"] for r in valid if r.get("cpu_ms") is not None]
    lengths = np.array([r["path_length"] for r in solved])
    checks = [r["checks"] for r in valid if r.get("checks") is not None]
    return {
        "problems": len(rows),
        "valid": len(valid),
        "solved": len(solved),
        "median_ms": float(np.median(times)) if len(times) else None,
        "p95_ms": float(np.percentile(times, 95)) if len(times) else None,
        "max_ms": float(np.max(times)) if len(times) else None,
        "path_length_median": float(np.median(lengths)) if len(lengths) else None,
        "cpu_median_ms": float(np.median(cpu)) if cpu else None,
        "validity_checks_median": float(np.median(checks)) if checks else None,
    }


def _fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def run_planner_bench(args: argparse.Namespace) -> int:
    """Plan every MBM problem; print per-scenario and overall figures (stdout), progress (stderr)."""
    from bt_manip.bench.mbm import load_problems
    from bt_manip.bench.planner import plan_problem, planner_setup
    from bt_manip.bench.report import command_from_args, machine_info
    from bt_manip.robot import load_robot

    if not args.timeout > 0:
        raise BtManipError(f"--timeout must be positive, got {args.timeout}")
    if args.limit is not None and args.limit < 1:
        raise BtManipError(f"--limit must be at least 1, got {args.limit}")
    robot = load_robot(args.robot)
    if getattr(args, "ray", None) is not None:
        from bt_manip.bench.scale_out import check_ray

        check_ray()  # before the problems are loaded
    t_load = time.perf_counter()
    problems = load_problems(args.problems, robot, scenario=args.scenario, limit=args.limit)
    print(f"loaded {len(problems)} problems in {time.perf_counter() - t_load:.1f} s", file=sys.stderr)
    options: dict[str, Any] = {}
    if args.simplify_time is not None:
        options["simplify_time"] = args.simplify_time
    if args.resolution is not None:
        options["resolution"] = args.resolution
    if args.planner_range is not None:
        options["planner_range"] = args.planner_range
    rows: list[dict[str, Any]] = []
    peer_rows: list[dict[str, Any]] = []
    tty = is_terminal()
    peer_name = getattr(args, "peer", None)
    if peer_name is not None:
        from bt_manip.bench.peer import peer_unavailable
        why = peer_unavailable(peer_name)
        if why:
            raise BtManipError(f"--peer {peer_name}: {why}")
    ray_address = getattr(args, "ray", None)
    if ray_address is not None and peer_name is not None:
        raise BtManipError("--peer runs in this process only; leave out --ray to compare with the peer")
    with contextlib.ExitStack() as stack:
        state = planner_setup(args.robot, args.planner, options)
        scene, planner = state["scene"], state["planner"]
        stack.callback(scene.close)
        peer = None
        if peer_name is not None:
            from bt_manip.bench.peer import PeerProcess, peer_setup
            peer = stack.enter_context(PeerProcess(peer_setup(robot, scene.excluded_self_pairs)))
        jobs = [(i, prob, args.seed, args.timeout, args.fingers) for i, prob in enumerate(problems)]
        t_all = time.perf_counter()
        bar = stack.enter_context(progress_bar(len(problems), "problems", "problem"))
        if ray_address is not None:
            from bt_manip.bench.scale_out import gather

            def finished(index: int, row: dict[str, Any]) -> None:
                if tty:
                    bar.set_postfix_str(f"{row['problem']} {row['code']}", refresh=False)
                    bar.update()
                else:
                    print(f"[{index + 1:4d}/{len(problems)}] {row['problem']} {row['code']}", file=sys.stderr,
                          flush=True)

            rows = gather(ray_address, plan_problem, jobs, progress=finished, setup=planner_setup,
                          setup_args=(args.robot, args.planner, options))
        for i, prob in enumerate(problems if ray_address is None else ()):
            rows.append(plan_problem(state, jobs[i]))
            fingers = prob.fingers if args.fingers == "clip" else prob.request_fingers
            if peer is not None:
                pr = peer.solve(prob.objects, prob.start, prob.goal, fingers, args.timeout, args.seed + i)
                peer_rows.append({"scenario": prob.scenario, "problem": prob.name, "code": pr.code, "message": "",
                                  "valid": pr.valid, "solved": pr.solved, "time_ms": pr.time_ms,
                                  "path_length": pr.path_length, "checks": None, "cpu_ms": pr.cpu_ms})
            last = i + 1 == len(problems) or problems[i + 1].scenario != prob.scenario
            if tty:
                bar.set_postfix_str(f"{prob.name} {rows[-1]['code']}", refresh=False)
                bar.update()
            elif last:
                done = [r for r in rows if r["scenario"] == prob.scenario]
                also = ""
                if peer is not None:
                    pdone = [r for r in peer_rows if r["scenario"] == prob.scenario]
                    also = f" (peer {sum(r['solved'] for r in pdone)})"
                print(f"[{i + 1:4d}/{len(problems)}] {prob.scenario}: {sum(r['solved'] for r in done)} of "
                      f"{len(done)} solved{also}", file=sys.stderr, flush=True)
        wall = time.perf_counter() - t_all

    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    report: dict[str, Any] = {
        "overall": _stats(rows),
        "scenarios": {s: _stats([r for r in rows if r["scenario"] == s]) for s in scenarios},
        "invalid": [{"problem": r["problem"], "code": r["code"], "message": r["message"]}
                    for r in rows if not r["valid"]],
        "unsolved": [{"problem": r["problem"], "code": r["code"], "message": r["message"]}
                     for r in rows if r["valid"] and not r["solved"]],
        "settings": {"planner": planner.planner_name, "timeout_s": args.timeout, "seed": args.seed,
                     "resolution_rad": planner.resolution, "simplify_time_s": planner.simplify_time,
                     "range_rad": planner.planner_range, "padding_m": 0.0, "fingers": args.fingers},
        "times_ms": [r["time_ms"] for r in rows if r["valid"]],
        "command": command_from_args(["bench", "planner"], args, {
            "problems": "--problems", "scenario": "--scenario", "limit": "--limit", "timeout": "--timeout",
            "seed": "--seed", "planner": "--planner", "robot": "--robot", "simplify_time": "--simplify-time",
            "resolution": "--resolution", "planner_range": "--range", "fingers": "--fingers", "peer": "--peer",
            "json": "--json"}, ("--problems", "--json")),
        "machine": machine_info(),
    }
    if peer_name is not None:
        report["peer"] = _peer_report(peer_name, rows, peer_rows, scenarios)
    head = (f"{'scenario':<18} {'problems':>8} {'valid':>6} {'solved':>6} {'median ms':>10} {'p95 ms':>8} "
            f"{'max ms':>8} {'length':>7} {'checks':>7} {'cpu ms':>7}")
    print(f"MotionBenchMaker: {planner.planner_name}, budget {args.timeout:g} s, resolution "
          f"{planner.resolution:g} rad, simplification <= {planner.simplify_time:g} s, padding 0, "
          f"fingers {'clipped to the URDF' if args.fingers == 'clip' else 'as requested'}")
    print(head)
    print("-" * len(head))
    for name, st in [*report["scenarios"].items(), ("overall", report["overall"])]:
        if name == "overall":
            print("-" * len(head))
        print(f"{name:<18} {st['problems']:>8} {st['valid']:>6} {st['solved']:>6} {_fmt(st['median_ms'], '.1f'):>10} "
              f"{_fmt(st['p95_ms'], '.1f'):>8} {_fmt(st['max_ms'], '.1f'):>8} "
              f"{_fmt(st['path_length_median'], '.2f'):>7} {_fmt(st['validity_checks_median'], '.0f'):>7} "
              f"{_fmt(st['cpu_median_ms'], '.1f'):>7}")
    print(f"(medians over the valid problems: planning + simplification wall-clock time, validity checks, "
          f"process CPU time; length: joint-space L2 of the simplified path, over the solved ones; "
          f"total {wall:.1f} s)")
    for title, key in (("invalid problems", "invalid"), ("valid but unsolved", "unsolved")):
        if report[key]:
            print(f"{title}:")
            for r in report[key]:
                print(f"  {r['problem']}: {r['code']}: {r['message']}")
    if peer_name is not None:
        _print_peer(report["peer"], head)
    if args.json:
        write_json(args.json, report)
    return 0


def _peer_report(name: str, rows: list[dict[str, Any]], peer_rows: list[dict[str, Any]],
                 scenarios: list[str]) -> dict[str, Any]:
    """The peer's figures beside ours: each side's own statistics, the ratio of the medians (peer /
    ours), and both sides over the problems valid for both."""
    ours, theirs = _stats(rows), _stats(peer_rows)
    both = [i for i, (a, b) in enumerate(zip(rows, peer_rows, strict=True)) if a["valid"] and b["valid"]]
    common_ours = _stats([rows[i] for i in both])
    common_peer = _stats([peer_rows[i] for i in both])

    def ratio(a: float | None, b: float | None) -> float | None:
        return a / b if a is not None and b is not None and b > 0 else None

    return {
        "name": name,
        "settings": {"function": "pybullet_planning.plan_joint_motion", "max_time_s": "the --timeout budget",
                     "max_iterations": "unbounded", "smoothing_iterations": 20, "resolution_rad_per_joint": 0.05,
                     "padding_m": 0.0, "robot": "the same URDF at the origin, fixed base",
                     "self_collision_exclusions": "the planning scene's excluded_self_pairs"},
        "ours": ours,
        "overall": theirs,
        "scenarios": {s: _stats([r for r in peer_rows if r["scenario"] == s]) for s in scenarios},
        "ratio_of_medians": ratio(theirs["median_ms"], ours["median_ms"]),
        "ratio_of_cpu_medians": ratio(theirs.get("cpu_median_ms"), ours.get("cpu_median_ms")),
        "common": {"problems": len(both), "ours": common_ours, "peer": common_peer,
                   "ratio_of_medians": ratio(common_peer["median_ms"], common_ours["median_ms"]),
                   "solved_by_both": sum(1 for i in both if rows[i]["solved"] and peer_rows[i]["solved"])},
        "invalid": [{"problem": r["problem"], "code": r["code"]} for r in peer_rows if not r["valid"]],
        "unsolved": [{"problem": r["problem"], "code": r["code"]} for r in peer_rows if r["valid"] and not r["solved"]],
        "times_ms": [r["time_ms"] for r in peer_rows if r["valid"]],
    }


def _print_peer(peer: dict[str, Any], head: str) -> None:
    print()
    print(f"peer {peer['name']} (plan_joint_motion, same problems, geometry and budget):")
    print(head.replace(" checks", "       "))
    print("-" * len(head))
    for name, st in [*peer["scenarios"].items(), ("overall", peer["overall"])]:
        if name == "overall":
            print("-" * len(head))
        print(f"{name:<18} {st['problems']:>8} {st['valid']:>6} {st['solved']:>6} {_fmt(st['median_ms'], '.1f'):>10} "
              f"{_fmt(st['p95_ms'], '.1f'):>8} {_fmt(st['max_ms'], '.1f'):>8} "
              f"{_fmt(st['path_length_median'], '.2f'):>7} {'':>7} {_fmt(st.get('cpu_median_ms'), '.1f'):>7}")
    ours, theirs = peer["ours"], peer["overall"]
    print(f"ours: {ours['solved']}/{ours['valid']} solved, median {_fmt(ours['median_ms'], '.1f')} ms, p95 "
          f"{_fmt(ours['p95_ms'], '.1f')} ms, length {_fmt(ours['path_length_median'], '.2f')}; peer: "
          f"{theirs['solved']}/{theirs['valid']} solved, median {_fmt(theirs['median_ms'], '.1f')} ms, p95 "
          f"{_fmt(theirs['p95_ms'], '.1f')} ms, length {_fmt(theirs['path_length_median'], '.2f')}")
    c = peer["common"]
    print(f"ratio of medians (peer / ours): {_fmt(peer['ratio_of_medians'], '.1f')}x (process CPU time: "
          f"{_fmt(peer['ratio_of_cpu_medians'], '.1f')}x); over the {c['problems']} problems valid for both: "
          f"{_fmt(c['ratio_of_medians'], '.1f')}x, solved by both {c['solved_by_both']}")


add_bench("planner", "plan the MotionBenchMaker problems with the OMPL planner", _configure_planner,
          run_planner_bench)
