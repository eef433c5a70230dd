"""Scale-out on Ray: the same answers as the serial runs (order aside); a clear exit without Ray."""

from __future__ import annotations

import sqlite3
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from bt_manip.cli import run

ROOT = Path(__file__).resolve().parent.parent
MBM = ROOT / "tests" / "fixtures" / "mbm" / "problems"
#: Figures that measure time (they differ from run to run): left out of the comparisons.
TIMES = {"wall_s", "planning_ms", "stages", "time_ms", "cpu_ms"}


@pytest.fixture(scope="session")
def local_ray() -> Iterator[Any]:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def untimed(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in TIMES} for r in rows]


@pytest.mark.slow
def test_pick_place_bench_on_ray_equals_serial(local_ray: Any) -> None:
    from bt_manip.bench.pick_place import run_bench

    seen: list[int] = []
    serial = run_bench(4, seed=5, kind="single")
    scaled = run_bench(4, seed=5, kind="single", workers=None, ray="local",
                       progress=lambda d, n, row: seen.append(row["index"]))
    assert sorted(seen) == [0, 1, 2, 3]
    assert untimed(scaled) == untimed(serial)
    assert all(r["status"] in ("SUCCESS", "FAILURE") for r in scaled)


@pytest.mark.slow
def test_fault_campaign_on_ray_equals_serial(local_ray: Any, tmp_path: Path) -> None:
    import json

    rows = []
    for extra in ([], ["--ray"]):
        out = tmp_path / f"faults{len(extra)}.json"
        assert run(["bench", "faults", "--episodes", "4", "--seed", "2", "--json", str(out), *extra]) == 0
        rows.append(json.loads(out.read_text())["rows"])
    serial, scaled = rows
    assert [r["index"] for r in scaled] == [0, 1, 2, 3]  # gathered in episode order
    assert untimed(scaled) == untimed(serial)
    assert all(r["fired"] for r in scaled)


def grasp_rows(path: Path) -> list[tuple[Any, ...]]:
    with sqlite3.connect(path) as c:
        cols = [r[1] for r in c.execute("PRAGMA table_info(grasps)") if r[1] not in ("id", "build_id")]
        return sorted(c.execute(f"SELECT {', '.join(cols)} FROM grasps").fetchall())


@pytest.mark.slow
def test_grasp_db_build_on_ray_equals_serial(local_ray: Any, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    serial, scaled = tmp_path / "serial.sqlite", tmp_path / "ray.sqlite"
    common = ["grasp-db", "build", "--model", "box:0.05x0.03x0.06", "--samples", "24", "--seed", "3"]
    assert run([*common, "--db", str(serial)]) == 0
    assert run([*common, "--db", str(scaled), "--ray"]) == 0
    assert "written" in capsys.readouterr().err  # the driver wrote the model as it arrived
    rows = grasp_rows(scaled)
    assert rows and rows == grasp_rows(serial)
    with sqlite3.connect(scaled) as c:
        assert c.execute("SELECT models, grasps FROM builds").fetchall() == [(1, len(rows))]


@pytest.mark.slow
def test_planner_bench_on_ray_equals_serial(local_ray: Any, tmp_path: Path) -> None:
    import json

    outs = []
    for extra in ([], ["--ray"]):
        out = tmp_path / f"planner{len(extra)}.json"
        assert run(["bench", "planner", "--problems", str(MBM), "--timeout", "1", "--json", str(out), *extra]) == 0
        data = json.loads(out.read_text())
        outs.append((data["invalid"], data["unsolved"], data["overall"]["solved"],
                     data["overall"]["path_length_median"], data["overall"]["validity_checks_median"]))
    assert outs[0] == outs[1]


def test_ray_flag_without_ray_says_what_to_install(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    db = tmp_path / "db.sqlite"
    for argv in (["bench", "pick-place", "--scenes", "1", "--ray"],
                 ["bench", "planner", "--problems", str(MBM), "--ray", "127.0.0.1:6379"],
                 ["bench", "faults", "--episodes", "1", "--ray"],
                 ["grasp-db", "build", "--model", "sphere:0.03", "--db", str(db), "--ray"]):
        assert run(argv) == 2
        err = capsys.readouterr().err
        assert "--ray needs Ray, which is not installed" in err and "bt_manip[ray]" in err
        assert "Traceback" not in err
    assert not db.exists()  # refused before the database was created
