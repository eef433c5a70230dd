"""Instantiating a :class:`~bt_manip.language.spec.TreeSpec` as py_trees behaviours.

Blackboard scopes: the main tree's keys are used as written (``goal``). Each subtree call opens a
scope named by the call's name; a subtree port bound to a parent reference ``$k`` *is* the
parent's key (remapping), every other key of the subtree is private, stored as
``<scope>/<key>`` (``pickup/grasp``; nested: ``pick_and_place/pickup/grasp``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import py_trees

from bt_manip.errors import BtManipError, Problem, TreeError, choices_text, suggest
from bt_manip.language.builtins import SubtreeNode
from bt_manip.language.node import Binding, Bindings, Blackboard
from bt_manip.language.ports import PortTypes
from bt_manip.language.spec import NodeSpec, Ref, SubtreeDef, TreeSpec

if TYPE_CHECKING:
    from bt_manip.language.registry import Registry
    from bt_manip.services.base import Services

Behaviour = py_trees.behaviour.Behaviour


@dataclass
class NodeInfo:
    """What the executive knows of one built node.

    Attributes:
        index: Position in :attr:`BuiltTree.nodes` (depth-first order).
        behaviour: The py_trees behaviour.
        name: Its name.
        type: Its node type (``Subtree`` for subtree instances).
        kind: Display kind: ``sequence_with_memory``, ``sequence_without_memory``,
            ``selector_with_memory``, ``selector_without_memory``, ``parallel``, ``decorator``, ``behaviour``.
        depth: 0 for the root.
        parent: Index of the parent, or -1.
        path: Slash-separated names from the root's scope, e.g. ``pickup/approach/MoveTo``.
        file: Defining file, ``line``: its line.
    """

    index: int
    behaviour: Behaviour
    name: str
    type: str
    kind: str
    depth: int
    parent: int
    path: str
    file: str = ""
    line: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.index, "name": self.name, "type": self.type, "kind": self.kind, "depth": self.depth,
                "parent": self.parent, "path": self.path}


@dataclass
class BuiltTree:
    """A built tree: its root behaviour, blackboard and node table."""

    spec: TreeSpec
    root: Behaviour
    blackboard: Blackboard
    nodes: list[NodeInfo] = field(default_factory=list)

    def find(self, name: str) -> list[NodeInfo]:
        """Nodes whose name or path is ``name`` (a path suffix such as ``approach/MoveTo`` also matches)."""
        out = [n for n in self.nodes if n.name == name or n.path == name]
        if not out and "/" in name:
            out = [n for n in self.nodes if n.path.endswith("/" + name)]
        return out

    def suggest(self, name: str) -> str:
        """A did-you-mean suffix for an unknown node name."""
        return suggest(name, sorted({n.name for n in self.nodes}))


def kind_of(b: Behaviour) -> str:
    """The py_trees display kind of a behaviour (as py_trees.display names them)."""
    if isinstance(b, py_trees.composites.Parallel):
        return "parallel"
    if isinstance(b, py_trees.decorators.Decorator):
        return "decorator"
    if isinstance(b, py_trees.composites.Sequence):
        return "sequence_with_memory" if b.memory else "sequence_without_memory"
    if isinstance(b, py_trees.composites.Selector):
        return "selector_with_memory" if b.memory else "selector_without_memory"
    return "behaviour"


def convert_inputs(d: SubtreeDef, inputs: Mapping[str, Any], *, strict: bool = True,
                   port_types: PortTypes | None = None) -> dict[str, Any]:
    """Check and convert the values given for a definition's inputs (defaults filled in), by the
    declared types of ``port_types`` (default: the standard types).

    Raises:
        TreeError: unknown inputs, missing required inputs (when ``strict``), values of the wrong type.
    """
    types = port_types if port_types is not None else PortTypes.standard()
    problems: list[Problem] = []
    out: dict[str, Any] = {}
    for key, value in inputs.items():
        decl = d.inputs.get(key)
        if decl is None:
            problems.append(Problem("inputs", 0, 0, key, f"unknown input '{key}' of tree '{d.name}'"
                                    f"{suggest(key, d.inputs)}; inputs: {choices_text(d.inputs) or 'none'}"))
            continue
        try:
            out[key] = types.convert(decl.type, value)
        except ValueError as exc:
            problems.append(Problem("inputs", 0, 0, key, f"input '{key}' ({decl.type}): {exc}"))
    for decl in d.inputs.values():
        if decl.name in out:
            continue
        if decl.has_default:
            out[decl.name] = decl.default
        elif decl.required and strict:
            problems.append(Problem("inputs", 0, 0, decl.name, f"missing required input '{decl.name}' "
                                                               f"({decl.type}) of tree '{d.name}'"))
    if problems:
        raise TreeError(problems)
    return out


class _Builder:
    def __init__(self, spec: TreeSpec, services: Services | None, blackboard: Blackboard) -> None:
        self.spec = spec
        self.services = services
        self.bb = blackboard
        self.nodes: list[NodeInfo] = []

    def node(self, n: NodeSpec, keymap: dict[str, Ref], prefix: str, path: str, depth: int, parent: int) -> Behaviour:
        index = len(self.nodes)
        my_path = f"{path}/{n.name}" if path else n.name
        info = NodeInfo(index, None, n.name, n.type, "behaviour", depth, parent, my_path, n.file, n.line)  # type: ignore[arg-type]
        self.nodes.append(info)

        def resolve(ref: Ref) -> Ref:
            base = keymap.get(ref.key)
            if base is None:
                return Ref(prefix + ref.key, ref.fields)
            return Ref(base.key, base.fields + ref.fields)

        if n.subtree is not None:
            d = self.spec.defs[n.subtree]
            scope = prefix + n.name + "/"
            child_map: dict[str, Ref] = {}
            for pname, pv in n.ports.items():
                if isinstance(pv, Ref):
                    child_map[pname] = resolve(pv)
                else:
                    self.bb.set(scope + pname, pv.value)
            for decl in d.inputs.values():
                if decl.name not in n.ports and decl.has_default:
                    self.bb.set(scope + decl.name, decl.default)
            assert d.root is not None
            child = self.node(d.root, child_map, scope, my_path, depth + 1, index)
            b: Behaviour = SubtreeNode(n.name, child, d.name, scope.rstrip("/"))
        else:
            nt = self.spec.registry[n.type]
            ports = {}
            for pname, pv in n.ports.items():
                if isinstance(pv, Ref):
                    r = resolve(pv)
                    port = nt.by_name[pname]
                    if r.fields and not port.is_input:
                        raise TreeError([Problem(n.file, n.line, n.column, f"{n.path}.{pname}",
                                                 f"output '{pname}' of {n.type} writes to a subtree input bound to "
                                                 f"a field reference ({r})")])
                    ports[pname] = Binding(key=r.key, fields=r.fields)
                else:
                    ports[pname] = Binding(value=pv.value)
            children = [self.node(c, keymap, prefix, my_path, depth + 1, index) for c in n.children]
            b = nt.factory(n.name, Bindings(ports, self.bb), self.services, children)
        info.behaviour = b
        info.kind = kind_of(b)
        return b


def build(spec: TreeSpec, services: Services | None = None, inputs: Mapping[str, Any] | None = None, *,
          strict_inputs: bool = True, blackboard: Blackboard | None = None) -> BuiltTree:
    """Build the behaviours of ``spec``, its blackboard initialised from ``inputs`` and defaults.

    Args:
        spec: A validated tree.
        services: The services bundle given to every node (None for trees of generic nodes).
        inputs: Values of the tree's inputs (plain data is converted by the declared types).
        strict_inputs: Whether a missing required input is an error (``False`` to render a tree).
        blackboard: The blackboard to use (a new one by default).

    Raises:
        TreeError: bad inputs, or a file with no root.
    """
    if spec.root is None:
        raise TreeError([Problem(spec.file, 0, 0, "", "no 'root': nothing to build")])
    bb = blackboard if blackboard is not None else Blackboard()
    for key, value in convert_inputs(spec.main, inputs or {}, strict=strict_inputs,
                                     port_types=spec.registry.port_types).items():
        bb.set(key, value)
    builder = _Builder(spec, services, bb)
    root = builder.node(spec.root, {}, "", "", 0, -1)
    return BuiltTree(spec, root, bb, builder.nodes)


def make_node(type_name: str, *, services: Services | None = None, blackboard: Blackboard | None = None,
              name: str = "", children: list[Behaviour] | None = None, registry: Registry | None = None,
              **ports: Any) -> Behaviour:
    """One node built outside a tree, for unit tests of behaviours: ``"$key"`` strings bind a port to
    blackboard key ``key``; other values are literals converted by the port's type.

    Raises:
        BtManipError: unknown node type or port, or a literal of the wrong type.
    """
    from bt_manip.language.defaults import default_registry

    reg = registry if registry is not None else default_registry()
    nt = reg.get(type_name)
    if nt is None:
        raise BtManipError(f"unknown node type '{type_name}'{suggest(type_name, reg.names())}")
    bindings: dict[str, Binding] = {}
    for pname, v in ports.items():
        p = nt.by_name.get(pname)
        if p is None:
            raise BtManipError(f"unknown port '{pname}' of {type_name}{suggest(pname, nt.by_name)}")
        if isinstance(v, str) and v.startswith("$") and not v.startswith("$$"):
            key, *fields = v[1:].split(".")
            bindings[pname] = Binding(key=key, fields=tuple(fields))
        else:
            try:
                bindings[pname] = Binding(value=reg.port_types.convert(p.type, v, p.choices))
            except ValueError as exc:
                raise BtManipError(f"port '{pname}' of {type_name}: {exc}") from None
    bb = blackboard if blackboard is not None else Blackboard()
    return nt.factory(name or type_name, Bindings(bindings, bb), services, list(children or []))
