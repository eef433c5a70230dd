"""Database planner vs cluster planner on the shipped scenes' known objects, randomised.

For each known object of the shipped scenes (``tabletop_mixed`` can, ``clutter`` can and block), the
object is moved to random positions (x in [0.38, 0.62], y in [-0.22, 0.22] m) and yaws, clear of
the scene's other objects by :data:`GAP`, and the same scene is run twice: with the shipped grasp database (the
database planner) and without one (the cluster planner on the same object). ``--task pickup`` runs
trees/pickup.yaml (success: SUCCESS and the object rose at least 5 cm); ``--task pick_and_place``
adds a place about a random free point (at least 12 cm from the object, clear of the others by
:data:`GAP`): with ``--place region`` (the default) the goal is a region, a :data:`REGION` m square
centred on the point with yaws every 45 degrees, as a user would say "put it there"; with ``--place
point`` the point alone at four yaws (a single spot 3 cm from taller neighbours is often
impossible for the 20 cm wide hand holding a 5 cm block). Success: SUCCESS, the object within 2 cm
of the place location the result reports.

Figures: success rate, mean attempts (``len(PickupResult.attempted_grasps)``: the candidates in
order up to the executed one that ended the pickup, each infeasible one counted, as ``bt-manip
bench pick-place`` counts them) and mean executed attempts (grasps actually tried on the robot),
mean number of candidates.

    .venv/bin/python benchmarks/bench_grasp_db.py --variants 17 --workers 2 --json out/grasp_db_bench.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import yaml

TARGETS = (("tabletop_mixed", "can"), ("clutter", "can"), ("clutter", "block"))
#: Clearance (m) between the moved object's bounding circle and its neighbours' (the Panda hand is
#: 20 cm wide across its fingers: with less, many clutter poses have no feasible grasp at all).
GAP = 0.03
#: Side (m) of the square place region about the free place point (``--place region``).
REGION = 0.10
LIFT = {"direction": [0, 0, 1], "desired_distance": 0.10, "min_distance": 0.05}


def _radius(obj: dict[str, Any]) -> float:
    if obj["shape"] == "box":
        return 0.5 * math.hypot(obj["size"][0], obj["size"][1])
    if obj["shape"] in ("cylinder", "sphere"):
        return float(obj["radius"])
    return 0.06 * float(obj.get("scale", 1.0)) / 0.7


def variant(scene: str, target: str, rng: np.random.Generator) -> tuple[dict[str, Any], tuple[float, float]]:
    """The scene's data with ``target`` moved to a random free pose, and a free place location."""
    from sim_world.scene import resolve_scene

    data = yaml.safe_load(resolve_scene(scene).read_text())
    objs = data["objects"]
    me = next(o for o in objs if o["name"] == target)
    others = [(o["xy"][0], o["xy"][1], _radius(o)) for o in objs if o is not me and "xy" in o]
    r = _radius(me)
    for _ in range(2000):
        xy = (float(rng.uniform(0.38, 0.62)), float(rng.uniform(-0.22, 0.22)))
        if all(math.hypot(xy[0] - x, xy[1] - y) >= r + rr + GAP for x, y, rr in others):
            break
    else:
        raise RuntimeError(f"no free pose for {target} in {scene}")
    me["xy"] = [round(xy[0], 4), round(xy[1], 4)]
    me["yaw"] = round(float(rng.uniform(-math.pi, math.pi)), 4)
    others.append((xy[0], xy[1], r))
    for _ in range(2000):
        p = (float(rng.uniform(0.38, 0.62)), float(rng.uniform(-0.25, 0.25)))
        if math.hypot(p[0] - xy[0], p[1] - xy[1]) >= 0.12 and all(
                math.hypot(p[0] - x, p[1] - y) >= r + rr + GAP for x, y, rr in others[:-1]):
            break
    else:
        raise RuntimeError("no free place location")
    return data, (round(p[0], 4), round(p[1], 4))


def place_section(xy: tuple[float, float], mode: str) -> dict[str, Any]:
    """The goal's place section: ``point`` (the free point at four yaws) or ``region`` (a
    :data:`REGION` m square about it, every 45 degrees; see the module docstring)."""
    section: dict[str, Any] = {"approach": {"direction": [0, 0, -1], "desired_distance": 0.10, "min_distance": 0.05},
                               "desired_retreat_distance": 0.10, "min_retreat_distance": 0.05}
    if mode == "point":
        section["locations"] = [{"xy": list(xy), "yaw": round(k * math.pi / 2, 4)} for k in range(4)]
    else:
        h = REGION / 2
        section["region"] = {"min": [round(xy[0] - h, 4), round(xy[1] - h, 4)],
                             "max": [round(xy[0] + h, 4), round(xy[1] + h, 4)],
                             "yaws": [round(k * math.pi / 4, 4) for k in range(8)], "spacing": 0.025,
                             "max_locations": 80}
    return section


def run_one(job: tuple[int, str, str, int, str, str, str]) -> dict[str, Any]:
    """One run: (index, scene, target, seed, planner 'database'|'cluster', task, place mode 'region'|'point')."""
    import logging

    logging.disable(logging.WARNING)
    from bt_manip.api import open_task
    from bt_manip.msgs import GraspResultCode

    index, scene, target, seed, planner, task_name, place_mode = job
    data, place_xy = variant(scene, target, np.random.default_rng([seed, index]))
    goal: dict[str, Any] = {"pickup": {"target": target, "lift": LIFT, "allow_gripper_support_collision": True}}
    if task_name == "pick_and_place":
        goal["place"] = place_section(place_xy, place_mode)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{scene}_{index}.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        t0 = time.perf_counter()
        options = {"grasp_db": "default" if planner == "database" else None, "warm_up": True}
        with open_task(task_name, path, goal, seed=seed + index, options=options) as task:
            start = task.session.object_poses()[target]
            out = task.run()
            bb = task.executive.blackboard
            n_candidates = len(bb.get("grasps") or bb.get("pickup/grasps") or [])
        wall = time.perf_counter() - t0
    pick = out.results.get("pickup")
    feas = {c for c in GraspResultCode if 1 < c.value <= GraspResultCode.LIFT_UNFEASIBLE.value}
    codes = [r.result_code for r in pick.attempted_grasp_results] if pick else []
    final = out.objects[target]
    ok = out.status.name == "SUCCESS"
    if ok and task_name == "pickup":
        ok = final.position[2] - start.position[2] >= 0.05 - 1e-3
    if ok and task_name == "pick_and_place":
        place = out.results.get("place")
        loc = place.place_location if place else None
        ok = loc is not None and math.hypot(final.position[0] - loc.position[0], final.position[1] - loc.position[1]) <= 0.02
    return {"index": index, "scene": scene, "target": target, "planner": planner, "task": task_name,
            "success": bool(ok), "pickup": pick.manipulation_result.name if pick else None,
            "place": (out.results["place"].manipulation_result.name if out.results.get("place") else None),
            "attempts": len(codes), "executed": sum(1 for c in codes if c not in feas),
            "candidates": n_candidates, "last_code": codes[-1].name if codes else None,
            "planning_ms": 1e3 * out.planning_time_s, "wall_s": wall}


def run_bench_scene(job: tuple[int, int, str, str, str]) -> dict[str, Any]:
    """One ``bt-manip bench pick-place`` scene with its target known: (index, seed, kind, planner, db)."""
    import logging

    logging.disable(logging.WARNING)
    from bt_manip.api import open_task
    from bt_manip.bench.scenes import goal_for, random_scene
    from bt_manip.msgs import GraspResultCode

    index, seed, kind, planner, db = job
    scene = random_scene(np.random.default_rng([seed, index]), kind, index)
    data = {**scene.data, "objects": [{**scene.data["objects"][0], "known": True}, *scene.data["objects"][1:]]}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"bench_{index}.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        with open_task("pick_and_place", path, goal_for(scene), seed=seed + index,
                       options={"grasp_db": db if planner == "database" else None}) as task:
            out = task.run()
    pick, place = out.results.get("pickup"), out.results.get("place")
    feas = {c for c in GraspResultCode if 1 < c.value <= GraspResultCode.LIFT_UNFEASIBLE.value}
    codes = [r.result_code for r in pick.attempted_grasp_results] if pick else []
    ok = out.status.name == "SUCCESS" and place is not None and place.place_location is not None
    if ok and place is not None:
        final, loc = out.objects[scene.target], place.place_location
        ok = math.hypot(final.position[0] - loc.position[0], final.position[1] - loc.position[1]) <= 0.02
    return {"index": index, "scene": f"bench_{kind}", "target": scene.shape, "planner": planner,
            "task": "pick_and_place", "success": bool(ok), "pickup": pick.manipulation_result.name if pick else None,
            "place": place.manipulation_result.name if place else None, "attempts": len(codes),
            "executed": sum(1 for c in codes if c not in feas), "candidates": 0,
            "last_code": codes[-1].name if codes else None, "planning_ms": 1e3 * out.planning_time_s, "wall_s": 0.0}


def build_bench_db(path: Path, scenes: int, seed: int, kind: str, samples: int) -> None:
    """A database of the targets of bench scenes 0..scenes-1 (the builder, run on demand)."""
    from bt_manip.bench.scenes import random_scene
    from bt_manip.robot import load_robot
    from bt_manip.services.grasp_database import GraspDatabase, build, load_evaluator

    ev = load_evaluator()
    models: dict[Any, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(scenes):
            sc = random_scene(np.random.default_rng([seed, i]), kind, i)
            data = {**sc.data, "objects": [{**sc.data["objects"][0], "known": True}, *sc.data["objects"][1:]]}
            f = Path(tmp) / f"s{i}.yaml"
            f.write_text(yaml.safe_dump(data, sort_keys=False))
            for m in ev.models_of_scene(str(f)):
                models.setdefault(m.model_id, m)
    with GraspDatabase.open(path, create=True, writable=True) as db:
        build(db, list(models.values()), load_robot("panda"), ev, samples, seed,
              lambda line: print(line, file=sys.stderr, flush=True) if "held" in line else None)


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for planner in ("database", "cluster"):
        rs = [r for r in rows if r["planner"] == planner]
        if not rs:
            continue
        per: dict[str, Any] = {}
        for key in sorted({f"{r['scene']}/{r['target']}" for r in rs}):
            sub = [r for r in rs if f"{r['scene']}/{r['target']}" == key]
            per[key] = {"n": len(sub), "success": sum(r["success"] for r in sub),
                        "attempts_mean": float(np.mean([r["attempts"] for r in sub])),
                        "executed_mean": float(np.mean([r["executed"] for r in sub]))}
        fails: dict[str, int] = {}
        for r in rs:
            if not r["success"]:
                k = f"{r['pickup']}/{r['last_code']}" + (f"/place {r['place']}" if r["place"] else "")
                fails[k] = fails.get(k, 0) + 1
        out[planner] = {"n": len(rs), "success": sum(r["success"] for r in rs),
                        "success_rate": sum(r["success"] for r in rs) / len(rs),
                        "attempts_mean": float(np.mean([r["attempts"] for r in rs])),
                        "executed_mean": float(np.mean([r["executed"] for r in rs])),
                        "candidates_mean": float(np.mean([r["candidates"] for r in rs])),
                        "planning_ms_median": float(np.median([r["planning_ms"] for r in rs])),
                        "failures": fails, "per_object": per}
    return out


def both_succeeded(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Mean attempts of each planner over the scenes (indices) that both planners succeed in, or
    None when the rows are not of both planners."""
    ok = {p: {r["index"]: r["attempts"] for r in rows if r["planner"] == p and r["success"]}
          for p in ("database", "cluster")}
    if not any(r["planner"] == "database" for r in rows) or not any(r["planner"] == "cluster" for r in rows):
        return None
    common = sorted(set(ok["database"]) & set(ok["cluster"]))
    return {"n": len(common), **{p: float(np.mean([ok[p][i] for i in common])) if common else float("nan")
                                 for p in ok}}


def parse_indices(text: str) -> set[int] | None:
    """``"3,5-7"`` -> {3, 5, 6, 7}; an empty text -> None (every index)."""
    if not text.strip():
        return None
    out: set[int] = set()
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        out.update(range(int(lo), int(hi or lo) + 1))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=17, help="randomised scenes per known object (default 17)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--task", choices=("pickup", "pick_and_place"), default="pickup")
    ap.add_argument("--planners", default="database,cluster", help="comma-separated: database, cluster")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--place", choices=("region", "point"), default="region",
                    help="pick and place goal: a 10 cm square about the free point, every 45 degrees (default), or "
                         "the point alone at four yaws")
    ap.add_argument("--only", default="", metavar="K,K-K",
                    help="run only these variant indices (0-based over every object's variants, as the progress "
                         "lines and the JSON rows number them: with --variants 17, 0-16 the tabletop_mixed can, "
                         "17-33 the clutter can, 34-50 the block)")
    ap.add_argument("--json", metavar="OUT")
    ap.add_argument("--bench-scenes", type=int, default=0, metavar="N",
                    help="instead: the first N scenes of `bt-manip bench pick-place --known` (random sizes), with a "
                         "database built on demand for their targets (pick and place)")
    ap.add_argument("--bench-kind", default="single", help="scene kind for --bench-scenes (default single)")
    ap.add_argument("--samples", type=int, default=150, help="builder samples per model for --bench-scenes")
    args = ap.parse_args()
    planners = [p for p in args.planners.split(",") if p]
    jobs: list[Any] = []
    worker: Any = run_one
    tmpdir = tempfile.TemporaryDirectory()
    if args.bench_scenes:
        db = Path(tmpdir.name) / "bench.sqlite"
        t0 = time.perf_counter()
        build_bench_db(db, args.bench_scenes, args.seed, args.bench_kind, args.samples)
        print(f"built {db.name} in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
        jobs = [(i, args.seed, args.bench_kind, planner, str(db)) for i in range(args.bench_scenes) for planner in planners]
        worker = run_bench_scene
        args.task = "pick_and_place"
    only = parse_indices(args.only)
    k = 0
    for scene, target in TARGETS if not args.bench_scenes else ():
        for _ in range(args.variants):
            for planner in planners:
                if only is None or k in only:
                    jobs.append((k, scene, target, args.seed, planner, args.task, args.place))
            k += 1
    rows: list[dict[str, Any]] = []
    if args.workers > 1:
        import multiprocessing

        with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for row in pool.map(worker, jobs):
                rows.append(row)
                print(f"[{len(rows)}/{len(jobs)}] {row['scene']}/{row['target']} #{row['index']} {row['planner']}: "
                      f"{'ok' if row['success'] else 'FAIL ' + str(row['last_code'])} attempts {row['attempts']} "
                      f"executed {row['executed']}", file=sys.stderr, flush=True)
    else:
        for job in jobs:
            row = worker(job)
            rows.append(row)
            print(f"[{len(rows)}/{len(jobs)}] {row['scene']}/{row['target']} #{row['index']} {row['planner']}: "
                  f"{'ok' if row['success'] else 'FAIL ' + str(row['last_code'])} attempts {row['attempts']} "
                  f"executed {row['executed']}", file=sys.stderr, flush=True)
    figures = summary(rows)
    for planner, f in figures.items():
        print(f"{args.task} with the {planner} planner: {f['success']}/{f['n']} = {100 * f['success_rate']:.1f}%; "
              f"attempts mean {f['attempts_mean']:.2f} (executed {f['executed_mean']:.2f}); candidates mean "
              f"{f['candidates_mean']:.1f}; planning median {f['planning_ms_median']:.0f} ms; failures {f['failures'] or 'none'}")
        for key, p in f["per_object"].items():
            print(f"    {key:<22} {p['success']}/{p['n']}  attempts {p['attempts_mean']:.2f}  executed {p['executed_mean']:.2f}")
    both = both_succeeded(rows)
    if both is not None:
        figures["both_succeeded"] = both
        print(f"on the {both['n']} scenes both planners succeed in: attempts mean {both['database']:.2f} (database) "
              f"vs {both['cluster']:.2f} (cluster)")
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({"figures": figures, "rows": rows, "task": args.task, "seed": args.seed}, indent=2) + "\n")
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
