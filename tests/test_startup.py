"""Start-up: the run path without torch (the chain tables come from the URDF); ``bt-manip bench startup``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL = ROOT / "config" / "goals" / "pickup_box1.yaml"

#: Runs one tick of ``bt-manip run`` in this interpreter, then reports the heavy modules loaded, then
#: asks for the torch chain and reports again.
PROBE = f"""
import sys
from bt_manip.cli import run
from bt_manip.api import open_task
code = run(["run", "pickup", "--scene", "tabletop", "--goal", {str(GOAL)!r}, "--max-ticks", "1"])
heavy = lambda: sorted(m for m in ("torch", "pytorch_kinematics") if m in sys.modules)
print("after run:", heavy(), code)
with open_task("pickup", "tabletop", {str(GOAL)!r}) as task:
    print("after open:", heavy())
    names = task.session.services.kinematics.chain.get_joint_parameter_names()
    print("after chain:", heavy(), len(names))
"""


def probe() -> str:
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def fill_cache() -> None:
    """The self-collision grids in this session's cache (the suite's ``BT_MANIP_CACHE_DIR``, which
    children inherit)."""
    from bt_manip.robot import load_robot
    from bt_manip.services.collision import PybulletPlanningScene

    PybulletPlanningScene(load_robot("panda")).close()


def test_run_path_does_not_import_torch() -> None:
    fill_cache()
    out = probe()
    assert "after run: [] 1" in out  # one tick: still RUNNING, exit status 1
    assert "after open: []" in out
    assert "after chain: ['pytorch_kinematics', 'torch'] 7" in out


def test_bench_startup_prints_the_split_and_the_ratio(tmp_path: Path) -> None:
    fill_cache()
    out_json = tmp_path / "startup.json"
    proc = subprocess.run([sys.executable, "-m", "bt_manip", "bench", "startup", "--repeats", "1",
                           "--json", str(out_json)], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    for label in ("reference", "process start to first tick", "imports", "world", "planning scene",
                  "kinematics", "first perception", "first tick"):
        assert label in proc.stdout
    data = json.loads(out_json.read_text())
    assert data["ratio"] == data["first_tick_s"] / data["reference_s"] > 0
    assert set(data["steps"]) >= {"imports", "world", "scene", "kinematics", "perception", "tick"}
    assert sum(data["steps"].values()) < data["first_tick_s"]  # the steps lie inside the measured span
    assert "torch" not in data["modules_at_first_tick"]


def test_bench_startup_reports_a_failing_child() -> None:
    proc = subprocess.run([sys.executable, "-m", "bt_manip", "bench", "startup", "--repeats", "1",
                           "--scene", "no_such_scene"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 2
    assert "start-up run of pickup in no_such_scene failed" in proc.stderr
    assert "Traceback" not in proc.stderr


#: A first retiming, then pyplot used the ways the project and toppra use it.
PYPLOT = """
import sys
import numpy as np
from bt_manip.robot import load_robot
from bt_manip.services.retimer import ToppraRetimer
robot = load_robot("panda")
ToppraRetimer(robot).retime(np.stack([robot.home, robot.home + 0.1 * (robot.upper - robot.home)]))
print("after retime:", "toppra" in sys.modules, "matplotlib.figure" in sys.modules)
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import toppra.algorithm.algorithm as algorithm
fig, ax = plt.subplots()
algorithm.plt.plot([0, 1], [1, 0])
print("plots:", type(fig).__name__, len(ax.lines) + len(plt.gca().lines) > 0, sys.modules["matplotlib.pyplot"] is plt)
"""


def test_toppra_leaves_pyplot_unloaded_until_used() -> None:
    proc = subprocess.run([sys.executable, "-c", PYPLOT], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "after retime: True False" in proc.stdout
    assert "plots: Figure True True" in proc.stdout
