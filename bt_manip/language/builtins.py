"""Built-in node types: py_trees' composites and decorators under stable names, the conditional
:class:`IfThenElse` (``If``), a few generic nodes (blackboard, waiting, scripted statuses), the
candidate iterator :class:`TryEach` and the loop :class:`ForEach`.

Importing this module registers nothing: :func:`register_builtins` adds them to a registry.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import py_trees
from py_trees.common import Status

from bt_manip.language.node import Bindings, BtDecorator, BtNode, follow
from bt_manip.language.ports import Port
from bt_manip.language.registry import NodeType, Registry

if TYPE_CHECKING:
    from bt_manip.services.base import Services

Behaviour = py_trees.behaviour.Behaviour
SOURCE = "py_trees"


def _lit(bindings: Bindings, port: str, default: Any) -> Any:
    b = bindings.ports.get(port)
    return default if b is None or b.key is not None else b.value


# --------------------------------------------------------------------------- composites
def _sequence(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
    return py_trees.composites.Sequence(name, memory=_lit(b, "memory", True), children=children)


def _selector(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
    return py_trees.composites.Selector(name, memory=_lit(b, "memory", False), children=children)


_POLICIES = ("SuccessOnAll", "SuccessOnOne", "SuccessOnSelected")


def _parallel(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
    policy = _lit(b, "policy", "SuccessOnAll")
    sync = _lit(b, "synchronise", True)
    pol: py_trees.common.ParallelPolicy.Base
    if policy == "SuccessOnOne":
        pol = py_trees.common.ParallelPolicy.SuccessOnOne()
    elif policy == "SuccessOnSelected":
        wanted = list(_lit(b, "selected", []))
        pol = py_trees.common.ParallelPolicy.SuccessOnSelected([c for c in children if c.name in wanted],
                                                               synchronise=sync)
    else:
        pol = py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=sync)
    return py_trees.composites.Parallel(name, policy=pol, children=children)


def _check_parallel(ports: dict[str, Any], child_names: list[str]) -> list[str]:
    out = []
    selected = ports.get("selected") or []
    if ports.get("policy") == "SuccessOnSelected" and not selected:
        out.append("policy 'SuccessOnSelected' needs 'selected': the names of the children that must succeed")
    for n in selected:
        if n not in child_names:
            out.append(f"selected child '{n}' is not the name of a child; children: {', '.join(child_names)}")
    return out


class IfThenElse(py_trees.composites.Composite):
    """``If``: its first child is the condition, the second the then-branch, an optional third the
    else-branch.

    The condition is ticked once per run: RUNNING keeps the ``If`` RUNNING; SUCCESS runs the then-branch,
    FAILURE the else-branch, and the ``If`` returns that branch's status (a false condition without an
    else-branch gives SUCCESS: nothing to do). The chosen branch is ticked on while it is RUNNING,
    without the condition being ticked again.
    """

    def tick(self) -> Iterator[Behaviour]:
        if self.status != Status.RUNNING:
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.current_child = self.children[0]
            self.initialise()
        if self.current_child is self.children[0]:
            condition = self.children[0]
            yield from condition.tick()
            if condition.status == Status.RUNNING:
                self.status = Status.RUNNING
                yield self
                return
            if condition.status == Status.SUCCESS:
                self.current_child = self.children[1]
            elif len(self.children) > 2:
                self.current_child = self.children[2]
            else:
                self.feedback_message = "condition false, no else-branch"
                self.stop(Status.SUCCESS)
                yield self
                return
        branch = self.current_child
        assert branch is not None  # set above, or kept from the previous RUNNING tick
        yield from branch.tick()
        self.feedback_message = "then-branch" if branch is self.children[1] else "else-branch"
        if branch.status == Status.RUNNING:
            self.status = Status.RUNNING
        else:
            self.stop(branch.status)
        yield self


def _if(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
    return IfThenElse(name, children)


def _check_if(ports: dict[str, Any], child_names: list[str]) -> list[str]:
    if len(child_names) in (2, 3):
        return []
    return [f"If needs 2 or 3 children (condition, then-branch, optional else-branch), got {len(child_names)}"]


def _register_composites(reg: Registry) -> None:
    reg.add(NodeType("Sequence", "composite", (
        Port.input("memory", "bool", default=True, literal_only=True,
                   description="resume from the running child (true) or restart from the first child each tick (false)"),
    ), "Ticks children in order until one fails or is running (py_trees Sequence).", _sequence, SOURCE))
    reg.add(NodeType("Selector", "composite", (
        Port.input("memory", "bool", default=False, literal_only=True,
                   description="resume from the running child (true) or re-check higher priorities each tick (false)"),
    ), "Ticks children in order until one succeeds or is running (py_trees Selector).", _selector, SOURCE))
    reg.add(NodeType("Parallel", "composite", (
        Port.input("policy", "str", default="SuccessOnAll", choices=_POLICIES, literal_only=True,
                   description="when the parallel succeeds; any child failure fails it"),
        Port.input("synchronise", "bool", default=True, literal_only=True,
                   description="do not re-tick children that already succeeded (SuccessOnAll/SuccessOnSelected)"),
        Port.input("selected", "list[str]", default=[], literal_only=True,
                   description="names of the children that must succeed (SuccessOnSelected)"),
    ), "Ticks every child each tick; success by policy (py_trees Parallel).", _parallel, SOURCE, _check_parallel))
    reg.add(NodeType("If", "composite", (),
                     "Children: a condition, a then-branch, an optional else-branch; runs the branch the condition "
                     "chooses (a false condition without else: SUCCESS).", _if, "bt_manip", _check_if))


# --------------------------------------------------------------------------- decorators
class SimTimeout(py_trees.decorators.Timeout):
    """py_trees Timeout measured on the world clock when services are present (else wall time)."""

    def __init__(self, name: str, child: Behaviour, duration: float, services: Services | None) -> None:
        super().__init__(name, child, duration)
        self._clock = services.clock if services is not None else None

    def _now(self) -> float:
        return float(self._clock.time) if self._clock is not None else time.monotonic()

    def initialise(self) -> None:
        self.finish_time = self._now() + self.duration
        self.feedback_message = ""

    def update(self) -> Status:
        now = self._now()
        if self.decorated.status == Status.RUNNING and now >= self.finish_time:
            self.feedback_message = "timed out"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{self.finish_time - now:.3g} s left"
        else:
            self.feedback_message = ""
        return self.decorated.status


class PortGuard(py_trees.decorators.EternalGuard):
    """EternalGuard whose condition is a bool input (usually a blackboard reference)."""

    def __init__(self, name: str, child: Behaviour, bindings: Bindings) -> None:
        binding = bindings.ports.get("condition")
        bb = bindings.blackboard

        def condition() -> bool:
            if binding is None:
                return False
            if binding.key is None:
                return bool(binding.value)
            if binding.key not in bb.data:
                return False
            return bool(follow(bb.data[binding.key], binding.fields))

        super().__init__(name, child, condition)


def _decorator(cls: type, **literal_ports: tuple[str, Any]) -> Any:
    def make(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
        kwargs = {arg: _lit(b, port, default) for arg, (port, default) in literal_ports.items()}
        return cls(name=name, child=children[0], **kwargs)
    return make


def _timeout(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
    return SimTimeout(name, children[0], float(_lit(b, "duration", 5.0)), s)


def _guard(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
    return PortGuard(name, children[0], b)


def _oneshot(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
    policy = py_trees.common.OneShotPolicy[_lit(b, "policy", "ON_SUCCESSFUL_COMPLETION")]
    return py_trees.decorators.OneShot(name, children[0], policy)


def _condition(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
    return py_trees.decorators.Condition(name, children[0], _lit(b, "status", Status.SUCCESS))


def _register_decorators(reg: Registry) -> None:
    def dec(name: str, factory: Any, description: str, *ports: Port) -> None:
        reg.add(NodeType(name, "decorator", tuple(ports), description, factory, SOURCE))

    dec("Retry", _decorator(py_trees.decorators.Retry, num_failures=("num_failures", 3)),
        "Re-ticks a failing child up to num_failures times (py_trees Retry).",
        Port.input("num_failures", "int", default=3, literal_only=True, minimum=1, description="failures allowed before failing"))
    dec("Repeat", _decorator(py_trees.decorators.Repeat, num_success=("num_success", -1)),
        "Re-ticks a succeeding child num_success times (-1: forever); fails on a failure (py_trees Repeat).",
        Port.input("num_success", "int", default=-1, literal_only=True, minimum=-1, description="successes needed (-1: forever)"))
    dec("Timeout", _timeout, "Fails and stops a child still running after duration seconds of world time.",
        Port.input("duration", "float", default=5.0, literal_only=True, minimum=0.0,
                   description="seconds (world clock when services are present, else wall clock)"))
    dec("Inverter", _decorator(py_trees.decorators.Inverter), "Swaps SUCCESS and FAILURE (py_trees Inverter).")
    dec("PassThrough", _decorator(py_trees.decorators.PassThrough), "Returns its child's status unchanged.")
    dec("OneShot", _oneshot, "Ticks its child until it completes, then returns that status forever (py_trees OneShot).",
        Port.input("policy", "str", default="ON_SUCCESSFUL_COMPLETION", literal_only=True,
                   choices=("ON_COMPLETION", "ON_SUCCESSFUL_COMPLETION"), description="what counts as done"))
    dec("EternalGuard", _guard, "Ticks its child while condition holds; invalidates it and fails otherwise.",
        Port.input("condition", "bool", required=True, description="checked before every tick (usually $key)"))
    dec("Condition", _condition, "RUNNING until the child returns status, then SUCCESS (py_trees Condition).",
        Port.input("status", "status", default=Status.SUCCESS, literal_only=True, description="the awaited status"))
    for mapping in ("SuccessIsFailure", "FailureIsSuccess", "FailureIsRunning", "SuccessIsRunning",
                    "RunningIsFailure", "RunningIsSuccess"):
        a, b = mapping.split("Is")
        dec(mapping, _decorator(getattr(py_trees.decorators, mapping)),
            f"Maps the child's {a.upper()} to {b.upper()} (py_trees {mapping}).")


def _leaf(cls: type, **kwargs: Any) -> Any:
    def make(name: str, b: Bindings, s: Services | None, children: list[Behaviour]) -> Behaviour:
        return cls(name=name, **kwargs)
    return make


def _register_leaves(reg: Registry) -> None:
    reg.add(NodeType("Success", "leaf", (), "Always SUCCESS.", _leaf(py_trees.behaviours.Success), SOURCE))
    reg.add(NodeType("Failure", "leaf", (), "Always FAILURE.", _leaf(py_trees.behaviours.Failure), SOURCE))
    reg.add(NodeType("Running", "leaf", (), "Always RUNNING.", _leaf(py_trees.behaviours.Running), SOURCE))


# --------------------------------------------------------------------------- generic bt_manip nodes
class SetBlackboard(BtNode):
    """Writes value to the blackboard key bound to key, then SUCCESS."""

    PORTS = (
        Port.output("key", "any", description="the blackboard reference to write ($name)"),
        Port.input("value", "any", required=True, description="the value (a literal or another reference)"),
    )

    def update(self) -> Status:
        self.write("key", self.read("value"))
        return Status.SUCCESS


class CheckBlackboard(BtNode):
    """SUCCESS when the key's value equals value, FAILURE otherwise (or when the key is unset)."""

    PORTS = (
        Port.input("key", "any", required=True, description="the blackboard reference to check ($name)"),
        Port.input("value", "any", required=True, description="the expected value"),
    )

    def update(self) -> Status:
        if not self.is_set("key"):
            self.feedback_message = f"'{self.bound_key('key')}' is not set"
            return Status.FAILURE
        actual, expected = self.read("key"), self.read("value")
        ok = bool(actual == expected)
        self.feedback_message = f"{actual!r} {'==' if ok else '!='} {expected!r}"
        return Status.SUCCESS if ok else Status.FAILURE


class Wait(BtNode):
    """RUNNING for the given number of ticks, then SUCCESS."""

    PORTS = (Port.input("ticks", "int", default=1, minimum=0, description="ticks spent RUNNING before SUCCESS"),)

    def initialise(self) -> None:
        self._left = int(self.read("ticks"))

    def update(self) -> Status:
        if self._left <= 0:
            self.feedback_message = ""
            return Status.SUCCESS
        self.feedback_message = f"{self._left} tick(s) left"
        self._left -= 1
        return Status.RUNNING


class Scripted(BtNode):
    """Returns the scripted statuses one per tick, then its last one (a stub for tests and dry runs)."""

    PORTS = (
        Port.input("statuses", "list[status]", required=True, literal_only=True,
                   description="statuses returned tick by tick (SUCCESS, FAILURE, RUNNING)"),
        Port.input("then", "status", literal_only=True,
                   description="status once the script is used up (default: repeat the last one)"),
        Port.input("feedback", "str", default="", description="feedback message; {n} is the 1-based tick count"),
    )

    def __init__(self, name: str = "", bindings: Bindings | None = None, services: Services | None = None) -> None:
        super().__init__(name, bindings, services)
        self._script: list[Status] = list(self.read("statuses") or [Status.SUCCESS])
        self._then: Status | None = self.read("then")
        self.calls = 0

    def update(self) -> Status:
        i = self.calls
        self.calls += 1
        if i < len(self._script):
            status = self._script[i]
        else:
            status = self._then if self._then is not None else self._script[-1]
        fb = self.read("feedback")
        self.feedback_message = fb.replace("{n}", str(self.calls)) if fb else ""
        return status


class _ListLoop(BtDecorator):
    """Shared part of :class:`TryEach` and :class:`ForEach`: the child once per item of ``items``.

    Subclasses decide, in :meth:`update`, what the child's status means after each item.
    """

    #: Status when ``items`` is empty.
    EMPTY_STATUS = Status.FAILURE
    EMPTY_MESSAGE = ""

    def __init__(self, name: str, bindings: Bindings | None, services: Services | None, child: Behaviour) -> None:
        super().__init__(name, bindings, services, child)
        self._items: list[Any] = []
        self._index = 0

    def _select(self, index: int) -> None:
        self._index = index
        self.write("item", self._items[index])
        self.write("index", index + 1)

    def _start(self) -> None:
        """Hook for subclasses, called when a new run over the items begins."""

    def _progress(self) -> str:
        return f"item {self._index + 1}/{len(self._items)}"

    def initialise(self) -> None:
        self._items = list(self.read("items") or [])
        self.write("count", len(self._items))
        self._index = 0
        self._start()
        if self._items:
            self._select(0)
            self.feedback_message = self._progress()
        else:
            self.feedback_message = self.EMPTY_MESSAGE

    def _next(self) -> bool:
        """Move to the next item; False when there is none."""
        if self._index + 1 < len(self._items):
            self._select(self._index + 1)
            self.feedback_message = self._progress()
            return True
        return False

    def tick(self) -> Iterator[Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
            if not self._items:
                self.stop(self.EMPTY_STATUS)
                yield self
                return
        yield from self.decorated.tick()
        new_status = self.update()
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self


class TryEach(_ListLoop):
    """Ticks its child once per item of a list, in order, until the child succeeds."""

    PORTS = (
        Port.input("items", "list", required=True, description="the candidates, best first"),
        Port.output("item", "any", description="the current candidate", element_of="items"),
        Port.output("index", "int", description="1-based number of the current candidate"),
        Port.output("count", "int", description="number of candidates"),
        Port.input("continue_if", "bool", default=True,
                   description="read after a child failure: false stops at once with FAILURE ($key written by the child)"),
    )
    EMPTY_MESSAGE = "no candidates left"

    def _progress(self) -> str:
        return f"trying candidate {self._index + 1}/{len(self._items)}"

    def update(self) -> Status:
        n = len(self._items)
        child = self.decorated.status
        if child == Status.SUCCESS:
            self.feedback_message = f"candidate {self._index + 1}/{n} succeeded"
            return Status.SUCCESS
        if child == Status.RUNNING:
            self.feedback_message = self._progress()
            return Status.RUNNING
        if not self.read("continue_if"):
            self.feedback_message = f"candidate {self._index + 1}/{n} failed; not continuing"
            return Status.FAILURE
        if self._next():
            return Status.RUNNING
        self.feedback_message = "no candidates left"
        return Status.FAILURE


class ForEach(_ListLoop):
    """Ticks its child once per item of a list, in order, until every item is done."""

    PORTS = (
        Port.input("items", "list", required=True, description="the items, in order"),
        Port.output("item", "any", description="the current item", element_of="items"),
        Port.output("index", "int", description="1-based number of the current item"),
        Port.output("count", "int", description="number of items"),
        Port.output("failed", "list", description="the items whose child run failed"),
        Port.input("stop_on_failure", "bool", default=True,
                   description="a failed item ends the loop with FAILURE; false: go on, and fail at the end"),
    )
    EMPTY_STATUS = Status.SUCCESS
    EMPTY_MESSAGE = "no items"

    def _start(self) -> None:
        self._failed: list[Any] = []
        self.write("failed", [])

    def update(self) -> Status:
        n = len(self._items)
        child = self.decorated.status
        if child == Status.RUNNING:
            self.feedback_message = self._progress()
            return Status.RUNNING
        if child == Status.FAILURE:
            self._failed.append(self._items[self._index])
            self.write("failed", list(self._failed))
            if self.read("stop_on_failure"):
                self.feedback_message = f"item {self._index + 1}/{n} failed"
                return Status.FAILURE
        if self._next():
            return Status.RUNNING
        self.feedback_message = f"{n - len(self._failed)} of {n} items done"
        return Status.FAILURE if self._failed else Status.SUCCESS


class SubtreeNode(py_trees.decorators.Decorator):
    """A subtree instance at run time: returns its root's status (built for ``Subtree`` calls)."""

    def __init__(self, name: str, child: Behaviour, ref: str, scope: str) -> None:
        super().__init__(name=name, child=child)
        self.ref = ref
        self.scope = scope

    def update(self) -> Status:
        return self.decorated.status


NODES: tuple[type, ...] = (SetBlackboard, CheckBlackboard, Wait, Scripted, TryEach, ForEach)
"""The built-in node classes (registered by :func:`register_builtins` under their class names)."""


def register_builtins(registry: Registry) -> None:
    """Add every built-in node type to ``registry``."""
    _register_composites(registry)
    _register_decorators(registry)
    _register_leaves(registry)
    for cls in NODES:
        registry.register(cls)
