"""The pybullet-planning peer adapter on the fixture MotionBenchMaker problems."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from bt_manip import cli
from bt_manip.bench import peer as peer_mod
from bt_manip.bench.mbm import load_problems
from bt_manip.bench.peer import PeerError, PeerProcess, PybulletPlanningPeer, peer_setup, peer_unavailable
from bt_manip.services.base import CollisionContext
from bt_manip.services.collision import PybulletPlanningScene

PROBLEMS = Path(__file__).resolve().parent.parent / "fixtures" / "mbm" / "problems"
needs_peer = pytest.mark.skipif(importlib.util.find_spec("pybullet_planning") is None,
                                reason="pybullet-planning is not installed (pip install 'bt_manip[bench]')")


@pytest.fixture(scope="module")
def problems(robot):
    return load_problems(PROBLEMS, robot)


BUDGET = 600.0  # s: a bound for a hung peer only; the iteration cap ends the search
ITERATIONS = 2000


@needs_peer
def test_peer_solves_the_fixture_problems_and_agrees_on_validity(robot, problems):
    ctx = CollisionContext(default_padding=0.0)
    with PybulletPlanningScene(robot) as scene:
        expected = []
        for prob in problems:
            for obj in prob.objects:
                scene.add_object(obj)
            scene.set_fingers(prob.fingers)
            expected.append((scene.valid(prob.start, ctx), scene.valid(prob.goal, ctx)))
            for obj in prob.objects:
                scene.remove_object(obj.name)
        setup = peer_setup(robot, scene.excluded_self_pairs)
    assert ("panda_hand", "panda_link7") in setup.excluded_self_pairs
    with PeerProcess(setup) as peer:
        # an iteration cap and a budget that never binds: the answers depend on the seed, not on the machine
        results = [peer.solve(p.objects, p.start, p.goal, p.fingers, BUDGET, seed=i, max_iterations=ITERATIONS)
                   for i, p in enumerate(problems)]
        again = peer.solve(problems[0].objects, problems[0].start, problems[0].goal, problems[0].fingers, BUDGET, seed=0,
                           max_iterations=ITERATIONS)
    by_name = dict(zip([p.name for p in problems], results, strict=True))
    # the same geometry: the peer finds the same starts and goals in collision as our planning scene
    for prob, res, (start_ok, goal_ok) in zip(problems, results, expected, strict=True):
        assert res.valid == (start_ok and goal_ok), (prob.name, res)
        if not start_ok:
            assert res.code == "START_STATE_IN_COLLISION"
        elif not goal_ok:
            assert res.code == "GOAL_IN_COLLISION"
    assert by_name["cage/0001"].code == "GOAL_IN_COLLISION"  # a finger in the cube (our scene agrees)
    for name in ("box/0002", "table_pick/0001"):
        res, prob = by_name[name], problems[[p.name for p in problems].index(name)]
        assert res.solved and res.waypoints >= 2, res
        assert 0 < res.cpu_ms <= res.time_ms + 50  # one thread: CPU time cannot much exceed wall time
        assert res.path_length >= np.linalg.norm(prob.goal - prob.start) - 1e-9
    # seeded: the same problem and seed give the same path
    assert again.path_length == pytest.approx(results[0].path_length)


@needs_peer
def test_peer_needs_pybullet_client_zero(robot):
    with PybulletPlanningScene(robot) as scene:  # holds a client, so this process cannot give the peer client 0
        setup = peer_setup(robot, scene.excluded_self_pairs)
        with pytest.raises(PeerError, match="process of its own"):
            PybulletPlanningPeer(setup)


def test_unknown_or_missing_peer(monkeypatch, capsys):
    assert "unknown peer 'ompl'" in (peer_unavailable("ompl") or "")
    monkeypatch.setattr(peer_mod.importlib.util, "find_spec", lambda name: None)
    why = peer_unavailable("pybullet-planning")
    assert why is not None and "bt_manip[bench]" in why
    code = cli.run(["bench", "planner", "--problems", str(PROBLEMS), "--peer", "pybullet-planning", "--limit", "1"])
    assert code == 2
    assert "--peer pybullet-planning: the peer needs the 'pybullet-planning' package" in capsys.readouterr().err
