"""Place locations: resting poses from xy + yaw, and the region generator."""

from __future__ import annotations

import math

import numpy as np

from bt_manip.geometry import Pose, quat_from_axis_angle
from bt_manip.goals import parse_goal
from bt_manip.msgs import CollisionObject
from bt_manip.services.place_locations import (
    Footprint,
    footprint_of,
    least_turn_order,
    region_locations,
    resolve_locations,
    resting_location,
    top_z,
    turn_angle,
    yaw_of,
)

TABLE = CollisionObject("table", "box", (0.8, 1.2, 0.04), Pose.of([0.55, 0.0, -0.02]), is_support=True)
BOX = CollisionObject("box1", "box", (0.05, 0.05, 0.1), Pose.of([0.5, 0.0, 0.05]))


def test_top_of_a_support() -> None:
    assert abs(top_z(TABLE)) < 1e-12
    tray = CollisionObject("tray", "box", (0.2, 0.3, 0.01), Pose.of([0.4, -0.3, 0.005]))
    assert abs(top_z(tray) - 0.01) < 1e-12


def test_resting_location_keeps_the_height_and_sets_the_yaw() -> None:
    start = Pose.of([0.5, 0.0, 0.05], quat_from_axis_angle([0, 0, 1], 0.4))
    loc = resting_location((0.4, -0.2), 1.0, start, 0.0, 0.01, lift=0.002)
    assert np.allclose(loc.position, (0.4, -0.2, 0.062))
    assert abs(yaw_of(loc) - 1.0) < 1e-9
    assert abs(loc.rotation[2, 2] - 1.0) < 1e-9, "stays upright"


def test_region_spots_are_free_inside_and_ordered_from_the_centre() -> None:
    others = [(0.5, 0.0, 0.04)]  # an object in the middle of the rectangle
    locs = region_locations(TABLE, BOX, BOX.pose, 0.0, others, lo=(0.4, -0.1), hi=(0.6, 0.1), yaws=(0.0, math.pi / 2),
                            spacing=0.02, max_locations=200)
    assert locs, "there is room around the obstacle"
    xy = np.array([p.position[:2] for p in locs])
    assert np.all((xy[:, 0] >= 0.4 - 1e-9) & (xy[:, 0] <= 0.6 + 1e-9) & (xy[:, 1] >= -0.1 - 1e-9) & (xy[:, 1] <= 0.1 + 1e-9))
    r = 0.5 * math.hypot(0.05, 0.05) + 0.01
    assert np.all(np.linalg.norm(xy - [0.5, 0.0], axis=1) >= 0.04 + r - 1e-9), "footprint clear of the other object"
    d = np.linalg.norm(xy[::2] - [0.5, 0.0], axis=1)
    assert np.all(np.diff(d) >= -1e-9), "nearest to the centre first"
    assert abs(yaw_of(locs[0])) < 1e-9 and abs(yaw_of(locs[1]) - math.pi / 2) < 1e-9, "every yaw at each spot, in order"
    assert all(abs(p.position[2] - 0.05) < 1e-9 for p in locs)


def test_region_limits_and_whole_surface() -> None:
    assert len(region_locations(TABLE, BOX, BOX.pose, 0.0, [], spacing=0.05, max_locations=7)) == 7
    xy = np.array([p.position[:2] for p in region_locations(TABLE, BOX, BOX.pose, 0.0, [], spacing=0.1,
                                                            max_locations=1000, yaws=(0.0,))])
    assert xy[:, 0].min() >= 0.15 - 1e-9 and xy[:, 0].max() <= 0.95 + 1e-9, "the table minus a 5 cm margin"
    assert region_locations(TABLE, BOX, BOX.pose, 0.0, [], lo=(2.0, 2.0), hi=(2.5, 2.5)) == []


def test_a_wall_beside_the_region_blocks_only_its_own_footprint() -> None:
    # a wall 2 cm thick and 60 cm long, turned 90 degrees: its bounding circle (30 cm) would cover the
    # whole rectangle; its footprint is a thin rectangle along x at y = 0.15
    wall = CollisionObject("wall", "box", (0.02, 0.6, 0.3), Pose.of([0.5, 0.15, 0.15], quat_from_axis_angle([0, 0, 1], math.pi / 2)))
    fp = footprint_of(wall, wall.pose)
    assert fp.rectangle and np.allclose(fp.distance(np.array([[0.5, 0.15], [0.5, 0.0], [0.9, 0.15]])), [0.0, 0.14, 0.1])
    locs = region_locations(TABLE, BOX, BOX.pose, 0.0, [fp], lo=(0.4, -0.1), hi=(0.6, 0.2), yaws=(0.0,), spacing=0.02,
                            max_locations=500)
    y = np.array([p.position[1] for p in locs])
    r = 0.5 * math.hypot(0.05, 0.05) + 0.01
    assert y.max() <= 0.15 - 0.01 - r + 1e-9 and y.max() >= 0.15 - 0.01 - r - 0.02 - 1e-9, "up to the wall's face"
    assert y.min() == -0.1 and len(locs) == 11 * len(set(np.round(y, 6)))
    tilted = CollisionObject("tilted", "box", (0.02, 0.6, 0.3), Pose.of([0.5, 0.15, 0.15], quat_from_axis_angle([1, 0, 0], 0.5)))
    assert not footprint_of(tilted, tilted.pose).rectangle
    assert Footprint(0.0, 0.0, (0.1, 0.1)).distance(np.array([[0.3, 0.4]]))[0] == 0.4


class _Scene:
    """The planning-scene calls of resolve_locations: the table, and the box to place."""

    def object(self, name: str) -> CollisionObject:
        return {"table": TABLE, "box1": BOX}[name]

    def object_names(self) -> list[str]:
        return ["table", "box1"]

    def object_pose(self, name: str) -> Pose:
        return self.object(name).pose

    def attached_objects(self) -> list[str]:
        return []


def test_least_turn_tries_first_at_each_spot_the_yaw_nearest_the_pick_yaw() -> None:
    start = Pose.of([0.5, 0.0, 0.05], quat_from_axis_angle([0, 0, 1], 2.0))
    text = ("place:\n  locations:\n" + "".join(f"    - {{xy: [{x}, 0.2], yaw: {k * math.pi / 2:.4f}}}\n"
                                                 for x in (0.4, 0.3) for k in range(4)))
    given = resolve_locations(_Scene(), parse_goal(text, "base").place, "box1", "table", "table", start)
    least = resolve_locations(_Scene(), parse_goal(text + "  yaw_order: least_turn\n", "base").place, "box1",
                              "table", "table", start)
    def quarter(p: Pose) -> int:
        return round(yaw_of(p) / (math.pi / 2)) % 4

    assert [quarter(p) for p in given] == [0, 1, 2, 3] * 2, "as written"
    # turns from 2.0 rad: 2.0, 0.43, 1.14, 2.71; each spot keeps its place in the order
    assert [quarter(p) for p in least] == [1, 2, 0, 3] * 2
    assert [p.position[0] for p in least] == [0.4] * 4 + [0.3] * 4
    assert [turn_angle(start, p) for p in least[4:]] == sorted(turn_angle(start, p) for p in given[4:])
    # equal turns keep their order; a single location stays
    assert least_turn_order(given[:1], start) == given[:1] and least_turn_order([], start) == []
