"""The validated form of a tree file: what :func:`~bt_manip.language.loader.load_tree` returns and
:func:`~bt_manip.language.builder.build` instantiates."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from bt_manip.language.node import ref_text
from bt_manip.language.registry import Registry


@dataclass(frozen=True)
class Ref:
    """A blackboard reference ``$key``, ``$key.field.sub`` or ``$key[0].field`` (``key`` is local to
    the definition it appears in; ``fields`` are read from the value, attribute by attribute, item by
    item for dicts, and an int is an index into a list)."""

    key: str
    fields: tuple[str | int, ...] = ()

    def __str__(self) -> str:
        return "$" + ref_text(self.key, self.fields)





@dataclass(frozen=True)
class Literal:
    """A literal port value, already converted to the port's type."""

    value: Any


PortValue = Ref | Literal


@dataclass
class VarDecl:
    """A tree or subtree input/output: a blackboard key of the definition's scope.

    Attributes:
        name: The key.
        type: A port type name.
        required: Inputs: a caller must give a value.
        default: Inputs: the value when none is given (converted), or None.
        has_default: Whether ``default`` was given.
        description: One line.
    """

    name: str
    type: str = "any"
    required: bool = False
    default: Any = None
    has_default: bool = False
    description: str = ""


@dataclass
class NodeSpec:
    """One node of a tree definition.

    Attributes:
        type: The registered type name, or ``Subtree``.
        name: The node's name (given, or derived from the type / the subtree's name).
        explicit_name: Whether ``name`` was given in the file.
        ports: Port name -> value as given (unlisted ports take their defaults).
        children: Child nodes (one for decorators, none for leaves and subtree calls).
        file: The file it comes from.
        line: 1-based line of the node in ``file``.
        column: 1-based column.
        path: Where in the file, e.g. ``root.children[2]``.
        subtree: For ``Subtree`` calls: the key of the called :class:`SubtreeDef` in
            :attr:`TreeSpec.defs`.
    """

    type: str
    name: str
    explicit_name: bool
    ports: dict[str, PortValue]
    children: list[NodeSpec]
    file: str
    line: int
    column: int
    path: str
    subtree: str | None = None

    def walk(self) -> list[NodeSpec]:
        """This node and its descendants, depth first (without entering subtree calls)."""
        out = [self]
        for c in self.children:
            out.extend(c.walk())
        return out


@dataclass
class SubtreeDef:
    """A tree definition: a file's main tree or one of its ``subtrees``.

    Attributes:
        key: Unique key in :attr:`TreeSpec.defs` (``file::name``; ``file::`` for a file's main tree).
        name: The name the defining file uses.
        file: Defining file.
        line: Line of the definition.
        description: One line.
        inputs: Keys given by the caller.
        outputs: Keys the definition writes for the caller.
        root: The root node (None for a library file without a main tree).
    """

    key: str
    name: str
    file: str
    line: int
    description: str = ""
    inputs: dict[str, VarDecl] = field(default_factory=dict)
    outputs: dict[str, VarDecl] = field(default_factory=dict)
    root: NodeSpec | None = None

    def port(self, name: str) -> tuple[str, VarDecl] | None:
        """``("input" | "output", decl)`` for a port of this definition, or None."""
        if name in self.inputs:
            return "input", self.inputs[name]
        if name in self.outputs:
            return "output", self.outputs[name]
        return None


@dataclass
class TreeSpec:
    """A validated tree file with everything it includes.

    Attributes:
        name: The tree's name (``tree:`` or the file stem).
        file: The main file.
        main: The file's main definition (its ``root``, ``inputs`` and ``outputs``).
        defs: Every definition reachable from the file, by key.
        registry: The registry the file was checked against.
        files: Every file read (the main one first).
    """

    name: str
    file: str
    main: SubtreeDef
    defs: dict[str, SubtreeDef]
    registry: Registry
    files: list[str] = field(default_factory=list)

    @property
    def root(self) -> NodeSpec | None:
        return self.main.root

    @property
    def inputs(self) -> dict[str, VarDecl]:
        return self.main.inputs

    @property
    def outputs(self) -> dict[str, VarDecl]:
        return self.main.outputs
