"""``run --verbose``'s progress: a line as each task-level node finishes (the progress bars of long
commands are in :mod:`bt_manip.bench.console`)."""

from __future__ import annotations

import sys
from typing import IO, Any

DONE = ("SUCCESS", "FAILURE")


def is_task_level(node_type: str, registry: Any) -> bool:
    """A subtree instance or a node of a node package (not a generic composite, decorator or built-in)."""
    if node_type == "Subtree":
        return True
    nt = registry.get(node_type)
    return nt is not None and not nt.source.startswith(("py_trees", "bt_manip.language"))


class FinishPrinter:
    """An executive observer (:meth:`Executive.add_observer`) that prints a line each time a task-level
    node finishes: ``tick N (t=...): PATH (TYPE) SUCCESS -- feedback``."""

    def __init__(self, executive: Any, stream: IO[str] | None = None) -> None:
        self.ex = executive
        self.stream = stream
        self.watched = [n for n in executive.nodes if is_task_level(n.type, executive.spec.registry)]
        self.last = {n.index: n.behaviour.status.name for n in self.watched}

    def node_entered(self, node: Any) -> None:
        """Entries are not printed (only completions)."""

    def tick_ended(self, tick: int) -> None:
        out = self.stream if self.stream is not None else sys.stdout
        t = self.ex._tick_time
        when = f" (t={t:.2f} s)" if t is not None else ""
        for n in self.watched:
            status = n.behaviour.status.name
            if status != self.last[n.index] and status in DONE:
                fb = n.behaviour.feedback_message
                print(f"tick {tick}{when}: {n.path} ({n.type}) {status}" + (f" -- {fb}" if fb else ""),
                      file=out, flush=True)
            self.last[n.index] = status
