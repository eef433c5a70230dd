"""BehaviorTree.CPP v4 XML for a tree (``bt-manip export TREE --format btcpp``), and back.

The file is what BT.CPP's factory and Groot2 read: ``<root BTCPP_format="4" main_tree_to_execute=...>``,
one ``<BehaviorTree ID=...>`` per tree and subtree definition, and a ``<TreeNodesModel>`` that
describes every node type that is not a BT.CPP built-in, with its typed ports, so that Groot2 draws
the tree and shows the ports.

Nodes with a BT.CPP equivalent of the same semantics take its name (:data:`MAPPED`): a Sequence
with memory is BT.CPP's ``Sequence`` (it resumes at the running child), without memory a
``ReactiveSequence``; a Selector with memory is a ``Fallback``, without a ``ReactiveFallback``;
``Retry`` is ``RetryUntilSuccessful``, ``Repeat`` ``Repeat``, ``Timeout`` ``Timeout`` (msec),
``FailureIsSuccess`` / ``SuccessIsFailure`` ``ForceSuccess`` / ``ForceFailure``, ``Success`` /
``Failure`` ``AlwaysSuccess`` / ``AlwaysFailure``, ``Parallel`` ``Parallel`` (success_count,
failure_count). Every other type (``TryEach``, ``ForEach``, ``Attempt``, the manipulation nodes, ...)
keeps its name and is described as a custom node in the model. Blackboard references ``$key`` are
written ``{key}`` (a field reference ``$key.f`` as ``{key.f}``); literals as text (structured
values as JSON). :func:`read_btcpp` reads such a file back into bt_manip's types, names and ports.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from bt_manip import msgs
from bt_manip.errors import BtManipError
from bt_manip.language.node import ref_text
from bt_manip.language.registry import NodeType, Registry
from bt_manip.language.spec import Literal, NodeSpec, PortValue, Ref, SubtreeDef, TreeSpec

KIND_TAGS = {"leaf": "Action", "decorator": "Decorator", "composite": "Control"}


class ExportError(BtManipError):
    """A tree or log cannot be exported, or an XML file cannot be read back."""


def encode(value: Any) -> str:
    """A port value as BT.CPP attribute text: ``{key}`` for a reference, text for a literal."""
    if isinstance(value, Ref):
        return "{" + ref_text(value.key, value.fields) + "}"
    if isinstance(value, Literal):
        value = value.value
    value = msgs.to_dict(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return str(value)
    return json.dumps(value)


def decode(text: str) -> str:
    """Attribute text back in bt_manip's notation: ``{key}`` -> ``$key``; other text unchanged."""
    if text.startswith("{") and text.endswith("}") and text[1:-1].replace(".", "_").isidentifier():
        return "$" + text[1:-1]
    return text


# --------------------------------------------------------------------------- the mapping
@dataclass(frozen=True)
class Mapped:
    """A bt_manip type with a BT.CPP equivalent: ``tag(ports)`` names the BT.CPP type for the node's
    effective literal ports, ``keeps`` are the bt_manip ports the BT.CPP form carries, ``to_btcpp`` /
    ``from_btcpp`` translate them (text both ways)."""

    tags: tuple[str, ...]
    tag: Callable[[dict[str, Any]], str]
    keeps: tuple[str, ...] = ()
    to_btcpp: Callable[[dict[str, Any]], dict[str, str]] = lambda p: {}
    from_btcpp: Callable[[str, dict[str, str]], dict[str, str]] = lambda tag, a: {}


def _flag(v: Any) -> str:
    return "true" if v else "false"


MAPPED: dict[str, Mapped] = {
    "Sequence": Mapped(("Sequence", "ReactiveSequence"),
                       lambda p: "Sequence" if p["memory"] else "ReactiveSequence", ("memory",),
                       from_btcpp=lambda tag, a: {"memory": _flag(tag == "Sequence")}),
    "Selector": Mapped(("Fallback", "ReactiveFallback"),
                       lambda p: "Fallback" if p["memory"] else "ReactiveFallback", ("memory",),
                       from_btcpp=lambda tag, a: {"memory": _flag(tag == "Fallback")}),
    "Retry": Mapped(("RetryUntilSuccessful",), lambda p: "RetryUntilSuccessful", ("num_failures",),
                    lambda p: {"num_attempts": str(p["num_failures"])},
                    lambda tag, a: {"num_failures": a["num_attempts"]}),
    "Repeat": Mapped(("Repeat",), lambda p: "Repeat", ("num_success",), lambda p: {"num_cycles": str(p["num_success"])},
                     lambda tag, a: {"num_success": a["num_cycles"]}),
    "Timeout": Mapped(("Timeout",), lambda p: "Timeout", ("duration",), lambda p: {"msec": str(round(1000 * p["duration"]))},
                      lambda tag, a: {"duration": str(int(a["msec"]) / 1000)}),
    "Inverter": Mapped(("Inverter",), lambda p: "Inverter"),
    "FailureIsSuccess": Mapped(("ForceSuccess",), lambda p: "ForceSuccess"),
    "SuccessIsFailure": Mapped(("ForceFailure",), lambda p: "ForceFailure"),
    "Success": Mapped(("AlwaysSuccess",), lambda p: "AlwaysSuccess"),
    "Failure": Mapped(("AlwaysFailure",), lambda p: "AlwaysFailure"),
}
# Parallel maps when its policy has a BT.CPP form (SuccessOnSelected stays a custom node).
_PARALLEL_COUNTS = {"SuccessOnAll": -1, "SuccessOnOne": 1}
MAPPED["Parallel"] = Mapped(
    ("Parallel",), lambda p: "Parallel", ("policy",),
    lambda p: {"success_count": str(_PARALLEL_COUNTS[p["policy"]]), "failure_count": "1"},
    lambda tag, a: {"policy": "SuccessOnAll" if a["success_count"] == "-1" else "SuccessOnOne"})
REVERSE = {tag: name for name, m in MAPPED.items() for tag in m.tags}


def is_mapped(node_type: str, literals: dict[str, Any]) -> bool:
    """Whether a node of ``node_type`` with these effective literal ports has a BT.CPP equivalent."""
    if node_type == "Parallel":
        return literals.get("policy") in _PARALLEL_COUNTS and literals.get("synchronise", True)
    return node_type in MAPPED


def effective(nt: NodeType, ports: dict[str, PortValue]) -> dict[str, Any]:
    """The literal ports of a node with the type's defaults filled in."""
    out = {p.name: p.default for p in nt.ports if p.is_input}
    out.update({k: v.value for k, v in ports.items() if isinstance(v, Literal)})
    return out


# --------------------------------------------------------------------------- export
class _Writer:
    def __init__(self, spec: TreeSpec) -> None:
        self.spec = spec
        self.registry: Registry = spec.registry
        self.used: dict[str, NodeType] = {}
        self.ids = tree_ids(spec)

    def node(self, n: NodeSpec, parent: ET.Element) -> None:
        if n.type == "Subtree":
            assert n.subtree is not None
            el = ET.SubElement(parent, "SubTree", {"ID": self.ids[n.subtree], "name": n.name})
            for k, v in n.ports.items():
                el.set(k, encode(v))
            return
        nt = self.registry[n.type]
        lits = effective(nt, n.ports)
        if is_mapped(n.type, lits):
            m = MAPPED[n.type]
            el = ET.SubElement(parent, m.tag(lits), {"name": n.name})
            for k, text in m.to_btcpp(lits).items():
                el.set(k, text)
        else:
            self.used[n.type] = nt
            el = ET.SubElement(parent, n.type, {"name": n.name})
            for k, v in n.ports.items():
                el.set(k, encode(v))
        for c in n.children:
            self.node(c, el)

    def model(self, root: ET.Element) -> None:
        model = ET.SubElement(root, "TreeNodesModel")
        for name in sorted(self.used):
            node_model(model, self.used[name])
        for key, d in self.spec.defs.items():
            if d.root is None:
                continue
            el = ET.SubElement(model, "SubTree", {"ID": self.ids[key]})
            for v in d.inputs.values():
                port_model(el, "input", v.name, v.type, v.description,
                           encode(Literal(v.default)) if v.has_default else None)
            for v in d.outputs.values():
                port_model(el, "output", v.name, v.type, v.description, None)


def node_model(model: ET.Element, nt: NodeType) -> None:
    """A custom node type's entry of ``<TreeNodesModel>``: ``<Action|Decorator|Control ID=...>`` and its ports."""
    el = ET.SubElement(model, KIND_TAGS[nt.kind], {"ID": nt.name})
    for p in nt.ports:
        port_model(el, p.direction, p.name, p.type, p.description,
                   None if not p.is_input or p.required or p.default is None else encode(Literal(p.default)))


def port_model(parent: ET.Element, direction: str, name: str, type_name: str, description: str,
               default: str | None) -> None:
    """One ``<input_port>`` / ``<output_port>`` of a node model (BT.CPP's manifest layout)."""
    el = ET.SubElement(parent, f"{direction}_port", {"name": name, "type": type_name})
    if default is not None:
        el.set("default", default)
    if description:
        el.text = description


def tree_ids(spec: TreeSpec) -> dict[str, str]:
    """The ``BehaviorTree`` ID of every definition: the main tree's name, its own subtrees by name,
    an included file's trees as the includer names them (``file_tree`` and ``file_tree.sub``)."""
    file_names = {d.file: d.name for k, d in spec.defs.items() if k.endswith("::")}
    out = {}
    for key, d in spec.defs.items():
        if key.endswith("::"):
            out[key] = d.name
        elif d.file == spec.file:
            out[key] = d.name
        else:
            out[key] = f"{file_names.get(d.file, d.file)}.{d.name}"
    return out


def _definitions(spec: TreeSpec) -> list[SubtreeDef]:
    main = [spec.main] if spec.main.root is not None else []
    return main + [d for k, d in spec.defs.items() if d is not spec.main and d.root is not None]


def export_btcpp(spec: TreeSpec) -> str:
    """The BT.CPP v4 XML of a validated tree (every definition it reaches, and the node models).

    Raises:
        ExportError: the file is a library without a main tree.
    """
    if spec.main.root is None:
        raise ExportError(f"{spec.file}: a library of subtrees (no 'root'): there is no main tree to export")
    w = _Writer(spec)
    root = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": spec.name})
    for d in _definitions(spec):
        bt = ET.SubElement(root, "BehaviorTree", {"ID": w.ids[d.key]})
        assert d.root is not None
        w.node(d.root, bt)
    w.model(root)
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="unicode") + "\n"


# --------------------------------------------------------------------------- reading back
@dataclass
class XmlNode:
    """A node read back from BT.CPP XML in bt_manip's terms: type, name, ports as text
    (references as ``$key``), children; ``ref`` is a SubTree's ID."""

    type: str
    name: str
    ports: dict[str, str]
    children: list[XmlNode] = field(default_factory=list)
    ref: str | None = None


def _read(el: ET.Element) -> XmlNode:
    attrs = {k: v for k, v in el.attrib.items() if not k.startswith("_")}
    name = attrs.pop("name", el.tag)
    if el.tag == "SubTree":
        ref = attrs.pop("ID")
        return XmlNode("Subtree", name, {k: decode(v) for k, v in attrs.items()}, ref=ref)
    kids = [_read(c) for c in el]
    if el.tag in REVERSE:
        t = REVERSE[el.tag]
        return XmlNode(t, name, MAPPED[t].from_btcpp(el.tag, attrs), kids)
    return XmlNode(el.tag, name, {k: decode(v) for k, v in attrs.items()}, kids)


def read_btcpp(text: str, source: str = "XML") -> dict[str, XmlNode]:
    """Each ``BehaviorTree`` of a BT.CPP v4 file (as :func:`export_btcpp` writes them) by ID.

    Raises:
        ExportError: not XML, or not a BT.CPP v4 file.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ExportError(f"{source}: not XML: {exc}") from None
    if root.tag != "root" or root.get("BTCPP_format") != "4":
        raise ExportError(f"{source}: not a BT.CPP v4 file (expected <root BTCPP_format=\"4\">)")
    out = {}
    for bt in root.findall("BehaviorTree"):
        kids = list(bt)
        if len(kids) != 1:
            raise ExportError(f"{source}: BehaviorTree {bt.get('ID')!r} has {len(kids)} root nodes, expected 1")
        out[bt.get("ID", "")] = _read(kids[0])
    return out
