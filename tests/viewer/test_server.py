"""The viewer's server: records, static files, loopback by default, step commands from the page and
the terminal in one stepping session, and the CLI's errors."""

from __future__ import annotations

import io
import json
import os
import threading
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from bt_manip.cli import run
from bt_manip.commands.tree_cmds import StepSession
from bt_manip.executive import Executive
from bt_manip.viewer.server import LiveSource, PageInput, Source, Viewer, ViewerError, log_records, parse_address

VALID = Path(__file__).resolve().parents[1] / "fixtures" / "trees" / "valid"


def get(url: str) -> Any:
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read()) if r.headers["Content-Type"] == "application/json" else r.read()


def post(url: str, command: str) -> tuple[int, Any]:
    req = urllib.request.Request(url + "api/command", json.dumps({"command": command}).encode(),
                                 {"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def test_replay_serves_the_records_and_the_page(pickup_log: Path) -> None:
    records = log_records(pickup_log)
    with Viewer(Source(records), port=0) as v:
        assert v.url.startswith("http://127.0.0.1:")
        info = get(v.url + "api/info")
        assert info["mode"] == "replay" and "GraspResultCode.GRASP_IN_COLLISION" in info["codes"]
        data = get(v.url + "api/records?since=0")
        assert data["next"] == len(records) and data["status"]["finished"]
        assert [r["type"] for r in data["records"][:2]] == ["header", "scene"]
        assert get(v.url + f"api/records?since={len(records) - 1}")["records"] == records[-1:]
        page = get(v.url).decode()
        assert 'src="/static/viewer.js"' in page and "http" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "")
        assert get(v.url + "static/three.module.min.js")[:200]
        for bad in ("static/../server.py", "static/record.py", "nothing"):
            with pytest.raises(urllib.error.HTTPError) as err:
                get(v.url + bad)
            assert err.value.code == 404
        code, body = post(v.url, "tick")
        assert code == 409 and "step --view" in body["error"]


def test_page_and_terminal_step_one_session() -> None:
    ex = Executive(str(VALID / "pick_and_place.yaml"), keep_log=True)
    source = LiveSource(ex, stepping=True)
    r, w = os.pipe()
    terminal = os.fdopen(r, "r")
    out = io.StringIO()
    with Viewer(source, port=0) as v:
        session = StepSession(ex, PageInput(terminal, source), out)  # type: ignore[arg-type]
        thread = threading.Thread(target=session.run, daemon=True)
        thread.start()
        assert post(v.url, "tick 2") == (200, {"ok": True, "command": "tick 2"})
        os.write(w, b"tick\n")  # the terminal
        assert post(v.url, "break accept")[0] == 200
        assert post(v.url, "bb")[0] == 409  # only step commands from the page
        assert post(v.url, "continue")[0] == 200
        os.write(w, b"quit\n")
        thread.join(timeout=30)
        assert not thread.is_alive()
        data = get(v.url + "api/records?since=0")
    ticks = [rec for rec in data["records"] if rec["type"] == "tick"]
    assert [t["tick"] for t in ticks][:3] == [1, 2, 3]
    assert data["status"]["breakpoints"] == ["task/pickup/pick/try_candidates/attempt/attempt_seq/accept"]
    assert data["status"]["paused"] and "accept" in data["status"]["paused"]
    text = out.getvalue()
    assert "> tick 2" in text and "> tick" in text and "breakpoint (before)" in text and "paused before" in text
    ex.close()


def test_addresses_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert parse_address("127.0.0.1:9000") == ("127.0.0.1", 9000)
    assert parse_address(":0") == ("127.0.0.1", 0) and parse_address("localhost") == ("localhost", 8080)
    with pytest.raises(ViewerError, match="expected HOST:PORT"):
        parse_address("host:port")
    with Viewer(Source([]), port=0) as v:
        port = int(v.url.rsplit(":", 1)[1].strip("/"))
        with pytest.raises(ViewerError, match="choose another --port"):
            Viewer(Source([]), port=port)
    assert run(["view", str(tmp_path / "missing.jsonl")]) == 2
    assert "cannot read tick log" in capsys.readouterr().err


def test_run_view_serves_the_live_run(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import bt_manip.viewer.server as server

    seen: dict[str, Any] = {}

    def after_run(viewer: Viewer) -> None:  # instead of waiting for Ctrl-C: what the page would read now
        seen["info"] = get(viewer.url + "api/info")
        seen["data"] = get(viewer.url + "api/records?since=0")

    monkeypatch.setattr(server, "wait_for_interrupt", after_run)
    goal = Path(__file__).resolve().parents[2] / "config" / "goals" / "pickup_box1.yaml"
    assert run(["run", "pickup", "--scene", "tabletop", "--goal", str(goal), "--view", "127.0.0.1:0"]) == 0
    out = capsys.readouterr().out
    assert "viewer at http://127.0.0.1:" in out and "status: SUCCESS" in out
    assert seen["info"]["mode"] == "live"
    records, status = seen["data"]["records"], seen["data"]["status"]
    assert status["finished"] and [r["type"] for r in records[:2]] == ["header", "scene"]
    assert records[-1]["type"] == "tick" and records[-1]["status"] == "SUCCESS" and "world" in records[-1]


def test_step_view_cli_runs_the_terminal_commands(monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("tick 2\nbreak accept\ncontinue\nquit\n"))
    assert run(["step", str(VALID / "pick_and_place.yaml"), "--view", "127.0.0.1:0"]) == 0
    out = capsys.readouterr().out
    assert "viewer at http://127.0.0.1:" in out and "> tick 2" in out and "tick 2: RUNNING" in out
    assert "paused before 'task/pickup/pick/try_candidates/attempt/attempt_seq/accept'" in out
