"""The executive: ticking, the world clock, breakpoints, the tick log and its replay, the CLI."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import py_trees
import pytest

from bt_manip.cli import run as cli_run
from bt_manip.commands.tree_cmds import StepSession
from bt_manip.executive import Executive, ExecutiveError, read_log, replay, summarise

S, F, R = py_trees.common.Status.SUCCESS, py_trees.common.Status.FAILURE, py_trees.common.Status.RUNNING
TREES = Path(__file__).resolve().parent / "fixtures" / "trees" / "valid"
PNP = TREES / "pick_and_place.yaml"


class FakeClock:
    def __init__(self) -> None:
        self.time = 0.0
        self.steps = 0

    def step(self) -> None:
        self.steps += 1
        self.time = self.steps * 0.1


class FakeServices:
    def __init__(self) -> None:
        self.clock = FakeClock()


def test_run_to_completion_and_blackboard() -> None:
    ex = Executive(PNP)
    assert ex.status == py_trees.common.Status.INVALID
    assert ex.run() == S
    assert ex.tick_count == 4 and ex.finished
    assert ex.get("held") == "good" and ex.get("missing", 5) == 5
    assert ex.time is None


def test_run_max_ticks_and_inputs() -> None:
    ex = Executive(PNP, inputs={"objects": ["bad", "worse"]})
    assert ex.run(max_ticks=2) == R and ex.tick_count == 2
    assert ex.run() == F
    assert ex.nodes[ex.find("try_candidates")[0].index].behaviour.feedback_message == "no candidates left"


def test_clock_steps_once_per_tick_and_log_times(tmp_path: Path) -> None:
    services = FakeServices()
    log = tmp_path / "run.jsonl"
    with Executive(PNP, services=services, log_path=log) as ex:  # type: ignore[arg-type]
        ex.run()
    assert services.clock.steps == 4
    tl = read_log(log)
    assert [t["time"] for t in tl.ticks] == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert [t["status"] for t in tl.ticks] == ["RUNNING", "RUNNING", "RUNNING", "SUCCESS"]


def test_tick_log_records(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    with Executive(PNP, log_path=log) as ex:
        ex.run()
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    header = lines[0]
    assert header["type"] == "header" and header["tree"] == "pick_and_place"
    assert [n["name"] for n in header["nodes"]][:4] == ["task", "pickup", "pick", "try_candidates"]
    assert header["blackboard"]["objects"] == ["bad", "good", "other"]
    t2 = lines[2]
    assert t2["tick"] == 2
    changes = {c["name"]: (c["status"], c["feedback"]) for c in t2["changes"]}
    assert changes["check"] == ("FAILURE", "'bad' != 'good'")
    assert changes["try_candidates"] == ("RUNNING", "trying candidate 2/3")
    assert "task" not in changes  # unchanged nodes are not repeated
    assert {"key": "pickup/candidate", "value": "good"} in t2["writes"]
    last = lines[-1]
    assert {"key": "held", "value": "good"} in last["writes"]


def test_replay_equals_live_run(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    live = []
    with Executive(PNP, log_path=log) as ex:
        while not ex.finished:
            ex.tick()
            live.append(ex.heading() + "\n" + ex.render())
    assert replay(log) == live
    assert replay(log, tick=2) == [live[1]]
    with pytest.raises(ExecutiveError, match="no tick 9; the log has ticks 1..4"):
        replay(log, tick=9)


def test_breakpoint_before_pauses_mid_tick_and_continue_resumes(tmp_path: Path) -> None:
    log = tmp_path / "bp.jsonl"
    ex = Executive(PNP, log_path=log)
    [info] = ex.add_breakpoint("check")
    assert info.path.endswith("attempt_seq/check")
    assert ex.run() == R
    assert ex.paused is not None and ex.paused.when == "before" and ex.paused.node.name == "check"
    assert ex.tick_count == 2
    check = info.behaviour
    assert check.status == py_trees.common.Status.INVALID  # not ticked yet
    assert ex.find("approach")[0].behaviour.status == S  # its sibling before it was
    assert ex.continue_() == R and ex.paused is not None and ex.tick_count == 4  # check's next tick
    ex.remove_breakpoint("check")
    assert ex.continue_() == S and ex.paused is None
    ex.close()
    # the log has one record per completed tick, as without the breakpoint
    assert [t["tick"] for t in read_log(log).ticks] == [1, 2, 3, 4]
    plain = tmp_path / "plain.jsonl"
    with Executive(PNP, log_path=plain) as ex2:
        ex2.run()
    assert replay(log) == replay(plain)


def test_breakpoint_on_status_change() -> None:
    ex = Executive(PNP)
    ex.add_breakpoint("holding", "change")
    ex.run()
    p = ex.paused
    assert p is not None and (p.when, p.old, p.new) == ("change", py_trees.common.Status.INVALID, S)
    assert p.describe() == "paused: 'task/holding' (CheckBlackboard) changed INVALID -> SUCCESS"
    assert ex.status == R  # the root has not finished its tick yet
    assert ex.tick() == S and ex.finished


def test_breakpoint_errors() -> None:
    ex = Executive(PNP)
    with pytest.raises(ExecutiveError, match="no node named 'chek' \\(did you mean 'check'\\?\\)"):
        ex.add_breakpoint("chek")
    with pytest.raises(ExecutiveError, match="breakpoint mode must be one of before, change"):
        ex.add_breakpoint("check", "after")


def test_summarise() -> None:
    assert summarise([1, 2]) == [1, 2]
    assert summarise(list(range(10))) == "list of 10 int"
    assert summarise("x" * 300).endswith("...") and len(summarise("x" * 300)) == 120
    assert summarise(S) == "SUCCESS"


SESSION = """break check
continue
tree
bb held
bb

frobnicate
break nothing
clear check
continue
quit
"""


def test_step_session_in_process() -> None:
    ex = Executive(PNP, keep_log=True)
    out = io.StringIO()
    assert StepSession(ex, io.StringIO(SESSION), out).run() == 0
    text = out.getvalue()
    assert "breakpoint (before) at 'task/pickup/pick/try_candidates/attempt/attempt_seq/check' (CheckBlackboard)" in text
    assert "tick 2 (in progress): paused before 'task/pickup/pick/try_candidates/attempt/attempt_seq/check'" in text
    assert "--> check (CheckBlackboard) [-]  <B>" in text  # `tree` marks the breakpoint
    assert "'held' is not set" in text  # bb KEY before it is written
    assert "pickup/candidate = bad" in text  # bb lists the whole blackboard
    assert "unknown command 'frobnicate'" in text
    assert "no node named 'nothing'" in text
    assert "cleared 1 breakpoint(s)" in text
    assert "tree finished: SUCCESS" in text
    # Enter repeats the last tick/continue: on to check's next tick
    assert "> continue\ntick 4 (in progress): paused before" in text


def test_step_session_output_matches_replay(tmp_path: Path) -> None:
    log = tmp_path / "step.jsonl"
    ex = Executive(PNP, log_path=log, keep_log=True)
    out = io.StringIO()
    StepSession(ex, io.StringIO("tick\n\ntick 2\nlog\nquit\n"), out).run()
    ex.close()
    for block in replay(log):
        assert block in out.getvalue()
    assert out.getvalue().count('"type": "tick"') == 4


def test_step_subprocess_through_stdin() -> None:
    proc = subprocess.run([sys.executable, "-m", "bt_manip", "step", str(PNP)], input=SESSION, text=True,
                          capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "paused before 'task/pickup/pick/try_candidates/attempt/attempt_seq/check'" in proc.stdout
    assert "pickup/total = 3" in proc.stdout
    assert "tree finished: SUCCESS" in proc.stdout


def test_cli_step_refuses_invalid_tree_and_scene(capsys: pytest.CaptureFixture[str]) -> None:
    bad = TREES.parent / "invalid" / "unknown_port.yaml"
    assert cli_run(["step", str(bad)]) == 2
    assert "unknown port 'tick' of Wait" in capsys.readouterr().err
    assert cli_run(["step", str(PNP), "--scene", "no_such_scene.yaml"]) == 2
    err = capsys.readouterr().err
    assert "no_such_scene.yaml" in err and "Traceback" not in err


def test_cli_nodes_show_replay(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                               monkeypatch: pytest.MonkeyPatch) -> None:
    assert cli_run(["nodes", "--json"]) == 0
    manifest = json.loads(capsys.readouterr().out)
    assert {"type", "kind", "description", "ports"} <= set(manifest[0])
    assert cli_run(["nodes"]) == 0
    assert "TryEach [decorator]: Ticks its child once per item" in capsys.readouterr().out
    assert cli_run(["show", str(PNP), "--format", "ascii"]) == 0
    shown = capsys.readouterr().out
    assert shown.splitlines()[0] == "{-} task (Sequence)"
    assert "            -^- try_candidates (TryEach)" in shown
    assert cli_run(["show", str(PNP), "--format", "dot"]) == 0
    assert "digraph" in capsys.readouterr().out
    monkeypatch.setattr("shutil.which", lambda name: None)
    assert cli_run(["show", str(PNP), "--format", "png", "--out", str(tmp_path / "t.png")]) == 2
    assert "install graphviz" in capsys.readouterr().err
    log = tmp_path / "r.jsonl"
    with Executive(PNP, log_path=log) as ex:
        ex.run()
    assert cli_run(["replay", str(log), "--tick", "4"]) == 0
    assert capsys.readouterr().out.startswith("tick 4: SUCCESS\n{-} task (Sequence) [\u2713]")


def test_make_executive_goal_file(tmp_path: Path) -> None:
    from bt_manip.commands._common import make_executive

    tree = tmp_path / "t.yaml"
    tree.write_text("inputs: {pickup: {type: PickupGoal, required: true}}\n"
                    "root: {CheckBlackboard: {key: $pickup.arm_name, value: left}}\n")
    goal = tmp_path / "g.yaml"
    goal.write_text("arm_name: left\n")
    ex = make_executive(str(tree), goal=str(goal))
    assert ex.run() == S
    goal.write_text("arm_nam: left\n")
    with pytest.raises(Exception, match="unknown field 'arm_nam' of PickupGoal"):
        make_executive(str(tree), goal=str(goal))


def test_node_error_during_step_is_reported_and_session_goes_on(tmp_path: Path) -> None:
    tree = tmp_path / "t.yaml"
    tree.write_text("inputs: {d: {type: any, default: {a: 1}}}\n"
                    "root: {CheckBlackboard: {key: $d.b, value: 1}}\n")
    ex = Executive(tree)
    out = io.StringIO()
    StepSession(ex, io.StringIO("tick\nbb\nquit\n"), out).run()
    assert "error during tick 1: node 'CheckBlackboard' raised PortError: CheckBlackboard: input 'key' reads $d.b: no item 'b' in dict" in out.getvalue()
    assert "d = {'a': 1}" in out.getvalue()
