"""Success over randomised scenes (slow; the full figures come from ``bt-manip bench pick-place``)."""

from __future__ import annotations

import pytest

from bt_manip.bench.pick_place import run_bench, summarise


@pytest.mark.slow
def test_single_object_pick_and_place_over_20_seeded_scenes() -> None:
    rows = run_bench(20, seed=0, kind="single")
    figures = summarise(rows)
    assert sum(r["pickup"] == "SUCCESS" for r in rows) >= 19, figures["failures"]
    assert figures["succeeded"] >= 19, figures["failures"]
    placed = [r for r in rows if r["success"]]
    assert all(r["place_error_m"] <= 0.02 and r["place_angle_rad"] <= 0.1 and r["others_moved_m"] <= 0.01
               for r in placed)


@pytest.mark.slow
def test_clutter_pick_and_place_over_10_seeded_scenes() -> None:
    rows = run_bench(10, seed=3, kind="clutter")
    assert summarise(rows)["succeeded"] >= 8, summarise(rows)["failures"]


@pytest.mark.slow
def test_tight_pick_and_place_over_20_seeded_scenes() -> None:
    # targets 2 to 4 cm from walls and taller neighbours; no neighbour may move more than 1 cm
    rows = run_bench(20, seed=0, kind="tight")
    figures = summarise(rows)
    assert figures["succeeded"] >= 14, figures["failures"]  # 15 of these 20 measured (84 of 100 overall)
    assert figures["others_moved_m"]["over_tolerance"] == 0
