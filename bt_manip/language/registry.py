"""The node registry: every node type a tree file may name, with its typed ports and port types.

Node types come only from a registry (never from Python names in a file), and registration is
explicit, as in BT.CPP's factory: ``registry.register(cls)`` adds a leaf or decorator class,
``registry.add(NodeType(...))`` any node type, ``registry.add_port_type(name, converter)`` a port
type. Importing a module registers nothing. :func:`bt_manip.language.defaults.default_registry`
makes the registry of the built-ins, :mod:`bt_manip.behaviours` and the plug-ins of the entry-point
group ``bt_manip.nodes`` (each a callable ``f(registry)``, or a module with a ``register(registry)``
function).
"""

from __future__ import annotations

import functools
import inspect
import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, Any, TypeVar

import py_trees

from bt_manip.errors import BtManipError
from bt_manip.language.node import Bindings, BtDecorator, BtNode
from bt_manip.language.ports import RESERVED_PORT_NAMES, Converter, Port, PortTypes

if TYPE_CHECKING:
    from bt_manip.services.base import Services

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "bt_manip.nodes"
KINDS = ("leaf", "decorator", "composite")

Factory = Callable[[str, Bindings, "Services | None", list[py_trees.behaviour.Behaviour]], py_trees.behaviour.Behaviour]
"""``factory(name, bindings, services, children) -> behaviour``."""


class RegistryError(BtManipError):
    """A node type was registered badly (twice, bad ports, unknown port type)."""


@dataclass(frozen=True)
class NodeType:
    """One registered node type.

    Attributes:
        name: The type name used in tree files.
        kind: ``leaf``, ``decorator`` (exactly one child) or ``composite`` (a list of children).
        ports: Its typed ports.
        description: One line for the manifest.
        factory: Builds an instance: ``factory(name, bindings, services, children)``.
        source: Where it was defined (module name), for the manifest.
        check: Optional extra validation ``check(ports, child_names) -> [message]`` of the given ports
            (literal values converted; a blackboard reference as its ``Ref``); a node class gives it as
            a ``check_ports`` static method.
    """

    name: str
    kind: str
    ports: tuple[Port, ...]
    description: str
    factory: Factory
    source: str = ""
    check: Callable[[dict[str, Any], list[str]], list[str]] | None = None
    by_name: dict[str, Port] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "by_name", {p.name: p for p in self.ports})

    def to_dict(self) -> dict[str, Any]:
        """The manifest entry (plain data)."""
        return {"type": self.name, "kind": self.kind, "description": self.description, "source": self.source,
                "ports": [p.to_dict() for p in self.ports]}


def _first_line(doc: str | None) -> str:
    if not doc:
        return ""
    lines = inspect.cleandoc(doc).strip().splitlines()
    return lines[0].strip() if lines else ""


def _check_ports(type_name: str, ports: Sequence[Port], types: PortTypes) -> None:
    seen: set[str] = set()
    for p in ports:
        if not isinstance(p, Port):
            raise RegistryError(f"node type '{type_name}': PORTS must hold Port objects, got {p!r}")
        if p.name in RESERVED_PORT_NAMES:
            raise RegistryError(f"node type '{type_name}': port name '{p.name}' is reserved")
        if not p.name.isidentifier():
            raise RegistryError(f"node type '{type_name}': port name '{p.name}' is not an identifier")
        if p.name in seen:
            raise RegistryError(f"node type '{type_name}': port '{p.name}' declared twice")
        seen.add(p.name)
        if p.type not in types:
            raise RegistryError(f"node type '{type_name}', port '{p.name}': {types.unknown_message(p.type)}")


def _class_factory(cls: type) -> tuple[str, Factory]:
    if issubclass(cls, BtDecorator):
        def make_decorator(name: str, bindings: Bindings, services: Services | None,
                           children: list[py_trees.behaviour.Behaviour]) -> py_trees.behaviour.Behaviour:
            return cls(name, bindings, services, children[0])
        return "decorator", make_decorator
    if issubclass(cls, BtNode):
        def make_leaf(name: str, bindings: Bindings, services: Services | None,
                      children: list[py_trees.behaviour.Behaviour]) -> py_trees.behaviour.Behaviour:
            return cls(name, bindings, services)
        return "leaf", make_leaf
    raise RegistryError(f"{cls.__name__}: a node class must subclass bt_manip.language.BtNode or BtDecorator")


class Registry:
    """Node types by name, and the port types their ports may use. Registering a name twice is an error.

    Args:
        port_types: The port type table (default: a new table of the standard types).
    """

    def __init__(self, port_types: PortTypes | None = None) -> None:
        self._types: dict[str, NodeType] = {}
        self.port_types: PortTypes = port_types if port_types is not None else PortTypes.standard()
        self.load_errors: list[str] = []

    # ------------------------------------------------------------------ registration
    def add(self, node_type: NodeType) -> NodeType:
        """Register a :class:`NodeType`.

        Raises:
            RegistryError: the name is taken, or the ports are invalid.
        """
        if not node_type.name.isidentifier():
            raise RegistryError(f"node type name '{node_type.name}' is not an identifier")
        if node_type.name == "Subtree":
            raise RegistryError("node type name 'Subtree' is reserved for subtree calls")
        if node_type.kind not in KINDS:
            raise RegistryError(f"node type '{node_type.name}': kind must be one of {KINDS}, got '{node_type.kind}'")
        old = self._types.get(node_type.name)
        if old is not None:
            raise RegistryError(f"node type '{node_type.name}' is already registered (by {old.source or 'unknown'})")
        _check_ports(node_type.name, node_type.ports, self.port_types)
        self._types[node_type.name] = node_type
        return node_type

    def add_port_type(self, name: str, converter: Converter) -> None:
        """Add a port type name to this registry (before the node types whose ports use it);
        ``converter(value)`` converts a literal or raises ``ValueError`` saying what was expected.

        Raises:
            BtManipError: the name is already a port type.
        """
        self.port_types.add(name, converter)

    def register(self, cls: type, name: str | None = None) -> type:
        """Register a :class:`BtNode` or :class:`BtDecorator` subclass under ``name`` (default: its
        ``NODE_TYPE`` or class name); returns the class, so it works as a decorator."""
        kind, factory = _class_factory(cls)
        type_name = name or getattr(cls, "NODE_TYPE", "") or cls.__name__
        self.add(NodeType(type_name, kind, tuple(getattr(cls, "PORTS", ())), _first_line(cls.__doc__), factory,
                          f"{cls.__module__}.{cls.__qualname__}", getattr(cls, "check_ports", None)))
        return cls

    # ------------------------------------------------------------------ lookup
    def get(self, name: str) -> NodeType | None:
        """The node type ``name``, or None."""
        return self._types.get(name)

    def __getitem__(self, name: str) -> NodeType:
        return self._types[name]

    def __contains__(self, name: object) -> bool:
        return name in self._types

    def __iter__(self) -> Iterator[NodeType]:
        return iter(sorted(self._types.values(), key=lambda t: t.name))

    def __len__(self) -> int:
        return len(self._types)

    def names(self) -> list[str]:
        """Every registered type name, sorted."""
        return sorted(self._types)

    def copy(self) -> Registry:
        """An independent registry with the same types (for tests that add their own)."""
        out = Registry(self.port_types.copy())
        out._types = dict(self._types)
        out.load_errors = list(self.load_errors)
        return out

    def manifest(self) -> list[dict[str, Any]]:
        """Every node type with its ports, as plain data (``bt-manip nodes --json``)."""
        return [t.to_dict() for t in self]

    # ------------------------------------------------------------------ plug-ins
    def load_entry_points(self, plugins: Sequence[Any] | None = None) -> None:
        """Call the plug-ins of the ``bt_manip.nodes`` entry points on this registry: each entry point
        is a callable ``f(registry)`` or a module with a ``register(registry)`` function. A plug-in
        that fails is logged and listed in :attr:`load_errors`; the others still load.

        Args:
            plugins: The entry points (default: those installed, looked up once per process).
        """
        for ep in plugins if plugins is not None else installed_plugins():
            try:
                obj = ep.load()
                hook = getattr(obj, "register", None) if inspect.ismodule(obj) else obj
                if not callable(hook):
                    raise RegistryError("expected a callable f(registry) or a module with register(registry)")
                hook(self)
            except Exception as exc:  # noqa: BLE001 - a broken plug-in must not hide the others
                msg = f"entry point {ep.name} ({ep.value}): {type(exc).__name__}: {exc}"
                log.error("cannot load node plug-in %s", msg)
                self.load_errors.append(msg)


@functools.cache
def installed_plugins() -> tuple[Any, ...]:
    """The installed entry points of the ``bt_manip.nodes`` group (looked up once: the lookup reads
    every installed package's metadata)."""
    return tuple(entry_points(group=ENTRY_POINT_GROUP))


C = TypeVar("C", bound=type)


def register_node(cls: C | None = None, *, name: str | None = None, registry: Registry | None = None) -> Any:
    """Register a node class on ``registry``: ``register_node(cls, registry=reg)``, or as a decorator
    ``@register_node(name="X", registry=reg)`` (the same as ``reg.register(cls, name)``).

    Without a registry it only returns the class: registration is explicit (a project node is listed
    in :data:`bt_manip.behaviours.NODES`), so the bare ``@register_node`` of older modules is inert.

    Raises:
        RegistryError: the name is already registered, or the class or its ports are invalid.
    """

    def deco(c: C) -> C:
        if registry is not None:
            registry.register(c, name)
        return c

    if cls is None:
        return deco
    return deco(cls)
