"""The reactive benchmark: its fault kinds, and its three cases in short form (open loop beside reactive)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bt_manip.bench.pick_place import perception_motion, run_scene, summarise_modes, surface_offset
from bt_manip.bench.scenes import random_scene
from bt_manip.faults import load_faults, table_of
from bt_manip.geometry import Pose, quat_angle

ROOT = Path(__file__).resolve().parent.parent.parent
CASES = ROOT / "benchmarks" / "faults"


def test_the_case_tables_load() -> None:
    kinds = {p.stem: [f.kind for f in load_faults(p).faults] for p in sorted(CASES.glob("*.yaml"))}
    assert kinds == {"misjudged_surface": ["world.raise_support"], "perception_bias": ["perception.random_bias"],
                     "slippery_heavy": ["world.target_dynamics"]}
    assert surface_offset(CASES / "misjudged_surface.yaml") == pytest.approx(0.01)
    assert surface_offset(None) == 0.0


def test_bad_case_entries_are_located(tmp_path: Path) -> None:
    from bt_manip.faults import FaultError

    path = tmp_path / "f.yaml"
    path.write_text("faults:\n  - {service: perception, random_bias: {yaw: 0.1}}\n"
                    "  - {node: move_to_preplace, world: raise_support}\n"
                    "  - {node: move_to_pregrasp, world: target_dynamics, mass: -1}\n")
    with pytest.raises(FaultError) as info:
        load_faults(path)
    text = [str(p) for p in info.value.problems]
    assert any(":2:" in t and "distance" in t for t in text), text
    assert any(":3:" in t and "height" in t for t in text), text
    assert any(":4:" in t and "positive" in t for t in text), text


def biased_run(seed: int) -> tuple[Any, Any, list[dict[str, Any]]]:
    """box1's true pose, its pose as perceived under the random bias in a run seeded ``seed``, and the
    run's ``faults_injected``."""
    from types import SimpleNamespace

    from bt_manip.faults import FaultInjector
    from bt_manip.geometry import Pose
    from bt_manip.msgs import CollisionObject, GraspableObject, PointCluster
    from bt_manip.services.base import PerceptionResult

    box = CollisionObject("box1", "box", (0.05, 0.05, 0.1), Pose.of([0.5, 0.0, 0.05]))
    seen = PerceptionResult((GraspableObject(cluster=PointCluster(points=((0.49, -0.01, 0.1), (0.51, 0.01, 0.1))),
                                             collision_name="box1"),), (box,), "table")
    services = SimpleNamespace(perception=SimpleNamespace(perceive=lambda: seen), rng=np.random.default_rng(seed),
                               world_model=None)
    table = table_of({"faults": [{"service": "perception", "random_bias": {"distance": 0.015, "yaw": 0.1}}]})
    injector = FaultInjector(table, services)  # type: ignore[arg-type]
    injector.install()
    moved = services.perception.perceive().collision_objects[0].pose
    return box.pose, moved, injector.to_json()


def perceived_offset(seed: int) -> tuple[float, float, float]:
    """(distance, direction, yaw) by which the random bias moves a perceived object, for a run seeded ``seed``."""
    true, moved, _ = biased_run(seed)
    d = np.subtract(moved.position, true.position)
    return float(np.hypot(d[0], d[1])), math.atan2(d[1], d[0]), quat_angle(moved.q, true.q)


def test_the_bias_is_recorded_and_the_bench_undoes_it() -> None:
    true, moved, injected = biased_run(3)
    motion = perception_motion(injected, "box1")
    assert motion != Pose()
    # the recorded motion takes the true pose to the perceived one; the bench's check applies it
    assert (motion @ true).position == pytest.approx(moved.position, abs=1e-9)
    assert quat_angle((motion @ true).q, moved.q) == pytest.approx(0.0, abs=1e-9)
    assert perception_motion(injected, "box2") == Pose() and perception_motion([], "box1") == Pose()


def test_random_bias_has_its_size_and_a_direction_drawn_from_the_seed() -> None:
    a, b, a_again = perceived_offset(1), perceived_offset(2), perceived_offset(1)
    for dist, _, yaw in (a, b):
        assert dist == pytest.approx(0.015) and yaw == pytest.approx(0.1)
    assert a == pytest.approx(a_again), "the same seed, the same direction"
    assert abs(a[1] - b[1]) > 0.1, "another seed, another direction"


def test_raise_support_and_target_dynamics_change_the_world() -> None:
    from bt_manip.robot import load_robot
    from sim_world.faults import apply_world_fault
    from sim_world.scene import load_scene
    from sim_world.world import SimWorld

    with SimWorld(load_scene("tabletop"), load_robot("panda"), seed=0) as w:
        before = w.object_pose("box1").position[2]
        detail = apply_world_fault(w, "raise_support", {"height": 0.01}, "box1")
        assert w.client.getAABB(w.table_id)[1][2] == pytest.approx(w.scene.table.top_z + 0.01, abs=1e-6)
        assert w.object_pose("box1").position[2] == pytest.approx(before + 0.01, abs=1e-6), "it rests on the table"
        assert "box1" in detail
        apply_world_fault(w, "target_dynamics", {"friction": 0.3, "mass": 0.8}, "box1")
        info = w.client.getDynamicsInfo(w.body("box1"), -1)
        assert info[0] == pytest.approx(0.8) and info[1] == pytest.approx(0.3)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["perception_bias", "slippery_heavy", "misjudged_surface"])
def test_the_three_cases_in_short_form(case: str) -> None:
    """Two scenes each, open loop and reactive: the reactive run succeeds where the case says it must."""
    faults = CASES / f"{case}.yaml"
    rows = []
    for index in range(2):
        scene = random_scene(np.random.default_rng([0, index]), "single", index)
        for reactive in (False, True):
            row = run_scene(scene, index, reactive=reactive, faults=str(faults))
            row["index"] = index
            rows.append(row)
    figures = summarise_modes(rows)
    reactive, open_loop = figures["reactive"], figures["open_loop"]
    # the case's figure: perception bias and a misjudged surface, the task; slippery and heavy, the lift
    # (the grip is servoed during the lift only: an object may still slip out on the way to the place,
    # which the place then reports, never as a success)
    if case == "slippery_heavy":
        assert all(r["failure"] in (None, "PLACE_FAILED/PLACE_FAILED") for r in rows if r["reactive"]), rows
    else:
        assert reactive["succeeded"] == 2, [r["failure"] for r in rows]
    assert reactive["unreported_drops"] == 0 and reactive["lifted"] == 2
    assert all(r["faults_injected"] for r in rows), "every run had its fault"
    if case == "perception_bias":
        assert open_loop["succeeded"] < 2, "open loop misses at least one of these two"
    if case == "misjudged_surface":
        assert reactive["releases_within_5mm"] == 2 and reactive["falls_over_1cm"] == 0
        assert open_loop["succeeded"] == 0, "open loop pushes the object into the higher surface"
    if case == "slippery_heavy":
        assert all(r["lifted"] for r in rows)
    if open_loop["succeeded"]:
        assert figures["extra_time"]["scenes"] >= 1 and figures["extra_time"]["motion_s_median"] > 0


def test_the_report_counts_the_rigid_carry_check_beside() -> None:
    from bt_manip.bench.report import _carry_counts

    rows = [{"reactive": False, "carry_error_m": 0.001, "carry_angle_rad": 0.0, "others_moved_m": 0.0},
            {"reactive": False, "failure": "PICKUP_FAILED/MOVE_ARM_FAILED"},
            {"reactive": True, "carry_error_m": 0.015, "carry_angle_rad": 0.12, "others_moved_m": 0.0},
            {"reactive": True, "carry_error_m": 0.004, "carry_angle_rad": 0.02, "others_moved_m": 0.0}]
    assert _carry_counts(rows) == {"open loop": (1, 2), "reactive": (1, 2)}
    assert _carry_counts([{"reactive": True, "place_angle_rad": 0.0}]) == {}, "no bias: no such count"
