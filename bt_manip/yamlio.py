"""YAML documents that remember where each value came from.

``load_yaml`` parses with PyYAML's safe loader (no Python tags, no eval) and returns a
:class:`YamlDoc`: the plain data (dicts, lists, scalars) plus the line and column of every
node, keyed by its path (a tuple of keys and indices). Checkers use it to report problems as
``file:line:col: path: message``. Every YAML input of the project (trees, scenes, goals, robot
configurations, fault tables) goes through it, so its limits hold everywhere:

- the document is at most :data:`MAX_BYTES` long, nests at most :data:`MAX_DEPTH` levels, and
  expands (aliases counted as often as they are used) to at most :data:`MAX_NODES` nodes, so an
  alias bomb is refused before it is expanded;
- numbers follow YAML 1.2 (``1e-6`` is a float, not a string);
- bytes that are not UTF-8 are reported with their line and column;
- :class:`Checker` refuses NaN and infinities wherever it reads a number.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from bt_manip.errors import InputError, Problem, choices_text, suggest

PathT = tuple[Any, ...]

#: Longest accepted document (bytes).
MAX_BYTES = 4_000_000
#: Deepest accepted nesting of mappings and lists.
MAX_DEPTH = 64
#: Most nodes a document may expand to, each alias counted as the nodes it repeats.
MAX_NODES = 200_000


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats (``1e-6``, ``1.0E+12``) and a nesting limit."""

    def __init__(self, text: str, file: str) -> None:
        super().__init__(text)
        self._file = file
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: D102 (PyYAML's hook)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise InputError([Problem(self._file, mark.line + 1, mark.column + 1, "",
                                          f"nesting deeper than {MAX_DEPTH} levels")])
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


# The YAML 1.2 core schema's float (PyYAML follows YAML 1.1, which needs a '.' and a signed exponent).
_Loader.yaml_implicit_resolvers = {k: [r for r in v if r[0] != "tag:yaml.org,2002:float"]
                                   for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:\.[0-9]+|[0-9][0-9_]*(?:\.[0-9_]*)?)(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _expanded_size(root: yaml.Node, file: str) -> None:
    """Refuse a document that expands to more than :data:`MAX_NODES` nodes (aliases repeat nodes)."""
    sizes: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        if id(node) in sizes:
            continue
        kids: list[yaml.Node] = []
        if isinstance(node, yaml.MappingNode):
            kids = [n for pair in node.value for n in pair]
        elif isinstance(node, yaml.SequenceNode):
            kids = list(node.value)
        if not done:
            stack.append((node, True))
            stack.extend((k, False) for k in kids if id(k) not in sizes)
            continue
        size = 1 + sum(sizes[id(k)] for k in kids)
        sizes[id(node)] = size
        if size > MAX_NODES:
            m = node.start_mark
            raise InputError([Problem(file, m.line + 1, m.column + 1, "",
                                      f"the document expands to more than {MAX_NODES} values (aliases repeat "
                                      f"what they refer to); refused")])


def path_text(path: PathT) -> str:
    """``("objects", 2, "size")`` -> ``objects[2].size``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


@dataclass
class YamlDoc:
    """Parsed YAML data with the position of every node.

    Attributes:
        file: The file name used in messages.
        data: The plain data (``None`` for an empty document).
        marks: Path -> (line, column), both 1-based. Mapping keys have their key's position.
    """

    file: str
    data: Any
    marks: dict[PathT, tuple[int, int]] = field(default_factory=dict)

    def mark(self, path: PathT) -> tuple[int, int]:
        """Line and column of ``path``, or of its nearest located ancestor."""
        p = tuple(path)
        while p not in self.marks and p:
            p = p[:-1]
        return self.marks.get(p, (0, 0))

    def problem(self, path: PathT, message: str) -> Problem:
        """A :class:`Problem` located at ``path``."""
        line, col = self.mark(path)
        return Problem(self.file, line, col, path_text(path), message)

    def sub(self, path: PathT) -> YamlDoc:
        """The document rooted at ``path`` (same file, marks re-keyed)."""
        n = len(path)
        marks = {k[n:]: v for k, v in self.marks.items() if k[:n] == tuple(path)}
        data = self.data
        for part in path:
            data = data[part]
        return YamlDoc(self.file, data, marks)


def _build(loader: yaml.SafeLoader, node: yaml.Node, path: PathT, marks: dict[PathT, tuple[int, int]],
           problems: list[Problem], file: str) -> Any:
    marks.setdefault(path, (node.start_mark.line + 1, node.start_mark.column + 1))
    if node.tag not in loader.yaml_constructors:
        problems.append(Problem(file, node.start_mark.line + 1, node.start_mark.column + 1, path_text(path),
                                f"unsupported YAML tag '{node.tag}' (only plain YAML data is accepted)"))
        return None
    if isinstance(node, yaml.MappingNode):
        loader.flatten_mapping(node)
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            if not isinstance(key, (str, int, float, bool)) :
                problems.append(Problem(file, key_node.start_mark.line + 1, key_node.start_mark.column + 1,
                                        path_text(path), "mapping keys must be plain scalars"))
                continue
            if key in out:
                problems.append(Problem(file, key_node.start_mark.line + 1, key_node.start_mark.column + 1,
                                        path_text(path + (key,)), f"duplicate key '{key}'"))
                continue
            marks[path + (key,)] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            out[key] = _build(loader, value_node, path + (key,), marks, problems, file)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(loader, child, path + (i,), marks, problems, file) for i, child in enumerate(node.value)]
    return loader.construct_object(node, deep=True)


def parse_yaml(text: str, file: str) -> YamlDoc:
    """Parse YAML text safely into a :class:`YamlDoc`.

    Raises:
        InputError: on a syntax error, a duplicate key or a non-scalar key, located.
    """
    if len(text) > MAX_BYTES:
        raise InputError([Problem(file, 0, 0, "", f"document longer than {MAX_BYTES} characters; refused")])
    try:
        loader = _Loader(text, file)
    except yaml.reader.ReaderError as exc:
        raise _reader_error(exc, text, file) from None
    try:
        try:
            node = loader.get_single_node()
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            line, col = (mark.line + 1, mark.column + 1) if mark else (0, 0)
            what = exc.problem or exc.context or "invalid YAML"
            raise InputError([Problem(file, line, col, "", f"YAML syntax error: {what}")]) from None
        except yaml.reader.ReaderError as exc:
            raise _reader_error(exc, text, file) from None
        except yaml.YAMLError as exc:
            raise InputError([Problem(file, 0, 0, "", f"YAML error: {exc}")]) from None
        if node is not None:
            _expanded_size(node, file)
        marks: dict[PathT, tuple[int, int]] = {}
        problems: list[Problem] = []
        try:
            data = None if node is None else _build(loader, node, (), marks, problems, file)
        except yaml.constructor.ConstructorError as exc:
            mark = exc.problem_mark
            line, col = (mark.line + 1, mark.column + 1) if mark else (0, 0)
            raise InputError([Problem(file, line, col, "", f"unsupported YAML: {exc.problem}")]) from None
        if problems:
            raise InputError(problems)
        return YamlDoc(file, data, marks)
    finally:
        loader.dispose()


def _reader_error(exc: yaml.reader.ReaderError, text: str, file: str) -> InputError:
    line, col = _line_col(text, exc.position)
    char = exc.character if isinstance(exc.character, int) else ord(exc.character)
    return InputError([Problem(file, line, col, "", f"character U+{char:04X} is not allowed in YAML text")])


def _line_col(text: str, pos: int) -> tuple[int, int]:
    """1-based line and column of character ``pos`` of ``text``."""
    line = text.count("\n", 0, pos) + 1
    return line, pos - (text.rfind("\n", 0, pos) + 1) + 1


def read_text(path: str | Path, what: str = "file") -> str:
    """A text file's content; missing, unreadable, too large or non-UTF-8 is a located :class:`InputError`."""
    file = str(path)
    try:
        p = Path(path)
        if p.is_dir():
            raise InputError([Problem(file, 0, 0, "", f"is a directory, expected a {what}")])
        with p.open("rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise InputError([Problem(file, 0, 0, "", "file not found")]) from None
    except OSError as exc:
        raise InputError([Problem(file, 0, 0, "", f"cannot read file: {exc.strerror or exc}")]) from None
    if len(raw) > MAX_BYTES:
        raise InputError([Problem(file, 0, 0, "", f"file larger than {MAX_BYTES} bytes; refused")])
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        good = raw[: exc.start].decode("utf-8")
        line, col = _line_col(good, len(good))
        raise InputError([Problem(file, line, col, "", f"byte 0x{raw[exc.start]:02x} is not UTF-8 text "
                                                       f"(expected a UTF-8 {what})")]) from None


def load_yaml(path: str | Path) -> YamlDoc:
    """Read and parse a YAML file; a missing, unreadable or non-UTF-8 file is an :class:`InputError`."""
    return parse_yaml(read_text(path, "YAML file"), str(path))


class Checker:
    """Collects located problems while a loader walks a :class:`YamlDoc`.

    Each ``get_*`` method returns the checked value (or ``None`` after recording a problem),
    so a loader can report every problem in a file at once, then call :meth:`raise_if_any`.
    """

    def __init__(self, doc: YamlDoc) -> None:
        self.doc = doc
        self.problems: list[Problem] = []

    def error(self, path: PathT, message: str) -> None:
        """Record a problem at ``path``."""
        self.problems.append(self.doc.problem(path, message))

    def raise_if_any(self, cls: type[InputError] = InputError) -> None:
        """Raise ``cls`` with every recorded problem, if there are any."""
        if self.problems:
            raise cls(self.problems)

    def mapping(self, value: Any, path: PathT, allowed: Iterable[str], required: Iterable[str] = ()) -> bool:
        """Check that ``value`` is a mapping with only ``allowed`` keys and all ``required`` ones;
        False when it is not a mapping or lacks a required key (so callers may index required keys
        after a True), each problem recorded."""
        allowed = list(allowed)
        if not isinstance(value, Mapping):
            self.error(path, f"expected a mapping, got {type_name(value)}")
            return False
        for key in value:
            if key not in allowed:
                self.error(path + (key,), f"unknown key '{key}'{suggest(str(key), allowed)}; "
                                          f"valid keys: {choices_text(allowed)}")
        complete = True
        for key in required:
            if key not in value:
                self.error(path, f"missing required key '{key}'")
                complete = False
        return complete

    def number(self, value: Any, path: PathT, *, positive: bool = False, nonneg: bool = False) -> float | None:
        """A real number (ints accepted; booleans are not numbers)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.error(path, f"expected a number, got {type_name(value)}")
            return None
        if not math.isfinite(value):
            self.error(path, f"expected a finite number, got {value}")
            return None
        if positive and not value > 0:
            self.error(path, f"must be positive, got {value}")
            return None
        if nonneg and value < 0:
            self.error(path, f"must not be negative, got {value}")
            return None
        return float(value)

    def vector(self, value: Any, path: PathT, n: int, *, positive: bool = False) -> list[float] | None:
        """A list of exactly ``n`` numbers."""
        if not isinstance(value, list) or len(value) != n:
            self.error(path, f"expected a list of {n} numbers, got {short(value)}")
            return None
        out = []
        for i, v in enumerate(value):
            x = self.number(v, path + (i,), positive=positive)
            if x is None:
                return None
            out.append(x)
        return out

    def string(self, value: Any, path: PathT, choices: Iterable[str] | None = None) -> str | None:
        """A string, optionally one of ``choices``."""
        if not isinstance(value, str):
            self.error(path, f"expected a string, got {type_name(value)}")
            return None
        if choices is not None:
            choices = list(choices)
            if value not in choices:
                self.error(path, f"unknown value '{value}'{suggest(value, choices)}; valid: {choices_text(choices)}")
                return None
        return value

    def boolean(self, value: Any, path: PathT) -> bool | None:
        """A boolean."""
        if not isinstance(value, bool):
            self.error(path, f"expected true or false, got {type_name(value)}")
            return None
        return value

    def string_list(self, value: Any, path: PathT) -> list[str] | None:
        """A list of strings."""
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            self.error(path, f"expected a list of strings, got {short(value)}")
            return None
        return list(value)


def type_name(value: Any) -> str:
    """A YAML-ish name of a value's type, for messages."""
    if value is None:
        return "null"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a mapping"}.get(type(value), type(value).__name__)


def short(value: Any, limit: int = 40) -> str:
    """A value's repr, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
