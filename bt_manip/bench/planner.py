"""``bt-manip bench planner``'s work: one planning scene and planner per process (or Ray actor), then
each MotionBenchMaker problem planned in it (:func:`plan_problem`) to a row of figures."""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from typing import Any

import numpy as np

from bt_manip.bench.console import is_terminal, progress_bar, write_json
from bt_manip.bench.mbm import MbmProblem
from bt_manip.errors import BtManipError


def planner_setup(robot: str, planner: str, options: dict[str, Any]) -> dict[str, Any]:
    """The state a process plans problems in: the robot, a planning scene (its compiled kernel
    loaded) and the OMPL planner, and the names of the objects the last problem added."""
    from bt_manip.robot import load_robot
    from bt_manip.services.collision import PybulletPlanningScene
    from bt_manip.services.motion_planner import OmplMotionPlanner

    model = load_robot(robot)
    scene = PybulletPlanningScene(model, warm_up=True)
    return {"robot": model, "scene": scene, "current": [],
            "planner": OmplMotionPlanner(model, scene, planner=planner, **options)}


def plan_problem(state: dict[str, Any], job: tuple[int, MbmProblem, int, float, str]) -> dict[str, Any]:
    """Plan problem ``job = (i, problem, seed, timeout, fingers)`` (seed ``seed + i``; fingers ``clip``
    or ``request``) with an unpadded robot; its row (code, validity, solved, times, length, checks)."""
    from bt_manip.services.base import CollisionContext, PlanCode
    from bt_manip.services.motion_planner import path_length

    i, prob, seed, timeout, fingers_mode = job
    scene = state["scene"]
    for name in state["current"]:
        scene.remove_object(name)
    for obj in prob.objects:
        scene.add_object(obj)
    state["current"] = [obj.name for obj in prob.objects]
    fingers = prob.fingers if fingers_mode == "clip" else prob.request_fingers
    cpu0 = time.process_time()
    result = state["planner"].plan(prob.start, prob.goal, CollisionContext(default_padding=0.0), time_budget=timeout,
                                   seed=seed + i, fingers=fingers)
    cpu = time.process_time() - cpu0
    valid = result.code not in (PlanCode.START_STATE_IN_COLLISION, PlanCode.GOAL_IN_COLLISION, PlanCode.INVALID_GOAL)
    return {"scenario": prob.scenario, "problem": prob.name, "code": result.code.value,
            "message": result.message, "valid": valid, "solved": result.success,
            "time_ms": 1e3 * (result.planning_time + result.simplification_time),
            "path_length": path_length(result.path) if result.success else None,
            "checks": result.validity_checks, "cpu_ms": 1e3 * cpu}


# --------------------------------------------------------------------------- the command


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


def run_cli(args: argparse.Namespace) -> int:
    """Plan every MBM problem; print per-scenario and overall figures (stdout), progress (stderr)."""
    from bt_manip.bench.mbm import load_problems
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
    _print_rows(report["scenarios"], report["overall"], head, checks=True)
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


def _print_rows(scenarios: dict[str, Any], overall: dict[str, Any], head: str, checks: bool) -> None:
    """One row of figures per scenario, a rule, the overall row (the checks column left blank without
    ``checks``)."""
    for name, st in [*scenarios.items(), ("overall", overall)]:
        if name == "overall":
            print("-" * len(head))
        checked = _fmt(st["validity_checks_median"], ".0f") if checks else ""
        print(f"{name:<18} {st['problems']:>8} {st['valid']:>6} {st['solved']:>6} {_fmt(st['median_ms'], '.1f'):>10} "
              f"{_fmt(st['p95_ms'], '.1f'):>8} {_fmt(st['max_ms'], '.1f'):>8} "
              f"{_fmt(st['path_length_median'], '.2f'):>7} {checked:>7} {_fmt(st.get('cpu_median_ms'), '.1f'):>7}")


def _print_peer(peer: dict[str, Any], head: str) -> None:
    print()
    print(f"peer {peer['name']} (plan_joint_motion, same problems, geometry and budget):")
    print(head.replace(" checks", "       "))
    print("-" * len(head))
    _print_rows(peer["scenarios"], peer["overall"], head, checks=False)
    ours, theirs = peer["ours"], peer["overall"]
    print(f"ours: {ours['solved']}/{ours['valid']} solved, median {_fmt(ours['median_ms'], '.1f')} ms, p95 "
          f"{_fmt(ours['p95_ms'], '.1f')} ms, length {_fmt(ours['path_length_median'], '.2f')}; peer: "
          f"{theirs['solved']}/{theirs['valid']} solved, median {_fmt(theirs['median_ms'], '.1f')} ms, p95 "
          f"{_fmt(theirs['p95_ms'], '.1f')} ms, length {_fmt(theirs['path_length_median'], '.2f')}")
    c = peer["common"]
    print(f"ratio of medians (peer / ours): {_fmt(peer['ratio_of_medians'], '.1f')}x (process CPU time: "
          f"{_fmt(peer['ratio_of_cpu_medians'], '.1f')}x); over the {c['problems']} problems valid for both: "
          f"{_fmt(c['ratio_of_medians'], '.1f')}x, solved by both {c['solved_by_both']}")
