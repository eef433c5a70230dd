"""The viewer page in a real headless Chromium (Debian's ``chromium``, driven by playwright with the
system browser; no browser is downloaded): a recorded log's nodes and statuses are on the page, the
timeline changes them, the 3D canvas is drawn; a stepping session is stepped and given a breakpoint
from the page."""

from __future__ import annotations

import io
import os
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib import image as mpimg

from bt_manip.commands.tree_cmds import StepSession
from bt_manip.executive import Executive, read_log
from bt_manip.viewer.server import LiveSource, PageInput, Source, Viewer, log_records

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VALID = Path(__file__).resolve().parents[1] / "fixtures" / "trees" / "valid"

pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed "
                                "(apt-get install chromium chromium-driver; .ci/run installs it)")

NODES_JS = """() => [...document.querySelectorAll('#tree .node')].map(
    g => [g.querySelector('.name').textContent, g.querySelector('.status').textContent])"""


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        context = p.chromium.launch_persistent_context(profile, executable_path=str(CHROMIUM), headless=True,
                                                       args=FLAGS, viewport={"width": 1400, "height": 900})
        yield context
        context.close()


def set_timeline(page: Any, value: int) -> None:
    page.eval_on_selector("#timeline", "(e, v) => { e.value = String(v); e.dispatchEvent(new Event('input')); }",
                          value)


def canvas_pixels(page: Any) -> np.ndarray:
    return mpimg.imread(io.BytesIO(page.locator("#scene-canvas").screenshot()), format="png")[:, :, :3]


def test_replayed_log_in_the_page(browser: Any, pickup_log: Path, tmp_path: Path) -> None:
    log = read_log(pickup_log)
    states = [s for _, s in log.states()]
    errors: list[str] = []
    with Viewer(Source(log_records(pickup_log)), port=0) as viewer:
        page = browser.new_page()
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(viewer.url)
        page.wait_for_function("document.getElementById('tick-label').textContent.startsWith('tick ')")
        n = len(log.ticks)
        assert page.inner_text("#tick-label").startswith(f"tick {n} / {n}")
        shown = page.evaluate(NODES_JS)
        assert [name for name, _ in shown] == [node["name"] for node in log.nodes]
        assert [s for _, s in shown] == [s for s, _ in states[-1]]
        text = page.inner_text("#tree-pane")
        assert "PlanGrasps" in text and "SUCCESS" in text and "MakePickupResult" in text
        end = canvas_pixels(page)
        page.screenshot(path=str(tmp_path / "viewer_end.png"))
        # the timeline moves the tree, the blackboard and the scene
        k = 100
        set_timeline(page, k)
        assert page.inner_text("#tick-label").startswith(f"tick {k} / {n}")
        middle = page.evaluate(NODES_JS)
        assert [s for _, s in middle] == [s for s, _ in states[k - 1]]
        assert middle != shown and "RUNNING" in [s for _, s in middle]
        assert "GRASP_" in page.inner_text("#candidates") or "SUCCESS" in page.inner_text("#candidates")
        mid = canvas_pixels(page)
        set_timeline(page, 0)
        assert set(s for _, s in page.evaluate(NODES_JS)) == {"INVALID"}
        assert "before the first tick" in page.inner_text("#tick-label")
    # the 3D canvas is drawn (not one flat colour), and shows the robot elsewhere at tick 100
    for img in (end, mid):
        assert img.reshape(-1, 3).std(axis=0).sum() > 0.05, "blank canvas"
    assert np.abs(end - mid).mean() > 0.002
    assert not errors, errors


def test_stepping_from_the_page(browser: Any) -> None:
    ex = Executive(str(VALID / "pick_and_place.yaml"), keep_log=True)
    source = LiveSource(ex, stepping=True)
    r, w = os.pipe()
    out = io.StringIO()
    with Viewer(source, port=0) as viewer:
        session = StepSession(ex, PageInput(os.fdopen(r, "r"), source), out)  # type: ignore[arg-type]
        thread = threading.Thread(target=session.run, daemon=True)
        thread.start()
        page = browser.new_page()
        page.goto(viewer.url)
        page.wait_for_selector("#stepbar:not([hidden])")
        page.click("#btn-tick")
        page.wait_for_function("document.getElementById('tick-label').textContent.startsWith('tick 1 ')")
        page.click("#tree .node[data-path$='/accept']")  # a breakpoint from the page
        page.wait_for_function("document.querySelector(\"#tree .node[data-path$='/accept'] .bp\")"
                               ".getAttribute('visibility') === 'visible'")
        page.click("#btn-continue")
        page.wait_for_function("document.getElementById('runstatus').textContent.includes('paused before')")
        assert "accept" in page.inner_text("#runstatus")
        os.write(w, b"tick\n")  # and from the terminal
        page.wait_for_function("document.getElementById('runstatus').textContent.includes('finished')")
        assert "SUCCESS" in page.inner_text("#runstatus")
        os.write(w, b"quit\n")
        thread.join(timeout=30)
    assert "breakpoint (before) at 'task/pickup/pick/try_candidates/attempt/attempt_seq/accept'" in out.getvalue()
    ex.close()
