"""Registry, ports and port types."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import py_trees
import pytest

from bt_manip import msgs
from bt_manip.errors import BtManipError, TreeError
from bt_manip.language import (
    Bindings,
    Blackboard,
    BtNode,
    Port,
    PortError,
    Registry,
    RegistryError,
    default_registry,
    loads_tree,
    make_node,
    register_node,
    register_port_type,
)
from bt_manip.language import registry as registry_module

Status = py_trees.common.Status


class Plan(BtNode):
    """Plans things for the goal.

    More text that is not in the manifest.
    """

    PORTS = (
        Port.input("goal", "PickupGoal", required=True, description="the pickup goal"),
        Port.input("max_grasps", "int", default=20, description="at most this many"),
        Port.output("grasps", "list", description="ordered candidates"),
    )

    def update(self) -> Status:
        goal = self.read("goal")
        self.write("grasps", [goal.arm_name] * self.read("max_grasps"))
        return Status.SUCCESS


def test_register_forms_and_duplicates() -> None:
    reg = Registry()
    assert register_node(Plan, registry=reg) is Plan
    t = reg["Plan"]
    assert t.kind == "leaf" and t.description == "Plans things for the goal."
    assert [p.name for p in t.ports] == ["goal", "max_grasps", "grasps"]
    with pytest.raises(RegistryError, match="node type 'Plan' is already registered"):
        register_node(Plan, registry=reg)
    register_node(Plan, name="PlanAgain", registry=reg)
    assert "PlanAgain" in reg

    @register_node(name="Other", registry=reg)
    class Renamed(Plan):
        NODE_TYPE = "Ignored"

    assert "Other" in reg and "Ignored" not in reg

    class Typed(Plan):
        NODE_TYPE = "TypedPlan"

    reg.register(Typed)
    assert "TypedPlan" in reg


def test_bad_registrations() -> None:
    reg = Registry()

    class BadType(BtNode):
        PORTS = (Port.input("x", "integer"),)

    with pytest.raises(RegistryError, match="unknown type 'integer' \\(did you mean 'int'\\?\\)"):
        reg.register(BadType)

    class Reserved(BtNode):
        PORTS = (Port.input("name", "str"),)

    with pytest.raises(RegistryError, match="reserved"):
        reg.register(Reserved)
    with pytest.raises(RegistryError, match="must subclass"):
        reg.register(dict)


def test_builtin_manifest() -> None:
    reg = default_registry()
    names = set(reg.names())
    assert {"Sequence", "Selector", "Parallel", "Retry", "Repeat", "Timeout", "Inverter", "OneShot", "EternalGuard",
            "Condition", "SuccessIsFailure", "FailureIsSuccess", "FailureIsRunning", "SuccessIsRunning",
            "RunningIsFailure", "RunningIsSuccess", "SetBlackboard", "CheckBlackboard", "Wait", "TryEach",
            "Scripted"} <= names
    manifest = {t["type"]: t for t in reg.manifest()}
    ports = {p["name"]: p for p in manifest["TryEach"]["ports"]}
    assert manifest["TryEach"]["kind"] == "decorator"
    assert ports["items"] == {"name": "items", "direction": "input", "type": "list", "required": True,
                              "description": "the candidates, best first"}
    assert ports["index"]["direction"] == "output" and ports["index"]["type"] == "int"
    assert ports["continue_if"]["default"] is True
    assert manifest["Parallel"]["ports"][0]["choices"] == ["SuccessOnAll", "SuccessOnOne", "SuccessOnSelected"]


def test_entry_point_plugins(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[Any] = []

    def plugin(reg: Registry) -> None:
        calls.append(reg)
        reg.register(Plan, name="PluginPlan")

    def broken(reg: Registry) -> None:
        raise RuntimeError("boom")

    eps = [SimpleNamespace(name="good", value="pkg:plugin", load=lambda: plugin),
           SimpleNamespace(name="bad", value="pkg:broken", load=lambda: broken)]
    monkeypatch.setattr(registry_module, "entry_points", lambda group: eps if group == "bt_manip.nodes" else [])
    reg = Registry()
    reg.discover()
    assert calls == [reg] and "PluginPlan" in reg
    assert any("boom" in e for e in reg.load_errors)


def test_message_ports_and_read_write() -> None:
    reg = default_registry().copy()
    reg.register(Plan)
    spec = loads_tree("inputs: {goal: {type: PickupGoal}}\n"
                      "root:\n  Plan: {goal: {arm_name: left}, max_grasps: 2, grasps: $g}\n", "m.yaml", reg)
    assert spec.root is not None
    goal = spec.root.ports["goal"].value  # type: ignore[union-attr]
    assert isinstance(goal, msgs.PickupGoal) and goal.arm_name == "left"
    with pytest.raises(TreeError, match="m.yaml:2:10: root.goal: port 'goal' of Plan \\(PickupGoal\\): "
                                        "PickupGoal.arm_name: expected a string"):
        loads_tree("root:\n  Plan: {goal: {arm_name: 3}}\n", "m.yaml", reg)
    bb = Blackboard()
    node = make_node("Plan", registry=reg, blackboard=bb, goal="$goal", max_grasps=3, grasps="$out")
    bb.set("goal", msgs.PickupGoal(arm_name="arm"))
    node.tick_once()
    assert node.status == Status.SUCCESS and bb["out"] == ["arm", "arm", "arm"]


def test_read_errors_and_defaults() -> None:
    bb = Blackboard()
    node = Plan("p", Bindings.of(bb, goal="$goal", grasps="$g"))
    assert node.read("max_grasps") == 20
    with pytest.raises(PortError, match="required input 'goal' has no value \\(blackboard key 'goal' is not set\\)"):
        node.read("goal")
    with pytest.raises(PortError, match="has no input port 'gaol'"):
        node.read("gaol")
    with pytest.raises(PortError, match="has no output port 'grsps'"):
        node.write("grsps", 1)
    unbound = Plan("q", Bindings.of(bb, goal=msgs.PickupGoal()))
    unbound.write("grasps", [1])  # an unbound output is dropped
    assert "grasps" not in bb


def test_register_port_type() -> None:
    def even(v: Any) -> int:
        if not isinstance(v, int) or v % 2:
            raise ValueError(f"expected an even integer, got {v!r}")
        return v

    register_port_type("even_test", even)
    with pytest.raises(BtManipError, match="already registered"):
        register_port_type("even_test", even)
    reg = Registry()

    class Evens(BtNode):
        PORTS = (Port.input("n", "even_test", default=0), Port.input("many", "list[even_test]", default=[]))

    reg.register(Evens)
    base = default_registry().copy()
    base.register(Evens)
    loads_tree("root: {Evens: {n: 4, many: [2, 6]}}", "e.yaml", base)
    with pytest.raises(TreeError) as info:
        loads_tree("root: {Evens: {n: 3, many: [2, 5]}}", "e.yaml", base)
    assert [p.message for p in info.value.problems] == [
        "port 'n' of Evens (even_test): expected an even integer, got 3",
        "port 'many' of Evens (list[even_test]): element [1]: expected an even integer, got 5"]
