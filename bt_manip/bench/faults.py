"""The fault campaign: randomised bench scenes, one injected fault each, the original's semantics checked.

Each episode draws a scene of the pick-and-place bench (:func:`bt_manip.bench.scenes.random_scene`,
the kinds in turn), a fault kind of :data:`CAMPAIGN` (in turn) and its trigger (from the episode's
generator), runs the stage's tree with that one-entry fault table (``pickup`` for pickup-stage
faults, ``pick_and_place`` for place-stage ones), lets the world come to rest, and checks:

1. SUCCESS only when the ground truth agrees (the object between the fingers after a pickup; at
   the location within 2 cm after a place).
2. Every FAILURE carries a result code and a reason.
3. The planning scene's attached objects are what the hand really holds.
4. No exception escapes, and the result JSON is written.
5. The ticks are bounded (:data:`MAX_TICKS`; a worker that does not answer within
   :data:`EPISODE_TIMEOUT` s is a hang too).
6. The arm ends at rest, touching nothing with links other than the hand's touch links.
7. A fault after which the next candidate may be tried (continuation) leads to it when there is one.

Then whether the outcome is the one the original object_manipulator gives for that fault
(:attr:`CampaignKind.expected`; ``docs/faults.md``).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from py_trees.common import Status

from bt_manip.bench.scenes import KINDS as SCENE_KINDS
from bt_manip.bench.scenes import goal_for, random_scene
from bt_manip.errors import BtManipError, choices_text

#: Ticks an episode may run (pick and place takes about 1,000 ticks; 10 ms each).
MAX_TICKS = 6000
#: Wall-clock seconds a worker has for one episode before it counts as a hang (pool only).
EPISODE_TIMEOUT = 300.0
#: After the tree ends the world runs on up to this many ticks for the arm to come to rest.
SETTLE_TICKS = 150
#: The arm is at rest below this joint speed (rad/s).
REST_SPEED = 0.05
#: A placed object must be this close (m, horizontally) to where the PlaceResult says.
PLACE_TOLERANCE = 0.02

EXECUTION_CODES = ("MOVE_ARM_FAILED", "GRASP_FAILED", "LIFT_FAILED", "RETREAT_FAILED", "PLACE_FAILED", "SUCCESS")


# --------------------------------------------------------------------------- episode facts
@dataclass
class Episode:
    """What an episode produced, for the invariants and the expected-outcome checks."""

    kind: str
    tree: str
    entry: dict[str, Any]
    status: str
    ticks: int
    pickup: dict[str, Any] | None
    place: dict[str, Any] | None
    injected: list[dict[str, Any]]
    executed: list[tuple[str, bool]]       # pickup attempts executed: (code, continuation), in order
    place_executed: list[tuple[str, bool]]
    feasible: int                          # feasible grasps
    place_feasible: int
    attached: list[str]
    truth: dict[str, Any]
    target: str
    reason: str
    place_error_m: float | None = None

    @property
    def fired(self) -> bool:
        return bool(self.injected)

    def first(self, stage: str = "pickup") -> tuple[str, bool] | None:
        runs = self.executed if stage == "pickup" else self.place_executed
        return runs[0] if runs else None

    def result(self, stage: str = "pickup") -> str | None:
        r = self.pickup if stage == "pickup" else self.place
        return r["manipulation_result"] if r else None


# --------------------------------------------------------------------------- the catalogue
@dataclass(frozen=True)
class CampaignKind:
    """A fault of the campaign: how its trigger is drawn and the outcome the original gives.

    Attributes:
        name: The ``by_fault`` key.
        stage: ``pickup`` (the pickup tree is run) or ``place`` (pick and place).
        draw: ``draw(rng) -> entry`` (one fault-table entry).
        expected: The outcome, as the docs state it.
        check: ``check(episode) -> bool``: the outcome is the expected one (the fault fired).
    """

    name: str
    stage: str
    draw: Callable[[np.random.Generator], dict[str, Any]]
    expected: str
    check: Callable[[Episode], bool]


def _direction(rng: np.random.Generator) -> list[float]:
    a = rng.uniform(-math.pi, math.pi)
    return [math.cos(a), math.sin(a)]


def _round(x: float) -> float:
    return round(float(x), 3)


def next_tried(ep: Episode, stage: str = "pickup") -> bool:
    """The first executed attempt failed with continuation and the next feasible candidate (if any) was executed."""
    runs = ep.executed if stage == "pickup" else ep.place_executed
    feasible = ep.feasible if stage == "pickup" else ep.place_feasible
    return bool(runs) and runs[0] == ("MOVE_ARM_FAILED", True) and (len(runs) >= 2 or feasible <= 1)


def ended(ep: Episode, code: str, result: str, stage: str = "pickup") -> bool:
    """The first executed attempt ended the action with ``code`` (no continuation) and the result ``result``."""
    return ep.first(stage) == (code, False) and ep.result(stage) == result


#: The pickup nodes whose arm motion a trajectory abort hits, and the outcome the original gives.
ABORT_NODES = ("move_to_pregrasp", "approach", "lift")


def _arm_abort(rng: np.random.Generator) -> dict[str, Any]:
    return {"service": "arm", "node": str(rng.choice(ABORT_NODES)), "call": 1,
            "abort_at": _round(rng.uniform(0.2, 0.8))}


def _arm_abort_check(ep: Episode) -> bool:
    node = ep.entry["node"]
    if node == "move_to_pregrasp":
        return next_tried(ep)
    return ended(ep, "MOVE_ARM_FAILED", "FAILED") if node == "approach" else \
        ended(ep, "LIFT_FAILED", "LIFT_FAILED") and ep.attached == [ep.target]


def _outcome_of_the_grasp(ep: Episode) -> bool:
    first = ep.first()
    if first is None:
        return ep.result() == "UNFEASIBLE"
    return first[0] in ("SUCCESS", "GRASP_FAILED", "MOVE_ARM_FAILED")


CAMPAIGN: dict[str, CampaignKind] = {k.name: k for k in (
    CampaignKind("pregrasp_plan_fails", "pickup", lambda rng: {"service": "motion_planner", "call": 1, "fail": True},
                 "MOVE_ARM_FAILED with continuation; the next feasible grasp is tried", next_tried),
    CampaignKind("ik_fails", "pickup", lambda rng: {"service": "kinematics", "call": "all", "fail": True},
                 "every candidate out of reach: UNFEASIBLE, nothing executed",
                 lambda ep: ep.result() == "UNFEASIBLE" and not ep.executed),
    CampaignKind("approach_stops_short", "pickup",
                 lambda rng: {"service": "cartesian", "node": "approach", "call": 1,
                              "fraction": _round(rng.uniform(0.0, 0.4))},
                 "the approach falls short of its minimum: MOVE_ARM_FAILED, no continuation, FAILED",
                 lambda ep: ended(ep, "MOVE_ARM_FAILED", "FAILED")),
    CampaignKind("lift_stops_short", "pickup",
                 lambda rng: {"service": "cartesian", "node": "lift", "call": 1,
                              "fraction": _round(rng.uniform(0.0, 0.4))},
                 "the lift falls short of its minimum: LIFT_FAILED, the object still held and attached",
                 lambda ep: ended(ep, "LIFT_FAILED", "LIFT_FAILED") and ep.attached == [ep.target]),
    CampaignKind("trajectory_aborts", "pickup", _arm_abort,
                 "the move to the pregrasp: MOVE_ARM_FAILED with continuation, the next grasp tried; the approach: "
                 "MOVE_ARM_FAILED, FAILED; the lift: LIFT_FAILED, the object still held and attached", _arm_abort_check),
    CampaignKind("pregrasp_node_fails", "pickup", lambda rng: {"node": "move_to_pregrasp", "status": "FAILURE"},
                 "as a failed move to the pregrasp: MOVE_ARM_FAILED with continuation, the next grasp tried", next_tried),
    CampaignKind("target_vanishes", "pickup", lambda rng: {"node": "close_hand", "world": "remove_target"},
                 "the hand closes on nothing: release, retreat, GRASP_FAILED, no continuation, FAILED",
                 lambda ep: ended(ep, "GRASP_FAILED", "FAILED") and not ep.attached),
    CampaignKind("target_drops", "pickup",
                 lambda rng: {"node": "lift", "world": "drop_target", "at": _round(rng.uniform(0.4, 0.9))},
                 "LIFT_FAILED, no continuation; the planning scene no longer holds the object attached",
                 lambda ep: ended(ep, "LIFT_FAILED", "LIFT_FAILED") and not ep.attached),
    CampaignKind("target_pushed", "pickup",
                 lambda rng: {"node": "approach", "world": "push_target",
                              "offset": [_round(c * rng.uniform(0.01, 0.03)) for c in _direction(rng)] + [0.0]},
                 "the grasp closes where the object was seen: SUCCESS when it is still between the fingers, "
                 "else GRASP_FAILED (or MOVE_ARM_FAILED when the approach is blocked); never a false success",
                 _outcome_of_the_grasp),
    CampaignKind("perception_bias", "pickup",
                 lambda rng: {"service": "perception",
                              "bias": {"position": [_round(c * rng.uniform(0.005, 0.02)) for c in _direction(rng)] + [0.0],
                                       "yaw": _round(rng.uniform(-0.15, 0.15))}},
                 "planned on the biased belief: SUCCESS, or a failed grasp (GRASP_FAILED) or approach "
                 "(MOVE_ARM_FAILED), or UNFEASIBLE; never a false success",
                 _outcome_of_the_grasp),
    CampaignKind("preplace_plan_fails", "place",
                 lambda rng: {"service": "motion_planner", "node": "move_to_preplace", "call": 1, "fail": True},
                 "MOVE_ARM_FAILED with continuation; the next feasible location is tried",
                 lambda ep: next_tried(ep, "place")),
    CampaignKind("descent_aborts", "place",
                 lambda rng: {"service": "arm", "node": "descend", "call": 1, "abort_at": _round(rng.uniform(0.2, 0.8))},
                 "PLACE_FAILED, no continuation; the object is still reported in the hand, and so it is",
                 lambda ep: ended(ep, "PLACE_FAILED", "FAILED", "place") and ep.attached == [ep.target]
                 and ep.truth["held"] == [ep.target]),
)}


# --------------------------------------------------------------------------- one episode
def _attempt_codes(attempts: Any) -> list[tuple[str, bool]]:
    return [(r.result_code.name, bool(r.continuation_possible)) for _, r in (attempts or [])]


def _reason(task: Any) -> str:
    """Why the tree failed: the feedback of the deepest failed node that gives one."""
    failed = [n for n in task.executive.nodes if n.behaviour.status is Status.FAILURE and n.behaviour.feedback_message]
    return max(failed, key=lambda n: n.depth).behaviour.feedback_message if failed else ""


def _settle(task: Any) -> dict[str, Any]:
    s = task.session.services
    truth: dict[str, Any] = task.session.ground_truth()
    for _ in range(SETTLE_TICKS):
        if truth["arm_speed"] < REST_SPEED:
            break
        s.clock.step()
        truth = task.session.ground_truth()
    for _ in range(20):  # a dropped or released object comes to rest
        s.clock.step()
    return {**task.session.ground_truth(), "arm_speed": truth["arm_speed"]}


def run_episode(scene: str | Path, goal: dict[str, Any], tree: str, entry: dict[str, Any], seed: int,
                kind: str = "", result_path: Path | None = None) -> tuple[Episode, list[str]]:
    """Run one episode; returns it and the violated invariants (``"3: attached ['box1'] but the hand
    holds []"``...). Exceptions propagate (the caller counts them)."""
    from bt_manip.api import open_task

    with open_task(tree, scene, goal, seed=seed, faults=[entry]) as task:
        start = task.session.object_poses()
        out = task.run(MAX_TICKS)
        result = out.to_json()
        if result_path is not None:
            result_path.write_text(json.dumps(result, indent=2) + "\n")
        bb = task.executive.blackboard
        scope = "pickup/" if tree == "pick_and_place" else ""
        executed = _attempt_codes(bb.get(f"{scope}attempts"))
        feasible = len(bb.get(f"{scope}plans") or [])
        place_executed = _attempt_codes(bb.get("place/attempts"))
        place_feasible = len(bb.get("place/plans") or [])
        truth = _settle(task)
        target = goal["pickup"]["target"]
        attached = sorted(task.session.services.scene.attached_objects())
        ep = Episode(kind, tree, entry, out.status.name, out.ticks, result.get("pickup"), result.get("place"),
                     out.faults_injected, executed, place_executed, feasible, place_feasible, attached, truth,
                     target, _reason(task))
        final = task.session.object_poses()
        place = out.results.get("place")
        if place is not None and place.manipulation_result.name == "SUCCESS" and target in final:
            perceived_start = task.executive.get("object_pose")
            expected = place.place_location @ perceived_start.inverse() @ start[target]
            ep.place_error_m = float(np.hypot(*(np.subtract(final[target].position, expected.position)[:2])))
    return ep, invariants(ep)


def invariants(ep: Episode) -> list[str]:
    """The violated invariants (1-7 of the module docstring) of a finished episode."""
    bad = []
    held = ep.truth["held"]
    stage_results = [r for r in (ep.pickup, ep.place) if r is not None]
    if ep.status == "SUCCESS":
        if ep.tree == "pickup" and held != [ep.target]:
            bad.append(f"1: pickup SUCCESS but the hand holds {held}")
        if ep.tree == "pick_and_place" and (ep.place_error_m is None or ep.place_error_m > PLACE_TOLERANCE):
            bad.append(f"1: place SUCCESS but the object is {ep.place_error_m} m from the location")
        if any(r["manipulation_result"] != "SUCCESS" for r in stage_results):
            bad.append("1: the tree succeeded but a result is not SUCCESS")
    for r in stage_results:
        if r["manipulation_result"] == "SUCCESS" and ep.tree == "pickup" and held != [ep.target]:
            bad.append(f"1: PickupResult SUCCESS but the hand holds {held}")
    if ep.status == "FAILURE":
        if not stage_results or all(r["manipulation_result"] == "SUCCESS" for r in stage_results):
            bad.append("2: the tree failed without a failed result code")
        if not ep.reason:
            bad.append("2: the tree failed without a reason")
    if ep.attached != held:
        bad.append(f"3: the planning scene holds {ep.attached} attached but the hand holds {held}")
    if ep.status == "RUNNING":
        bad.append(f"5: still running after {ep.ticks} ticks")
    if ep.truth["arm_speed"] >= REST_SPEED:
        bad.append(f"6: the arm is not at rest ({ep.truth['arm_speed']:.3f} rad/s)")
    if ep.truth["contacts"]:
        bad.append(f"6: arm links in contact: {ep.truth['contacts']}")
    for runs, feasible, name in ((ep.executed, ep.feasible, "grasp"), (ep.place_executed, ep.place_feasible, "location")):
        if runs and runs[-1][1] and runs[-1][0] != "SUCCESS" and len(runs) < feasible:
            bad.append(f"7: the last {name} attempt allowed continuation ({runs[-1][0]}) but the next of "
                       f"{feasible} feasible was not tried")
    return bad


# --------------------------------------------------------------------------- the campaign
def episode_plan(index: int, seed: int, kinds: list[str] | None = None) -> dict[str, Any]:
    """Episode ``index``'s scene, fault kind and entry (all from ``[seed, index]``)."""
    names = kinds or list(CAMPAIGN)
    kind = CAMPAIGN[names[index % len(names)]]
    rng = np.random.default_rng([seed, index])
    scene_kind = SCENE_KINDS[(index // len(names)) % len(SCENE_KINDS)]
    scene = random_scene(rng, scene_kind, index)
    return {"index": index, "seed": seed + index, "kind": kind.name, "scene_kind": scene_kind, "scene": scene,
            "entry": kind.draw(rng)}


def _job(args: tuple[int, int, list[str] | None]) -> dict[str, Any]:
    index, seed, kinds = args
    plan = episode_plan(index, seed, kinds)
    kind = CAMPAIGN[plan["kind"]]
    scene = plan["scene"]
    tree = "pickup" if kind.stage == "pickup" else "pick_and_place"
    goal = goal_for(scene)
    if tree == "pickup":
        goal = {"pickup": goal["pickup"]}
    row: dict[str, Any] = {"index": index, "seed": plan["seed"], "kind": kind.name, "scene_kind": plan["scene_kind"],
                           "shape": scene.shape, "entry": plan["entry"], "tree": tree}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"fault_scene_{index}.yaml"
        path.write_text(yaml.safe_dump(scene.data, sort_keys=False))
        out = Path(tmp) / "result.json"
        try:
            ep, bad = run_episode(path, goal, tree, plan["entry"], plan["seed"], kind.name, out)
        except Exception:  # invariant 4: counted, the campaign goes on
            row.update(traceback=traceback.format_exc(limit=8), violations=["4: an exception escaped"])
            return row
        if not out.exists():
            bad.append("4: no result JSON written")
        row["scene_data"] = scene.data
    row.update(status=ep.status, ticks=ep.ticks, pickup=ep.result(), place=ep.result("place"),
               executed=[c for c, _ in ep.executed], place_executed=[c for c, _ in ep.place_executed],
               fired=ep.fired, injected=ep.injected, violations=bad, reason=ep.reason, attached=ep.attached,
               held=ep.truth["held"], as_expected=bool(ep.fired and kind.check(ep)),
               wall_s=round(time.perf_counter() - t0, 3))
    if not bad:
        row.pop("scene_data")
    return row


def _actor_job(state: None, args: tuple[int, int, list[str] | None]) -> dict[str, Any]:
    return _job(args)


def run_campaign(episodes: int, seed: int = 0, workers: int | None = 1, kinds: list[str] | None = None,
                 progress: Callable[[int, int, dict[str, Any]], None] | None = None,
                 timeout: float = EPISODE_TIMEOUT, first: int = 0, ray: str | None = None) -> list[dict[str, Any]]:
    """Run ``episodes`` episodes from episode ``first`` (episode i from ``[seed, i]``); rows in episode
    order. With ``workers`` > 1 a pool of spawned processes runs them, and an episode without an
    answer within ``timeout`` s is a hang (its row has ``hang``). With ``ray`` (``"local"`` or a
    cluster address) the episodes run on Ray actors instead (:mod:`bt_manip.bench.scale_out`), at
    most ``workers`` of them (None: one per CPU); each episode depends on its index and seed alone,
    so the rows are the serial run's."""
    jobs = [(i, seed, kinds) for i in range(first, first + episodes)]
    rows: list[dict[str, Any]] = []

    def add(row: dict[str, Any]) -> None:
        rows.append(row)
        if progress is not None:
            progress(len(rows), episodes, row)

    if ray is not None:
        from bt_manip.bench.scale_out import run_jobs

        for _, row in run_jobs(ray, _actor_job, jobs, workers=workers):
            add(row)
    elif workers is None or workers <= 1:
        for job in jobs:
            add(_job(job))
    else:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        try:
            futures = [(job, pool.submit(_job, job)) for job in jobs]
            for job, fut in futures:
                try:
                    add(fut.result(timeout=timeout))
                except FutureTimeout:
                    add({"index": job[0], "seed": seed + job[0], "kind": episode_plan(*job)["kind"], "hang": True,
                         "entry": episode_plan(*job)["entry"], "violations": [f"5: no answer within {timeout:.0f} s"]})
        finally:
            pool.shutdown(wait=False, cancel_futures=True)
    return sorted(rows, key=lambda r: r["index"])


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The campaign's JSON: totals, ``by_fault`` and ``examples`` (every episode with a violation)."""
    by: dict[str, dict[str, Any]] = {}
    for name, kind in CAMPAIGN.items():
        rs = [r for r in rows if r["kind"] == name]
        if not rs:
            continue
        fired = [r for r in rs if r.get("fired")]
        ok = sum(1 for r in fired if r.get("as_expected"))
        by[name] = {"episodes": len(rs), "injected": len(fired), "expected": kind.expected, "as_expected": ok,
                    "as_expected_rate": ok / len(fired) if fired else None,
                    "violations": sum(1 for r in rs if r.get("violations")),
                    "outcomes": _counts(f"{r.get('pickup')}/{r.get('place')}" if r.get("tree") == "pick_and_place"
                                        else str(r.get("pickup")) for r in rs),
                    "unexpected": [{"index": r["index"], "seed": r["seed"], "entry": r["entry"],
                                    "executed": r.get("executed"), "place_executed": r.get("place_executed"),
                                    "result": r.get("pickup"), "place": r.get("place")}
                                   for r in fired if not r.get("as_expected")][:10]}
    examples = [{k: r.get(k) for k in ("index", "seed", "kind", "scene_kind", "entry", "violations", "status", "pickup",
                                       "place", "traceback", "scene_data")}
                for r in rows if r.get("violations")]
    return {"episodes": len(rows), "violations": sum(1 for r in rows if r.get("violations") and not r.get("hang")
                                                     and not r.get("traceback")),
            "tracebacks": sum(1 for r in rows if r.get("traceback")), "hangs": sum(1 for r in rows if r.get("hang")),
            "fault_kinds": len(by), "injected": sum(1 for r in rows if r.get("fired")), "by_fault": by,
            "examples": examples}


def _counts(values: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for v in values:
        out[v] = out.get(v, 0) + 1
    return dict(sorted(out.items()))


# --------------------------------------------------------------------------- the command


def run_cli(args: argparse.Namespace) -> int:
    from bt_manip.bench.report import machine_info

    if args.episodes < 1 or (args.workers is not None and args.workers < 1) or args.first < 0:
        raise BtManipError("--episodes and --workers must be at least 1, --first at least 0")
    kinds = args.kinds.split(",") if args.kinds else None
    unknown = [k for k in kinds or [] if k not in CAMPAIGN]
    if unknown:
        raise BtManipError(f"unknown fault kind {', '.join(unknown)}; kinds: {choices_text(CAMPAIGN)}")
    if args.ray is not None:
        from bt_manip.bench.scale_out import check_ray

        check_ray()  # before any episode runs

    def progress(done: int, total: int, row: dict[str, Any]) -> None:
        verdict = ("VIOLATION " + "; ".join(row["violations"])) if row.get("violations") else \
            ("as expected" if row.get("as_expected") else ("not injected" if not row.get("fired") else "unexpected"))
        print(f"[{done}/{total}] episode {row['index']} {row['kind']}: {row.get('pickup')}"
              f"{'/' + str(row.get('place')) if row.get('tree') == 'pick_and_place' else ''}  {verdict}",
              file=sys.stderr, flush=True)

    rows = run_campaign(args.episodes, args.seed, args.workers if args.ray else (args.workers or 1), kinds, progress,
                        args.timeout or EPISODE_TIMEOUT, first=args.first, ray=args.ray)
    figures = summarise(rows)
    print(f"fault campaign: {figures['episodes']} episodes (seed {args.seed}), {figures['fault_kinds']} fault kinds, "
          f"{figures['injected']} faults injected")
    print(f"  violations {figures['violations']}, tracebacks {figures['tracebacks']}, hangs {figures['hangs']}")
    print(f"  {'kind':22s} {'episodes':>8s} {'injected':>8s} {'as expected':>12s} {'violations':>10s}")
    for name, k in figures["by_fault"].items():
        rate = f"{100 * k['as_expected_rate']:.1f}%" if k["as_expected_rate"] is not None else "-"
        print(f"  {name:22s} {k['episodes']:8d} {k['injected']:8d} {k['as_expected']:5d} {rate:>6s} {k['violations']:10d}")
    if args.json:
        out = Path(args.json)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps({**figures, "seed": args.seed, "first": args.first, "kinds": kinds,
                                       "machine": machine_info(),
                                       "rows": [{k: r.get(k) for k in ("index", "seed", "kind", "scene_kind", "shape",
                                                                      "entry", "status", "pickup", "place", "executed",
                                                                      "place_executed", "fired", "as_expected",
                                                                      "ticks", "wall_s")}
                                                for r in rows]}, indent=1) + "\n")
        except OSError as exc:
            raise BtManipError(f"cannot write {out}: {exc}") from None
        print(f"wrote {out}")
    return 0 if not (figures["violations"] or figures["tracebacks"] or figures["hangs"]) else 1
