"""Typed ports of node types and the converters of their type names.

A port type is a *name*: ``int``, ``float``, ``bool``, ``str``, ``list``, ``dict``, ``any``,
``pose`` (a :class:`~bt_manip.geometry.Pose` from ``{position: [x, y, z], orientation: [x, y, z, w]}``),
``status`` (a py_trees status name), every message class of :mod:`bt_manip.msgs` by class name
(``PickupGoal``, ``Grasp``, ...; literals are converted with ``Cls.from_dict``) and its result-code
enums, the records of :data:`bt_manip.msgs.RECORDS` (``GraspPlan``, ``PlacePlan``, ``TestedCandidate``,
``AttemptRecord``: values written by nodes, no literals), and ``list[T]`` for a list whose elements are converted as ``T``. Each registry holds its own
table (:class:`PortTypes`); more types are added with ``registry.add_port_type(name, converter)``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import py_trees

from bt_manip import msgs
from bt_manip.errors import BtManipError, choices_text, suggest
from bt_manip.geometry import Pose

Converter = Callable[[Any], Any]
"""``converter(value) -> converted value``; raises ``ValueError``/``TypeError``/``MessageError`` with a
message saying what was expected."""

RESERVED_PORT_NAMES = frozenset({"name", "child", "children"})


class PortError(BtManipError):
    """A node read or wrote a port it does not have, or a required value is missing at run time."""


class _Missing:
    def __repr__(self) -> str:
        return "<missing>"


MISSING: Any = _Missing()


@dataclass(frozen=True)
class Port:
    """One typed port of a node type.

    Attributes:
        name: The key used in tree files and in ``read``/``write``.
        direction: ``"input"`` or ``"output"``.
        type: A port type name (see the module docstring).
        required: Inputs only: the tree must give a value (literal or blackboard reference).
        default: Inputs only: the value when the port is not given or its blackboard key is unset.
        description: One line for the manifest.
        choices: For string ports: the allowed values.
        literal_only: The value is needed when the tree is built (e.g. a composite's policy), so a
            blackboard reference is not allowed.
        minimum: For ``int``/``float`` inputs: the smallest value allowed (checked for literals when
            the tree is loaded).
        element_of: Outputs only: the name of a ``list`` input whose elements this output holds
            (``TryEach.item``): the loader gives the key it writes the element type of the key bound
            to that input (``list[GraspPlan]`` -> ``GraspPlan``), ``type`` when that is unknown.
    """

    name: str
    direction: str
    type: str = "any"
    required: bool = False
    default: Any = None
    description: str = ""
    choices: tuple[str, ...] | None = None
    literal_only: bool = False
    minimum: float | None = None
    element_of: str | None = None

    @classmethod
    def input(cls, name: str, type: str = "any", *, required: bool = False, default: Any = None,  # noqa: A002
              description: str = "", choices: Sequence[str] | None = None, literal_only: bool = False,
              minimum: float | None = None) -> Port:
        """An input port (read by the node)."""
        return cls(name, "input", type, required, default, description,
                   tuple(choices) if choices is not None else None, literal_only, minimum)

    @classmethod
    def output(cls, name: str, type: str = "any", *, description: str = "",  # noqa: A002
               element_of: str | None = None) -> Port:
        """An output port (written by the node, always bound to a blackboard reference)."""
        return cls(name, "output", type, False, None, description, element_of=element_of)

    @property
    def is_input(self) -> bool:
        return self.direction == "input"

    def to_dict(self) -> dict[str, Any]:
        """The port for the manifest (plain data)."""
        out: dict[str, Any] = {"name": self.name, "direction": self.direction, "type": self.type}
        if self.is_input:
            out["required"] = self.required
            if not self.required:
                out["default"] = msgs.to_dict(self.default)
        if self.choices is not None:
            out["choices"] = list(self.choices)
        if self.literal_only:
            out["literal_only"] = True
        if self.minimum is not None:
            out["minimum"] = self.minimum
        if self.element_of is not None:
            out["element_of"] = self.element_of
        out["description"] = self.description
        return out


# --------------------------------------------------------------------------- converters
def _int(v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"expected an integer, got {_what(v)}")
    return v


def _float(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"expected a number, got {_what(v)}")
    if not math.isfinite(v):
        raise ValueError(f"expected a finite number, got {v}")
    return float(v)


def _bool(v: Any) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"expected true or false, got {_what(v)}")
    return v


def _str(v: Any) -> str:
    if not isinstance(v, str):
        raise ValueError(f"expected a string, got {_what(v)}")
    return v


def _list(v: Any) -> list[Any]:
    if not isinstance(v, (list, tuple)):
        raise ValueError(f"expected a list, got {_what(v)}")
    return list(v)


def _dict(v: Any) -> dict[Any, Any]:
    if not isinstance(v, dict):
        raise ValueError(f"expected a mapping, got {_what(v)}")
    return dict(v)


def _pose(v: Any) -> Pose:
    if isinstance(v, Pose):
        return v
    return msgs.from_dict(Pose, v, "pose")


def _status(v: Any) -> py_trees.common.Status:
    if isinstance(v, py_trees.common.Status):
        return v
    names = [s.name for s in py_trees.common.Status if s is not py_trees.common.Status.INVALID]
    if isinstance(v, str) and v.upper() in names:
        return py_trees.common.Status[v.upper()]
    raise ValueError(f"expected a status ({', '.join(names)}), got {_what(v)}")


def _message(cls: type) -> Converter:
    def convert(v: Any) -> Any:
        if isinstance(v, cls):
            return v
        return msgs.from_dict(cls, v, cls.__name__)
    return convert


def _record(cls: type) -> Converter:
    def convert(v: Any) -> Any:
        if isinstance(v, cls):
            return v
        raise ValueError(f"expected a {cls.__name__} (written by a node, not given in a tree file), got {_what(v)}")
    return convert


def _enum(cls: type[enum.Enum]) -> Converter:
    def convert(v: Any) -> Any:
        if isinstance(v, cls):
            return v
        if isinstance(v, str) and v in cls.__members__:
            return cls[v]
        raise ValueError(f"expected a {cls.__name__} code ({', '.join(cls.__members__)}), got {_what(v)}")
    return convert


def _what(v: Any) -> str:
    from bt_manip.yamlio import short, type_name

    return f"{type_name(v)} {short(v)}" if isinstance(v, (str, int, float)) and not isinstance(v, bool) else type_name(v)


def _standard_types() -> dict[str, Converter]:
    out: dict[str, Converter] = {
        "any": lambda v: v,
        "int": _int,
        "float": _float,
        "bool": _bool,
        "str": _str,
        "list": _list,
        "dict": _dict,
        "pose": _pose,
        "status": _status,
    }
    for cls in msgs.MESSAGES:
        out[cls.__name__] = _message(cls)
    for cls in msgs.RECORDS:
        out[cls.__name__] = _record(cls)
    for enum_cls in (msgs.ManipulationResult, msgs.GraspResultCode, msgs.PlaceLocationResultCode):
        out[enum_cls.__name__] = _enum(enum_cls)
    return out


class PortTypes:
    """The port type names one registry knows, with their converters.

    :meth:`standard` gives the built-in types (see the module docstring); :meth:`add` adds one.
    ``list[T]`` is known for every known ``T``.
    """

    def __init__(self, types: dict[str, Converter] | None = None) -> None:
        self._types: dict[str, Converter] = dict(types or {})

    @classmethod
    def standard(cls) -> PortTypes:
        """A new table of the built-in types."""
        return cls(_standard_types())

    def copy(self) -> PortTypes:
        """An independent table with the same types."""
        return PortTypes(self._types)

    def add(self, name: str, converter: Converter) -> None:
        """Add a port type name; ``converter(value)`` converts a literal or raises ``ValueError``.

        Raises:
            BtManipError: the name is already a port type, or starts with ``list[``.
        """
        if name in self._types or name.startswith("list["):
            raise BtManipError(f"port type '{name}' is already registered")
        self._types[name] = converter

    def names(self) -> list[str]:
        """Every type name, sorted (``list[T]`` is accepted for each of them as well)."""
        return sorted(self._types)

    def __contains__(self, name: object) -> bool:
        """Whether ``name`` is a known port type (including ``list[T]``)."""
        if not isinstance(name, str):
            return False
        if name.startswith("list[") and name.endswith("]"):
            return name[5:-1] in self
        return name in self._types

    def unknown_message(self, name: str) -> str:
        """The message for an unknown port type name, with a suggestion."""
        return f"unknown type '{name}'{suggest(name, self._types)}; valid types: {choices_text(self._types)} or list[T]"

    def convert(self, type_name: str, value: Any, choices: Sequence[str] | None = None,
                minimum: float | None = None) -> Any:
        """Convert a literal ``value`` to port type ``type_name`` (at least ``minimum`` when given).

        Raises:
            ValueError: the value does not fit, with a message saying what was expected.
        """
        if type_name.startswith("list[") and type_name.endswith("]"):
            inner = type_name[5:-1]
            items = _list(value)
            out = []
            for i, item in enumerate(items):
                try:
                    out.append(self.convert(inner, item))
                except ValueError as exc:
                    raise ValueError(f"element [{i}]: {exc}") from None
            return out
        try:
            conv = self._types[type_name]
        except KeyError:
            raise ValueError(self.unknown_message(type_name)) from None
        try:
            result = conv(value)
        except msgs.MessageError as exc:
            raise ValueError(str(exc)) from None
        except TypeError as exc:
            raise ValueError(str(exc)) from None
        if choices is not None and result not in choices:
            raise ValueError(f"unknown value {result!r}{suggest(str(result), choices)}; valid: {choices_text(choices)}")
        if minimum is not None and isinstance(result, (int, float)) and not isinstance(result, bool) and result < minimum:
            raise ValueError(f"must be at least {minimum}, got {result}")
        return result
