"""Text rendering of a tree with statuses, shared by the live executive and the log replay (so a
replayed tick prints exactly what the live run printed)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

SYMBOLS: dict[str, dict[str, str]] = {
    "unicode": {
        "sequence_with_memory": "{-}", "selector_with_memory": "{o}", "sequence_without_memory": "[-]",
        "selector_without_memory": "[o]", "parallel": "/_/", "decorator": "-^-", "behaviour": "-->",
        "SUCCESS": "\u2713", "FAILURE": "\u2715", "RUNNING": "*", "INVALID": "-",
    },
    "ascii": {
        "sequence_with_memory": "{-}", "selector_with_memory": "{o}", "sequence_without_memory": "[-]",
        "selector_without_memory": "[o]", "parallel": "/_/", "decorator": "-^-", "behaviour": "-->",
        "SUCCESS": "o", "FAILURE": "x", "RUNNING": "*", "INVALID": "-",
    },
}


class NodeView(Protocol):
    name: str
    type: str
    kind: str
    depth: int


def _get(n: Any, attr: str) -> Any:
    return n[attr] if isinstance(n, dict) else getattr(n, attr)


def render(nodes: Sequence[Any], states: Sequence[tuple[str, str]] | None = None, style: str = "unicode",
           marks: Sequence[str] | None = None) -> str:
    """The tree as text, one node per line, py_trees style.

    Args:
        nodes: Depth-first nodes with ``name``, ``type``, ``kind``, ``depth`` (attributes or dict keys).
        states: Per node ``(status name, feedback message)``; None renders without statuses.
        style: ``unicode`` or ``ascii``.
        marks: Optional per-node prefix marks (e.g. ``"B"`` for a breakpoint), same length as nodes.
    """
    sym = SYMBOLS[style]
    lines = []
    for i, n in enumerate(nodes):
        name, tp = _get(n, "name"), _get(n, "type")
        label = name if tp == name else f"{name} ({tp})"
        line = "    " * _get(n, "depth") + sym[_get(n, "kind")] + " " + label
        if states is not None:
            status, feedback = states[i]
            line += f" [{sym[status]}]"
            if feedback:
                line += " -- " + feedback.replace("\n", " ")
        if marks is not None and marks[i]:
            line = f"{line}  <{marks[i]}>"
        lines.append(line)
    return "\n".join(lines)


def tick_heading(tick: int, time: float | None, status: str) -> str:
    """``tick 3 (t=0.300 s): RUNNING`` (time omitted when there is no world clock)."""
    t = f" (t={time:.3f} s)" if time is not None else ""
    return f"tick {tick}{t}: {status}"
