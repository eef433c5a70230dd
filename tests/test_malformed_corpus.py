"""A corpus of malformed inputs, each run through the command line in-process (``bt_manip.cli.run``):
every bad input exits 2 with a message and no traceback, none hangs; runtime outcomes (a node that
raises, a target perception does not see) exit 1 with a result. The counts per class are printed
(``pytest -s``) for the record.

The classes follow the robustness issue: YAML attacks (alias bombs, deep nesting, bytes that are not
UTF-8, syntax), non-finite numbers, values out of range and bad combinations, wrong structure and
types, output paths and flags, tick logs, numbers in exponent form, and runtime outcomes.
"""

from __future__ import annotations

import collections
import signal
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from bt_manip.cli import run

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "tests" / "fixtures" / "malformed"
HANG_GUARD_S = 120  # a case still running after this is a hang (a guard, not a budget: cases take ~0.1 s)

GOOD_TREE = (ROOT / "trees" / "pickup.yaml").read_text()
GOOD_SCENE = (ROOT / "sim_world" / "scenes" / "tabletop.yaml").read_text()
GOOD_GOAL = "pickup:\n  target: box1\n  lift: {direction: [0, 0, 1], desired_distance: 0.1, min_distance: 0.05}\n"
GOOD_ROBOT = (ROOT / "config" / "panda.yaml").read_text()
SCENE_WITH_ROBOT = GOOD_SCENE.replace("robot: panda", "robot: robot.yaml")


@dataclass
class Case:
    """One input: its class, files to write (name -> text or bytes), the command (``{d}`` is the
    case's directory) and the exit status expected (2: bad input)."""

    cls: str
    name: str
    argv: list[str]
    files: dict[str, str | bytes] = field(default_factory=dict)
    expect: int = 2


def _bomb(levels: int = 9) -> str:
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


#: YAML-level attacks, each applied to a tree, a scene, a goal and a robot file: (name, text or bytes).
YAML_ATTACKS: list[tuple[str, str | bytes]] = [
    ("alias_bomb", _bomb()),
    ("alias_bomb_in_a_key", "root: " + _bomb().replace("\n", "\n  ")),
    ("deep_flow_nesting", "root: " + "[" * 300 + "]" * 300 + "\n"),
    ("deep_block_nesting", "root:\n" + "".join("  " * i + f"k{i}:\n" for i in range(1, 150)) + "  " * 150 + "x\n"),
    ("not_utf8", b"name: caf\xe9\nroot: Success\n"),
    ("utf16_bytes", "root: Success\n".encode("utf-16")),
    ("nul_character", "root: Success\x00\n"),
    ("syntax_error", "root: [1, 2\nnext: 3\n"),
    ("tab_indentation", "root:\n\tSuccess: {}\n"),
    ("duplicate_key", "root: Success\nroot: Failure\n"),
    ("python_tag", "root: !!python/object/apply:os.system ['true']\n"),
    ("empty_file", ""),
    ("only_a_comment", "# nothing here\n"),
    ("top_level_list", "- root\n- Success\n"),
    ("top_level_scalar", "just a string\n"),
    ("binary_garbage", bytes(range(256)) * 4),
]


def _yaml_cases() -> Iterator[Case]:
    for name, text in YAML_ATTACKS:
        yield Case("yaml", f"tree/{name}/validate", ["validate", "{d}/t.yaml"], {"t.yaml": text})
        yield Case("yaml", f"tree/{name}/run", ["run", "{d}/t.yaml", "--scene", "tabletop", "--goal", "{d}/g.yaml"],
                   {"t.yaml": text, "g.yaml": GOOD_GOAL})
        yield Case("yaml", f"scene/{name}/validate", ["validate", "{d}/s.yaml"], {"s.yaml": text})
        yield Case("yaml", f"scene/{name}/run", ["run", "pickup", "--scene", "{d}/s.yaml", "--goal", "{d}/g.yaml"],
                   {"s.yaml": text, "g.yaml": GOOD_GOAL})
        yield Case("yaml", f"goal/{name}/run", ["run", "pickup", "--scene", "tabletop", "--goal", "{d}/g.yaml"],
                   {"g.yaml": text})
        yield Case("yaml", f"goal/{name}/step", ["step", "pickup", "--scene", "tabletop", "--goal", "{d}/g.yaml"],
                   {"g.yaml": text})
        yield Case("yaml", f"robot/{name}/validate", ["validate", "{d}/s.yaml"],
                   {"s.yaml": SCENE_WITH_ROBOT, "robot.yaml": text})


def _sub(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


SCENE_BOX = "{name: box1, shape: box, size: [0.05, 0.05, 0.10], xy: [0.5, 0.0], yaw: 0.0, mass: 0.1}"


def _scene(box: str | None = None, table: str | None = None, extra: str = "") -> str:
    text = GOOD_SCENE if box is None else _sub(GOOD_SCENE, SCENE_BOX, box)
    if table is not None:
        text = _sub(text, "table: {center: [0.55, 0.0], size: [0.8, 1.2], top_z: 0.0}", table)
    return text + extra


#: Scenes with bad values: (class, name, text).
BAD_SCENES = [
    ("non_finite", "xy_nan", _scene("{name: box1, shape: box, size: [0.05, 0.05, 0.10], xy: [.nan, 0], mass: 0.1}")),
    ("non_finite", "mass_inf", _scene("{name: box1, shape: box, size: [0.05, 0.05, 0.10], xy: [0.5, 0], mass: .inf}")),
    ("non_finite", "size_inf", _scene("{name: box1, shape: box, size: [0.05, .inf, 0.10], xy: [0.5, 0], mass: 0.1}")),
    ("non_finite", "yaw_nan", _scene("{name: box1, shape: box, size: [0.05, 0.05, 0.1], xy: [0.5, 0], yaw: .nan}")),
    ("non_finite", "top_z_inf", _scene(table="table: {center: [0.55, 0.0], size: [0.8, 1.2], top_z: .inf}")),
    ("non_finite", "camera_fov_nan", _scene(extra="camera: {fov: .nan}\n")),
    ("non_finite", "camera_eye_inf", _scene(extra="camera: {eye: [1, 0, .inf]}\n")),
    ("range", "negative_size", _scene("{name: box1, shape: box, size: [0.05, -0.05, 0.10], xy: [0.5, 0], mass: 0.1}")),
    ("range", "zero_mass", _scene("{name: box1, shape: box, size: [0.05, 0.05, 0.10], xy: [0.5, 0], mass: 0}")),
    ("range", "negative_exponent_size",
     _scene("{name: box1, shape: box, size: [5e-2, -5e-2, 1e-1], xy: [0.5, 0], mass: 0.1}")),
    ("structure", "objects_not_a_list", _sub(GOOD_SCENE, "objects:\n  - " + SCENE_BOX, "objects: {box1: 1}")),
    ("structure", "object_a_string", _sub(GOOD_SCENE, "  - " + SCENE_BOX, "  - box1")),
    ("structure", "unknown_shape", _scene("{name: box1, shape: cube, size: [0.05, 0.05, 0.1], xy: [0.5, 0]}")),
    ("structure", "unknown_key", _scene(extra="colour: red\n")),
    ("structure", "size_a_string", _scene("{name: box1, shape: box, size: big, xy: [0.5, 0], mass: 0.1}")),
    ("structure", "xy_three_values", _scene("{name: box1, shape: box, size: [0.05, 0.05, 0.1], xy: [0.5, 0, 1]}")),
    ("structure", "unknown_robot", _sub(GOOD_SCENE, "robot: panda", "robot: pandaa")),
    ("structure", "missing_table", _sub(GOOD_SCENE, "table: {center: [0.55, 0.0], size: [0.8, 1.2], top_z: 0.0}\n", "")),
]


def _scene_cases() -> Iterator[Case]:
    for cls, name, text in BAD_SCENES:
        yield Case(cls, f"scene/{name}/validate", ["validate", "{d}/s.yaml"], {"s.yaml": text})
        yield Case(cls, f"scene/{name}/run", ["run", "pickup", "--scene", "{d}/s.yaml", "--goal", "{d}/g.yaml"],
                   {"s.yaml": text, "g.yaml": GOOD_GOAL})


PLACE = "place:\n  locations: [{xy: [0.45, -0.25], yaw: 0.0}]\n"

#: Goals with bad values or bad combinations with the pick-and-place tree and tabletop: (class, name, text).
BAD_GOALS = [
    ("non_finite", "place_yaw_nan", GOOD_GOAL + "place:\n  locations: [{xy: [0.45, -0.25], yaw: .nan}]\n"),
    ("non_finite", "place_xy_inf", GOOD_GOAL + "place:\n  locations: [{xy: [.inf, -0.25]}]\n"),
    ("non_finite", "lift_distance_inf", "pickup:\n  target: box1\n  lift: {direction: [0, 0, 1], desired_distance: .inf}\n"
     + PLACE),
    ("non_finite", "lift_direction_nan", "pickup:\n  target: box1\n  lift: {direction: [0, .nan, 1]}\n" + PLACE),
    ("non_finite", "max_contact_force_nan", "pickup: {target: box1, max_contact_force: .nan}\n" + PLACE),
    ("non_finite", "retreat_inf", GOOD_GOAL + PLACE + "  desired_retreat_distance: .inf\n"),
    ("non_finite", "region_spacing_nan", GOOD_GOAL + "place:\n  region: {surface: table, spacing: .nan}\n"),
    ("non_finite", "position_nan", GOOD_GOAL + "place:\n  locations: [{position: [0.4, 0, .nan]}]\n"),
    ("non_finite", "region_yaw_inf", GOOD_GOAL + "place:\n  region: {surface: table, yaws: [0, .inf]}\n"),
    ("range", "max_contact_force_negative", "pickup: {target: box1, max_contact_force: -40}\n" + PLACE),
    ("range", "locations_empty", GOOD_GOAL + "place:\n  locations: []\n"),
    ("range", "retreat_negative", GOOD_GOAL + PLACE + "  desired_retreat_distance: -0.1\n"),
    ("range", "min_over_desired", "pickup:\n  target: box1\n  lift: {direction: [0, 0, 1], desired_distance: 0.05, "
     "min_distance: 0.1}\n" + PLACE),
    ("range", "zero_direction", "pickup:\n  target: box1\n  lift: {direction: [0, 0, 0]}\n" + PLACE),
    ("range", "region_max_locations_zero", GOOD_GOAL + "place:\n  region: {surface: table, max_locations: 0}\n"),
    ("range", "negative_padding", GOOD_GOAL + PLACE + "  place_padding: -0.01\n"),
    ("range", "link_padding_negative", "pickup:\n  target: box1\n  additional_link_padding: "
     "[{link_name: panda_hand, padding: -0.1}]\n" + PLACE),
    ("range", "exponent_negative_distance", "pickup:\n  target: box1\n  lift: {direction: [0, 0, 1], "
     "desired_distance: -1e-3}\n" + PLACE),
    ("combination", "unknown_target", "pickup: {target: box7}\n" + PLACE),
    ("combination", "unknown_region_surface", GOOD_GOAL + "place:\n  region: {surface: shelf}\n"),
    ("combination", "unknown_support_surface", "pickup: {target: box1, collision_support_surface_name: desk}\n" + PLACE),
    ("combination", "unknown_place_support", GOOD_GOAL + PLACE + "  collision_support_surface_name: floor\n"),
    ("combination", "no_pickup_section", PLACE),
    ("combination", "unknown_input", GOOD_GOAL + PLACE + "inputs: {sead: 1}\n"),
    ("structure", "unknown_section", GOOD_GOAL + PLACE + "plaec: {}\n"),
    ("structure", "target_a_list", "pickup: {target: [box1]}\n" + PLACE),
    ("structure", "locations_a_mapping", GOOD_GOAL + "place:\n  locations: {xy: [0.4, 0]}\n"),
    ("structure", "location_without_xy", GOOD_GOAL + "place:\n  locations: [{yaw: 1.0}]\n"),
    ("structure", "xy_and_position", GOOD_GOAL + "place:\n  locations: [{xy: [0.4, 0], position: [0.4, 0, 0]}]\n"),
    ("structure", "lift_a_string", "pickup: {target: box1, lift: up}\n" + PLACE),
    ("structure", "force_a_string", "pickup: {target: box1, max_contact_force: strong}\n" + PLACE),
    ("structure", "boolean_a_number", GOOD_GOAL + PLACE + "  only_perform_feasibility_test: 1\n"),
    ("structure", "place_neither", GOOD_GOAL + "place: {approach: {direction: [0, 0, -1]}}\n"),
    ("structure", "region_min_without_max", GOOD_GOAL + "place:\n  region: {surface: table, min: [0.3, -0.3]}\n"),
    ("structure", "inputs_a_list", GOOD_GOAL + PLACE + "inputs: [1, 2]\n"),
]


def _goal_cases() -> Iterator[Case]:
    for cls, name, text in BAD_GOALS:
        yield Case(cls, f"goal/{name}/run", ["run", "pick_and_place", "--scene", "tabletop", "--goal", "{d}/g.yaml"],
                   {"g.yaml": text})
        yield Case(cls, f"goal/{name}/validate", ["validate", "trees/pick_and_place.yaml", "--scene", "tabletop",
                                                  "--goal", "{d}/g.yaml"], {"g.yaml": text})


TREE_HEAD = "inputs: {pickup: {type: PickupGoal, required: true}, n: {type: int, default: 1}}\nroot:\n  "

#: Trees with bad port values or structure: (class, name, root node).
BAD_TREES = [
    ("non_finite", "wait_ticks_nan", "Wait: {ticks: .nan}"),
    ("non_finite", "timeout_inf", "Timeout: {duration: .inf, child: Success}"),
    ("non_finite", "retry_nan", "Retry: {num_failures: .nan, child: Success}"),
    ("non_finite", "time_budget_inf", "MoveArmTo: {joints: [0, 0, 0, 0, 0, 0, 0], time_budget: .inf}"),
    ("non_finite", "max_effort_nan", "SetHandPosture: {posture: GRASP, max_effort: .nan}"),
    ("non_finite", "distance_inf", "InterpolatedMove: {along: approach, distance: .inf}"),
    ("range", "wait_ticks_negative", "Wait: {ticks: -5}"),
    ("range", "timeout_negative", "Timeout: {duration: -1.0, child: Success}"),
    ("range", "retry_zero", "Retry: {num_failures: 0, child: Success}"),
    ("range", "repeat_below_minus_one", "Repeat: {num_success: -3, child: Success}"),
    ("range", "seed_negative", "MoveArmTo: {joints: [0, 0, 0, 0, 0, 0, 0], seed: -1}"),
    ("range", "time_budget_negative", "MoveArmTo: {joints: [0, 0, 0, 0, 0, 0, 0], time_budget: -1}"),
    ("combination", "interpolated_move_no_direction", "InterpolatedMove: {distance: 0.1}"),
    ("combination", "int_fed_to_pickup_goal", "MakePickupResult: {goal: $n, result: $r}"),
    ("combination", "index_into_an_int", "CheckBlackboard: {key: '$n[0]', value: 1}"),
    ("combination", "bad_index", "CheckBlackboard: {key: '$n[a]', value: 1}"),
    ("combination", "undefined_key", "CheckBlackboard: {key: $m, value: 1}"),
    ("structure", "unknown_node", "Sequense: {children: [Success]}"),
    ("structure", "unknown_port", "Wait: {tiks: 3}"),
    ("structure", "two_node_keys", "{Wait: {}, Success: {}}"),
    ("structure", "children_a_mapping", "Sequence: {children: {a: Success}}"),
    ("structure", "leaf_with_children", "Wait: {children: [Success]}"),
    ("structure", "decorator_two_children", "Inverter: {children: [Success, Failure]}"),
    ("structure", "wrong_port_type", "Wait: {ticks: many}"),
    ("structure", "posture_unknown", "SetHandPosture: {posture: FIST}"),
    ("structure", "node_a_number", "42"),
    ("structure", "unknown_subtree", "Subtree: {ref: nowhere}"),
]


def _tree_cases() -> Iterator[Case]:
    for cls, name, node in BAD_TREES:
        text = TREE_HEAD + node + "\n"
        yield Case(cls, f"tree/{name}/validate", ["validate", "{d}/t.yaml"], {"t.yaml": text})
        yield Case(cls, f"tree/{name}/run", ["run", "{d}/t.yaml", "--scene", "tabletop", "--goal", "{d}/g.yaml"],
                   {"t.yaml": text, "g.yaml": GOOD_GOAL})


#: Robot files with bad values: (class, name, text).
BAD_ROBOTS = [
    ("non_finite", "control_rate_nan", _sub(GOOD_ROBOT, "control_rate_hz: 120.0", "control_rate_hz: .nan")),
    ("non_finite", "joint_limit_inf", _sub(GOOD_ROBOT, "upper: 2.8973, velocity: 2.1750, acceleration: 15.0",
                                           "upper: .inf, velocity: 2.1750, acceleration: 15.0")),
    ("non_finite", "home_nan", _sub(GOOD_ROBOT, "home: [0.0, -0.785", "home: [.nan, -0.785")),
    ("structure", "unknown_urdf", _sub(GOOD_ROBOT, "urdf: franka_panda/panda.urdf", "urdf: nowhere/robot.urdf")),
    ("structure", "home_too_short", _sub(GOOD_ROBOT, "home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]",
                                         "home: [0.0, -0.785]")),
    ("structure", "hand_a_list", _sub(GOOD_ROBOT, "hand:\n", "hand: []\nhand_old:\n")),
]


def _robot_cases() -> Iterator[Case]:
    for cls, name, text in BAD_ROBOTS:
        files: dict[str, str | bytes] = {"s.yaml": SCENE_WITH_ROBOT, "robot.yaml": text, "g.yaml": GOOD_GOAL}
        yield Case(cls, f"robot/{name}/validate", ["validate", "{d}/s.yaml"], files)
        yield Case(cls, f"robot/{name}/run", ["run", "pickup", "--scene", "{d}/s.yaml", "--goal", "{d}/g.yaml"], files)


RUN = ["run", "pickup", "--scene", "tabletop", "--goal", "{d}/g.yaml"]


def _flag_cases() -> Iterator[Case]:
    g = {"g.yaml": GOOD_GOAL, "file": "x", "dir/keep": "x"}
    for name, extra in [("json_is_a_directory", ["--json", "{d}/dir"]), ("json_under_a_file", ["--json", "{d}/file/r.json"]),
                        ("log_is_a_directory", ["--log", "{d}/dir"]), ("log_under_a_file", ["--log", "{d}/file/t.jsonl"]),
                        ("seed_negative", ["--seed", "-5"]), ("seed_not_a_number", ["--seed", "abc"]),
                        ("max_ticks_zero", ["--max-ticks", "0"]), ("max_ticks_negative", ["--max-ticks", "-3"]),
                        ("max_ticks_float", ["--max-ticks", "1.5"]), ("unknown_flag", ["--speed", "2"]),
                        ("grasp_db_missing", ["--grasp-db", "{d}/nowhere.sqlite"])]:
        yield Case("flags_and_paths", f"run/{name}", RUN + extra, g)
    yield Case("flags_and_paths", "run/missing_scene_flag", ["run", "pickup", "--goal", "{d}/g.yaml"], g)
    yield Case("flags_and_paths", "run/unknown_scene", ["run", "pickup", "--scene", "tabeltop", "--goal", "{d}/g.yaml"], g)
    yield Case("flags_and_paths", "run/unknown_tree", ["run", "pikup", "--scene", "tabletop", "--goal", "{d}/g.yaml"], g)
    yield Case("flags_and_paths", "run/missing_goal_file", ["run", "pickup", "--scene", "tabletop", "--goal", "{d}/no.yaml"])
    yield Case("flags_and_paths", "run/goal_is_a_directory", ["run", "pickup", "--scene", "tabletop", "--goal", "{d}/dir"], g)
    yield Case("flags_and_paths", "validate/goal_without_scene", ["validate", "trees/pickup.yaml", "--goal", "{d}/g.yaml"], g)
    yield Case("flags_and_paths", "validate/missing_file", ["validate", "{d}/nowhere.yaml"])
    yield Case("flags_and_paths", "show/bad_format", ["show", "trees/pickup.yaml", "--format", "jpeg"])
    yield Case("flags_and_paths", "step/seed_not_a_number", ["step", "pickup", "--seed", "x"])
    yield Case("flags_and_paths", "unknown_command", ["fly", "pickup"])


def _log_cases() -> Iterator[Case]:
    header = '{"type": "header", "tree": "t", "nodes": [{"id": 0, "name": "W", "type": "Wait", ' \
             '"kind": "behaviour", "depth": 0}], "blackboard": {}}\n'
    tick = '{"type": "tick", "tick": 1, "time": null, "status": "RUNNING", "changes": ' \
           '[{"id": 0, "name": "W", "type": "Wait", "status": "RUNNING", "feedback": ""}], "writes": []}\n'
    bad = {
        "binary": (FIXTURES / "binary.jsonl").read_bytes(),
        "not_json": "this is not a log\n",
        "empty": "",
        "no_header": tick,
        "tick_before_header": tick + header,
        "change_of_an_unknown_node": header + tick.replace('"id": 0', '"id": 7'),
        "unknown_status": header + tick.replace('"status": "RUNNING", "feedback"', '"status": "DONE", "feedback"'),
        "tick_not_a_number": header + tick.replace('"tick": 1', '"tick": "one"'),
        "header_nodes_malformed": '{"type": "header", "nodes": [{"name": 1}]}\n',
        "a_list_per_line": "[1, 2, 3]\n",
        "torn_in_the_middle": header + tick[:30] + "\n" + tick,
        "yaml_not_jsonl": "type: header\nnodes: []\n",
    }
    for name, content in bad.items():
        yield Case("tick_log", f"replay/{name}", ["replay", "{d}/t.jsonl"], {"t.jsonl": content})
    yield Case("tick_log", "replay/a_directory", ["replay", "{d}/dir"], {"dir/keep": "x"})
    yield Case("tick_log", "replay/missing", ["replay", "{d}/none.jsonl"])
    yield Case("tick_log", "replay/no_such_tick", ["replay", "{d}/t.jsonl", "--tick", "9"], {"t.jsonl": header + tick})
    yield Case("tick_log", "replay/torn_last_line", ["replay", "{d}/t.jsonl"], {"t.jsonl": header + tick + tick[:25]},
               expect=0)


def _exponent_cases() -> Iterator[Case]:
    """Numbers in exponent form are numbers (YAML 1.2): accepted where they fit, refused by range."""
    ok_goal = "pickup:\n  target: box1\n  lift: {direction: [0, 0, 1e0], desired_distance: 1e-1, min_distance: 5e-2}\n"
    yield Case("exponent_numbers", "goal/exponents_accepted", ["validate", "{d}/g.yaml"], {"g.yaml": ok_goal}, expect=0)
    yield Case("exponent_numbers", "scene/exponents_accepted", ["validate", "{d}/s.yaml"],
               {"s.yaml": _sub(GOOD_SCENE, "size: [0.05, 0.05, 0.10]", "size: [5e-2, 5E-2, 1.0e-1]")}, expect=0)
    yield Case("exponent_numbers", "tree/exponent_duration", ["validate", "{d}/t.yaml"],
               {"t.yaml": "root: {Timeout: {duration: 1e1, child: Success}}\n"}, expect=0)
    yield Case("exponent_numbers", "tree/exponent_for_an_int", ["validate", "{d}/t.yaml"],
               {"t.yaml": "root: {Wait: {ticks: 1e3}}\n"})
    yield Case("exponent_numbers", "goal/huge_exponent_force", ["validate", "{d}/g.yaml"],
               {"g.yaml": "pickup: {target: box1, max_contact_force: 1e400}\n"})


def _runtime_cases() -> Iterator[Case]:
    """Outcomes of the world, not bad input: exit 1 with a result file."""
    tree = TREE_HEAD + "MoveArmTo: {joints: hello}\n"
    yield Case("runtime", "node_raises", ["run", "{d}/t.yaml", "--scene", "tabletop", "--goal", "{d}/g.yaml",
                                          "--json", "{d}/r.json"], {"t.yaml": tree, "g.yaml": GOOD_GOAL}, expect=1)
    yield Case("runtime", "target_not_perceived",
               ["run", "pickup", "--scene", str(ROOT / "tests/fixtures/scenes/pickup/out_of_view.yaml"),
                "--goal", "{d}/g.yaml", "--json", "{d}/r.json"], {"g.yaml": GOOD_GOAL}, expect=1)


def corpus() -> list[Case]:
    cases = [*_yaml_cases(), *_scene_cases(), *_goal_cases(), *_tree_cases(), *_robot_cases(), *_flag_cases(),
             *_log_cases(), *_exponent_cases(), *_runtime_cases()]
    names = [c.name for c in cases]
    assert len(names) == len(set(names)), "case names must be unique"
    return cases


class Hang(Exception):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise Hang


def run_case(case: Case, directory: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int | str, str]:
    """Write the case's files, run its command in-process; (exit status or 'hang', output)."""
    directory.mkdir(parents=True)
    (directory / "dir").mkdir()
    for name, content in case.files.items():
        f = directory / name
        f.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            f.write_bytes(content)
        else:
            f.write_text(content, encoding="utf-8", errors="surrogatepass")
    argv = [a.replace("{d}", str(directory)) for a in case.argv]
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(HANG_GUARD_S)
    try:
        code: int | str = run(argv)
    except Hang:
        code = "hang"
    except SystemExit as exc:  # pragma: no cover - cli.run returns argparse's status
        code = f"SystemExit {exc.code}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    out = capsys.readouterr()
    return code, out.out + out.err


def test_corpus_is_large_and_covers_every_class() -> None:
    cases = corpus()
    bad = [c for c in cases if c.expect == 2]
    assert len(bad) >= 150
    assert {c.cls for c in cases} == {"yaml", "non_finite", "range", "combination", "structure", "flags_and_paths",
                                      "tick_log", "exponent_numbers", "runtime"}


def test_every_malformed_input_exits_2_cleanly(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    check_cases([c for c in corpus() if c.cls != "runtime"], tmp_path, capsys, monkeypatch)


@pytest.mark.slow
def test_runtime_outcomes_exit_1_with_a_result(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    check_cases([c for c in corpus() if c.cls == "runtime"], tmp_path, capsys, monkeypatch)


def check_cases(cases: list[Case], tmp_path: Path, capsys: pytest.CaptureFixture[str],
                monkeypatch: pytest.MonkeyPatch) -> None:
    """Run each case; print the counts per class; fail listing every case that went wrong."""
    monkeypatch.chdir(ROOT)
    counts: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    failures = []
    for i, case in enumerate(cases):
        code, output = run_case(case, tmp_path / f"c{i}", capsys)
        tracebacks = output.count("Traceback")
        counts[case.cls]["cases"] += 1
        counts[case.cls]["tracebacks"] += tracebacks
        counts[case.cls]["hangs"] += code == "hang"
        counts[case.cls][f"exit {code}"] += 1
        problems = []
        if code != case.expect:
            problems.append(f"exit {code}, expected {case.expect}")
        if tracebacks or "internal error" in output:
            problems.append("a traceback or an internal error")
        if case.expect == 2 and not output.strip():
            problems.append("no message")
        if case.expect == 1 and not (tmp_path / f"c{i}" / "r.json").exists():
            problems.append("no result file")
        if problems:
            failures.append(f"{case.cls} {case.name}: {'; '.join(problems)}\n    {output.strip()[-400:]}")
    with capsys.disabled():
        print("\nmalformed-input corpus, per class:")
        for cls, c in sorted(counts.items()):
            exits = ", ".join(f"{k}: {v}" for k, v in sorted(c.items()) if k.startswith("exit"))
            print(f"  {cls:<17} {c['cases']:>4} cases  tracebacks {c['tracebacks']}  hangs {c['hangs']}  ({exits})")
        print(f"  total {sum(c['cases'] for c in counts.values())}")
    assert not failures, "\n".join(failures)
