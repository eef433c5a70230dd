"""Fault injection: a fault table (YAML) and the injector that applies it to a run from outside.

A fault table lists faults, each triggered by a service call or by a node of the tree::

    faults:
      - {service: motion_planner, call: 1, fail: true}              # the 1st planning request finds no path
      - {service: kinematics, call: all, fail: true}                # every IK request finds no solution
      - {service: cartesian, call: 2, fraction: 0.3}                # the 2nd straight-line path stops at 30 %
      - {service: arm, call: 1, abort_at: 0.5}                      # the 1st trajectory aborts halfway
      - {service: perception, bias: {position: [0.015, 0.0, 0.0], yaw: 0.1}}  # objects reported this far off
      - {node: close_hand, world: remove_target}                    # the target vanishes as close_hand starts
      - {node: lift, world: drop_target, at: 0.5}                   # the target slips out halfway through the lift
      - {node: approach, world: push_target, offset: [0.02, 0.0, 0.0]}  # the target is pushed as approach starts
      - {node: move_to_pregrasp, status: FAILURE}                   # the node fails (with its own result code)

``service`` is a field of :class:`~bt_manip.services.base.Services`; ``call`` counts that service's
calls of the faulted method (1-based, or ``all``; default ``all``); with a ``node`` as well, only the
calls made while that node runs count (``{service: arm, node: descend, call: 1, abort_at: 0.5}``).
``node`` alone is a node fault: ``node`` is a node's name (or path) in the tree, and ``call`` counts
the node's entries (default 1: the first time it starts).
``world`` is a change made to the world through the session (:meth:`Session.apply_world_fault`;
the simulated world's are in ``sim_world/faults.py``), at the node's start or, with ``at``, when
that fraction of the node's arm motion has been executed.

Which entry is which fault *kind* is decided by :data:`KINDS`, an explicit registry: a kind is named
``SERVICE.KEY`` (``motion_planner.fail``), ``world.NAME`` (``world.drop_target``) or ``status``; it
lists the keys it takes, how to check them and how to apply itself (:func:`register_kind`).

The :class:`FaultInjector` wraps the ``Services`` fields (trees and behaviours know nothing of it),
observes the executive (:meth:`Executive.add_observer`) for node triggers, notes each injection in
the tick log and lists them in :attr:`FaultInjector.injected` (the result JSON's ``faults_injected``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from py_trees.common import Status

from bt_manip.errors import BtManipError, InputError, Problem, choices_text, suggest
from bt_manip.geometry import Pose
from bt_manip.yamlio import Checker, PathT, YamlDoc, load_yaml, type_name

if TYPE_CHECKING:
    from bt_manip.executive import Executive
    from bt_manip.language import NodeInfo
    from bt_manip.services.base import Services

#: The fields of ``Services`` a fault may name.
SERVICES = ("kinematics", "scene", "motion_planner", "cartesian", "retimer", "arm", "hand", "perception",
            "cluster_planner", "database_planner")

#: Keys that say what triggers a fault.
TRIGGER_KEYS = ("service", "node", "call")

#: Node statuses a ``status`` fault may force.
FORCED_STATUSES = ("FAILURE", "SUCCESS")

#: Prefix of every message an injected fault produces (so results say why they failed).
MESSAGE = "injected fault"


class FaultError(InputError):
    """A fault table is invalid (every problem located)."""


class FaultInjectionError(BtManipError):
    """A fault cannot be applied in this world (a world fault the backend does not offer)."""


# --------------------------------------------------------------------------- the catalogue
@dataclass(frozen=True)
class Param:
    """One key a fault kind takes: its checker (returns the value, or None after recording a problem)."""

    name: str
    check: Callable[[Checker, Any, PathT], Any]
    required: bool = True
    default: Any = None
    description: str = ""


@dataclass(frozen=True)
class FaultKind:
    """One kind of fault in the catalogue.

    Attributes:
        name: ``SERVICE.KEY``, ``world.NAME`` or ``status``.
        params: The entry's keys besides ``service``/``node``/``call`` (for service kinds the first is
            the selecting key, e.g. ``fail``; for world kinds ``world`` itself is not listed).
        apply: For service kinds: ``apply(injector, fault, proxy)`` installs the fault on the service's
            proxy. For node kinds: ``apply(injector, fault, node_info)`` when it fires (world kinds
            need not give one: the session applies ``world.NAME``).
        description: One line for the docs and ``--help``.
        expected: The original object_manipulator's answer to this fault (for the docs).
        motion: Whether the kind takes ``at`` (a fraction of the node's arm motion).
    """

    name: str
    params: tuple[Param, ...]
    apply: Callable[..., Any] | None
    description: str = ""
    expected: str = ""
    motion: bool = False

    @property
    def trigger(self) -> str:
        """``service`` or ``node``."""
        return "node" if self.name == "status" or self.name.startswith("world.") else "service"


#: The fault kinds by name (see :func:`register_kind`).
KINDS: dict[str, FaultKind] = {}


def register_kind(kind: FaultKind) -> FaultKind:
    """Add (or replace) a kind in :data:`KINDS`; returns it."""
    if kind.trigger == "service" and kind.name.split(".", 1)[0] not in SERVICES:
        raise ValueError(f"fault kind '{kind.name}': the service must be one of {', '.join(SERVICES)}")
    KINDS[kind.name] = kind
    return kind


def check_true(c: Checker, value: Any, path: PathT) -> Any:
    if value is not True:
        c.error(path, f"expected true, got {type_name(value)}" if not isinstance(value, bool) else
                "expected true (leave the fault out to disable it)")
        return None
    return True


def check_fraction(c: Checker, value: Any, path: PathT) -> Any:
    x = c.number(value, path)
    if x is not None and not 0.0 <= x <= 1.0:
        c.error(path, f"expected a fraction in [0, 1], got {x}")
        return None
    return x


def check_vector3(c: Checker, value: Any, path: PathT) -> Any:
    return c.vector(value, path, 3)


def check_status(c: Checker, value: Any, path: PathT) -> Any:
    return c.string(value, path, FORCED_STATUSES)


def check_bias(c: Checker, value: Any, path: PathT) -> Any:
    if not c.mapping(value, path, ("position", "yaw")):
        return None
    pos = c.vector(value.get("position", [0.0, 0.0, 0.0]), path + ("position",), 3)
    yaw = c.number(value.get("yaw", 0.0), path + ("yaw",))
    if pos is None or yaw is None:
        return None
    return {"position": pos, "yaw": yaw}


AT = Param("at", check_fraction, required=False, default=None,
           description="fraction of the node's arm motion at which the change happens (default: as the node starts)")


# --------------------------------------------------------------------------- the table
@dataclass(frozen=True)
class Fault:
    """One entry of a fault table.

    Attributes:
        index: 0-based position in the table.
        kind: The catalogue's kind name.
        service: The faulted ``Services`` field, or None for node faults.
        node: The triggering node's name (for a service fault: only calls made while it runs count), or None.
        call: 1-based call (service) or entry (node) number; None for every one.
        params: The checked values of the kind's keys.
        entry: The entry as written (for reports and reruns).
        location: ``file:line:col`` of the entry.
        node_location: ``(line, col)`` of the ``node`` value, for messages.
    """

    index: int
    kind: str
    service: str | None
    node: str | None
    call: int | None
    params: Mapping[str, Any]
    entry: Mapping[str, Any]
    location: str = ""
    node_location: tuple[int, int] = (0, 0)

    def text(self) -> str:
        """The entry in YAML flow style, e.g. ``{service: arm, call: 1, abort_at: 0.5}``."""
        return flow(self.entry)

    def matches(self, n: int) -> bool:
        """Whether the ``n``-th call (1-based) triggers this fault."""
        return self.call is None or self.call == n


def flow(value: Any) -> str:
    """A plain value in YAML flow style."""
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(flow(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


@dataclass(frozen=True)
class FaultTable:
    """A loaded fault table."""

    faults: tuple[Fault, ...] = ()
    file: str = "<faults>"

    def __bool__(self) -> bool:
        return bool(self.faults)

    def check_nodes(self, find: Callable[[str], list[Any]], names: Iterable[str]) -> None:
        """Check every node fault names a node of the tree (``find`` as :meth:`Executive.find`).

        Raises:
            FaultError: an unknown node name, located, with a suggestion.
        """
        problems = []
        known = sorted(set(names))
        for f in self.faults:
            if f.node is not None and not find(f.node):
                line, col = f.node_location
                problems.append(Problem(self.file, line, col, f"faults[{f.index}].node",
                                        f"no node named '{f.node}' in the tree{suggest(f.node, known)}"))
        if problems:
            raise FaultError(problems)


def kinds_for(service: str) -> list[str]:
    """The keys that select a fault kind of ``service`` (``fail``, ``fraction`` ...)."""
    return [name.split(".", 1)[1] for name in KINDS if name.startswith(service + ".")]


def world_kinds() -> list[str]:
    """Names of the world faults (``remove_target`` ...)."""
    return [name.split(".", 1)[1] for name in KINDS if name.startswith("world.")]


def _check_call(c: Checker, entry: Mapping[str, Any], path: PathT, default: int | None) -> tuple[bool, int | None]:
    if "call" not in entry:
        return True, default
    v = entry["call"]
    if v == "all":
        return True, None
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        c.error(path + ("call",), f"expected a call number (1, 2, ...) or 'all', got {flow(v) if v is not None else 'null'}")
        return False, None
    return True, v


def _entry(c: Checker, doc: YamlDoc, i: int, entry: Any) -> Fault | None:
    path: PathT = ("faults", i)
    if not isinstance(entry, Mapping):
        c.error(path, f"expected a fault (a mapping with 'service' or 'node'), got {type_name(entry)}")
        return None
    has_s, has_n = "service" in entry, "node" in entry
    if not has_s and not has_n:
        c.error(path, "a fault names a 'service' (and optionally the 'node' whose calls count) or a 'node'")
        return None
    kind: FaultKind | None = None
    service = node = None
    if has_s:
        service = c.string(entry["service"], path + ("service",), SERVICES)
        if service is None:
            return None
        keys = kinds_for(service)
        chosen = [k for k in entry if k in keys]
        if len(chosen) != 1:
            if chosen:
                c.error(path, f"one fault per entry: {' and '.join(chosen)} given")
            elif not keys:
                c.error(path + ("service",), f"no fault kind for service '{service}' yet; services with faults: "
                                             f"{choices_text({n.split('.')[0] for n in KINDS if '.' in n and not n.startswith('world.')})}")
            else:
                c.error(path, f"missing the fault: one of {choices_text(keys)} for service '{service}'")
            if not chosen:
                return None
        kind = KINDS[f"{service}.{chosen[0]}"]
        allowed = ["service", "node", "call", *(p.name for p in kind.params)]
        if has_n:
            node = c.string(entry["node"], path + ("node",))
    else:
        node = c.string(entry["node"], path + ("node",))
        if node is None:
            return None
        if "world" in entry:
            name = c.string(entry["world"], path + ("world",), world_kinds())
            if name is None:
                return None
            kind = KINDS[f"world.{name}"]
            allowed = ["node", "call", "world", *(p.name for p in kind.params)]
        elif "status" in entry:
            kind = KINDS["status"]
            allowed = ["node", "call", *(p.name for p in kind.params)]
        else:
            c.error(path, "missing the fault: 'world' (a change to the world) or 'status' (the node's result)")
            return None
    before = len(c.problems)
    c.mapping(entry, path, allowed)
    ok, call = _check_call(c, entry, path, None if has_s else 1)
    params: dict[str, Any] = {}
    for p in kind.params:
        if p.name in entry:
            params[p.name] = p.check(c, entry[p.name], path + (p.name,))
        elif p.required:
            c.error(path, f"missing required key '{p.name}'")
        else:
            params[p.name] = p.default
    if len(c.problems) > before or not ok:
        return None
    line, col = doc.mark(path)
    return Fault(i, kind.name, service, node, call, params, dict(entry), f"{doc.file}:{line}:{col}",
                 doc.mark(path + ("node",)) if has_n else (0, 0))


def faults_from_doc(doc: YamlDoc) -> FaultTable:
    """Check a parsed fault table (every problem at once).

    Raises:
        FaultError: the problems, each with file, line and column.
    """
    c = Checker(doc)
    data = doc.data
    if data is None:
        return FaultTable((), doc.file)
    if not c.mapping(data, (), ("faults",), ("faults",)):
        c.raise_if_any(FaultError)
    entries = data.get("faults")
    if entries is None:
        entries = []
    if not isinstance(entries, list):
        c.error(("faults",), f"expected a list of faults, got {type_name(entries)}")
        c.raise_if_any(FaultError)
    faults = [f for i, e in enumerate(entries) if (f := _entry(c, doc, i, e)) is not None]
    c.raise_if_any(FaultError)
    return FaultTable(tuple(faults), doc.file)


def load_faults(path: str | Path) -> FaultTable:
    """Read and check a fault table file.

    Raises:
        FaultError: a missing or unreadable file, bad YAML, or a bad entry (located).
    """
    try:
        doc = load_yaml(path)
    except InputError as exc:
        raise FaultError(exc.problems) from None
    return faults_from_doc(doc)


def table_of(value: FaultTable | str | Path | Mapping[str, Any] | list[Any] | None) -> FaultTable:
    """A fault table from a table, a file, plain data (``{"faults": [...]}`` or the list), or None."""
    if value is None:
        return FaultTable()
    if isinstance(value, FaultTable):
        return value
    if isinstance(value, (str, Path)):
        return load_faults(value)
    data = {"faults": list(value)} if isinstance(value, list) else dict(value)
    return faults_from_doc(YamlDoc("<faults>", data))


# --------------------------------------------------------------------------- service proxies
class ServiceProxy:
    """Stands in for one ``Services`` field: faulted methods count their calls, the rest pass through."""

    def __init__(self, inner: Any, name: str) -> None:
        self._inner = inner
        self._name = name
        self._calls: dict[str, int] = {}
        self._chains: dict[str, list[Callable[..., Any]]] = {}

    @property
    def inner(self) -> Any:
        """The wrapped service."""
        return self._inner

    def __getattr__(self, attr: str) -> Any:
        if attr.startswith("__"):
            raise AttributeError(attr)
        return getattr(self._inner, attr)

    def count(self, method: str) -> int:
        """Count one call of ``method``; returns its number (1-based)."""
        self._calls[method] = n = self._calls.get(method, 0) + 1
        return n

    def intercept(self, method: str, handler: Callable[..., Any]) -> None:
        """Route calls of ``method`` through ``handler(n, original, *args, **kwargs)``: ``n`` is the
        call's 1-based number among this proxy's calls of ``method`` (counted once however many
        faults share the method), ``original`` the next handler in, the service's method last."""
        chain = self._chains.setdefault(method, [])
        chain.append(handler)
        if len(chain) > 1:
            return
        inner = getattr(self._inner, method)

        def call(*args: Any, **kwargs: Any) -> Any:
            n = self.count(method)
            fn: Callable[..., Any] = inner
            for h in chain:
                fn = functools.partial(h, n, fn)
            return fn(*args, **kwargs)

        setattr(self, method, call)

    def __repr__(self) -> str:
        return f"ServiceProxy({self._name}, {self._inner!r})"


# --------------------------------------------------------------------------- the injector
@dataclass
class Injection:
    """One fault that fired: the result JSON's ``faults_injected`` entry."""

    fault: str
    kind: str
    entry: int
    tick: int
    node: str | None
    detail: str = ""
    #: What the fault did, as data (for checks that must undo it; e.g. a perception bias's ``moved``
    #: poses); in the dict only when given.
    data: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        out = {"fault": self.fault, "kind": self.kind, "entry": self.entry, "tick": self.tick, "node": self.node,
               "detail": self.detail}
        if self.data:
            out["data"] = self.data
        return out


@dataclass
class _Armed:
    """A node-triggered fault waiting for its fraction of the node's motion."""

    fault: Fault
    info: Any
    start: float
    executed: int
    done: bool = False


class FaultInjector:
    """Applies a fault table to one run: wraps the services, watches the executive.

    Use :meth:`install` once the session is open (before the goal is resolved: a perception fault
    re-perceives), then :meth:`attach` to the executive.

    Args:
        table: The faults.
        services: The services bundle to wrap (its fields are replaced by proxies).
        session: The world session (``apply_world_fault`` for world faults, ``refresh_planning_scene``).
    """

    def __init__(self, table: FaultTable, services: Services, session: Any = None) -> None:
        self.table = table
        self.services = services
        self.session = session
        self.executive: Executive | None = None
        self.injected: list[Injection] = []
        self.node: str | None = None  # the leaf last entered
        self.node_info: NodeInfo | None = None
        self._calls_in_node: dict[int, int] = {}
        self._entries: dict[int, int] = {}
        self._armed: list[_Armed] = []
        self._proxies: dict[str, ServiceProxy] = {}
        #: node index -> the status its current entry is forced to end with
        self.forcing: dict[int, Status] = {}

    # ------------------------------------------------------------------ setup
    def proxy(self, service: str) -> ServiceProxy:
        """The proxy standing in for ``service`` (created on first use)."""
        p = self._proxies.get(service)
        if p is None:
            inner = getattr(self.services, service)
            if inner is None:
                raise FaultInjectionError(f"the fault table faults service '{service}', which this world does not have")
            p = ServiceProxy(inner, service)
            self._proxies[service] = p
            setattr(self.services, service, p)
        return p

    def install(self) -> None:
        """Wrap the faulted services; with a perception fault, perceive again (the belief is faulted).

        Raises:
            FaultInjectionError: a faulted service the world lacks, or a world fault it does not offer.
        """
        offered = getattr(self.session, "world_faults", None)
        for f in self.table.faults:
            kind = KINDS[f.kind]
            if f.service is not None:
                assert kind.apply is not None
                kind.apply(self, f, self.proxy(f.service))
            elif f.kind.startswith("world."):
                name = f.kind.split(".", 1)[1]
                names = list(offered()) if offered is not None else []
                if name not in names:
                    raise FaultInjectionError(f"{f.location}: this world offers no world fault '{name}'"
                                              f"; it offers: {choices_text(names) or 'none'}")
        self.services.extras.pop("feasibility_tester", None)  # built with the unwrapped services
        if any(f.service == "perception" for f in self.table.faults):
            refresh = getattr(self.session, "refresh_planning_scene", None)
            if refresh is not None:
                refresh()

    def uninstall(self) -> None:
        """Put the wrapped services back in the services bundle (before the world is reset for a reload)."""
        for name, p in self._proxies.items():
            if getattr(self.services, name) is p:
                setattr(self.services, name, p.inner)
        self._proxies.clear()
        self.services.extras.pop("feasibility_tester", None)  # built with the proxies

    def attach(self, executive: Executive) -> None:
        """Check the node names against the executive's tree and observe it.

        Raises:
            FaultError: a fault names a node the tree does not have (located).
        """
        self.table.check_nodes(executive.find, (n.name for n in executive.nodes))
        problems = []
        for f in self.table.faults:
            composite = [i for i in executive.find(f.node or "") if i.kind != "behaviour"] if f.kind == "status" else []
            if composite:
                line, col = f.node_location
                problems.append(Problem(self.table.file, line, col, f"faults[{f.index}].node",
                                        f"a status fault needs a leaf node; '{f.node}' is a {composite[0].type}"))
        if problems:
            raise FaultError(problems)
        self.executive = executive
        for f in self.table.faults:
            if f.kind == "status":
                for info in executive.find(f.node or ""):
                    self.gate(info)
        executive.add_observer(self)  # after the gates: the executive's entry hook runs first

    def gate(self, info: NodeInfo) -> None:
        """Let a ``status`` fault replace one entry of the node: its ``initialise`` is skipped and its
        ``update`` returns the forced status. A FAILURE is reported with the node's own failure code
        and continuation (its ``failure_code`` and ``continuation`` ports), as its own failure would be."""
        from bt_manip.behaviours.outcome import report_failure

        b: Any = info.behaviour
        if b.__dict__.get("_fault_gated"):
            return
        initialise, update = b.initialise, b.update

        def gated_initialise() -> None:
            if info.index not in self.forcing:
                initialise()

        def gated_update() -> Status:
            status = self.forcing.pop(info.index, None)
            if status is None:
                return update()  # type: ignore[no-any-return]
            if status is Status.FAILURE:
                ports = getattr(b, "_PORT_MAP", {})
                code = b.read("failure_code") if "failure_code" in ports else ""
                cont = bool(b.read("continuation")) if "continuation" in ports else False
                return report_failure(b, code, cont, f"{MESSAGE}: the node fails")
            b.feedback_message = f"{MESSAGE}: {status.name}"
            return status

        b.initialise, b.update = gated_initialise, gated_update
        b._fault_gated = True

    # ------------------------------------------------------------------ recording
    def record(self, fault: Fault, detail: str = "", node: str | None = None,
               data: dict[str, Any] | None = None) -> None:
        """Note that ``fault`` fired (the result's list and the tick log)."""
        tick = self.executive.tick_count if self.executive is not None else 0
        inj = Injection(fault.text(), fault.kind, fault.index, tick, node if node is not None else self.node, detail,
                        data)
        self.injected.append(inj)
        if self.executive is not None:
            self.executive.note({"type": "fault", **inj.to_dict()})

    def to_json(self) -> list[dict[str, Any]]:
        """The ``faults_injected`` list."""
        return [i.to_dict() for i in self.injected]

    def triggered(self, f: Fault, n: int) -> bool:
        """Whether call ``n`` of a service fault's method triggers it: ``n`` itself, or for a fault with
        a ``node``, the number of the calls made while that node runs."""
        if f.node is None:
            return f.matches(n)
        if self.executive is None or self.node_info is None or self.node_info not in self.executive.find(f.node):
            return False
        k = self._calls_in_node[f.index] = self._calls_in_node.get(f.index, 0) + 1
        return f.matches(k)

    @property
    def clock_time(self) -> float:
        return float(self.services.clock.time)

    # ------------------------------------------------------------------ executive observer
    def node_entered(self, info: NodeInfo) -> None:
        if info.kind == "behaviour":
            self.node, self.node_info = info.name, info
        for f in self.table.faults:
            if f.node is None or f.service is not None or info not in self._matching(f):
                continue
            n = self._entries[f.index] = self._entries.get(f.index, 0) + 1
            if not f.matches(n):
                continue
            kind = KINDS[f.kind]
            at = f.params.get("at") if kind.motion else None
            if at:
                self._armed.append(_Armed(f, info, self.clock_time, len(self.services.executed)))
            else:
                self.fire(f, info, "as the node started")

    def tick_ended(self, tick: int) -> None:
        for a in self._armed:
            if a.done:
                continue
            at = float(a.fault.params["at"])
            traj = next((t for name, t in self.services.executed[a.executed:] if name == a.info.name), None)
            running = a.info.behaviour.status is Status.RUNNING
            if traj is None:
                if not running:
                    a.done = True  # the node ended before it moved: the fault never fired
                continue
            progress = (self.clock_time - a.start) / max(traj.duration, 1e-9)
            if progress >= at or not running:
                a.done = True
                self.fire(a.fault, a.info, f"at {100 * min(progress, 1.0):.0f}% of the node's motion")
        self._armed = [a for a in self._armed if not a.done]

    def _matching(self, f: Fault) -> list[Any]:
        assert self.executive is not None and f.node is not None
        return self.executive.find(f.node)

    def fire(self, f: Fault, info: Any, when: str) -> None:
        """Apply a node-triggered fault now."""
        kind = KINDS[f.kind]
        if kind.apply is not None:
            detail = kind.apply(self, f, info)
        else:
            apply = getattr(self.session, "apply_world_fault", None)
            if apply is None:
                raise FaultInjectionError(f"{f.location}: this world cannot apply world faults")
            detail = apply(f.kind.split(".", 1)[1], {k: v for k, v in f.params.items() if k != "at"},
                           self.target())
        self.record(f, f"{detail}, {when}" if detail else when, info.name)

    def target(self) -> str | None:
        """The collision name of the goal's object (the pickup goal's target), if the tree has one."""
        from bt_manip.services.contexts import object_name

        if self.executive is None:
            return None
        for key in ("pickup", "goal"):
            goal = self.executive.get(key)
            if goal is not None:
                name = object_name(goal)
                if name:
                    return name
        return None


# --------------------------------------------------------------------------- service kinds
def _fail_plan(inj: FaultInjector, f: Fault, proxy: ServiceProxy) -> None:
    from bt_manip.services.base import PlanCode, PlanResult

    def plan(n: int, original: Callable[..., Any], start: Any, goals: Any, *args: Any, **kwargs: Any) -> Any:
        if not inj.triggered(f, n):
            return original(start, goals, *args, **kwargs)
        inj.record(f, f"planning request {n} finds no path")
        dof = np.atleast_2d(np.asarray(goals, dtype=float)).shape[1]
        return PlanResult(PlanCode.PLANNING_FAILED, f"{MESSAGE}: no path found", np.zeros((0, dof)))

    proxy.intercept("plan", plan)


def _fail_ik(inj: FaultInjector, f: Fault, proxy: ServiceProxy) -> None:
    from bt_manip.services.base import IKResult

    def ik(n: int, original: Callable[..., Any], targets: Any, *args: Any, **kwargs: Any) -> Any:
        res = original(targets, *args, **kwargs)
        if not inj.triggered(f, n):
            return res
        inj.record(f, f"IK request {n} ({len(res.converged)} targets) finds no solution")
        return IKResult(res.solutions, np.zeros_like(np.asarray(res.converged), dtype=bool), res.position_error,
                        res.orientation_error)

    proxy.intercept("ik", ik)


def _short_line(inj: FaultInjector, f: Fault, proxy: ServiceProxy) -> None:
    from bt_manip.services.base import StopReason

    fraction = float(f.params.get("fraction", 0.0))

    def line(n: int, original: Callable[..., Any], anchor_q: Any, direction: Any, distance: float,
             *args: Any, **kwargs: Any) -> Any:
        if not inj.triggered(f, n):
            return original(anchor_q, direction, distance, *args, **kwargs)
        res = original(anchor_q, direction, fraction * float(distance), *args, **kwargs)
        inj.record(f, f"straight-line path {n} stops at {100 * fraction:.0f}% of {float(distance):.3f} m")
        return dataclasses.replace(res, requested=float(distance), reason=StopReason.UNFEASIBLE,
                                   message=f"{MESSAGE}: the path stops at {100 * fraction:.0f}%")

    proxy.intercept("line", line)


def _abort_arm(inj: FaultInjector, f: Fault, proxy: ServiceProxy) -> None:
    from bt_manip.services.base import ExecStatus

    at = float(f.params.get("abort_at", 0.0))
    state: dict[str, Any] = {}

    def execute(n: int, original: Callable[..., Any], trajectory: Any) -> Any:
        state.clear()
        if inj.triggered(f, n):
            state.update(deadline=inj.clock_time + at * trajectory.duration, n=n, node=inj.node)
        return original(trajectory)

    def status(n: int, original: Callable[..., Any]) -> Any:
        code, why = original()
        if "deadline" not in state:
            return code, why
        if "reason" in state:
            return ExecStatus.FAILED, state["reason"]
        if code is ExecStatus.RUNNING and inj.clock_time >= state["deadline"] - 1e-9:
            proxy.inner.stop()
            state["reason"] = f"{MESSAGE}: trajectory {state['n']} aborted at {100 * at:.0f}%"
            inj.record(f, f"trajectory {state['n']} aborted at {100 * at:.0f}%", state["node"])
            return ExecStatus.FAILED, state["reason"]
        if code is not ExecStatus.RUNNING:
            state.clear()  # it ended before the abort point
        return code, why

    proxy.intercept("execute", execute)
    proxy.intercept("status", status)


def _no_grasps(inj: FaultInjector, f: Fault, proxy: ServiceProxy) -> None:
    def plan(n: int, original: Callable[..., Any], target: Any, **kwargs: Any) -> Any:
        if not inj.triggered(f, n):
            return original(target, **kwargs)  # e.g. support_z, which the cluster planner takes
        inj.record(f, f"grasp planning request {n} returns no grasps")
        return []

    proxy.intercept("plan", plan)


def bias_transform(bias: Mapping[str, Any], centre: Iterable[float]) -> Pose:
    """The rigid motion of a perception bias: rotate by ``yaw`` about the vertical through ``centre``,
    then translate by ``position``."""
    c = np.asarray(list(centre), dtype=float)
    yaw = float(bias.get("yaw", 0.0))
    rot = Pose.of([0.0, 0.0, 0.0], [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    return Pose.of(c + np.asarray(bias.get("position", (0, 0, 0)), dtype=float), [0, 0, 0, 1]) @ rot @ \
        Pose.of(-c, [0, 0, 0, 1])


def biased(result: Any, bias: Mapping[str, Any], moved: dict[str, Pose] | None = None) -> Any:
    """A perception result with every graspable object (its cluster, model poses and collision object)
    moved by ``bias`` (see :func:`bias_transform`, about the cluster's centre); ``moved``, when given,
    receives each object's motion by its collision name."""
    objects: list[Any] = []
    moved = {} if moved is None else moved
    for o in result.objects:
        pts = np.asarray(o.cluster.points, dtype=float).reshape(-1, 3)
        centre = pts.mean(axis=0) if len(pts) else np.zeros(3)
        if o.potential_models and not len(pts):
            centre = np.asarray(o.potential_models[0].pose.position, dtype=float)
        T = bias_transform(bias, (centre[0], centre[1], 0.0))
        moved[o.collision_name] = T
        cluster = dataclasses.replace(o.cluster, points=tuple(tuple(float(v) for v in p) for p in T.apply(pts))) \
            if len(pts) else o.cluster
        models = tuple(dataclasses.replace(m, pose=T @ m.pose) for m in o.potential_models)
        objects.append(dataclasses.replace(o, cluster=cluster, potential_models=models))
    collision = tuple(dataclasses.replace(co, pose=moved[co.name] @ co.pose) if co.name in moved else co
                      for co in result.collision_objects)
    return dataclasses.replace(result, objects=tuple(objects), collision_objects=collision)


def _intercept_bias(inj: FaultInjector, f: Fault, proxy: ServiceProxy, bias: Mapping[str, Any], text: str) -> None:
    """Every triggered perception call returns its result moved by ``bias`` (``text`` says how, for the log)."""

    def perceive(n: int, original: Callable[..., Any]) -> Any:
        res = original()
        if not inj.triggered(f, n):
            return res
        moved: dict[str, Pose] = {}
        out = biased(res, bias, moved)
        inj.record(f, f"perception {n}: {len(res.objects)} objects off by {text}",
                   data={"moved": {k: {"position": [float(v) for v in T.position],
                                       "orientation": [float(v) for v in T.orientation]} for k, T in moved.items()}})
        return out

    proxy.intercept("perceive", perceive)


def _bias_perception(inj: FaultInjector, f: Fault, proxy: ServiceProxy) -> None:
    bias = f.params["bias"]
    _intercept_bias(inj, f, proxy, bias, f"{flow(bias['position'])} m, {bias['yaw']} rad")


# --------------------------------------------------------------------------- node kinds
def _force_status(inj: FaultInjector, f: Fault, info: Any) -> str:
    """This entry of the node does nothing and ends with the forced status (see :meth:`FaultInjector.gate`)."""
    inj.forcing[info.index] = Status[f.params["status"]]
    return f"forced {f.params['status']}"


def _install_defaults() -> None:
    fail = Param("fail", check_true, description="true")
    register_kind(FaultKind(
        "motion_planner.fail", (fail,), _fail_plan, "the planning request finds no path",
        "MOVE_ARM_FAILED with continuation: the world is undisturbed, the next feasible candidate is tried"))
    register_kind(FaultKind(
        "kinematics.fail", (fail,), _fail_ik, "the IK request finds no solution",
        "IK in feasibility testing fails: candidates *_OUT_OF_REACH, continuation; with every call: UNFEASIBLE"))
    register_kind(FaultKind(
        "cartesian.fraction", (Param("fraction", check_fraction, description="fraction of the distance"),),
        _short_line, "the straight-line path stops at this fraction of its distance",
        "short of the minimum distance: the stage's code (approach MOVE_ARM_FAILED, lift LIFT_FAILED, descent "
        "PLACE_FAILED, retreat RETREAT_FAILED), no continuation; at or above it the move goes on"))
    register_kind(FaultKind(
        "arm.abort_at", (Param("abort_at", check_fraction, description="fraction of the trajectory's duration"),),
        _abort_arm, "the trajectory aborts at this fraction of its duration",
        "the stage's code; continuation only for the planned move to the pregrasp / preplace"))
    register_kind(FaultKind(
        "perception.bias", (Param("bias", check_bias, description="{position: [x, y, z], yaw}"),),
        _bias_perception, "objects are reported moved by this offset (robot frame) and turned by this yaw",
        "small biases are absorbed by the approach and the grasp; larger ones give GRASP_FAILED"))
    register_kind(FaultKind(
        "cluster_planner.fail", (fail,), _no_grasps, "the cluster grasp planner returns no grasps",
        "no candidates: UNFEASIBLE (the database planner's, when the object is recognised, still apply)"))
    register_kind(FaultKind(
        "database_planner.fail", (fail,), _no_grasps, "the database grasp planner returns no grasps",
        "the cluster planner's candidates are used instead"))
    register_kind(FaultKind(
        "status", (Param("status", check_status, description="FAILURE or SUCCESS"),), _force_status,
        "the node ends with this status without doing anything (a FAILURE carries the node's failure code)",
        "as the node's own failure: move_to_pregrasp MOVE_ARM_FAILED with continuation, ..."))
    register_kind(FaultKind(
        "world.remove_target", (), None, "the target object vanishes from the world",
        "at close_hand: the hand closes on nothing: release, retreat, GRASP_FAILED, no continuation"))
    register_kind(FaultKind(
        "world.drop_target", (AT,), None, "the target slips out of the hand and falls straight down",
        "during the lift: LIFT_FAILED, the object no longer attached in the planning scene", motion=True))
    register_kind(FaultKind(
        "world.push_target", (Param("offset", check_vector3, description="[x, y, z] m, robot frame"), AT), None,
        "the target is pushed by this offset",
        "the approach meets the object where it now is: a grasp, or GRASP_FAILED", motion=True))


_install_defaults()


# --------------------------------------------------------------------------- the reactive benchmark's cases
def check_random_bias(c: Checker, value: Any, path: PathT) -> Any:
    if not c.mapping(value, path, ("distance", "yaw"), ("distance",)):
        return None
    dist = c.number(value.get("distance"), path + ("distance",), nonneg=True)
    yaw = c.number(value.get("yaw", 0.0), path + ("yaw",), nonneg=True)
    if dist is None or yaw is None:
        return None
    return {"distance": dist, "yaw": yaw}


def check_positive(c: Checker, value: Any, path: PathT) -> Any:
    return c.number(value, path, positive=True)


def check_number(c: Checker, value: Any, path: PathT) -> Any:
    return c.number(value, path)


def _random_bias_perception(inj: FaultInjector, f: Fault, proxy: ServiceProxy) -> None:
    """A perception bias of a fixed size in a direction drawn once per run from the run's seeded generator
    (the same draw in runs of the same seed, open loop or reactive)."""
    rng = np.random.default_rng(int(inj.services.rng.integers(2**62)))
    spec = f.params["random_bias"]
    angle = float(rng.uniform(-math.pi, math.pi))
    yaw = float(spec["yaw"]) * (1.0 if rng.random() < 0.5 else -1.0)
    position = [spec["distance"] * math.cos(angle), spec["distance"] * math.sin(angle), 0.0]
    _intercept_bias(inj, f, proxy, {"position": position, "yaw": yaw},
                    f"{flow([round(v, 4) for v in position])} m, {yaw:.3f} rad")


def _install_case_kinds() -> None:
    register_kind(FaultKind(
        "perception.random_bias",
        (Param("random_bias", check_random_bias, description="{distance: m, yaw: rad}"),),
        _random_bias_perception,
        "objects are reported moved by this distance in a random horizontal direction and turned by +-yaw "
        "(drawn once per run from its seed)",
        "open loop: fingers land on the object (MOVE_ARM_FAILED) or the hand closes beside it (GRASP_FAILED); "
        "the reactive grasp side-steps (use_reactive_execution)"))
    register_kind(FaultKind(
        "world.target_dynamics",
        (Param("friction", check_positive, required=False, description="Coulomb friction of the target"),
         Param("mass", check_positive, required=False, description="kg")), None,
        "the target's friction and mass change (the robot is not told)",
        "a slippery heavy object slides out of a gentle grasp: open loop reports SUCCESS with the object left "
        "behind; the reactive lift servos the grip on slip (use_reactive_lift)"))
    register_kind(FaultKind(
        "world.raise_support",
        (Param("height", check_number, description="m, up (negative: down)"),), None,
        "the support surface (and what rests on it) is moved up by this height; the planning scene keeps "
        "the old surface",
        "open loop: the descent pushes the object into the surface (PLACE_FAILED on a tracking error); the "
        "reactive place stops on contact (use_reactive_place)"))


_install_case_kinds()


def catalogue() -> list[dict[str, Any]]:
    """Every kind with its keys and descriptions (for docs and ``--help``)."""
    return [{"kind": k.name, "keys": [p.name for p in k.params], "description": k.description,
             "expected": k.expected} for k in KINDS.values()]


__all__ = ["KINDS", "SERVICES", "Fault", "FaultError", "FaultInjectionError", "FaultInjector", "FaultKind",
           "FaultTable", "Injection", "Param", "ServiceProxy", "biased", "faults_from_doc",
           "load_faults", "register_kind", "table_of"]
