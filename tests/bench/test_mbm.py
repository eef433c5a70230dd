"""MotionBenchMaker loader (fixtures good and malformed) and the ``bench planner`` command."""

from __future__ import annotations

import argparse
import json
import tarfile
from pathlib import Path

import numpy as np
import pytest

from bt_manip import cli
from bt_manip.bench.mbm import finger_limits, load_problems, request_states, scene_objects
from bt_manip.commands import bench as bench_cmd
from bt_manip.errors import InputError
from bt_manip.yamlio import load_yaml

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "mbm"
PROBLEMS = FIXTURES / "problems"
MALFORMED = FIXTURES / "malformed"


def test_load_directory(robot):
    problems = load_problems(PROBLEMS, robot)
    assert [p.name for p in problems] == ["box/0002", "cage/0001", "table_pick/0001"]
    box = problems[0]
    assert box.scenario == "box" and box.index == 2
    assert box.scene_file.endswith("scene0002.yaml") and box.request_file.endswith("request0002.yaml")
    names = [o.name for o in box.objects]
    assert names == ["Can1", "base", "side_back", "side_cap", "side_front", "side_left", "side_right"]
    can = box.objects[0]
    assert can.shape == "cylinder" and can.dimensions == pytest.approx((0.03, 0.14))  # MoveIt [h, r] -> (r, h)
    base = box.objects[1]
    assert base.shape == "box" and base.dimensions == pytest.approx((0.7, 0.7, 0.04))
    assert np.linalg.norm(base.pose.q) == pytest.approx(1.0)
    np.testing.assert_allclose(box.start, [0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    assert box.goal.shape == (7,)
    assert box.fingers == (0.04, 0.04)  # 0.065 in the file, clipped to the URDF
    assert box.request_fingers == (0.065, 0.065)


def test_load_archive_same_as_directory(robot, tmp_path):
    archive = tmp_path / "problems.tar.bz2"
    with tarfile.open(archive, "w:bz2") as tar:
        tar.add(PROBLEMS, arcname="problems")
    from_tar = load_problems(archive, robot)
    from_dir = load_problems(PROBLEMS, robot)
    assert [p.name for p in from_tar] == [p.name for p in from_dir]
    for a, b in zip(from_tar, from_dir, strict=True):
        np.testing.assert_array_equal(a.start, b.start)
        np.testing.assert_array_equal(a.goal, b.goal)
        assert a.objects == b.objects
    assert from_tar[0].scene_file == f"{archive}:problems/box_panda/scene0002.yaml"


def test_scenario_and_limit(robot, tmp_path):
    assert [p.name for p in load_problems(PROBLEMS, robot, scenario="cage")] == ["cage/0001"]
    assert [p.name for p in load_problems(PROBLEMS, robot, scenario="cage_panda")] == ["cage/0001"]
    assert len(load_problems(PROBLEMS, robot, limit=1)) == 3  # per scenario
    with pytest.raises(InputError) as err:
        load_problems(PROBLEMS, robot, scenario="cages")
    assert "unknown scenario 'cages' (did you mean 'cage'?)" in str(err.value)
    assert "'box', 'cage', 'table_pick'" in str(err.value)
    with pytest.raises(InputError, match="problem set not found"):
        load_problems(tmp_path / "nothing.tar.bz2", robot)
    with pytest.raises(InputError, match="no sceneNNNN.yaml"):
        load_problems(tmp_path, robot)
    bad = tmp_path / "bad.tar.bz2"
    bad.write_bytes(b"not an archive")
    with pytest.raises(InputError, match="bad.tar.bz2: cannot read the problem archive"):
        load_problems(bad, robot)


def test_scene_without_request(robot, tmp_path):
    d = tmp_path / "problems" / "box_panda"
    d.mkdir(parents=True)
    (d / "scene0001.yaml").write_text((PROBLEMS / "box_panda" / "scene0002.yaml").read_text())
    with pytest.raises(InputError) as err:
        load_problems(tmp_path, robot)
    assert "scene0001.yaml: no matching request0001.yaml" in str(err.value)


def test_malformed_file_inside_a_set_is_named(robot, tmp_path):
    d = tmp_path / "problems" / "box_panda"
    d.mkdir(parents=True)
    (d / "scene0001.yaml").write_text((MALFORMED / "scene_bad_type.yaml").read_text())
    (d / "request0001.yaml").write_text((PROBLEMS / "box_panda" / "request0002.yaml").read_text())
    with pytest.raises(InputError) as err:
        load_problems(tmp_path, robot)
    assert str(err.value) == (f"{d / 'scene0001.yaml'}:7:11: world.collision_objects[0].primitives[0].type: "
                              "unknown value 'cone'; valid: 'box', 'cylinder', 'sphere'")


@pytest.mark.parametrize("name, expected", [
    ("scene_bad_type.yaml", ["scene_bad_type.yaml:7:11: world.collision_objects[0].primitives[0].type: "
                             "unknown value 'cone'"]),
    ("scene_bad_dimensions.yaml", ["scene_bad_dimensions.yaml:7:11: world.collision_objects[0].primitives[0]"
                                   ".dimensions: expected a list of 2 numbers"]),
    ("scene_no_world.yaml", ["scene_no_world.yaml:2:1: missing required key 'world'"]),
    ("scene_bad_pose.yaml", ["scene_bad_pose.yaml:9:11: world.collision_objects[0].primitive_poses[0]: "
                             "missing required key 'orientation'",
                             "scene_bad_pose.yaml:16:11: world.collision_objects[1].primitive_poses[0]"
                             ".orientation: zero quaternion"]),
    ("scene_syntax.yaml", ["scene_syntax.yaml:5:1: YAML syntax error"]),
])
def test_malformed_scenes(name, expected):
    with pytest.raises(InputError) as err:
        scene_objects(load_yaml(MALFORMED / name))
    lines = str(err.value).splitlines()
    assert len(lines) == len(expected)
    for line, want in zip(lines, expected, strict=True):
        assert want in line and line.startswith(str(MALFORMED)), line


@pytest.mark.parametrize("name, expected", [
    ("request_missing_joint.yaml", ["request_missing_joint.yaml:3:5: goal_constraints[0].joint_constraints: "
                                    "joint goal lacks arm joint(s) 'panda_joint7'"]),
    ("request_bad_start.yaml", ["request_bad_start.yaml:14:5: start_state.joint_state.position: expected a "
                                "list of 9 numbers",
                                "request_bad_start.yaml:10:10: goal_constraints[0].joint_constraints[6]."
                                "joint_name: unknown arm joint 'panda_joint8' (did you mean 'panda_joint7'?)"]),
])
def test_malformed_requests(robot, name, expected):
    with pytest.raises(InputError) as err:
        request_states(load_yaml(MALFORMED / name), robot)
    lines = str(err.value).splitlines()
    assert len(lines) == len(expected)
    for line, want in zip(lines, expected, strict=True):
        assert want in line, line


def test_sphere_and_multi_primitive_objects(robot, tmp_path):
    f = tmp_path / "scene.yaml"
    f.write_text("world:\n  collision_objects:\n    - id: thing\n      primitives:\n"
                 "        - {type: sphere, dimensions: [0.1]}\n        - {type: box, dimensions: [0.1, 0.2, 0.3]}\n"
                 "      primitive_poses:\n        - {position: [1, 0, 0], orientation: [0, 0, 0, 2]}\n"
                 "        - {position: [0, 1, 0], orientation: [0, 0, 0, 1]}\n")
    objs = scene_objects(load_yaml(f))
    assert [(o.name, o.shape, o.dimensions) for o in objs] == [("thing/0", "sphere", (0.1,)),
                                                               ("thing/1", "box", (0.1, 0.2, 0.3))]
    assert objs[0].pose.orientation == (0.0, 0.0, 0.0, 1.0)


def test_finger_limits(robot):
    assert finger_limits(robot) == [(0.0, 0.04), (0.0, 0.04)]


# --------------------------------------------------------------------------- the command
def test_bench_planner_command(tmp_path, capsys):
    out = tmp_path / "figures.json"
    code = cli.run(["bench", "planner", "--problems", str(PROBLEMS), "--json", str(out), "--seed", "3",
                    "--timeout", "5"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    report = json.loads(out.read_text())
    keys = {"problems", "valid", "solved", "median_ms", "p95_ms", "path_length_median"}
    assert keys <= set(report["overall"])
    assert set(report["scenarios"]) == {"box", "cage", "table_pick"}
    for stats in report["scenarios"].values():
        assert keys <= set(stats)
        assert stats["problems"] == 1
    overall = report["overall"]
    assert overall["problems"] == 3
    # cage/0001's goal puts a finger into the cage in our model: invalid, and listed with the reason.
    assert overall["valid"] == 2 and report["scenarios"]["cage"]["valid"] == 0
    assert [r["problem"] for r in report["invalid"]] == ["cage/0001"]
    assert report["invalid"][0]["code"] == "GOAL_IN_COLLISION"
    assert overall["solved"] == 2
    assert 0 < overall["median_ms"] <= overall["p95_ms"]
    assert overall["cpu_median_ms"] > 0
    assert overall["path_length_median"] > 0
    assert report["scenarios"]["cage"]["median_ms"] is None
    for name in ("box", "cage", "table_pick", "overall", "invalid problems", "cage/0001: GOAL_IN_COLLISION"):
        assert name in captured.out
    assert "table_pick: 1 of 1 solved" in captured.err  # progress on stderr


def test_bench_planner_bad_problems(tmp_path, capsys):
    assert cli.run(["bench", "planner", "--problems", str(tmp_path / "missing")]) == 2
    assert "problem set not found" in capsys.readouterr().err
    assert cli.run(["bench", "planner", "--problems", str(PROBLEMS), "--timeout", "0"]) == 2
    assert "--timeout must be positive" in capsys.readouterr().err


def test_bench_group_takes_more_benchmarks(capsys):
    """The table of benchmarks is explicit: a command line built with one more lists and runs it."""
    ran: list[argparse.Namespace] = []

    def configure(p: argparse.ArgumentParser) -> None:
        p.add_argument("--size", type=int, default=1)

    def run(args: argparse.Namespace) -> int:
        ran.append(args)
        return 0

    parser = argparse.ArgumentParser(prog="bt-manip")
    bench_cmd.register(parser.add_subparsers(dest="command"),
                       (*bench_cmd.BENCHES, bench_cmd.Bench("dummy-test", "a test benchmark", configure, run)))
    args = parser.parse_args(["bench", "dummy-test", "--size", "4"])
    assert args.func(args) == 0 and ran and ran[0].size == 4
    args = parser.parse_args(["bench"])
    assert args.func(args) == 2
    out = capsys.readouterr().out
    assert "planner" in out and "dummy-test" in out and "pick-place" in out
    assert [b.name for b in bench_cmd.BENCHES] == ["planner", "tick", "report", "faults", "pick-place", "startup"]
    assert cli.run(["bench", "dummy-test"]) == 2  # not in the shipped table


def test_meshes_and_removals_are_refused(tmp_path):
    f = tmp_path / "scene.yaml"
    f.write_text("world:\n  collision_objects:\n    - id: mug\n      meshes: [{vertices: []}]\n"
                 "      primitives: [{type: box, dimensions: [0.1, 0.1, 0.1]}]\n"
                 "      primitive_poses: [{position: [0, 0, 0], orientation: [0, 0, 0, 1]}]\n"
                 "      operation: 1\n")
    with pytest.raises(InputError) as err:
        scene_objects(load_yaml(f))
    text = str(err.value)
    assert "scene.yaml:7:7: world.collision_objects[0].operation: only ADD (0) objects are supported, got 1" in text
    assert "scene.yaml:3:7: world.collision_objects[0]: meshes and planes are not supported" in text
