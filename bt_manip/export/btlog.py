"""Groot2's replay file (BT.CPP v4 ``FileLogger2``, ``.btlog``) from a tick log
(``bt-manip export LOG --format btlog``).

Layout (little-endian):

- the 18 ASCII bytes ``BTCPP4-FileLogger2`` and one protocol byte (1);
- a u32 length N, then N bytes of the tree's XML as the running tree describes itself: one
  ``<BehaviorTree>`` per tree and per subtree *instance* (``_fullpath`` its path), every node with
  its ``_uid`` (the tick log's node id + 1) and ``_fullpath``, and the ``<TreeNodesModel>``;
- an i64 first timestamp (microseconds since the epoch: the run's start when the log has it, else 0);
- one 9-byte record per status transition: the microseconds since the first timestamp in 6 bytes,
  the node's u16 uid, its u8 status (0 IDLE, 1 RUNNING, 2 SUCCESS, 3 FAILURE; py_trees' INVALID
  is IDLE). A transition is stamped with its tick's world time (tick number x 1 ms without one).
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

from bt_manip.executive import TickLog
from bt_manip.export.btcpp import MAPPED, ExportError, node_model
from bt_manip.language.registry import Registry

MAGIC = b"BTCPP4-FileLogger2"
PROTOCOL = 1
RECORD = struct.Struct("<6sHB")
STATUS_CODES = {"INVALID": 0, "RUNNING": 1, "SUCCESS": 2, "FAILURE": 3}
KIND_TAG = {"sequence_with_memory": "Sequence", "sequence_without_memory": "ReactiveSequence",
            "selector_with_memory": "Fallback", "selector_without_memory": "ReactiveFallback"}


@dataclass(frozen=True)
class Transition:
    """One record: microseconds since the first timestamp, node uid, status code."""

    usec: int
    uid: int
    status: int


def node_tag(node: dict[str, Any]) -> str:
    """The BT.CPP type name of a node of the tick log's node table."""
    if node["kind"] in KIND_TAG:
        return KIND_TAG[node["kind"]]
    m = MAPPED.get(node["type"])
    if m is not None and len(m.tags) == 1:
        return m.tags[0]
    return str(node["type"])


def instance_xml(log: TickLog, registry: Registry | None = None) -> str:
    """The running tree's XML with ``_uid`` and ``_fullpath`` (what FileLogger2 writes)."""
    nodes = log.nodes
    if len(nodes) >= 0xFFFF:
        raise ExportError(f"the tree has {len(nodes)} nodes; a .btlog holds at most 65534")
    children: dict[int, list[dict[str, Any]]] = {}
    for n in nodes:
        children.setdefault(n["parent"], []).append(n)
    root = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": str(log.header["tree"])})
    used: set[str] = set()
    pending: list[tuple[str, str, dict[str, Any]]] = []

    def add(n: dict[str, Any], parent: ET.Element) -> None:
        attrs = {"_uid": str(n["id"] + 1), "_fullpath": n["path"]}
        if n["type"] == "Subtree":
            ET.SubElement(parent, "SubTree", {"ID": n["name"], **attrs})
            used.add(n["name"])
            for c in children.get(n["id"], []):
                pending.append((n["name"], n["path"], c))
            return
        tag = node_tag(n)
        if tag == n["type"]:
            used.add(tag)
        el = ET.SubElement(parent, tag, {"name": n["name"], **attrs})
        for c in children.get(n["id"], []):
            add(c, el)

    pending.extend(("", "", n) for n in children.get(-1, []))
    first = True
    while pending:
        tree_id, path, top = pending.pop(0)
        bt = ET.SubElement(root, "BehaviorTree", {"ID": str(log.header["tree"]) if first else tree_id,
                                                  "_fullpath": path})
        first = False
        add(top, bt)
    model = ET.SubElement(root, "TreeNodesModel")
    subtrees = {n["name"] for n in nodes if n["type"] == "Subtree"}
    for name in sorted(used):
        nt = registry.get(name) if registry is not None else None
        if name in subtrees:
            ET.SubElement(model, "SubTree", {"ID": name})
        elif nt is not None:
            node_model(model, nt)
        else:
            kind = next(n["kind"] for n in nodes if n["type"] == name)
            ET.SubElement(model, "Decorator" if kind == "decorator" else "Action", {"ID": name})
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="unicode")


def transitions(log: TickLog) -> list[Transition]:
    """Every status change of the log, in order, stamped relative to the first tick."""
    last = ["INVALID"] * len(log.nodes)
    t0 = next((rec["time"] for rec in log.ticks if rec.get("time") is not None), None)
    out = []
    for rec in log.ticks:
        if rec.get("time") is not None and t0 is not None:
            usec = round((float(rec["time"]) - float(t0)) * 1e6)
        else:
            usec = (int(rec["tick"]) - 1) * 1000
        for ch in rec["changes"]:
            if ch["status"] != last[ch["id"]]:
                last[ch["id"]] = ch["status"]
                out.append(Transition(usec, ch["id"] + 1, STATUS_CODES[ch["status"]]))
    return out


def btlog_bytes(log: TickLog, registry: Registry | None = None) -> bytes:
    """The ``.btlog`` file of a tick log."""
    xml = instance_xml(log, registry).encode("utf-8")
    first = int(log.header.get("started_us") or 0)
    parts = [MAGIC, bytes([PROTOCOL]), struct.pack("<I", len(xml)), xml, struct.pack("<q", first)]
    for t in transitions(log):
        parts.append(RECORD.pack(t.usec.to_bytes(6, "little"), t.uid, t.status))
    return b"".join(parts)


def read_btlog(data: bytes, source: str = "btlog") -> tuple[str, int, list[Transition]]:
    """``(xml, first timestamp, transitions)`` of a ``.btlog`` file.

    Raises:
        ExportError: not a FileLogger2 file, or truncated.
    """
    if not data.startswith(MAGIC):
        raise ExportError(f"{source}: not a .btlog file (no {MAGIC.decode()} header)")
    p = len(MAGIC) + 1
    if len(data) < p + 4:
        raise ExportError(f"{source}: truncated header")
    (n,) = struct.unpack_from("<I", data, p)
    p += 4
    if len(data) < p + n + 8:
        raise ExportError(f"{source}: truncated: the XML says {n} bytes")
    xml = data[p:p + n].decode("utf-8")
    p += n
    (first,) = struct.unpack_from("<q", data, p)
    p += 8
    if (len(data) - p) % RECORD.size:
        raise ExportError(f"{source}: {len(data) - p} bytes of records is not a multiple of {RECORD.size}")
    out = []
    for off in range(p, len(data), RECORD.size):
        usec, uid, status = RECORD.unpack_from(data, off)
        out.append(Transition(int.from_bytes(usec, "little"), uid, status))
    return xml, first, out
