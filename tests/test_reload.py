"""Reloading a task in the same process: ``Task.reload()`` and the stepping session's ``reload``."""

from __future__ import annotations

import argparse
import io
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from bt_manip.api import TREES_DIR, open_task
from bt_manip.commands.tree_cmds import cmd_step
from bt_manip.errors import BtManipError, GoalError, TreeError

ROOT = TREES_DIR.parent
TICKS = 40


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, Path]:
    """Copies of the pickup tree and its goal file, to edit."""
    tree, goal = tmp_path / "pickup.yaml", tmp_path / "goal.yaml"
    shutil.copy(TREES_DIR / "pickup.yaml", tree)
    shutil.copy(ROOT / "config" / "goals" / "pickup_box1.yaml", goal)
    return tree, goal


def ticks(task, n: int = TICKS) -> list[dict]:
    for _ in range(n):
        task.executive.tick()
    return [r for r in task.executive.records if r["type"] == "tick"]


def test_reload_restarts_the_task_on_the_reset_world(files: tuple[Path, Path]) -> None:
    tree, goal = files
    with open_task(tree, "tabletop", goal, seed=2, keep_log=True) as task:
        start = task.session.object_poses()
        first = ticks(task)
        assert task.session.services.clock.time > 0 and task.session.services.executed
        tree.write_text(tree.read_text().replace("name: move_to_pregrasp", "name: go_to_pregrasp"))
        old = task.executive
        task.reload()
        assert task.executive is not old
        assert task.session.services.clock.time == 0.0 and not task.session.services.executed
        assert task.session.object_poses() == start
        assert "go_to_pregrasp" in {n.name for n in task.executive.nodes}
        again = ticks(task)
    # the same ticks as the first time, but for the renamed node
    rename = lambda recs: str(recs).replace("go_to_pregrasp", "move_to_pregrasp")  # noqa: E731
    assert rename(again) == rename(first)


def test_invalid_edits_leave_the_task_usable(files: tuple[Path, Path]) -> None:
    tree, goal = files
    good_tree, good_goal = tree.read_text(), goal.read_text()
    with open_task(tree, "tabletop", goal, seed=0, keep_log=True) as task:
        ticks(task, 5)
        ex, t = task.executive, task.session.services.clock.time
        tree.write_text(good_tree.replace("MoveArmTo:", "MoveArmToo:", 1))
        with pytest.raises(TreeError) as err:
            task.reload()
        line = good_tree[: good_tree.index("MoveArmTo:")].count("\n") + 1
        assert f"{tree}:{line}:" in str(err.value) and "MoveArmToo" in str(err.value)
        tree.write_text(good_tree)
        goal.write_text(good_goal.replace("target: box1", "target: box9"))
        with pytest.raises(GoalError) as err:
            task.reload()
        assert "box9" in str(err.value) and str(goal) in str(err.value)
        goal.write_text(good_goal.replace("target: box1", "target: [box1"))
        with pytest.raises(BtManipError) as err:
            task.reload()
        assert str(goal) in str(err.value)
        # the task goes on where it was, on the same world
        assert task.executive is ex and task.session.services.clock.time == t
        ticks(task, 3)
        assert task.executive.tick_count == 8 and task.session.services.clock.time > t
        goal.write_text(good_goal)
        task.reload()
        assert task.executive.tick_count == 0


class Script(io.StringIO):
    """Standard input that runs an action (an edit of a file) before handing out given lines."""

    def __init__(self, lines: list[str | Callable[[], None]]) -> None:
        super().__init__()
        self.lines = lines

    def readline(self, *args: object) -> str:  # type: ignore[override]
        while self.lines and callable(self.lines[0]):
            self.lines.pop(0)()  # type: ignore[operator]
        return self.lines.pop(0) + "\n" if self.lines else ""  # type: ignore[operator]


def test_step_reload(files: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch,
                     capsys: pytest.CaptureFixture[str]) -> None:
    tree, goal = files
    good = tree.read_text()
    script = Script(["break close_hand", "tick 2",
                     lambda: tree.write_text(good.replace("tree: pickup", "tree: pickup\nbogus: 1")), "reload",
                     "tick",
                     lambda: tree.write_text(good.replace("name: move_to_pregrasp", "name: go_to_pregrasp")), "reload",
                     "tree", "quit"])
    monkeypatch.setattr("sys.stdin", script)
    args = argparse.Namespace(tree=str(tree), scene="tabletop", goal=str(goal), seed=0, log=None, ascii=True)
    assert cmd_step(args) == 0
    out = capsys.readouterr().out
    failed = out.index("reload failed; the task is as it was:")
    line = good[: good.index("tree: pickup")].count("\n") + 2
    assert f"{tree}:{line}:1: bogus" in out[failed:]
    assert "> tick\ntick 3 (t=" in out  # the old task went on: its third tick
    nodes = out[out.index("stepping tree 'pickup' ("):].split("(", 1)[1].split(" ", 1)[0]  # the tree as first loaded
    assert f"reloaded tree 'pickup' ({nodes} nodes) in " in out
    after = out[out.index("reloaded tree"):]
    assert "go_to_pregrasp" in after and "move_to_pregrasp" not in after
    assert "close_hand (" in after and "<B>" in after  # the breakpoint was carried over


def test_step_reload_without_a_scene(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    src = ROOT / "tests" / "fixtures" / "trees" / "valid" / "scripted.yaml"
    tree = tmp_path / "scripted.yaml"
    shutil.copy(src, tree)
    script = Script(["tick", lambda: tree.write_text("tree: [\n"), "reload", lambda: shutil.copy(src, tree),
                     "reload", "quit"])
    monkeypatch.setattr("sys.stdin", script)
    args = argparse.Namespace(tree=str(tree), scene=None, goal=None, seed=0, log=str(tmp_path / "log.jsonl"),
                              ascii=True)
    assert cmd_step(args) == 0
    out = capsys.readouterr().out
    assert "reload failed; the task is as it was:" in out and f"{tree}:" in out
    assert "reloaded tree" in out
    assert (tmp_path / "log.jsonl").read_text().count('"type": "header"') == 1  # the log started again


def test_reload_with_a_fault_table(files: tuple[Path, Path], tmp_path: Path) -> None:
    from bt_manip.faults import FaultError, ServiceProxy

    tree, goal = files
    table = tmp_path / "faults.yaml"
    good = ("faults:\n  - {service: motion_planner, call: 1, fail: true}\n"
            "  - {service: perception, bias: {position: [0.01, 0.0, 0.0], yaw: 0.05}}\n")
    table.write_text(good)
    with open_task(tree, "tabletop", goal, seed=1, keep_log=True, faults=table) as task:
        first = ticks(task)
        fired = task.outcome().faults_injected
        assert fired
        old_perception = task.session.services.perception.inner
        table.write_text(good + "  - {node: move_to_pregrasp_typo, status: FAILURE}\n")
        with pytest.raises(FaultError) as err:
            task.reload()
        assert f"{table}:4:" in str(err.value) and "move_to_pregrasp" in str(err.value)  # located, suggested
        assert task.session.services.perception.inner is old_perception  # untouched
        table.write_text(good)
        task.reload()
        s = task.session.services
        assert isinstance(s.perception, ServiceProxy) and s.perception.inner is not old_perception
        assert not isinstance(s.perception.inner, ServiceProxy)  # wrapped once, not twice
        assert ticks(task) == first
        assert task.outcome().faults_injected == fired


def test_step_view_follows_a_reload(monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    import json
    import urllib.request

    import bt_manip.viewer.server as server

    seen: dict[str, object] = {}

    class Recording(server.Viewer):  # what the page reads just before the session's viewer closes
        def __exit__(self, *exc: object) -> None:
            with urllib.request.urlopen(self.url + "api/records?since=0", timeout=10) as r:
                seen["data"] = json.loads(r.read())
            super().__exit__(*exc)

    monkeypatch.setattr(server, "Viewer", Recording)
    tree = ROOT / "tests" / "fixtures" / "trees" / "valid" / "pick_and_place.yaml"  # reloaded unchanged
    monkeypatch.setattr("sys.stdin", io.StringIO("tick 3\nreload\ntick\nquit\n"))
    args = argparse.Namespace(tree=str(tree), scene=None, goal=None, seed=0, log=None, ascii=True,
                              view="127.0.0.1:0")
    assert cmd_step(args) == 0
    assert "reloaded tree" in capsys.readouterr().out
    data = seen["data"]
    assert isinstance(data, dict)
    assert [r["tick"] for r in data["records"] if r["type"] == "tick"] == [1]  # the restarted task's
    assert data["status"]["tick"] == 1
