"""Robustness: the YAML loader's limits, port value ranges, exceptions inside nodes as failures, the
failure that decided a run, output paths and flags checked before the world starts."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest
from py_trees.common import Status

from bt_manip.cli import run
from bt_manip.errors import InputError, TreeError
from bt_manip.executive import Executive, read_log
from bt_manip.language import loads_tree
from bt_manip.yamlio import MAX_DEPTH, Checker, load_yaml, parse_yaml

ROOT = Path(__file__).resolve().parent.parent
GOAL = ROOT / "config" / "goals" / "pickup_box1.yaml"


# --------------------------------------------------------------------------- YAML loader
@pytest.mark.parametrize("text, value", [("1e-6", 1e-6), ("1.0e12", 1e12), ("1e30", 1e30), ("-2E+3", -2000.0),
                                         (".5", 0.5), ("3", 3), ("1_000", 1000), ("1e", "1e")])
def test_numbers_follow_yaml_1_2(text: str, value: object) -> None:
    got = parse_yaml(f"a: {text}\n", "f.yaml").data["a"]
    assert got == value and type(got) is type(value)


def test_alias_bomb_is_refused_before_it_is_expanded() -> None:
    lines = ["a: &a [x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):
        prev, cur = chr(96 + i), chr(97 + i)
        lines.append(f"{cur}: &{cur} [" + ", ".join([f"*{prev}"] * 9) + "]")
    with pytest.raises(InputError, match=r"b.yaml:\d+:\d+: the document expands to more than 200000 values"):
        parse_yaml("\n".join(lines) + "\n", "b.yaml")


@pytest.mark.parametrize("text", ["a: " + "[" * 300 + "]" * 300, "a:\n" + "".join("  " * i + f"k{i}:\n"
                                                                              for i in range(1, 200)) + "  " * 200 + "x"])
def test_deep_nesting_is_a_located_error(text: str) -> None:
    with pytest.raises(InputError, match=rf"d.yaml:\d+:\d+: nesting deeper than {MAX_DEPTH} levels"):
        parse_yaml(text, "d.yaml")


def test_non_utf8_bytes_are_located(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_bytes(b"a: 1\nname: caf\xe9\n")
    with pytest.raises(InputError, match=r"s.yaml:2:10: byte 0xe9 is not UTF-8 text"):
        load_yaml(f)
    with pytest.raises(InputError, match=r"x.yaml:1:4: character U\+0000 is not allowed"):
        parse_yaml("a: \x00\n", "x.yaml")


@pytest.mark.parametrize("text", ["a: .nan", "a: .inf", "a: -.inf"])
def test_checker_refuses_non_finite_numbers(text: str) -> None:
    doc = parse_yaml(text, "f.yaml")
    c = Checker(doc)
    assert c.number(doc.data["a"], ("a",)) is None
    assert "f.yaml:1:1: a: expected a finite number" in str(c.problems[0])


# --------------------------------------------------------------------------- port values
@pytest.mark.parametrize("node, message", [
    ("Wait: {ticks: -5}", "port 'ticks' of Wait (int): must be at least 0, got -5"),
    ("Timeout: {duration: .inf, child: Success}", "port 'duration' of Timeout (float): expected a finite number"),
    ("Timeout: {duration: -1, child: Success}", "must be at least 0.0, got -1"),
    ("Retry: {num_failures: .nan, child: Success}", "port 'num_failures' of Retry (int): expected an integer"),
    ("Retry: {num_failures: 0, child: Success}", "must be at least 1, got 0"),
    ("InterpolatedMove: {goal: $g}", "InterpolatedMove needs 'translation' (a GripperTranslation) or 'along'"),
])
def test_port_values_out_of_range_are_refused(node: str, message: str) -> None:
    with pytest.raises(TreeError) as exc:
        loads_tree(f"inputs: {{g: {{type: PickupGoal, required: true}}}}\nroot:\n  {node}\n", "t.yaml")
    assert message in str(exc.value), str(exc.value)


# --------------------------------------------------------------------------- exceptions inside nodes
RAISES = """
inputs: {d: {type: any, default: {a: 1}}}
root:
  Selector:
    children:
      - CheckBlackboard: {name: bad, key: $d.b, value: 1}
      - Success: {name: fallback}
"""


def test_a_node_that_raises_fails_with_code_error_and_the_tree_goes_on(tmp_path: Path) -> None:
    log = tmp_path / "t.jsonl"
    with Executive(loads_tree(RAISES, "t.yaml"), log_path=log) as ex:
        assert ex.run() is Status.SUCCESS  # the selector went on to its next child
        assert [e.failure.code for e in ex.errors] == ["ERROR"]
        err = ex.errors[0]
        assert err.failure.path == "Selector/bad" and err.failure.tick == 1
        assert err.failure.message == "PortError: bad: input 'key' reads $d.b: no item 'b' in dict"
        assert "Traceback" in err.traceback
    records = [json.loads(line) for line in log.read_text().splitlines()]
    error = next(r for r in records if r["type"] == "error")
    assert error["path"] == "Selector/bad" and error["error"] == "PortError" and "Traceback" in error["traceback"]
    assert len(read_log(log).ticks) == 1


def test_the_deciding_failure_is_named() -> None:
    text = """
root:
  Sequence:
    children:
      - Success
      - Selector:
          name: choose
          children:
            - Failure: {name: first}
            - Inverter: {name: second, child: {Success: {name: inner}}}
"""
    with Executive(loads_tree(text, "t.yaml")) as ex:
        assert ex.run() is Status.FAILURE
        f = ex.failure()
    assert f is not None and (f.path, f.code, f.tick) == ("Sequence/choose/second", "FAILURE", 1)


def test_run_with_a_raising_node_writes_the_result_and_exits_1(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    tree = tmp_path / "t.yaml"
    tree.write_text("inputs: {pickup: {type: PickupGoal, required: true}}\n"
                    "outputs: {n: {type: int}}\n"
                    "root:\n  Sequence:\n    children:\n      - SetBlackboard: {key: $n, value: 7}\n"
                    "      - MoveArmTo: {name: bad_move, joints: hello}\n")
    out = tmp_path / "r.json"
    assert run(["--debug", "run", str(tree), "--scene", "tabletop", "--goal", str(GOAL), "--json", str(out)]) == 1
    result = json.loads(out.read_text())
    assert result["status"] == "FAILURE"
    assert result["failure"] == {"node": "bad_move", "path": "Sequence/bad_move", "type": "MoveArmTo",
                                 "code": "ERROR", "tick": 1,
                                 "message": "ValueError: could not convert string to float: 'hello'"}
    assert result["outputs"] == {"n": 7}
    cap = capsys.readouterr()
    assert "failure: ERROR at 'Sequence/bad_move' (tick 1): ValueError" in cap.out
    assert "Traceback" in cap.err  # --debug only
    assert run(["run", str(tree), "--scene", "tabletop", "--goal", str(GOAL)]) == 1
    assert "Traceback" not in capsys.readouterr().err


# --------------------------------------------------------------------------- arguments checked first
@pytest.mark.parametrize("flags, message", [
    (["--seed", "-5"], "argument --seed: must be at least 0, got -5"),
    (["--max-ticks", "0"], "argument --max-ticks: must be at least 1, got 0"),
    (["--json", "{tmp}"], "is a directory; give a file name to write"),
    (["--log", "{tmp}/file/x.jsonl"], "cannot write here"),
])
def test_bad_flags_and_output_paths_exit_2_before_the_world_starts(tmp_path: Path, flags: list[str], message: str,
                                                                   capsys: pytest.CaptureFixture[str],
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "file").write_text("")
    import bt_manip.api

    def no_world(*a: object, **k: object) -> None:
        raise AssertionError("the world was opened")

    monkeypatch.setattr(bt_manip.api, "open_task", no_world)
    argv = ["run", "pickup", "--scene", "tabletop", "--goal", str(GOAL), *[f.format(tmp=tmp_path) for f in flags]]
    assert run(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


# --------------------------------------------------------------------------- the tick log survives a kill
def test_replay_of_a_torn_log_replays_the_complete_ticks_and_warns(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "t.jsonl"
    with Executive(loads_tree("root: {Wait: {ticks: 4}}\n", "t.yaml"), log_path=log) as ex:
        ex.run()
    text = log.read_text()
    assert text.count("\n") == 6  # header + 5 ticks, each written whole
    torn = tmp_path / "torn.jsonl"
    torn.write_text(text[: len(text) - 20])  # killed while writing the last tick
    assert run(["replay", str(torn), "--tick", "4"]) == 0
    cap = capsys.readouterr()
    assert cap.out.startswith("tick 4: RUNNING")
    assert "torn.jsonl:6: the last line is incomplete" in cap.err and "replaying the 4 complete tick(s)" in cap.err
    assert run(["replay", str(torn), "--tick", "5"]) == 2
    assert "no tick 5; the log has ticks 1..4" in capsys.readouterr().err


@pytest.mark.parametrize("content, message", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\xff", "t.jsonl:1: not a tick log (byte 0x89 is not UTF-8 text)"),
    (b"hello\nworld\n", "t.jsonl:1: not a tick log (not a JSON line"),
    (b'{"type": "tick", "tick": 1}\n', "t.jsonl:1: not a tick log (a tick record before the header)"),
    (b'{"type": "header", "nodes": [1]}\n', "not a tick log (a header without a valid node table)"),
    (b"[1, 2]\n", "not a tick log (expected a JSON object per line)"),
    (b"", "not a tick log (no header record)"),
])
def test_replay_of_a_file_that_is_not_a_log_exits_2(tmp_path: Path, content: bytes, message: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "t.jsonl"
    f.write_bytes(content)
    assert run(["replay", str(f)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


# --------------------------------------------------------------------------- check before acting
SCENE_OUT_OF_VIEW = ROOT / "tests" / "fixtures" / "scenes" / "pickup" / "out_of_view.yaml"


@pytest.mark.parametrize("goal, message", [
    ("pickup: {target: box1, max_contact_force: -40}", "pickup.max_contact_force: must not be negative, got -40"),
    ("pickup: {target: box1, lift: {direction: [0, 0, 1], desired_distance: .inf}}",
     "pickup.lift.desired_distance: expected a finite number, got inf"),
    ("pickup: {target: boxx}", "pickup.target: scene 'tabletop' has no object 'boxx' (did you mean 'box1'?)"),
    ("pickup: {target: box1, collision_support_surface_name: shelf}", "has no surface 'shelf'"),
    ("pickup: {target: box1}\nplace: {locations: []}", "place.locations: expected a non-empty list of locations"),
    ("pickup: {target: box1}\nplace: {locations: [{xy: [0.4, 0.1], yaw: .nan}]}",
     "place.locations[0].yaw: expected a finite number, got nan"),
    ("pickup: {target: box1}\nplace: {region: {surface: shelf}}",
     "place.region.surface: scene 'tabletop' has no surface 'shelf'; surfaces: 'box1', 'table'"),
    ("place: {locations: [{xy: [0.4, 0.1]}]}", "the goal gives no 'pickup' section, which tree"),
    ("pickup: {target: box1}\ninputs: {sead: 3}", "inputs.sead: tree trees/pick_and_place.yaml has no input 'sead'"),
])
def test_a_bad_goal_for_the_tree_and_scene_exits_2_before_the_world_opens(
        tmp_path: Path, goal: str, message: str, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    import sim_world.backend

    g = tmp_path / "goal.yaml"
    g.write_text(goal + "\n")
    monkeypatch.setattr(sim_world.backend, "SimWorld", None)  # opening a world would raise a TypeError
    tree = "trees/pick_and_place.yaml"
    assert run(["run", str(ROOT / tree), "--scene", "tabletop", "--goal", str(g)]) == 2
    err = capsys.readouterr().err
    assert message.replace("trees/", f"{ROOT}/trees/") in err and str(g) in err, err
    assert run(["validate", str(ROOT / tree), "--scene", "tabletop", "--goal", str(g)]) == 2
    assert message.replace("trees/", f"{ROOT}/trees/") in capsys.readouterr().err


def test_validate_takes_scenes_and_goals_on_their_own(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "s.yaml"
    scene.write_text("robot: panda\ntable: {center: [0.5, 0], size: [0.8, 1.2], top_z: 0}\n"
                     "objects:\n  - {name: b, shape: box, size: [0.05, 0.05, 0.1], xy: [.nan, 0], mass: .inf}\n")
    goal = tmp_path / "g.yaml"
    goal.write_text("pickup: {target: b, max_contact_force: -1}\n")
    good = [str(ROOT / "sim_world" / "scenes" / "clutter.yaml"), str(GOAL)]
    assert run(["validate", *good]) == 0
    assert capsys.readouterr().out.count(": ok") == 2
    assert run(["validate", str(scene), str(goal)]) == 2
    err = capsys.readouterr().err
    assert f"{scene}:4:" in err and "objects[0].xy[0]: expected a finite number, got nan" in err
    assert "objects[0].mass: expected a finite number, got inf" in err
    assert f"{goal}:1:21: pickup.max_contact_force: must not be negative" in err


def test_a_target_perception_does_not_see_is_a_failure_result(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    assert run(["run", "pickup", "--scene", str(SCENE_OUT_OF_VIEW), "--goal", str(GOAL), "--json", str(out)]) == 1
    result = json.loads(out.read_text())
    assert result["status"] == "FAILURE" and result["perceived"] == ["box2"]
    assert result["failure"]["code"] == "TARGET_NOT_PERCEIVED"
    assert "perception saw no object 'box1'" in result["failure"]["message"]
    assert "failure: TARGET_NOT_PERCEIVED" in capsys.readouterr().out


# --------------------------------------------------------------------------- real processes: signals, pipes
def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "bt_manip", *args]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


WAIT_FOREVER = "inputs: {pickup: {type: PickupGoal, required: true}}\nroot: {Wait: {ticks: 100000000}}\n"


def _check_interrupted(out: Path, log: Path, name: str, stdout: str) -> None:
    result = json.loads(out.read_text())
    assert result["status"] == "INTERRUPTED" and result["interrupted_by"] == name
    assert result["ticks"] >= 2
    assert "status: INTERRUPTED" in stdout
    assert log.read_text().endswith("\n")  # every record whole: the log was flushed and closed
    assert len(read_log(log).ticks) >= 2


def _ticking(log: Path, alive: Any) -> None:
    """Wait until the run logs ticks (polling, not a time budget)."""
    while alive() and not (log.exists() and log.read_text().count('"type": "tick"') >= 2):
        threading.Event().wait(0.02)


def test_sigint_stops_a_real_run_writes_the_result_and_closes_the_log(tmp_path: Path) -> None:
    out, log, tree = tmp_path / "r.json", tmp_path / "t.jsonl", tmp_path / "t.yaml"
    tree.write_text(WAIT_FOREVER)  # ticks until stopped (Wait counts ticks: no wall clock)
    proc = subprocess.Popen(_cli("run", str(tree), "--scene", "tabletop", "--goal", str(GOAL), "--json", str(out),
                                 "--log", str(log)), env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        _ticking(log, lambda: proc.poll() is None)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    _check_interrupted(out, log, "SIGINT", stdout)


def test_sigterm_stops_the_run_in_process(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, log, tree = tmp_path / "r.json", tmp_path / "t.jsonl", tmp_path / "t.yaml"
    tree.write_text(WAIT_FOREVER)
    done = threading.Event()

    def killer() -> None:
        _ticking(log, lambda: not done.is_set())
        if not done.is_set():
            os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=killer)
    thread.start()
    try:
        code = run(["run", str(tree), "--scene", "tabletop", "--goal", str(GOAL), "--json", str(out), "--log", str(log)])
    finally:
        done.set()
        thread.join()
    assert code == 143
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handlers are restored
    _check_interrupted(out, log, "SIGTERM", capsys.readouterr().out)


def test_show_into_a_closed_pipe_ends_quietly() -> None:
    proc = subprocess.run(f"{shlex.join(_cli('show', 'trees/pick_and_place.yaml'))} | head -1", shell=True,
                          cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=120)
    assert proc.stdout.count("\n") == 1
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr


# --------------------------------------------------------------------------- list indexing in references
INDEXED = """
inputs:
  names: {type: 'list[str]', default: [a, b]}
  goals: {type: 'list[PickupGoal]', default: []}
  n: {type: int, default: 1}
root:
  {node}
"""


@pytest.mark.parametrize("node, status", [("CheckBlackboard: {key: '$names[1]', value: b}", Status.SUCCESS),
                                          ("CheckBlackboard: {key: '$names[-2]', value: a}", Status.SUCCESS),
                                          ("CheckBlackboard: {key: '$names[0]', value: b}", Status.FAILURE)])
def test_a_reference_reads_a_list_element(node: str, status: Status) -> None:
    with Executive(loads_tree(INDEXED.replace("{node}", node), "t.yaml")) as ex:
        assert ex.run() is status and not ex.errors


@pytest.mark.parametrize("node, message", [
    ("MakePickupResult: {goal: '$names[0]', result: $r}", "$names[0] holds str but the port takes PickupGoal"),
    ("CheckBlackboard: {key: '$n[0]', value: 1}", "$n[0]: cannot index int with [0] (not a list)"),
    ("CheckBlackboard: {key: '$goals[0].targt', value: 1}", "$goals[0].targt: no field 'targt' in PickupGoal"),
    ("CheckBlackboard: {key: '$names[x]', value: 1}", "bad blackboard reference '$names[x]'"),
])
def test_list_references_are_type_checked_at_load_time(node: str, message: str) -> None:
    with pytest.raises(TreeError) as exc:
        loads_tree(INDEXED.replace("{node}", node), "t.yaml")
    assert message in str(exc.value), str(exc.value)


def test_an_index_past_the_end_fails_the_node_with_code_error() -> None:
    with Executive(loads_tree(INDEXED.replace("{node}", "CheckBlackboard: {key: '$names[5]', value: a}"),
                              "t.yaml")) as ex:
        assert ex.run() is Status.FAILURE
        f = ex.failure()
    assert f is not None and f.code == "ERROR" and "index [5] out of range: the list has 2 item(s)" in f.message


def test_make_pickup_goal_takes_an_object_by_name_or_as_seen() -> None:
    from bt_manip.api import open_task

    tree = """
root:
  Sequence:
    children:
      - ListObjects: {objects: $objects, names: $names}
      - MakePickupGoal: {name: by_name, object: '$names[0]', goal: $by_name}
      - MakePickupGoal: {name: as_seen, object: '$objects[0]', goal: $as_seen}
"""
    with open_task(loads_tree(tree, "t.yaml"), "tabletop") as task:
        assert task.executive.run(max_ticks=5) is Status.SUCCESS, task.executive.failure()
        by_name, as_seen = task.executive.get("by_name"), task.executive.get("as_seen")
    assert by_name.collision_object_name == as_seen.collision_object_name == "box1"
    assert by_name.target.cluster.points  # what perception saw, not a bare name


@pytest.mark.slow
@pytest.mark.parametrize("yaw", [0.0, 1.0])
def test_a_place_yaw_turns_the_perceived_frame(yaw: float) -> None:
    """The documented frame of a place location's yaw: an elongated box (x along its longer side, as
    perception fits it) ends at the asked yaw, up to the box's 180-degree symmetry."""
    import math

    from bt_manip import api
    from bt_manip.services.place_locations import yaw_of

    goal = {"pickup": {"target": "bar", "allow_gripper_support_collision": True,
                       "lift": {"direction": [0, 0, 1], "desired_distance": 0.1, "min_distance": 0.05}},
            "place": {"locations": [{"xy": [0.45, -0.25], "yaw": yaw}]}}
    scene = ROOT / "tests" / "fixtures" / "scenes" / "pickup" / "elongated.yaml"
    with api.open_task("pick_and_place", scene, goal) as task:
        out = task.run()
    assert out.status is Status.SUCCESS, out.failure
    off = (yaw_of(out.objects["bar"]) - yaw + math.pi / 2) % math.pi - math.pi / 2
    assert abs(math.degrees(off)) < 8.0


def test_the_suite_plans_by_checked_states_in_this_process_and_its_children(monkeypatch: pytest.MonkeyPatch) -> None:
    from bt_manip.errors import ServiceError
    from sim_world import backend

    assert backend._check_options(None)["planner_check_budget"] == 100_000  # tests/conftest.py
    assert backend._check_options({"planner_check_budget": 5})["planner_check_budget"] == 5
    monkeypatch.setenv(backend.CHECK_BUDGET_ENV, "many")
    with pytest.raises(ServiceError, match="expected a positive integer"):
        backend._check_options(None)
