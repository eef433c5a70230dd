"""The tree language: node registry with typed ports, YAML tree files, validation, building.

Authoring a node::

    class PlanGrasps(BtNode):
        \"\"\"Plans grasp candidates for the goal's target.\"\"\"
        PORTS = (Port.input("goal", "PickupGoal", required=True), Port.output("grasps", "list"))
        def update(self):
            self.write("grasps", plan(self.read("goal")))
            return py_trees.common.Status.SUCCESS

Registering it (explicitly, as in BT.CPP's factory): ``registry.register(PlanGrasps)``; a project
node is listed in ``bt_manip.behaviours.NODES``, which :func:`default_registry` registers. A port
type: ``registry.add_port_type(name, converter)``.

Loading and building: ``spec = load_tree("trees/pickup.yaml")`` (raises
:class:`~bt_manip.errors.TreeError` with every problem), ``built = build(spec, services, inputs)``.
The format is described in ``docs/tree_format.md``.
"""

from __future__ import annotations

from bt_manip.language.builder import BuiltTree, NodeInfo, build, convert_inputs, make_node
from bt_manip.language.builtins import ForEach, IfThenElse, SubtreeNode, TryEach, register_builtins
from bt_manip.language.defaults import default_registry
from bt_manip.language.loader import load_tree, loads_tree, validate_files
from bt_manip.language.node import Binding, Bindings, Blackboard, BtDecorator, BtNode
from bt_manip.language.ports import MISSING, Port, PortError, PortTypes
from bt_manip.language.registry import ENTRY_POINT_GROUP, NodeType, Registry, RegistryError, register_node
from bt_manip.language.spec import Literal, NodeSpec, Ref, SubtreeDef, TreeSpec, VarDecl

__all__ = [
    "ENTRY_POINT_GROUP", "MISSING", "Binding", "Bindings", "Blackboard", "BtDecorator", "BtNode",
    "BuiltTree", "IfThenElse", "Literal", "NodeInfo", "NodeSpec", "NodeType", "Port", "PortError", "PortTypes", "Ref",
    "Registry", "RegistryError", "SubtreeDef", "SubtreeNode", "TreeSpec", "TryEach", "ForEach", "VarDecl", "build",
    "convert_inputs", "default_registry", "load_tree", "loads_tree", "make_node", "register_builtins", "register_node",
    "validate_files",
]
