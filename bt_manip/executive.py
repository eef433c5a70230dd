"""The executive: owns a built tree, its services and the world clock; ticks, runs, pauses at
breakpoints and writes a replayable tick log.

Each :meth:`Executive.tick` ticks the tree once, then advances the world by one control period
(``services.clock.step()``; nothing when there are no services). Breakpoints by node name pause
*before* the node is ticked or *when its status changes*, in the middle of a tick; the next
:meth:`~Executive.tick` or :meth:`~Executive.continue_` resumes it.

Tick log (JSON Lines): a ``header`` record (tree name, file, ``started_us``, the node table, the initial blackboard)
then one ``tick`` record per completed tick: ``tick``, ``time`` (world time when the tick started,
seconds, or null), ``status`` (the root's), ``changes`` (each node whose status or feedback changed:
``id``, ``name``, ``type``, ``status``, ``feedback``) and ``writes`` (each blackboard write: ``key``,
``value`` summarised), and ``events`` when something outside the tree noted one during the tick
(:meth:`Executive.note`: an injected fault, for instance). A node that raises is recorded in an
``error`` record (``tick``, ``id``, ``name``, ``path``, ``error`` (the exception's type), ``message``,
``traceback``) before its tick record.

Observers (:meth:`Executive.add_observer`) are told when a node is entered (ticked while not
RUNNING, before its ``initialise``) and when a tick ends (before the world clock steps): the hook
that fault injection (:mod:`bt_manip.faults`) uses, without the tree or its nodes knowing.

Exceptions raised inside a node (its ``initialise`` or ``update``) do not escape the tick: that node
FAILS with code ``ERROR`` (see :class:`NodeError`), and the tree goes on as after any failure.
:meth:`Executive.failure` names the failure that decided a FAILED root.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import logging
import os
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Protocol

import py_trees
from py_trees.common import Status

from bt_manip.errors import BtManipError
from bt_manip.language import BuiltTree, NodeInfo, TreeSpec, build, load_tree
from bt_manip.language.node import Blackboard
from bt_manip.language.registry import Registry
from bt_manip.language.render import SYMBOLS, render, tick_heading

if TYPE_CHECKING:
    from bt_manip.services.base import Services

log = logging.getLogger(__name__)

WHEN = ("before", "change")
DONE = (Status.SUCCESS, Status.FAILURE)


class Observer(Protocol):
    """Told what the executive does (see :meth:`Executive.add_observer`); an observer has both methods."""

    def node_entered(self, node: NodeInfo) -> None:
        """``node`` is being entered: ticked while not RUNNING, just before its ``initialise``."""
        ...

    def tick_ended(self, tick: int) -> None:
        """Tick ``tick`` has completed (the clock has not yet stepped)."""
        ...


class ExecutiveError(BtManipError):
    """Misuse of the executive (unknown node for a breakpoint, unreadable log, ...)."""


@dataclass(frozen=True)
class Failure:
    """Why a node FAILED: the node, its path, a code, a message and the tick.

    ``code`` is ``ERROR`` for a node that raised, the result code the node reported (a ``failure_code``
    attribute it set: a GraspResult / PlaceLocationResult / ManipulationResult code name), else
    ``FAILURE``. ``message`` is the node's feedback message.
    """

    node: str
    path: str
    type: str
    code: str
    message: str
    tick: int

    def to_dict(self) -> dict[str, Any]:
        return {"node": self.node, "path": self.path, "type": self.type, "code": self.code,
                "message": self.message, "tick": self.tick}

    def describe(self) -> str:
        """One line for the console."""
        return f"failed at '{self.path}' ({self.type}), tick {self.tick}: {self.code}: {self.message}"


@dataclass(frozen=True)
class NodeError:
    """An exception raised inside a node during a tick (the node FAILED with code ERROR)."""

    failure: Failure
    error: str
    traceback: str


@dataclass(frozen=True)
class Pause:
    """Where a tick stopped at a breakpoint.

    Attributes:
        node: The node.
        when: ``before`` (about to be ticked) or ``change`` (its status just changed).
        old: Status before (``change`` only).
        new: Status after (``change`` only).
    """

    node: NodeInfo
    when: str
    old: Status | None = None
    new: Status | None = None

    def describe(self) -> str:
        """One line for the user."""
        if self.when == "before":
            return f"paused before '{self.node.path}' ({self.node.type})"
        assert self.old is not None and self.new is not None
        return f"paused: '{self.node.path}' ({self.node.type}) changed {self.old.name} -> {self.new.name}"


def summarise(value: Any, limit: int = 120) -> Any:
    """A JSON-friendly short form of a blackboard value for the log."""
    if value is None or isinstance(value, (bool, int, float)):
        return value
    if isinstance(value, str):
        return value if len(value) <= limit else value[: limit - 3] + "..."
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, (list, tuple)):
        kinds = sorted({type(v).__name__ for v in value})
        if len(value) <= 5 and all(v is None or isinstance(v, (bool, int, float, str)) for v in value):
            text = json.dumps(list(value))
            if len(text) <= limit:
                return list(value)
        return f"{type(value).__name__} of {len(value)} {'/'.join(kinds)}" if value else f"empty {type(value).__name__}"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        text = repr(value)
    elif hasattr(value, "shape") and hasattr(value, "dtype"):
        text = f"array{tuple(value.shape)} {value.dtype}"
    else:
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class Executive:
    """Runs one tree: tick by tick, to completion, or to a breakpoint.

    Args:
        spec_or_path: A validated :class:`TreeSpec`, or a tree file (validated first; an invalid
            tree raises :class:`~bt_manip.errors.TreeError`).
        services: The services bundle for the nodes (None for trees of generic nodes).
        inputs: Values of the tree's inputs.
        log_path: Where to write the tick log (JSON Lines); None for no file.
        keep_log: Keep the log records in :attr:`records` as well (the stepping session does).
        registry: Node types for loading a path (default registry otherwise).
    """

    def __init__(self, spec_or_path: TreeSpec | str | os.PathLike[str], services: Services | None = None,
                 inputs: Mapping[str, Any] | None = None, log_path: str | os.PathLike[str] | None = None, *,
                 keep_log: bool = False, registry: Registry | None = None) -> None:
        spec = spec_or_path if isinstance(spec_or_path, TreeSpec) else load_tree(spec_or_path, registry)
        self.spec = spec
        self.services = services
        self.tree: BuiltTree = build(spec, services, inputs)
        self.root: py_trees.behaviour.Behaviour = self.tree.root
        self.nodes: list[NodeInfo] = self.tree.nodes
        self.tick_count = 0
        self.paused: Pause | None = None
        self.breakpoints: dict[int, str] = {}
        self.records: list[dict[str, Any]] = []
        self._keep = keep_log
        self._closers: list[Callable[[], None]] = []
        self._observers: list[Observer] = []
        self._events: list[dict[str, Any]] = []
        self._gen: Iterator[Any] | None = None
        self._tick_time: float | None = None
        self._file: IO[str] | None = None
        self._logging = bool(log_path) or keep_log
        self.log_path = Path(log_path) if log_path else None
        self._last: list[tuple[Status, str]] = [(n.behaviour.status, n.behaviour.feedback_message) for n in self.nodes]
        #: Each returns fields added to every tick record of the log (the world's state for the viewer).
        self.recorders: list[Callable[[], dict[str, Any]]] = []
        self._status: list[Status] = [n.behaviour.status for n in self.nodes]
        self._fail_tick: dict[int, int] = {}
        self.errors: list[NodeError] = []
        for info in self.nodes:
            if info.kind in ("behaviour", "decorator"):
                self._guard(info)
        self.tree.blackboard.record = self._logging
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.log_path.open("w", encoding="utf-8")
        if self._logging:
            self._emit({"type": "header", "tree": spec.name, "file": spec.file, "started_us": time.time_ns() // 1000,
                        "nodes": [n.to_dict() for n in self.nodes],
                        "blackboard": {k: summarise(v) for k, v in self.tree.blackboard.items()}})
            self.tree.blackboard.writes.clear()

    # ------------------------------------------------------------------ state
    @property
    def status(self) -> Status:
        """The root's status (INVALID before the first tick)."""
        return self.root.status

    @property
    def blackboard(self) -> Blackboard:
        """The tree's blackboard."""
        return self.tree.blackboard

    def get(self, key: str, default: Any = None) -> Any:
        """The value of blackboard ``key`` (``default`` when unset)."""
        return self.tree.blackboard.get(key, default)

    @property
    def time(self) -> float | None:
        """World time (seconds), or None without services."""
        return float(self.services.clock.time) if self.services is not None else None

    @property
    def finished(self) -> bool:
        """Whether the root has ended (SUCCESS or FAILURE) and no tick is in progress."""
        return self._gen is None and self.root.status in DONE

    # ------------------------------------------------------------------ ticking
    def tick(self) -> Status:
        """Tick once (or finish the tick a breakpoint paused). Returns the root's status; check
        :attr:`paused` to know whether the tick stopped at a breakpoint.

        Raises:
            Exception: whatever a node raised (a :class:`~bt_manip.language.PortError` for a port
                misused at run time); that tick is abandoned.
        """
        if self._gen is None:
            self.tick_count += 1
            self._tick_time = self.time
            self._gen = self.root.tick()
        self.paused = None
        try:
            for item in self._gen:
                if item.__class__ is Pause:
                    self.paused = item
                    return self.root.status
        except BaseException:
            # a node raised: the tick is abandoned (the next tick starts afresh)
            self._gen = None
            raise
        self._gen = None
        for n in self.nodes:
            st = n.behaviour.status
            if st is not self._status[n.index]:
                self._status[n.index] = st
                if st is Status.FAILURE:
                    self._fail_tick[n.index] = self.tick_count
        for obs in self._observers:
            obs.tick_ended(self.tick_count)
        if self._logging:
            self._record()
        if self.services is not None:
            self.services.clock.step()
        return self.root.status

    def run(self, max_ticks: int | None = None) -> Status:
        """Tick until the root ends, a breakpoint pauses, or ``max_ticks`` ticks; the root's status."""
        n = 0
        while True:
            status = self.tick()
            n += 1
            if self.paused is not None or (self._gen is None and status in DONE):
                return status
            if max_ticks is not None and n >= max_ticks:
                return status

    def continue_(self, max_ticks: int | None = None) -> Status:
        """Resume after a breakpoint and run on until the next one or the end (see :meth:`run`)."""
        return self.run(max_ticks)

    # ------------------------------------------------------------------ node errors and failures
    def _guard(self, info: NodeInfo) -> None:
        """Make an exception inside ``info``'s ``initialise`` or ``update`` a FAILURE with code ERROR
        (recorded in :attr:`errors` and the tick log); one in ``terminate`` is recorded only."""
        b = info.behaviour
        init, update, terminate = b.initialise, b.update, b.terminate
        pending: list[NodeError] = []

        def guarded_initialise() -> None:
            b.__dict__.pop("failure_code", None)  # a code from an earlier run of the node
            try:
                init()
            except Exception as exc:  # noqa: BLE001 - any exception of a node is that node's failure
                pending.append(self._node_error(info, exc))

        def guarded_update() -> Status:
            if not pending:
                try:
                    return update()  # type: ignore[no-any-return]
                except Exception as exc:  # noqa: BLE001
                    pending.append(self._node_error(info, exc))
            err = pending.pop()
            pending.clear()
            b.feedback_message = err.failure.message
            b.failure_code = "ERROR"  # type: ignore[attr-defined]
            return Status.FAILURE

        def guarded_terminate(new_status: Status) -> None:
            try:
                terminate(new_status)
            except Exception as exc:  # noqa: BLE001
                self._node_error(info, exc)

        b.initialise = guarded_initialise  # type: ignore[method-assign]
        b.update = guarded_update  # type: ignore[method-assign]
        b.terminate = guarded_terminate  # type: ignore[method-assign]

    def _node_error(self, info: NodeInfo, exc: Exception) -> NodeError:
        message = f"{type(exc).__name__}: {exc}"
        failure = Failure(info.name, info.path, info.type, "ERROR", message, self.tick_count)
        err = NodeError(failure, type(exc).__name__, "".join(traceback.format_exception(exc)))
        self.errors.append(err)
        log.debug("node '%s' raised during tick %d:\n%s", info.path, self.tick_count, err.traceback)
        if self._logging:
            self._emit({"type": "error", "tick": self.tick_count, "id": info.index, "name": info.name,
                        "path": info.path, "error": err.error, "message": str(exc), "traceback": err.traceback})
        return err

    def failure(self) -> Failure | None:
        """The failure that decided the root's FAILURE (None unless the root FAILED).

        From the root down, each FAILED node's decisive child is its last child that FAILED (a
        sequence's failing child, a selector's last alternative, a decorator's child); the node whose
        failure is its own (no child FAILED: a leaf, or a decorator turning SUCCESS into FAILURE)
        decided.
        """
        if self.root.status is not Status.FAILURE:
            return None
        by_id = {id(n.behaviour): n for n in self.nodes}
        node = self.nodes[0]
        while True:
            failed = [by_id[id(c)] for c in node.behaviour.children
                      if id(c) in by_id and c.status is Status.FAILURE]
            if not failed:
                break
            node = failed[-1]
        b = node.behaviour
        code = getattr(b, "failure_code", None) or "FAILURE"
        return Failure(node.name, node.path, node.type, str(code), b.feedback_message,
                       self._fail_tick.get(node.index, self.tick_count))

    # ------------------------------------------------------------------ breakpoints
    def find(self, name: str) -> list[NodeInfo]:
        """Nodes named ``name`` (or whose path is ``name``)."""
        return self.tree.find(name)

    def add_breakpoint(self, name: str, when: str = "before") -> list[NodeInfo]:
        """Pause before every node named ``name`` is entered (``when="before"``: ticked while not
        RUNNING, so a long-running node pauses once) or when its status changes (``"change"``).
        Returns the nodes.

        Raises:
            ExecutiveError: no node of that name (with a suggestion), or a bad ``when``.
        """
        if when not in WHEN:
            raise ExecutiveError(f"breakpoint mode must be one of {', '.join(WHEN)}, got '{when}'")
        found = self.find(name)
        if not found:
            raise ExecutiveError(f"no node named '{name}'{self.tree.suggest(name)}")
        for info in found:
            self.breakpoints[info.index] = when
            self._wrap(info, when)
        return found

    def remove_breakpoint(self, name: str) -> list[NodeInfo]:
        """Remove the breakpoints of the nodes named ``name``; returns those that had one.

        Raises:
            ExecutiveError: no node of that name.
        """
        found = self.find(name)
        if not found:
            raise ExecutiveError(f"no node named '{name}'{self.tree.suggest(name)}")
        out = []
        for info in found:
            if self.breakpoints.pop(info.index, None) is not None:
                info.behaviour.__dict__.pop("tick", None)
                out.append(info)
        return out

    def _wrap(self, info: NodeInfo, when: str) -> None:
        b = info.behaviour
        b.__dict__.pop("tick", None)
        original: Callable[[], Iterator[Any]] = b.tick

        def tick() -> Iterator[Any]:
            if when == "before":
                if b.status != Status.RUNNING:  # entering the node, not each tick while it runs
                    yield Pause(info, "before")
                yield from original()
                return
            old = b.status
            yield from original()
            if b.status != old:
                yield Pause(info, "change", old, b.status)

        b.tick = tick  # type: ignore[method-assign]

    # ------------------------------------------------------------------ observers
    def add_observer(self, observer: Observer) -> None:
        """Tell ``observer`` of every node entry and tick end (see :class:`Observer`), in the order added."""
        if not self._observers:
            for info in self.nodes:
                self._watch(info)
        self._observers.append(observer)

    def _watch(self, info: NodeInfo) -> None:
        b = info.behaviour
        original: Callable[[], None] = b.initialise

        def initialise() -> None:
            for obs in self._observers:
                obs.node_entered(info)
            original()

        b.initialise = initialise  # type: ignore[method-assign]

    def note(self, event: Mapping[str, Any]) -> None:
        """Add an event to the tick in progress (its log record's ``events``)."""
        if self._logging:
            self._events.append(dict(event))

    # ------------------------------------------------------------------ log and display
    def states(self) -> list[tuple[str, str]]:
        """``(status name, feedback)`` of every node, depth first."""
        return [(n.behaviour.status.name, n.behaviour.feedback_message) for n in self.nodes]

    def render(self, style: str = "unicode", *, statuses: bool = True, marks: bool = False) -> str:
        """The tree with each node's status and feedback (the format :func:`replay` prints); ``marks``
        flags nodes with a breakpoint (``<B>`` before, ``<C>`` on change)."""
        flags = [("B" if self.breakpoints[n.index] == "before" else "C") if n.index in self.breakpoints else ""
                 for n in self.nodes] if marks and self.breakpoints else None
        return render(self.nodes, self.states() if statuses else None, style, flags)

    def heading(self) -> str:
        """``tick N (t=...): STATUS`` for the last completed tick."""
        return tick_heading(self.tick_count, self._tick_time, self.root.status.name)

    def _record(self) -> None:
        changes = []
        for n in self.nodes:
            b = n.behaviour
            state = (b.status, b.feedback_message)
            if state != self._last[n.index]:
                self._last[n.index] = state
                changes.append({"id": n.index, "name": n.name, "type": n.type, "status": b.status.name,
                                "feedback": b.feedback_message})
        bb = self.tree.blackboard
        writes = [{"key": k, "value": summarise(v)} for k, v in bb.writes]
        record = {"type": "tick", "tick": self.tick_count, "time": self._tick_time,
                  "status": self.root.status.name, "changes": changes, "writes": writes}
        if self._events:
            record["events"], self._events = self._events, []
        for recorder in self.recorders:  # they may read this tick's blackboard writes
            record.update(recorder())
        bb.writes.clear()
        self._emit(record)

    def add_record(self, record: dict[str, Any]) -> None:
        """Add a record of another ``type`` to the log (kept by :func:`read_log` in ``extras``)."""
        if self._logging:
            self._emit(record)

    def _emit(self, record: dict[str, Any]) -> None:
        if self._keep:
            self.records.append(record)
        if self._file is not None:
            self._file.write(json.dumps(record, default=str) + "\n")
            self._file.flush()

    def also_close(self, closer: Callable[[], None]) -> None:
        """Call ``closer`` when the executive closes (e.g. the world a stepping session opened)."""
        self._closers.append(closer)

    def close(self) -> None:
        """Close the log file, then whatever :meth:`also_close` was given (last given first)."""
        if self._file is not None:
            self._file.close()
            self._file = None
        while self._closers:
            self._closers.pop()()

    def __enter__(self) -> Executive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- replay
@dataclass
class TickLog:
    """A tick log read back: the header and the tick records."""

    header: dict[str, Any]
    ticks: list[dict[str, Any]]
    extras: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    warnings: list[str] = dataclasses.field(default_factory=list)

    @property
    def nodes(self) -> list[dict[str, Any]]:
        return list(self.header["nodes"])

    def states(self) -> Iterator[tuple[dict[str, Any], list[tuple[str, str]]]]:
        """Each tick record with every node's ``(status, feedback)`` after it."""
        state = [("INVALID", "") for _ in self.header["nodes"]]
        for rec in self.ticks:
            for ch in rec["changes"]:
                state[ch["id"]] = (ch["status"], ch["feedback"])
            yield rec, list(state)

    def render_tick(self, record: dict[str, Any], states: list[tuple[str, str]], style: str = "unicode") -> str:
        """The heading and the tree, as the live session printed them."""
        return tick_heading(record["tick"], record["time"], record["status"]) + "\n" + render(
            self.header["nodes"], states, style)


def read_log(path: str | os.PathLike[str]) -> TickLog:
    """Read a tick log. A torn last line (the run was killed while writing it) is left out with a
    warning in :attr:`TickLog.warnings`; every complete tick before it is kept.

    Raises:
        ExecutiveError: the file is missing, not UTF-8 text, or not a tick log (the line is named).
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ExecutiveError(f"{path}: cannot read tick log: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        where = raw.count(b"\n", 0, exc.start) + 1
        raise ExecutiveError(f"{path}:{where}: not a tick log (byte 0x{raw[exc.start]:02x} is not UTF-8 text)") from None
    lines = text.split("\n")
    last = max((i for i, line in enumerate(lines) if line.strip()), default=-1)
    header: dict[str, Any] | None = None
    ticks: list[dict[str, Any]] = []
    extras: list[dict[str, Any]] = []
    warnings: list[str] = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            if i == last and header is not None and not text.endswith("\n"):
                warnings.append(f"{path}:{i + 1}: the last line is incomplete (the run was stopped while "
                                f"writing it); replaying the {len(ticks)} complete tick(s) before it")
                break
            raise ExecutiveError(f"{path}:{i + 1}: not a tick log (not a JSON line: {exc.msg})") from None
        if not isinstance(rec, dict):
            raise ExecutiveError(f"{path}:{i + 1}: not a tick log (expected a JSON object per line)")
        kind = rec.get("type")
        if kind == "header":
            if not isinstance(rec.get("nodes"), list) or not all(_node_ok(n) for n in rec["nodes"]):
                raise ExecutiveError(f"{path}:{i + 1}: not a tick log (a header without a valid node table)")
            header = rec
        elif kind == "tick":
            if header is None:
                raise ExecutiveError(f"{path}:{i + 1}: not a tick log (a tick record before the header)")
            if not _tick_record_ok(rec, len(header["nodes"])):
                raise ExecutiveError(f"{path}:{i + 1}: not a tick log (a malformed tick record)")
            ticks.append(rec)
        else:
            extras.append(rec)
    if header is None:
        raise ExecutiveError(f"{path}: not a tick log (no header record)")
    return TickLog(header, ticks, extras, warnings)


def _node_ok(n: Any) -> bool:
    return (isinstance(n, dict) and isinstance(n.get("name"), str) and isinstance(n.get("type"), str)
            and n.get("kind") in SYMBOLS["unicode"] and isinstance(n.get("depth"), int) and n["depth"] >= 0)


def _tick_record_ok(rec: dict[str, Any], n_nodes: int) -> bool:
    changes = rec.get("changes")
    t = rec.get("time")
    if (not isinstance(rec.get("tick"), int) or not isinstance(changes, list) or not isinstance(rec.get("status"), str)
            or not (t is None or (isinstance(t, (int, float)) and not isinstance(t, bool)))):
        return False
    return all(isinstance(ch, dict) and isinstance(ch.get("id"), int) and 0 <= ch["id"] < n_nodes
               and ch.get("status") in SYMBOLS["unicode"] and isinstance(ch.get("feedback"), str) for ch in changes)


def replay(path: str | os.PathLike[str], tick: int | None = None, style: str = "unicode",
           warn: Callable[[str], None] | None = None) -> list[str]:
    """The rendered tree at tick ``tick`` (one block), or at each tick in turn (default); ``warn`` is
    given the log's warnings (a torn last line).

    Raises:
        ExecutiveError: unreadable log, or no such tick (the message gives the range).
    """
    tl = read_log(path)
    for w in tl.warnings:
        if warn is not None:
            warn(w)
    blocks = []
    for rec, states in tl.states():
        if tick is None or rec["tick"] == tick:
            blocks.append(tl.render_tick(rec, states, style))
    if tick is not None and not blocks:
        n = len(tl.ticks)
        raise ExecutiveError(f"{path}: no tick {tick}; the log has ticks 1..{n}" if n else f"{path}: the log has no ticks")
    return blocks
