"""Loading and validating tree files (the format is described in ``docs/tree_format.md``).

The whole file (and every file it includes) is checked before anything is built; every problem
is collected and raised at once as a :class:`~bt_manip.errors.TreeError`, each located as
``file:line:col: path.in.tree: message (did you mean ...)``.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bt_manip import msgs
from bt_manip.errors import InputError, Problem, TreeError, choices_text, suggest
from bt_manip.geometry import Pose
from bt_manip.language.defaults import default_registry
from bt_manip.language.node import parse_ref
from bt_manip.language.registry import Registry
from bt_manip.language.spec import Literal, NodeSpec, PortValue, Ref, SubtreeDef, TreeSpec, VarDecl
from bt_manip.yamlio import PathT, YamlDoc, load_yaml, parse_yaml, path_text, short, type_name

TOP_KEYS = ("tree", "description", "inputs", "outputs", "include", "subtrees", "root")
SUBTREE_KEYS = ("description", "inputs", "outputs", "root")
INPUT_KEYS = ("type", "required", "default", "description")
OUTPUT_KEYS = ("type", "description")
CALL_KEYS = ("ref", "name", "ports")
SUBTREE_CALL = "Subtree"


def _is_ident(s: Any) -> bool:
    return isinstance(s, str) and s.isidentifier()


@dataclass
class _File:
    """One loaded file: its name, main definition and own subtrees (name -> def key)."""

    name: str
    display: str
    main: SubtreeDef
    own: dict[str, str] = field(default_factory=dict)


@dataclass
class _Scope:
    """What a definition's nodes read, write and name, for the checks after its root is parsed."""

    d: SubtreeDef
    doc: YamlDoc
    table: dict[str, str]
    reads: list[tuple[Ref, PathT, str, str]] = field(default_factory=list)
    writes: dict[str, str] = field(default_factory=dict)
    names: dict[str, int] = field(default_factory=dict)
    instances: dict[str, int] = field(default_factory=dict)


class _Loader:
    def __init__(self, registry: Registry) -> None:
        self.registry = registry
        self.problems: list[Problem] = []
        self.defs: dict[str, SubtreeDef] = {}
        self.files: dict[Path, _File | None] = {}
        self.order: list[str] = []
        self.calls: dict[str, list[tuple[str, Problem]]] = {}

    # ------------------------------------------------------------------ helpers
    def err(self, doc: YamlDoc, ypath: PathT, tpath: str, message: str) -> None:
        line, col = doc.mark(ypath)
        self.problems.append(Problem(doc.file, line, col, tpath, message))

    # ------------------------------------------------------------------ files
    def load_path(self, display: str, stack: tuple[Path, ...]) -> _File | None:
        try:
            doc = load_yaml(display)
        except InputError as exc:
            self.problems.extend(exc.problems)
            return None
        return self.load_doc(doc, stack)

    def load_doc(self, doc: YamlDoc, stack: tuple[Path, ...]) -> _File | None:
        file = doc.file
        self.order.append(file)
        data = doc.data
        if data is None:
            self.err(doc, (), "", "empty tree file: expected a mapping with 'root' (and optionally "
                                  "'tree', 'inputs', 'outputs', 'include', 'subtrees')")
            return None
        if not isinstance(data, Mapping):
            self.err(doc, (), "", f"a tree file is a mapping with 'root', got {type_name(data)}")
            return None
        self._keys(doc, data, (), "", TOP_KEYS)
        name = Path(file).stem
        if "tree" in data:
            if _is_ident(data["tree"]):
                name = data["tree"]
            else:
                self.err(doc, ("tree",), "tree", f"the tree's name must be an identifier, got {short(data['tree'])}")
        main = SubtreeDef(f"{file}::", name, file, doc.mark(())[0], self._text(doc, data, ("description",)))
        self.defs[main.key] = main
        result = _File(name, file, main)
        table: dict[str, str] = {}
        where: dict[str, str] = {}

        # includes: each included file's main tree as its name, its subtrees as name.sub
        includes = data.get("include", [])
        if isinstance(includes, str):
            includes = [includes]
            inc_paths: list[PathT] = [("include",)]
        elif isinstance(includes, list):
            inc_paths = [("include", i) for i in range(len(includes))]
        else:
            self.err(doc, ("include",), "include", f"expected a list of file names, got {type_name(includes)}")
            includes, inc_paths = [], []
        base = os.path.dirname(file)
        for inc, ip in zip(includes, inc_paths, strict=True):
            if not isinstance(inc, str) or not inc:
                self.err(doc, ip, path_text(ip), f"expected a file name, got {short(inc)}")
                continue
            disp = os.path.normpath(os.path.join(base, inc))
            resolved = Path(disp).resolve()
            if resolved in stack:
                chain = [p.name for p in stack[stack.index(resolved):]] + [resolved.name]
                self.err(doc, ip, path_text(ip), f"include cycle: {' -> '.join(chain)}")
                continue
            if resolved in self.files:
                sub = self.files[resolved]
            else:
                if not resolved.exists():
                    self.err(doc, ip, path_text(ip), f"included file not found: {disp}")
                    self.files[resolved] = None
                    continue
                self.files[resolved] = None  # placeholder while loading
                sub = self.load_path(disp, stack + (resolved,))
                self.files[resolved] = sub
            if sub is None:
                continue
            exported = {sub.name: sub.main.key} if sub.main.root is not None else {}
            exported.update({f"{sub.name}.{n}": k for n, k in sub.own.items()})
            for n, k in exported.items():
                if n in table and table[n] != k:
                    self.err(doc, ip, path_text(ip), f"subtree name '{n}' from {disp} is already defined by {where[n]}")
                    continue
                table[n], where[n] = k, disp

        # own subtrees: interfaces first (calls may come before definitions)
        subtrees = data.get("subtrees", {})
        own_docs: list[tuple[SubtreeDef, Mapping[str, Any], PathT]] = []
        if subtrees is None:
            subtrees = {}
        if not isinstance(subtrees, Mapping):
            self.err(doc, ("subtrees",), "subtrees", f"expected a mapping of subtree names to definitions, "
                                                     f"got {type_name(subtrees)}")
            subtrees = {}
        for sname, sbody in subtrees.items():
            sp: PathT = ("subtrees", sname)
            if not _is_ident(sname):
                self.err(doc, sp, path_text(sp), f"subtree name must be an identifier, got {short(sname)}")
                continue
            if sname in table:
                self.err(doc, sp, path_text(sp), f"subtree '{sname}' is already defined by {where[sname]}")
                continue
            d = SubtreeDef(f"{file}::{sname}", sname, file, doc.mark(sp)[0])
            table[sname], where[sname] = d.key, file
            self.defs[d.key] = d
            result.own[sname] = d.key
            if not isinstance(sbody, Mapping):
                self.err(doc, sp, path_text(sp), f"a subtree is a mapping with 'root' (and optionally 'inputs', "
                                                 f"'outputs', 'description'), got {type_name(sbody)}")
                continue
            self._keys(doc, sbody, sp, path_text(sp), SUBTREE_KEYS, required=("root",))
            d.description = self._text(doc, sbody, sp + ("description",))
            d.inputs = self._vars(doc, sbody.get("inputs"), sp + ("inputs",), True)
            d.outputs = self._vars(doc, sbody.get("outputs"), sp + ("outputs",), False)
            self._both(doc, d, sp)
            own_docs.append((d, sbody, sp))
        main.inputs = self._vars(doc, data.get("inputs"), ("inputs",), True)
        main.outputs = self._vars(doc, data.get("outputs"), ("outputs",), False)
        self._both(doc, main, ())

        for d, sbody, sp in own_docs:
            if "root" in sbody:
                self._definition(doc, d, sbody["root"], sp + ("root",), table)
        if "root" in data:
            self._definition(doc, main, data["root"], ("root",), table)
        elif not result.own:
            self.err(doc, (), "", "no 'root' and no 'subtrees': the file defines nothing")
        return result

    # ------------------------------------------------------------------ pieces
    def _keys(self, doc: YamlDoc, value: Mapping[str, Any], ypath: PathT, tpath: str, allowed: tuple[str, ...],
              required: tuple[str, ...] = ()) -> None:
        for key in value:
            if key not in allowed:
                self.err(doc, ypath + (key,), _join(tpath, str(key)),
                         f"unknown key '{key}'{suggest(str(key), allowed)}; valid keys: {choices_text(allowed)}")
        for key in required:
            if key not in value:
                self.err(doc, ypath, tpath, f"missing required key '{key}'")

    def _text(self, doc: YamlDoc, data: Mapping[str, Any], ypath: PathT) -> str:
        key = ypath[-1]
        if key not in data:
            return ""
        v = data[key]
        if not isinstance(v, str):
            self.err(doc, ypath, path_text(ypath), f"expected a string, got {type_name(v)}")
            return ""
        return v

    def _vars(self, doc: YamlDoc, value: Any, ypath: PathT, inputs: bool) -> dict[str, VarDecl]:
        out: dict[str, VarDecl] = {}
        if value is None:
            return out
        tp = path_text(ypath)
        if not isinstance(value, Mapping):
            self.err(doc, ypath, tp, f"expected a mapping of key names to {{type: ...}}, got {type_name(value)}")
            return out
        for name, body in value.items():
            vp = ypath + (name,)
            vt = path_text(vp)
            if not _is_ident(name):
                self.err(doc, vp, vt, f"a blackboard key must be an identifier, got {short(name)}")
                continue
            decl = VarDecl(name)
            if isinstance(body, str):
                body = {"type": body}
            elif body is None:
                body = {}
            if not isinstance(body, Mapping):
                self.err(doc, vp, vt, f"expected a type name or a mapping {{type: ..., default: ...}}, "
                                      f"got {type_name(body)}")
                continue
            self._keys(doc, body, vp, vt, INPUT_KEYS if inputs else OUTPUT_KEYS)
            t = body.get("type", "any")
            if not isinstance(t, str) or t not in self.registry.port_types:
                self.err(doc, vp + ("type",), vt + ".type", self.registry.port_types.unknown_message(str(t)))
                t = "any"
            decl.type = t
            if "required" in body:
                if isinstance(body["required"], bool):
                    decl.required = body["required"]
                else:
                    self.err(doc, vp + ("required",), vt + ".required",
                             f"expected true or false, got {type_name(body['required'])}")
            if "default" in body and inputs:
                try:
                    decl.default = self.registry.port_types.convert(t, body["default"])
                    decl.has_default = True
                except ValueError as exc:
                    self.err(doc, vp + ("default",), vt + ".default", f"bad default for {t}: {exc}")
            if "description" in body:
                decl.description = self._text(doc, body, vp + ("description",))
            out[name] = decl
        return out

    def _both(self, doc: YamlDoc, d: SubtreeDef, ypath: PathT) -> None:
        for name in set(d.inputs) & set(d.outputs):
            p = ypath + ("outputs", name)
            self.err(doc, p, path_text(p), f"'{name}' is declared both as an input and as an output")

    def _definition(self, doc: YamlDoc, d: SubtreeDef, root: Any, ypath: PathT, table: dict[str, str]) -> None:
        scope = _Scope(d, doc, table)
        self.calls.setdefault(d.key, [])
        d.root = self._node(root, ypath, path_text(ypath), scope)
        types = {**scope.writes, **{k: v.type for k, v in d.outputs.items()},
                 **{k: v.type for k, v in d.inputs.items()}}
        for ref, rp, tp, want in scope.reads:
            key = ref.key
            if key not in types:
                self.err(doc, rp, tp, f"undefined blackboard key '{key}'{suggest(key, types)}: declare it "
                                      f"under inputs or write it with an output port")
            elif ref.fields:
                msg = field_problem(types[key], ref.fields)
                if msg:
                    self.err(doc, rp, tp, f"{ref}: {msg}")
                else:
                    have = element_type(types[key], ref.fields)
                    if have is not None and not compatible(have, want):
                        self.err(doc, rp, tp, f"{ref} holds {have} but the port takes {want}")
            elif not compatible(types[key], want):
                self.err(doc, rp, tp, f"{ref} holds {types[key]} but the port takes {want}")
        for name in d.outputs:
            if name not in scope.writes:
                p = (ypath[:-1] + ("outputs", name))
                self.err(doc, p, path_text(p), f"output '{name}' is never written by a node of this tree")

    def _node(self, value: Any, ypath: PathT, tpath: str, scope: _Scope) -> NodeSpec | None:
        doc = scope.doc
        args: Any
        if isinstance(value, str):
            tname, args, apath = value, {}, ypath
        elif isinstance(value, Mapping) and len(value) == 1:
            tname, args = next(iter(value.items()))
            apath = ypath + (tname,)
            if args is None:
                args = {}
        else:
            if isinstance(value, Mapping):
                keys = ", ".join(str(k) for k in value)
                msg = (f"a node is a mapping with exactly one key, its type, got {len(value)} keys ({keys}); "
                       f"put 'name' and the ports under the type: {{Type: {{name: ..., port: ...}}}}")
            else:
                msg = f"expected a node ({{Type: {{ports...}}}} or a type name), got {type_name(value)}"
            self.err(doc, ypath, tpath, msg)
            return None
        if not isinstance(tname, str):
            self.err(doc, ypath, tpath, f"a node type is a name, got {short(tname)}")
            return None
        line, col = doc.mark(apath)
        if tname == SUBTREE_CALL:
            return self._call(args, ypath, apath, tpath, scope, line, col)
        nt = self.registry.get(tname)
        if nt is None:
            self.err(doc, apath, tpath, f"unknown node type '{tname}'"
                                        f"{suggest(tname, self.registry.names() + [SUBTREE_CALL])}")
            if isinstance(args, Mapping):  # keep checking the children for more problems
                kids = args.get("children")
                if isinstance(kids, list):
                    for i, k in enumerate(kids):
                        self._node(k, apath + ("children", i), f"{tpath}.children[{i}]", scope)
                if "child" in args:
                    self._node(args["child"], apath + ("child",), f"{tpath}.child", scope)
            return None
        if not isinstance(args, Mapping):
            self.err(doc, apath, tpath, f"the ports of {tname} must be a mapping, got {type_name(args)}")
            return None
        port_names = [p.name for p in nt.ports]
        for key in args:
            if key == "name" or key in nt.by_name:
                continue
            if key in ("child", "children") and nt.kind != "leaf":
                continue
            if key in ("child", "children"):
                msg = f"{tname} is a leaf and takes no children"
            else:
                msg = (f"unknown port '{key}' of {tname}{suggest(str(key), port_names)}; "
                       f"ports: {choices_text(port_names) if port_names else 'none'}")
            self.err(doc, apath + (key,), _join(tpath, str(key)), msg)
        name, explicit = tname, False
        if "name" in args:
            if isinstance(args["name"], str) and args["name"].strip():
                name, explicit = args["name"], True
                self._unique(scope.names, name, apath + ("name",), f"{tpath}.name", scope,
                             "duplicate node name '{n}' (also at line {l}): names given in one tree must be unique")
            else:
                self.err(doc, apath + ("name",), f"{tpath}.name", f"a node name is a non-empty string, got "
                                                                  f"{short(args['name'])}")
        ports: dict[str, PortValue] = {}
        for p in nt.ports:
            if p.name in args:
                tp = p.type if p.element_of is None else self._element_of(args.get(p.element_of), scope, p.type)
                pv = self._value(args[p.name], tp, p.is_input, p.choices, p.literal_only, apath + (p.name,),
                                 f"{tpath}.{p.name}", f"port '{p.name}' of {tname}", scope, p.minimum)
                if pv is not None:
                    ports[p.name] = pv
            elif p.required:
                self.err(doc, apath, tpath, f"missing required port '{p.name}' ({p.type}) of {tname}")
        children: list[NodeSpec] = []
        kids_ok = True
        if nt.kind == "composite":
            kids = args.get("children")
            if "child" in args:
                self.err(doc, apath + ("child",), f"{tpath}.child", f"{tname} is a composite: use 'children' "
                                                                    f"(a list of nodes), not 'child'")
                kids_ok = False
            elif kids is None:
                self.err(doc, apath, tpath, f"{tname} is a composite and needs 'children': a list of nodes")
                kids_ok = False
            elif not isinstance(kids, list):
                self.err(doc, apath + ("children",), f"{tpath}.children",
                         f"expected a list of nodes, got {type_name(kids)}")
                kids_ok = False
            else:
                for i, k in enumerate(kids):
                    c = self._node(k, apath + ("children", i), f"{tpath}.children[{i}]", scope)
                    kids_ok &= c is not None
                    if c is not None:
                        children.append(c)
        elif nt.kind == "decorator":
            items: list[tuple[Any, PathT, str]] = []
            if "child" in args:
                items.append((args["child"], apath + ("child",), f"{tpath}.child"))
            if "children" in args:
                kids = args["children"]
                if isinstance(kids, list):
                    items.extend((k, apath + ("children", i), f"{tpath}.children[{i}]") for i, k in enumerate(kids))
                else:
                    items.append((kids, apath + ("children",), f"{tpath}.children"))
            if len(items) != 1:
                self.err(doc, apath, tpath, f"{tname} is a decorator and takes exactly one child ('child: ...'), "
                                            f"got {len(items)}")
                kids_ok = False
            for k, kp, kt in items:
                c = self._node(k, kp, kt, scope)
                kids_ok &= c is not None
                if c is not None:
                    children.append(c)
        if nt.check is not None and kids_ok:
            literal = {k: v.value if isinstance(v, Literal) else v for k, v in ports.items()}  # refs as Ref
            for msg in nt.check(literal, [c.name for c in children]):
                self.err(doc, apath, tpath, msg)
        return NodeSpec(tname, name, explicit, ports, children, doc.file, line, col, tpath)

    def _element_of(self, value: Any, scope: _Scope, default: str) -> str:
        """The element type of the ``list[T]`` key that ``value`` (a port's value) reads, else ``default``."""
        parsed = parse_ref(value[1:]) if isinstance(value, str) and value.startswith("$") else None
        if parsed is None:
            return default
        key, fields = parsed
        d = scope.d
        held = scope.writes.get(key) or (d.inputs[key].type if key in d.inputs else None) or \
            (d.outputs[key].type if key in d.outputs else None)
        if held is None or field_problem(held, fields) is not None:
            return default
        inner = element_type(held, (*fields, 0))
        return default if inner is None else inner

    def _unique(self, seen: dict[str, int], name: str, ypath: PathT, tpath: str, scope: _Scope, template: str) -> None:
        line = scope.doc.mark(ypath)[0]
        if name in seen:
            self.err(scope.doc, ypath, tpath, template.format(n=name, l=seen[name]))
        else:
            seen[name] = line

    def _value(self, value: Any, tp: str, is_input: bool, choices: tuple[str, ...] | None, literal_only: bool,
               ypath: PathT, tpath: str, what: str, scope: _Scope, minimum: float | None = None) -> PortValue | None:
        doc = scope.doc
        if isinstance(value, str) and value.startswith("$") and not value.startswith("$$"):
            parsed = parse_ref(value[1:])
            if parsed is None:
                self.err(doc, ypath, tpath, f"bad blackboard reference {value!r}: expected $name, $name.field or "
                                            f"$name[0] (letters, digits and '_'; integer indices); write $$ for "
                                            f"a literal '$'")
                return None
            key, fields = parsed
            ref = Ref(key, fields)
            if literal_only:
                self.err(doc, ypath, tpath, f"{what} takes a literal (it is needed to build the tree), "
                                            f"not a blackboard reference")
                return None
            if is_input:
                scope.reads.append((ref, ypath, tpath, tp))
            elif fields:
                self.err(doc, ypath, tpath, f"{what} is an output and cannot write to a field ({value}); "
                                            f"write to ${key}")
                return None
            else:
                scope.writes.setdefault(key, tp)
            return ref
        if not is_input:
            self.err(doc, ypath, tpath, f"{what} is an output and must be a blackboard reference like "
                                        f"${ypath[-1]}, got {short(value)}")
            return None
        if isinstance(value, str) and value.startswith("$$"):
            value = value[1:]
        try:
            return Literal(self.registry.port_types.convert(tp, value, choices, minimum))
        except ValueError as exc:
            self.err(doc, ypath, tpath, f"{what} ({tp}): {exc}")
            return None

    def _call(self, args: Any, ypath: PathT, apath: PathT, tpath: str, scope: _Scope, line: int,
              col: int) -> NodeSpec | None:
        doc = scope.doc
        if not isinstance(args, Mapping):
            self.err(doc, apath, tpath, f"a subtree call is {{Subtree: {{ref: NAME, ports: {{...}}}}}}, "
                                        f"got {type_name(args)}")
            return None
        self._keys(doc, args, apath, tpath, CALL_KEYS, required=("ref",))
        ref = args.get("ref")
        if ref is None:
            return None
        if not isinstance(ref, str) or ref not in scope.table:
            avail = sorted(scope.table)
            self.err(doc, apath + ("ref",), f"{tpath}.ref", f"unknown subtree {short(ref)}"
                     f"{suggest(str(ref), avail)}; defined: {choices_text(avail) if avail else 'none'}")
            return None
        target = self.defs[scope.table[ref]]
        name, explicit = ref.rsplit(".", 1)[-1], False
        if "name" in args:
            if _is_ident(args["name"]):
                name, explicit = args["name"], True
                self._unique(scope.names, name, apath + ("name",), f"{tpath}.name", scope,
                             "duplicate node name '{n}' (also at line {l}): names given in one tree must be unique")
            else:
                self.err(doc, apath + ("name",), f"{tpath}.name",
                         f"a subtree call's name is an identifier (it names a blackboard scope), got "
                         f"{short(args['name'])}")
        self._unique(scope.instances, name, apath + ("name",) if explicit else apath, tpath, scope,
                     "two subtree calls named '{n}' (the other at line {l}) in one tree: give one a distinct 'name'")
        ports: dict[str, PortValue] = {}
        given = args.get("ports", {}) or {}
        if not isinstance(given, Mapping):
            self.err(doc, apath + ("ports",), f"{tpath}.ports", f"expected a mapping of the subtree's inputs and "
                                                                f"outputs to values, got {type_name(given)}")
            given = {}
        names = list(target.inputs) + list(target.outputs)
        for key, v in given.items():
            pp = apath + ("ports", key)
            found = target.port(str(key))
            if found is None:
                self.err(doc, pp, f"{tpath}.ports.{key}", f"unknown port '{key}' of subtree '{ref}'"
                         f"{suggest(str(key), names)}; ports: {choices_text(names) if names else 'none'}")
                continue
            direction, decl = found
            pv = self._value(v, decl.type, direction == "input", None, False, pp, f"{tpath}.ports.{key}",
                             f"port '{key}' of subtree '{ref}'", scope)
            if pv is not None:
                ports[str(key)] = pv
        for decl in target.inputs.values():
            if decl.required and decl.name not in given:
                self.err(doc, apath, tpath, f"missing required port '{decl.name}' ({decl.type}) of subtree '{ref}'")
        problem = Problem(doc.file, line, col, tpath, "")
        self.calls.setdefault(scope.d.key, []).append((target.key, problem))
        return NodeSpec(SUBTREE_CALL, name, explicit, ports, [], doc.file, line, col, tpath, subtree=target.key)

    # ------------------------------------------------------------------ whole-spec checks
    def check_recursion(self) -> None:
        state: dict[str, int] = {}
        reported: set[str] = set()

        def visit(key: str, chain: list[str]) -> None:
            state[key] = 1
            for target, where in self.calls.get(key, []):
                if state.get(target) == 1:
                    cycle = chain[chain.index(target):] + [target] if target in chain else [key, target]
                    names = " -> ".join(self.defs[k].name for k in cycle)
                    if where.path not in reported:
                        reported.add(where.path)
                        self.problems.append(Problem(where.file, where.line, where.column, where.path,
                                                     f"recursive subtree call: {names}"))
                elif state.get(target) is None:
                    visit(target, chain + [target])
            state[key] = 2

        for key in list(self.calls):
            if key not in state:
                visit(key, [key])


_NUMBERS = {"int", "float"}


def compatible(have: str, want: str) -> bool:
    """Whether a key holding port type ``have`` may feed an input of type ``want``. Only types that
    surely differ are incompatible: ``any`` fits everything, ``int`` feeds ``float``, ``list`` and
    ``list[T]`` fit each other."""
    if have == want or "any" in (have, want):
        return True
    if have == "int" and want == "float":
        return True
    h_list, w_list = have == "list" or have.startswith("list["), want == "list" or want.startswith("list[")
    if h_list and w_list:
        return have == "list" or want == "list" or compatible(have[5:-1], want[5:-1])
    return False


def _is_list(type_name: str) -> bool:
    return type_name == "list" or (type_name.startswith("list[") and type_name.endswith("]"))


def element_type(type_name: str, fields: tuple[str | int, ...]) -> str | None:
    """The port type of ``$key[i][j]`` for a key of ``type_name`` when every field is an index into
    a ``list[T]`` (None when it cannot be known)."""
    for f in fields:
        if not isinstance(f, int) or not (type_name.startswith("list[") and type_name.endswith("]")):
            return None
        type_name = type_name[5:-1]
    return type_name


_SCALARS = {"int", "float", "bool", "str", "status"}


def field_problem(type_name: str, fields: tuple[str | int, ...]) -> str | None:
    """Why ``fields`` cannot be read from a value of port type ``type_name`` (None when they can, or
    when that cannot be known: types other than messages and lists)."""
    while fields and isinstance(fields[0], int):  # indices into lists
        if type_name in _SCALARS or type_name in _MESSAGE_NAMES or type_name in ("pose", "dict"):
            return f"cannot index {type_name} with [{fields[0]}] (not a list)"
        if not _is_list(type_name) or type_name == "list":
            return None
        type_name, fields = type_name[5:-1], fields[1:]
    if fields and (_is_list(type_name) or type_name in _SCALARS):
        return f"no field '{fields[0]}' in a {type_name}"
    tp: Any = getattr(msgs, type_name, None) if type_name in _MESSAGE_NAMES else None
    if type_name == "pose":
        tp = Pose
    for f in fields:
        if tp is None:
            return None
        if isinstance(f, int):
            return None  # an index into a message's tuple field: checked when read
        if tp is Pose:
            names = ["position", "orientation"]
            if f not in names:
                return f"no field '{f}' in Pose{suggest(f, names)}; fields: {choices_text(names)}"
            tp = None
            continue
        if not dataclasses.is_dataclass(tp):
            return None
        names = [x.name for x in dataclasses.fields(tp)]
        if f not in names:
            return f"no field '{f}' in {getattr(tp, '__name__', tp)}{suggest(f, names)}; fields: {choices_text(names)}"
        hint = typing.get_type_hints(tp)[f]
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if typing.get_origin(hint) in (typing.Union, types.UnionType) and args:
            hint = args[0]
        tp = hint if (dataclasses.is_dataclass(hint) or hint is Pose) else None
    return None


_MESSAGE_NAMES = {c.__name__ for c in (*msgs.MESSAGES, *msgs.RECORDS)}


def _join(tpath: str, key: str) -> str:
    return f"{tpath}.{key}" if tpath else key


def _finish(loader: _Loader, f: _File | None, file: str, require_root: bool) -> TreeSpec:
    if f is not None:
        loader.check_recursion()
        if require_root and f.main.root is None and not any(p.file == file for p in loader.problems):
            loader.problems.append(Problem(file, 0, 0, "", "no 'root': this file only defines subtrees "
                                                           "(include it from a tree to use them)"))
    if loader.problems or f is None:
        raise TreeError(_sorted(loader.problems))
    return TreeSpec(f.name, file, f.main, loader.defs, loader.registry, loader.order)


def _sorted(problems: list[Problem]) -> list[Problem]:
    seen: set[Problem] = set()
    out = []
    for p in problems:
        if p not in seen:
            seen.add(p)
            out.append(p)
    return sorted(out, key=lambda p: (p.file, p.line, p.column))


def load_tree(path: str | os.PathLike[str], registry: Registry | None = None, *, require_root: bool = True) -> TreeSpec:
    """Load and validate a tree file and everything it includes.

    Args:
        path: The tree file (messages use it as given).
        registry: Node types to check against (default: :func:`default_registry`).
        require_root: Whether a file with only subtrees (a library) is an error.

    Raises:
        TreeError: every problem found, located (``file:line:col: path: message``).
    """
    loader = _Loader(registry if registry is not None else default_registry())
    file = str(path)
    start = Path(file).resolve()
    loader.files[start] = None
    f = loader.load_path(file, (start,))
    loader.files[start] = f
    return _finish(loader, f, file, require_root)


def loads_tree(text: str, file: str = "<string>", registry: Registry | None = None, *,
               require_root: bool = True) -> TreeSpec:
    """Like :func:`load_tree` for YAML text; includes are relative to ``file``'s directory."""
    loader = _Loader(registry if registry is not None else default_registry())
    try:
        doc = parse_yaml(text, file)
    except InputError as exc:
        raise TreeError(exc.problems) from None
    start = Path(file).resolve()
    f = loader.load_doc(doc, (start,))
    return _finish(loader, f, file, require_root)


def validate_files(paths: list[str], registry: Registry | None = None) -> dict[str, list[Problem]]:
    """Problems of each file (an empty list when valid); library files without a root are valid."""
    reg = registry if registry is not None else default_registry()
    out: dict[str, list[Problem]] = {}
    for p in paths:
        try:
            load_tree(p, reg, require_root=False)
            out[p] = []
        except TreeError as exc:
            out[p] = exc.problems
    return out
