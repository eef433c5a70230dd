"""The JSON Schema of the tree format (``bt-manip schema``), generated from the node registry.

It describes what ``docs/tree_format.md`` does: the top-level keys, tree inputs and outputs, subtree
definitions and calls, and one entry per registered node type with its ports (their types, choices,
defaults, literal-only and required flags), its children (none, ``child``, or ``children``) and its
description. Editors' YAML language servers use it to complete and check tree files. It checks the
shape of a file only; what needs the whole file (undefined keys, duplicate names, includes, reference
types) stays with ``bt-manip validate``.
"""

from __future__ import annotations

import dataclasses
import enum
import types
import typing
from typing import Any

from bt_manip import msgs
from bt_manip.geometry import Pose
from bt_manip.language.defaults import default_registry
from bt_manip.language.loader import INPUT_KEYS, OUTPUT_KEYS, SUBTREE_CALL, SUBTREE_KEYS, TOP_KEYS
from bt_manip.language.ports import Port
from bt_manip.language.registry import NodeType, Registry

DRAFT = "http://json-schema.org/draft-07/schema#"
IDENT = r"^[A-Za-z_][A-Za-z0-9_]*$"
REF = r"^\$[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$"
OUT_REF = r"^\$[A-Za-z_][A-Za-z0-9_]*$"
STATUSES = ("SUCCESS", "FAILURE", "RUNNING")
ENUMS: dict[str, type[enum.Enum]] = {e.__name__: e for e in
                                     (msgs.ManipulationResult, msgs.GraspResultCode, msgs.PlaceLocationResultCode)}
MESSAGES: dict[str, type] = {m.__name__: m for m in msgs.MESSAGES}


def _ref(name: str) -> dict[str, Any]:
    return {"$ref": f"#/definitions/{name}"}


class _Builder:
    def __init__(self) -> None:
        self.defs: dict[str, Any] = {}

    # ------------------------------------------------------------------ values of port types
    def literal(self, type_name: str) -> dict[str, Any]:
        """The schema of a literal of port type ``type_name``."""
        if type_name.startswith("list[") and type_name.endswith("]"):
            return {"type": "array", "items": self.literal(type_name[5:-1])}
        simple: dict[str, dict[str, Any]] = {"int": {"type": "integer"}, "float": {"type": "number"}, "bool": {"type": "boolean"},
                  "str": {"type": "string"}, "list": {"type": "array"}, "dict": {"type": "object"}, "any": {},
                  "status": {"enum": [*STATUSES, *(s.lower() for s in STATUSES)]}}
        if type_name in simple:
            return dict(simple[type_name])
        if type_name == "pose":
            return self._message_def(Pose, "pose")
        if type_name in ENUMS:
            return {"enum": list(ENUMS[type_name].__members__)}
        if type_name in MESSAGES:
            return self._message_def(MESSAGES[type_name], type_name)
        return {}  # a port type registered by a plug-in: its converter alone knows

    def _message_def(self, cls: type, name: str) -> dict[str, Any]:
        if name not in self.defs:
            self.defs[name] = {}  # placeholder: messages nest
            self.defs[name] = self._message(cls)
        return _ref(name)

    def _message(self, cls: type) -> dict[str, Any]:
        if cls is Pose:
            return {"type": "object", "description": "a pose: position [x, y, z] (m), orientation quaternion [x, y, z, w]",
                    "additionalProperties": False,
                    "properties": {"position": _numbers(3), "orientation": _numbers(4)}}
        hints = typing.get_type_hints(cls)
        props = {f.name: self._field(hints[f.name]) for f in dataclasses.fields(cls)}
        return {"type": "object", "description": (cls.__doc__ or "").strip().splitlines()[0],
                "additionalProperties": False, "properties": props}

    def _field(self, tp: Any) -> dict[str, Any]:
        origin = typing.get_origin(tp)
        if origin in (typing.Union, types.UnionType):
            options = [self._field(a) for a in typing.get_args(tp) if a is not type(None)]
            return {"anyOf": [*options, {"type": "null"}]}
        if tp is Pose:
            return self._message_def(Pose, "pose")
        if isinstance(tp, type) and issubclass(tp, enum.Enum):
            return {"anyOf": [{"enum": list(tp.__members__)}, {"enum": [int(m.value) for m in tp]}]}
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            return self._message_def(tp, tp.__name__)
        if origin is tuple:
            args = typing.get_args(tp)
            if len(args) == 2 and args[1] is Ellipsis:
                return {"type": "array", "items": self._field(args[0])}
            return {"type": "array", "items": [self._field(a) for a in args], "minItems": len(args),
                    "maxItems": len(args)}
        return {float: {"type": "number"}, int: {"type": "integer"}, bool: {"type": "boolean"},
                str: {"type": "string"}}.get(tp, {})

    # ------------------------------------------------------------------ ports and nodes
    def port(self, port: Port) -> dict[str, Any]:
        text = f"{port.direction} ({port.type})"
        if port.is_input:
            text += ", required" if port.required else f", default {msgs.to_dict(port.default)!r}"
        if port.literal_only:
            text += ", literal only"
        if port.description:
            text += f": {port.description}"
        if not port.is_input:
            return {"type": "string", "pattern": OUT_REF, "description": text + " (a blackboard reference $key)"}
        lit = self.literal(port.type)
        if port.choices is not None:
            lit = {"enum": list(port.choices)}
        if port.literal_only:
            return {**lit, "description": text}
        return {"anyOf": [{"type": "string", "pattern": REF}, lit], "description": text}

    def node_args(self, nt: NodeType) -> dict[str, Any]:
        props: dict[str, Any] = {"name": {"type": "string", "pattern": r"\S", "description": "the node's name"}}
        props.update({p.name: self.port(p) for p in nt.ports})
        required = [p.name for p in nt.ports if p.is_input and p.required]
        out: dict[str, Any] = {"type": "object", "description": f"{nt.kind}: {nt.description}",
                               "properties": props, "additionalProperties": False}
        if nt.kind == "composite":
            props["children"] = {"type": "array", "items": _ref("node"), "minItems": 1}
            required.append("children")
        elif nt.kind == "decorator":
            props["child"] = _ref("node")
            props["children"] = {"type": "array", "items": _ref("node"), "minItems": 1, "maxItems": 1}
            out["oneOf"] = [{"required": ["child"]}, {"required": ["children"]}]
        if required:
            out["required"] = required
        elif nt.kind == "leaf":
            out["type"] = ["object", "null"]
        return out


def _numbers(n: int) -> dict[str, Any]:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n}


def _vars(inputs: bool, type_names: list[str]) -> dict[str, Any]:
    type_schema = {"anyOf": [{"enum": type_names}, {"type": "string", "pattern": r"^list\[.+\]$"}],
                   "description": "a port type name"}
    body: dict[str, Any] = {"type": ["object", "null"], "additionalProperties": False,
                            "properties": {"type": type_schema, "description": {"type": "string"}}}
    if inputs:
        body["properties"].update({"required": {"type": "boolean"}, "default": {}})
    assert set(body["properties"]) == set(INPUT_KEYS if inputs else OUTPUT_KEYS)
    return {"type": ["object", "null"], "propertyNames": {"pattern": IDENT},
            "additionalProperties": {"anyOf": [type_schema, body]},
            "description": "the caller's keys: name: {type, required, default, description}, or name: TYPE"
            if inputs else "keys written for the caller: name: {type, description}, or name: TYPE"}


def tree_schema(registry: Registry | None = None) -> dict[str, Any]:
    """The JSON Schema (draft-07) of a tree file for the node types of ``registry`` (default: :func:`default_registry`)."""
    reg = registry if registry is not None else default_registry()
    b = _Builder()
    node_types = list(reg)
    bare = [nt.name for nt in node_types if nt.kind == "leaf" and not any(p.required for p in nt.ports)]
    call = {"type": "object", "description": "a subtree call: ref (the subtree), name (the instance), ports",
            "additionalProperties": False, "required": ["ref"],
            "properties": {"ref": {"type": "string", "description": "the subtree: NAME or FILE_TREE.NAME"},
                           "name": {"type": "string", "pattern": r"\S"},
                           "ports": {"type": ["object", "null"], "propertyNames": {"pattern": IDENT},
                                     "description": "the subtree's inputs and outputs: $key or literal"}}}
    typed = {nt.name: b.node_args(nt) for nt in node_types}
    typed[SUBTREE_CALL] = call
    b.defs["node"] = {
        "description": "a node: {Type: {name: ..., ports..., child/children}}, or a bare type name",
        "oneOf": [{"type": "string", "enum": bare},
                  {"type": "object", "minProperties": 1, "maxProperties": 1,
                   "propertyNames": {"enum": sorted(typed)}, "properties": typed}]}
    b.defs["vars_in"] = _vars(True, reg.port_types.names())
    b.defs["vars_out"] = _vars(False, reg.port_types.names())
    subtree_props = {"description": {"type": "string"}, "inputs": _ref("vars_in"), "outputs": _ref("vars_out"),
                     "root": _ref("node")}
    assert set(subtree_props) == set(SUBTREE_KEYS)
    subtree = {"type": "object", "additionalProperties": False, "required": ["root"], "properties": subtree_props}
    top = {"tree": {"type": "string", "pattern": IDENT, "description": "the tree's name (default: the file stem)"},
           "description": {"type": "string"},
           "include": {"anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string", "minLength": 1}}],
                       "description": "files whose trees become subtrees (relative to this file)"},
           "inputs": _ref("vars_in"), "outputs": _ref("vars_out"),
           "subtrees": {"type": ["object", "null"], "propertyNames": {"pattern": IDENT},
                        "additionalProperties": subtree},
           "root": _ref("node")}
    assert set(top) == set(TOP_KEYS)
    return {"$schema": DRAFT, "title": "bt_manip tree file",
            "description": "A behaviour tree of bt_manip (see docs/tree_format.md); generated by `bt-manip schema`.",
            "type": "object", "additionalProperties": False, "properties": top,
            "anyOf": [{"required": ["root"]}, {"required": ["subtrees"]}],
            "definitions": dict(sorted(b.defs.items()))}
