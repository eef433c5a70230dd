"""The pick-and-place bench's scene distribution (bt_manip/bench/scenes.py) over 500 seeded scenes per kind."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from bt_manip.bench.scenes import KINDS, MESHES, TIGHT_GAP, footprint_polygon, goal_for, polygon_distance, random_scene
from bt_manip.robot import load_robot

N = 500
#: The Panda's reach from the shoulder axis is about 0.855 m; targets and places must be well inside it.
REACH = 0.855


@pytest.fixture(scope="module")
def opening() -> float:
    return load_robot("panda").gripper.max_opening


@functools.cache
def scenes(kind: str):
    return [random_scene(np.random.default_rng([0, i]), kind, i) for i in range(N)]


def footprint(obj: dict) -> float:
    """Bounding-circle radius of an object's footprint (m)."""
    if obj["shape"] == "box":
        return 0.5 * math.hypot(obj["size"][0], obj["size"][1])
    if obj["shape"] in ("cylinder", "sphere"):
        return obj["radius"]
    if obj["urdf"].startswith("random_urdfs/"):
        return float(np.linalg.norm(footprint_polygon(obj) - np.array(obj["xy"]), axis=1).max())
    return 0.06 * obj["scale"] / 0.7  # the duck mesh


def graspable_width(obj: dict) -> float:
    """The narrowest horizontal width the fingers close across (m)."""
    if obj["shape"] == "box":
        return min(obj["size"][0], obj["size"][1])
    if obj["shape"] in ("cylinder", "sphere"):
        return 2 * obj["radius"]
    if obj["urdf"].startswith("random_urdfs/"):
        b = MESHES[int(obj["urdf"].split("/")[1])]
        return obj["scale"] * min(b[1] - b[0], b[3] - b[2])
    return 0.0  # the duck: checked by its scale range below


@pytest.mark.parametrize("kind", KINDS)
def test_sizes_fit_the_hand(kind, opening):
    for sc in scenes(kind):
        for obj in sc.data["objects"]:
            assert 0 < graspable_width(obj) + (0.01 if obj["shape"] == "urdf" else 0) < opening, (sc.data, obj)
            if obj["shape"] == "box":  # a tight scene's neighbours stand up to 10 cm taller than the target
                assert all(s > 0 for s in obj["size"]) and 0.04 <= obj["size"][2] <= (0.22 if kind == "tight" else 0.12)
            elif obj["shape"] == "urdf" and obj["urdf"] == "duck_vhacd.urdf":
                assert 0.6 <= obj["scale"] <= 0.8
            elif obj["shape"] == "urdf":  # a random_urdfs mesh: 3 to 5.5 cm across, at most 9 cm long
                b = MESHES[int(obj["urdf"].split("/")[1])]
                assert 0.03 - 1e-3 <= graspable_width(obj) <= 0.055 + 1e-3
                assert obj["scale"] * max(b[1] - b[0], b[3] - b[2]) <= 0.09 + 1e-3


@pytest.mark.parametrize("kind", KINDS)
def test_positions_within_reach_and_on_the_table(kind):
    for sc in scenes(kind):
        table = sc.data["table"]
        (cx, cy), (sx, sy) = table["center"], table["size"]
        target = sc.data["objects"][0]
        assert target["name"] == sc.target
        x, y = target["xy"]
        assert 0.38 <= x <= 0.62 and -0.22 <= y <= 0.22
        px, py = sc.place_xy
        assert 0.38 <= px <= 0.62 and -0.25 <= py <= 0.25
        assert math.hypot(x, y) < REACH - 0.15  # the target (distractors only need to be on the table)
        for obj in sc.data["objects"]:
            ox, oy = obj["xy"]
            r = footprint(obj)
            assert cx - sx / 2 <= ox - r and ox + r <= cx + sx / 2 and cy - sy / 2 <= oy - r and oy + r <= cy + sy / 2
        assert math.hypot(px, py) < REACH - 0.15
        assert -math.pi <= sc.place_yaw <= math.pi and -math.pi <= target["yaw"] <= math.pi


@pytest.mark.parametrize("kind", KINDS)
def test_no_overlaps_and_a_clear_place(kind):
    for sc in scenes(kind):
        objs = sc.data["objects"]
        for i, a in enumerate(objs):
            for b in objs[i + 1:]:
                if kind == "tight":  # the footprints themselves keep 1.5 cm (the target its 2 to 4 cm)
                    assert polygon_distance(footprint_polygon(a), footprint_polygon(b)) >= 0.015 - 1e-9
                    continue
                d = math.dist(a["xy"], b["xy"])
                assert d >= footprint(a) + footprint(b), (sc.data["description"], a["name"], b["name"], d)
        target = objs[0]
        assert math.dist(sc.place_xy, target["xy"]) >= 0.12
        for other in objs[1:]:
            assert math.dist(sc.place_xy, other["xy"]) >= footprint(target) + footprint(other)
        for wall in sc.data["obstacles"]:
            if kind == "tight":
                t = np.linspace(0, 2 * math.pi, 16, endpoint=False)
                circle = np.stack([sc.place_xy[0] + footprint(target) * np.cos(t),
                                   sc.place_xy[1] + footprint(target) * np.sin(t)], axis=1)
                assert polygon_distance(circle, footprint_polygon(wall)) >= 0.12 - 1e-6


def test_no_object_overlaps_the_wall():
    for sc in scenes("clutter"):
        for wall in sc.data["obstacles"]:
            (wx, wy, _), (hx, hy) = wall["position"], (wall["size"][0] / 2, wall["size"][1] / 2)
            for o in sc.data["objects"]:  # the footprint circle clear of the wall's rectangle
                dx = max(abs(o["xy"][0] - wx) - hx, 0.0)
                dy = max(abs(o["xy"][1] - wy) - hy, 0.0)
                assert math.hypot(dx, dy) >= footprint(o), (sc.data["description"], o, wall)


def test_tight_targets_are_2_to_4cm_from_walls_and_taller_neighbours():
    tight = scenes("tight")
    kinds = {"wall": 0, "neighbour": 0, "slot": 0}
    for sc in tight:
        target = sc.data["objects"][0]
        height = target.get("height", target.get("size", [0, 0, 0])[2])
        obstacles = [*sc.data["objects"][1:], *sc.data["obstacles"]]
        assert 1 <= len(obstacles) <= 2
        for o in obstacles:
            assert TIGHT_GAP[0] - 1e-9 <= polygon_distance(footprint_polygon(target), footprint_polygon(o)) <= TIGHT_GAP[1] + 1e-9
            if o["name"].startswith("neighbour") and target["shape"] != "urdf":
                assert o["size"][2] > height + 0.029
        kinds["wall"] += bool(sc.data["obstacles"])
        kinds["neighbour"] += len(sc.data["objects"]) > 1
        kinds["slot"] += len(obstacles) == 2
    assert {sc.shape for sc in tight} == {"box", "cylinder", "mesh"}
    assert all(0.3 < v / N < 0.8 for v in kinds.values()), kinds


def test_the_distribution_covers_its_ranges():
    single = scenes("single")
    shapes = [sc.shape for sc in single]
    assert set(shapes) == {"box", "cylinder"} and 0.4 < shapes.count("box") / N < 0.6
    mixed = {sc.shape for sc in scenes("mixed")}
    assert mixed == {"box", "cylinder", "sphere", "duck"}
    radii = [sc.data["objects"][0]["radius"] for sc in single if sc.shape == "cylinder"]
    assert min(radii) < 0.02 and max(radii) > 0.03
    xs = [sc.data["objects"][0]["xy"][0] for sc in single]
    assert min(xs) < 0.40 and max(xs) > 0.60
    clutter = scenes("clutter")
    counts = {len(sc.data["objects"]) - 1 for sc in clutter}
    assert counts <= {1, 2, 3, 4} and {2, 3, 4} <= counts
    walls = sum(1 for sc in clutter if sc.data["obstacles"])
    assert 0.4 < walls / N < 0.6


def test_seeded_and_goal_shape():
    a = random_scene(np.random.default_rng([3, 7]), "clutter", 7)
    b = random_scene(np.random.default_rng([3, 7]), "clutter", 7)
    assert a == b
    goal = goal_for(a)
    assert goal["pickup"]["target"] == a.target
    yaws = [loc["yaw"] for loc in goal["place"]["locations"]]
    assert len(yaws) == 4 and all(loc["xy"] == list(a.place_xy) for loc in goal["place"]["locations"])
    np.testing.assert_allclose(np.diff(yaws), math.pi / 2, atol=1e-3)
    assert goal["place"]["yaw_order"] == "least_turn"  # the yaw turning the object least first


def test_unknown_kind():
    with pytest.raises(ValueError, match="unknown scene kind 'heap'"):
        random_scene(np.random.default_rng(0), "heap")
