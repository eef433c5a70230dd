"""Robot configuration loading: the shipped Panda and each bad case, located."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bt_manip.errors import ConfigError
from bt_manip.robot import CONFIG_DIR, load_robot

GOOD = (CONFIG_DIR / "panda.yaml").read_text()


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "robot.yaml"
    p.write_text(text)
    return p


def problems(tmp_path: Path, text: str) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_robot(write(tmp_path, text))
    return [str(p) for p in info.value.problems]


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_panda_loads_with_manufacturer_limits() -> None:
    r = load_robot("panda")
    assert r.dof == 7
    assert r.arm_joints[0] == "panda_joint1"
    assert r.velocity[4] == pytest.approx(2.61)
    assert r.acceleration[1] == pytest.approx(7.5)
    assert r.gripper.max_opening == pytest.approx(0.08)
    assert r.default_padding == pytest.approx(0.02)
    assert np.all(r.lower < r.upper)
    assert r.within_limits(r.home)
    assert r.hand.hand_frame in r.links and r.hand.attach_link in r.links
    assert r.hand_posture("open") == (0.04, 0.04)


def test_unknown_robot_name_lists_choices() -> None:
    with pytest.raises(ConfigError, match="unknown robot 'pandaa'.*did you mean 'panda'"):
        load_robot("pandaa")


def test_unknown_key_is_located(tmp_path: Path) -> None:
    text = GOOD.replace("control_rate_hz: 120.0", "control_rate: 120.0")
    msgs = problems(tmp_path, text)
    n = line_of(text, "control_rate: 120.0")
    assert any(f"robot.yaml:{n}:1: control_rate: unknown key 'control_rate' (did you mean 'control_rate_hz'?)" in m
               for m in msgs), msgs
    assert any("missing required key 'control_rate_hz'" in m for m in msgs)


def test_link_not_in_urdf(tmp_path: Path) -> None:
    text = GOOD.replace("attach_link: panda_hand", "attach_link: panda_hnd")
    msgs = problems(tmp_path, text)
    n = line_of(text, "attach_link: panda_hnd")
    assert any(m.startswith(f"{tmp_path / 'robot.yaml'}:{n}:") and "link 'panda_hnd' is not in the URDF "
               "(did you mean 'panda_hand'?)" in m for m in msgs), msgs


def test_joint_not_in_urdf(tmp_path: Path) -> None:
    text = GOOD.replace("hand_joints: [panda_finger_joint1,", "hand_joints: [panda_finger_joint9,")
    msgs = problems(tmp_path, text)
    assert any("hand.hand_joints[0]: joint 'panda_finger_joint9' is not in the URDF" in m for m in msgs), msgs


def test_zero_approach_direction(tmp_path: Path) -> None:
    text = GOOD.replace("hand_approach_direction: [0.0, 0.0, 1.0]", "hand_approach_direction: [0.0, 0.0, 0.0]")
    msgs = problems(tmp_path, text)
    assert any("hand.hand_approach_direction: must not be the zero vector" in m for m in msgs), msgs


def test_limits_of_wrong_sign_and_shape(tmp_path: Path) -> None:
    text = GOOD.replace("velocity: 2.1750, acceleration: 15.0", "velocity: -2.1750, acceleration: 15.0")
    text = text.replace("home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]", "home: [0.0, -0.785]")
    msgs = problems(tmp_path, text)
    assert any("joint_limits.panda_joint1.velocity: must be positive, got -2.175" in m for m in msgs), msgs
    assert any("home: expected a list of 7 numbers" in m for m in msgs), msgs


def test_lower_above_upper_and_beyond_urdf(tmp_path: Path) -> None:
    text = GOOD.replace("panda_joint2: {lower: -1.7628, upper: 1.7628", "panda_joint2: {lower: 1.8, upper: 1.7")
    text = text.replace("panda_joint3: {lower: -2.8973", "panda_joint3: {lower: -3.5")
    msgs = problems(tmp_path, text)
    assert any("joint_limits.panda_joint2.upper: upper (1.7) must be greater than lower (1.8)" in m for m in msgs)
    assert any("joint_limits.panda_joint3: limits [-3.5, 2.8973] exceed the URDF's" in m for m in msgs), msgs


def test_missing_urdf_and_yaml_syntax(tmp_path: Path) -> None:
    msgs = problems(tmp_path, GOOD.replace("urdf: franka_panda/panda.urdf", "urdf: nowhere/robot.urdf"))
    assert any("urdf: URDF 'nowhere/robot.urdf' not found" in m for m in msgs), msgs
    msgs = problems(tmp_path, GOOD.replace("name: panda", "name: [panda"))
    assert len(msgs) == 1 and "YAML syntax error" in msgs[0], msgs


def test_all_problems_reported_at_once(tmp_path: Path) -> None:
    text = GOOD.replace("attach_link: panda_hand", "attach_link: nope").replace(
        "default_padding: 0.02", "default_padding: -1")
    msgs = problems(tmp_path, text)
    assert len(msgs) >= 2


def test_hand_sensors_and_reactive_sections() -> None:
    r = load_robot("panda")
    assert r.hand.sensors is not None and r.hand.reactive is not None
    assert r.hand.sensors.pad_z == (0.0, 0.054)
    assert r.hand.reactive.max_tries == 5 and isinstance(r.hand.reactive.max_tries, int)


def test_a_hand_without_sensors_loads_without_them(tmp_path: Path) -> None:
    start, end = GOOD.index("  # Simulated fingertip sensing"), GOOD.index("gripper:")
    bare = GOOD[:start] + "\n" + GOOD[end:]
    r = load_robot(write(tmp_path, bare.replace("urdf: franka_panda", "urdf: franka_panda")))
    assert r.hand.sensors is None and r.hand.reactive is None


def test_bad_sensor_and_reactive_values_are_located(tmp_path: Path) -> None:
    text = (GOOD.replace("slip_fraction: 0.08", "slip_fraction: 1.5")
            .replace("max_tries: 5", "max_tries: 2.5")
            .replace("force_gain: 1.02", "force_gain: 0.9")
            .replace("pad_x: [-0.009, 0.009]", "pad_x: [0.009, -0.009]"))
    found = problems(tmp_path, text)
    assert any(f":{line_of(text, 'slip_fraction:')}:" in p and "below 1" in p for p in found), found
    assert any(f":{line_of(text, 'max_tries:')}:" in p and "whole number" in p for p in found), found
    assert any(f":{line_of(text, 'force_gain:')}:" in p and "greater than 1" in p for p in found), found
    assert any(f":{line_of(text, 'pad_x:')}:" in p and "min < max" in p for p in found), found


def test_sensors_without_reactive_is_refused(tmp_path: Path) -> None:
    start, end = GOOD.index("  # The reactive grasp, lift"), GOOD.index("gripper:")
    text = GOOD[:start] + "\n" + GOOD[end:]
    found = problems(tmp_path, text)
    assert any("needs 'reactive' too" in p for p in found), found
