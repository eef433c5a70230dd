"""Property-based fuzzing of the loaders: the shipped trees, scenes, goals and robot configuration,
mutated (types, values, structure, raw bytes), must each load or be refused with the project's own
error (:class:`~bt_manip.errors.BtManipError`, located), within a bound, never another exception.

Hypothesis runs derandomized (the same cases every run). The default suite runs a short form; the
``slow`` run holds 2,000+ cases.
"""

from __future__ import annotations

import math
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bt_manip.errors import BtManipError
from bt_manip.goals import goal_from_doc
from bt_manip.language import loads_tree
from bt_manip.robot import robot_from_doc
from bt_manip.yamlio import parse_yaml
from sim_world.scene import scene_from_doc

ROOT = Path(__file__).resolve().parent.parent
BOUND_S = 60  # a case still running after this is a hang (a guard; cases take milliseconds)


def _tree(path: Path) -> Callable[[str], Any]:
    return lambda text: loads_tree(text, str(path))


def _scene(path: Path) -> Callable[[str], Any]:
    return lambda text: scene_from_doc(parse_yaml(text, str(path)), path.parent, path.stem)


def _goal(path: Path) -> Callable[[str], Any]:
    return lambda text: goal_from_doc(parse_yaml(text, str(path)), "panda_link0")


def _robot(path: Path) -> Callable[[str], Any]:
    return lambda text: robot_from_doc(parse_yaml(text, str(path)), path.parent)


#: (file, loader of its text) for every shipped input.
SHIPPED: list[tuple[Path, Callable[[str], Any]]] = [
    *[(p, _tree(p)) for p in sorted((ROOT / "trees").rglob("*.yaml"))],
    *[(p, _scene(p)) for p in sorted((ROOT / "sim_world" / "scenes").glob("*.yaml"))],
    *[(p, _goal(p)) for p in sorted((ROOT / "config" / "goals").glob("*.yaml"))],
    (ROOT / "config" / "panda.yaml", _robot(ROOT / "config" / "panda.yaml")),
]
DATA = {p: yaml.safe_load(p.read_text()) for p, _ in SHIPPED}

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.integers(),
                    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([math.nan, math.inf, -math.inf, -1,
                                                                                   0, -0.0, 1e300, -1e-300]),
                    st.text(max_size=12), st.sampled_from(["$x", "$$x", "$a[0]", "$a.b", "SUCCESS", "box1", "table"]))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=8)


def _paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(data, dict):
        for k, v in data.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _paths(v, prefix + (i,))
    return out


def _get(data: Any, path: tuple[Any, ...]) -> Any:
    for part in path:
        data = data[part]
    return data


def _set(data: Any, path: tuple[Any, ...], value: Any) -> Any:
    if not path:
        return value
    parent = _get(data, path[:-1])
    parent[path[-1]] = value
    return data


@st.composite
def mutated(draw: st.DrawFn) -> tuple[Path, Callable[[str], Any], str]:
    """A shipped file and a mutation of its text: a value replaced, a key removed or renamed, a node
    wrapped or duplicated, or raw bytes changed."""
    path, load = draw(st.sampled_from(SHIPPED))
    kind = draw(st.sampled_from(["value", "value", "delete", "rename", "wrap", "duplicate", "bytes"]))
    if kind == "bytes":
        raw = bytearray(path.read_bytes())
        for _ in range(draw(st.integers(1, 4))):
            pos = draw(st.integers(0, len(raw) - 1))
            op = draw(st.sampled_from(["flip", "insert", "delete"]))
            byte = draw(st.integers(0, 255))
            if op == "flip":
                raw[pos] = byte
            elif op == "insert":
                raw.insert(pos, byte)
            else:
                del raw[pos]
        return path, load, raw.decode("utf-8", errors="surrogateescape")
    data = yaml.safe_load(path.read_text())
    where = draw(st.sampled_from(_paths(data)))
    if kind == "value":
        data = _set(data, where, draw(values))
    elif kind == "delete" and where:
        parent = _get(data, where[:-1])
        del parent[where[-1]]
    elif kind == "rename" and where and isinstance(where[-1], str):
        parent = _get(data, where[:-1])
        parent[draw(st.text(min_size=1, max_size=8))] = parent.pop(where[-1])
    elif kind == "wrap":
        data = _set(data, where, draw(st.sampled_from([[_get(data, where)], {"x": _get(data, where)}])))
    elif kind == "duplicate" and isinstance(_get(data, where), list):
        node = _get(data, where)
        node.extend(node[:2])
    return path, load, yaml.safe_dump(data, allow_unicode=True, sort_keys=False)


class Hang(Exception):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise Hang


def check(case: tuple[Path, Callable[[str], Any], str]) -> None:
    """The case loads, or raises the project's error; anything else (or a hang) fails."""
    path, load, text = case
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(BOUND_S)
    try:
        load(text)
    except BtManipError as exc:
        assert str(exc).strip(), f"{path}: an error without a message"
    except Hang:
        pytest.fail(f"{path}: still loading after {BOUND_S} s (a hang)\n{text[:2000]}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


COMMON = {"derandomize": True, "deadline": None, "database": None,
          "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large]}


def test_shipped_inputs_load() -> None:
    for path, load in SHIPPED:
        load(path.read_text())


@settings(max_examples=150, **COMMON)
@given(mutated())
def test_mutated_inputs_load_or_are_refused_cleanly(case: tuple[Path, Callable[[str], Any], str]) -> None:
    check(case)


@pytest.mark.slow
@settings(max_examples=2100, **COMMON)
@given(mutated())
def test_mutated_inputs_load_or_are_refused_cleanly_long(case: tuple[Path, Callable[[str], Any], str]) -> None:
    check(case)
