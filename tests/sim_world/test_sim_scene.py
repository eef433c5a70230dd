"""Scene files: the shipped scenes, a file with every feature, and each bad case (located)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from bt_manip.errors import SceneError
from sim_world.scene import load_scene, polygon_overlap, scene_names

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "scenes"


def problems_of(name: str) -> list[tuple[str, int, str, str]]:
    """(file name, line, key path, message) of every problem of a fixture."""
    with pytest.raises(SceneError) as info:
        load_scene(FIXTURES / name)
    return [(Path(p.file).name, p.line, p.path, p.message) for p in info.value.problems]


def test_shipped_scenes_load_and_are_graspable_and_reachable() -> None:
    assert {"tabletop", "tabletop_mixed", "clutter"} <= set(scene_names())
    tabletop = load_scene("tabletop")
    assert [o.name for o in tabletop.objects] == ["box1"]
    mixed = load_scene("tabletop_mixed")
    assert {o.shape for o in mixed.objects} == {"box", "cylinder", "sphere", "urdf"}
    clutter = load_scene("clutter")
    assert len(clutter.objects) >= 6 and len(clutter.obstacles) >= 1
    for scene in (tabletop, mixed, clutter):
        for o in scene.objects:
            (x0, y0, _), (x1, y1, _) = o.local_aabb
            assert min(x1 - x0, y1 - y0) < 0.075, f"{scene.name}/{o.name} too wide for the Panda hand"
            assert 0.35 <= o.position[0] <= 0.7 and abs(o.position[1]) < 0.35, f"{scene.name}/{o.name} out of reach"


def test_every_feature_is_read_as_written() -> None:
    s = load_scene(FIXTURES / "good.yaml")
    assert s.name == "good" and s.robot == "panda" and s.description == "test scene"
    assert s.table.center == (0.5, 0.0) and s.table.size == (0.6, 0.8)
    assert s.table.top_z == 0.1 and s.table.thickness == 0.04
    assert s.table.pose.position == pytest.approx((0.5, 0.0, 0.08))
    box = s.object("box1")
    assert box.dimensions == (0.04, 0.06, 0.08) and box.mass == 0.2 and box.yaw == 0.3 and not box.known
    assert box.position == pytest.approx((0.45, 0.1, 0.1 + 0.04))  # resting: centre half a height above the top
    can = s.object("can")
    assert can.dimensions == (0.03, 0.12) and can.known and can.mass == pytest.approx(0.1)
    assert can.position == pytest.approx((0.5, -0.1, 0.16))
    ball = s.object("ball")
    assert ball.position == (0.6, 0.0, 0.125) and ball.color == (0.1, 0.2, 0.3, 1.0)
    duck = s.object("duck")
    assert duck.urdf is not None and duck.urdf.name == "duck_vhacd.urdf" and duck.scale == 0.7
    assert duck.roll == pytest.approx(1.5708) and duck.yaw == 1.0
    assert duck.position[2] + duck.local_aabb[0][2] == pytest.approx(0.1)  # lowest point on the top
    wall = s.obstacles[0]
    assert wall.static and wall.mass == 0.0 and wall.position == (0.78, 0.0, 0.25)
    cam = s.camera
    assert (cam.width, cam.height, cam.fov, cam.depth_noise) == (320, 240, 60.0, 0.001)
    assert cam.eye == (1.0, 0.0, 1.0) and cam.target == (0.5, 0.0, 0.1)


@pytest.mark.parametrize(("fixture", "expected"), [
    ("bad_shape.yaml", [(3, "objects[0].shape", "unknown value 'cube'; valid: 'box', 'cylinder', 'sphere', 'urdf'")]),
    ("missing_size.yaml", [(4, "objects[1]", "missing required key 'size' for shape 'box'")]),
    ("nonpositive_size.yaml", [(5, "objects[0].size[1]", "must be positive, got 0.0"),
                               (7, "objects[1].radius", "must be positive, got -0.03")]),
    ("duplicate_names.yaml", [(4, "objects[1].name", "duplicate name 'box1' (first used at line 3)")]),
    ("off_table.yaml", [(4, "objects[1]", "object 'faraway' is off the table")]),
    ("overlap.yaml", [(4, "objects[1]", "'b' overlaps 'a' (footprints intersect by 15.0 mm)")]),
    ("overlap_obstacle.yaml", [(4, "objects[1].position", "object 'sunk' reaches -0.020 m, below the table top"),
                               (6, "obstacles[0]", "'wall' overlaps 'box1' (footprints intersect by 20.0 mm)")]),
    ("missing_urdf.yaml", [(3, "objects[0].urdf", "URDF 'no_such_model.urdf' not found")]),
    ("wrong_types.yaml", [(1, "table.top_z", "expected a number, got a string"),
                          (3, "objects[0].mass", "expected a number, got a string"),
                          (3, "objects[0].known", "expected true or false, got a string"),
                          (3, "objects[0].xy", "expected a list of 2 numbers, got 'here'")]),
    ("unknown_key.yaml", [(5, "obstacle", "unknown key 'obstacle' (did you mean 'obstacles'?)"),
                          (3, "objects[0].colour", "unknown key 'colour' (did you mean 'color'?)"),
                          (4, "objects[1].radius", "key 'radius' does not apply to shape 'box'")]),
    ("obstacle_no_position.yaml", [(5, "obstacles[0].xy", "unknown key 'xy'"),
                                   (5, "obstacles[0]", "missing required key 'position'")]),
    ("syntax_error.yaml", [(4, "", "YAML syntax error")]),
    ("unknown_robot.yaml", [(1, "robot", "unknown robot 'pandaa' (did you mean 'panda'?)")]),
])
def test_bad_scene_reports_every_problem_located(fixture: str, expected: list[tuple[int, str, str]]) -> None:
    got = problems_of(fixture)
    assert len(got) == len(expected), got
    for (file, line, path, message), (e_line, e_path, e_msg) in zip(got, expected, strict=True):
        assert file == fixture
        assert (line, path) == (e_line, e_path), (line, path, message)
        assert message.startswith(e_msg), message


def test_error_text_has_file_line_column_and_key() -> None:
    with pytest.raises(SceneError) as info:
        load_scene(FIXTURES / "bad_shape.yaml")
    text = str(info.value)
    assert text.startswith(str(FIXTURES / "bad_shape.yaml") + ":3:18: objects[0].shape: unknown value 'cube'")


def test_unknown_scene_name_lists_shipped_scenes() -> None:
    with pytest.raises(SceneError) as info:
        load_scene("tabletopp")
    assert "unknown scene 'tabletopp' (did you mean 'tabletop'?)" in str(info.value)
    assert "'clutter'" in str(info.value)


def test_touching_objects_are_not_overlapping() -> None:
    s = load_scene(FIXTURES / "touching.yaml")
    a, b = s.objects
    assert polygon_overlap(a.footprint(), b.footprint()) == pytest.approx(0.0, abs=1e-9)


def test_rotated_footprints_overlap_by_separating_axes() -> None:
    import numpy as np

    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    diamond = (sq - 0.5) @ np.array([[c, -s], [s, c]]).T + [1.0 + math.sqrt(0.5) - 0.1, 0.5]
    assert polygon_overlap(sq, diamond) == pytest.approx(0.1, abs=1e-9)
    assert polygon_overlap(sq, diamond + [0.2, 0.0]) < 0
