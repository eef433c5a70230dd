"""``bt-manip export``: BT.CPP v4 XML that parses and round-trips node types, names and ports; the
Groot2 ``.btlog`` checked byte by byte against the FileLogger2 layout."""

from __future__ import annotations

import glob
import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from bt_manip.cli import run
from bt_manip.executive import Executive, read_log
from bt_manip.export.btcpp import MAPPED, ExportError, XmlNode, effective, encode, is_mapped, read_btcpp, tree_ids
from bt_manip.export.btlog import MAGIC, STATUS_CODES, btlog_bytes, read_btlog, transitions
from bt_manip.language import load_tree
from bt_manip.language.spec import NodeSpec, Ref, TreeSpec

ROOT = Path(__file__).resolve().parents[2]
VALID = ROOT / "tests" / "fixtures" / "trees" / "valid"
TREES = sorted(glob.glob(str(ROOT / "trees" / "**" / "*.yaml"), recursive=True)) + [
    str(VALID / "pick_and_place.yaml"), str(VALID / "scripted.yaml")]


def expected(spec: TreeSpec) -> dict[str, XmlNode]:
    """Each definition's nodes as bt_manip has them: the read-back XML must equal this."""
    ids = tree_ids(spec)

    def text(v: object) -> str:
        return str(v) if isinstance(v, Ref) else encode(v)

    def node(n: NodeSpec) -> XmlNode:
        if n.type == "Subtree":
            assert n.subtree is not None
            return XmlNode("Subtree", n.name, {k: text(v) for k, v in n.ports.items()}, ref=ids[n.subtree])
        lits = effective(spec.registry[n.type], n.ports)
        kids = [node(c) for c in n.children]
        if is_mapped(n.type, lits):  # the BT.CPP form carries these ports of ours
            return XmlNode(n.type, n.name, {k: encode(lits[k]) for k in MAPPED[n.type].keeps}, kids)
        return XmlNode(n.type, n.name, {k: text(v) for k, v in n.ports.items()}, kids)

    out = {ids[spec.main.key]: node(spec.main.root)} if spec.main.root else {}
    out.update({ids[k]: node(d.root) for k, d in spec.defs.items() if d.root is not None})
    return out


@pytest.mark.parametrize("path", TREES, ids=lambda p: Path(p).name)
def test_btcpp_round_trips_types_names_and_ports(tmp_path: Path, path: str) -> None:
    out = tmp_path / "tree.xml"
    assert run(["export", path, "--format", "btcpp", "--out", str(out)]) == 0
    spec = load_tree(path)
    text = out.read_text()
    root = ET.fromstring(text)
    assert root.tag == "root" and root.get("BTCPP_format") == "4" and root.get("main_tree_to_execute") == spec.name
    assert read_btcpp(text) == expected(spec)
    # every custom node type used is in the model with its typed ports; built-ins are not
    model = root.find("TreeNodesModel")
    assert model is not None
    models = {el.get("ID"): el for el in model}
    used = {n.type for d in spec.defs.values() if d.root for n in d.root.walk() if n.type != "Subtree"}
    for t in used:
        nt = spec.registry[t]
        if t in MAPPED and t != "Parallel":
            assert t not in models
            continue
        el = models[t]
        assert el.tag == {"leaf": "Action", "decorator": "Decorator", "composite": "Control"}[nt.kind]
        ports = {(p.tag, p.get("name"), p.get("type")) for p in el}
        assert ports == {(f"{p.direction}_port", p.name, p.type) for p in nt.ports}
    for key, d in spec.defs.items():
        if d.root is not None:
            sub = models[tree_ids(spec)[key]]
            assert sub.tag == "SubTree"
            assert {p.get("name") for p in sub} == set(d.inputs) | set(d.outputs)


def test_composites_map_to_btcpp_names(tmp_path: Path) -> None:
    tree = tmp_path / "t.yaml"
    tree.write_text("""
root:
  Sequence:
    name: top
    memory: false
    children:
      - Selector: {name: reactive, children: [Success]}
      - Selector: {name: remembers, memory: true, children: [Failure, Success]}
      - Retry: {name: again, num_failures: 4, child: Success}
      - Timeout: {name: soon, duration: 2.5, child: {Wait: {ticks: 2}}}
      - Parallel: {name: both, policy: SuccessOnOne, children: [Success, Running]}
      - FailureIsSuccess: {child: {SuccessIsFailure: {child: Success}}}
      - TryEach: {items: [a, b], item: $x, child: {CheckBlackboard: {key: $x, value: b}}}
      - Sequence: {name: with_memory, children: [Success]}
""")
    root = ET.fromstring((lambda p: (run(["export", str(tree), "--format", "btcpp", "--out", str(p)]), p.read_text())[1])(
        tmp_path / "t.xml"))
    tags = {el.get("name"): el for el in root.iter() if el.get("name")}
    assert tags["top"].tag == "ReactiveSequence" and tags["with_memory"].tag == "Sequence"
    assert tags["reactive"].tag == "ReactiveFallback" and tags["remembers"].tag == "Fallback"
    assert tags["again"].tag == "RetryUntilSuccessful" and tags["again"].get("num_attempts") == "4"
    assert tags["soon"].tag == "Timeout" and tags["soon"].get("msec") == "2500"
    assert tags["both"].tag == "Parallel" and tags["both"].get("success_count") == "1"
    assert tags["FailureIsSuccess"].tag == "ForceSuccess" and tags["SuccessIsFailure"].tag == "ForceFailure"
    assert tags["TryEach"].tag == "TryEach" and tags["TryEach"].get("item") == "{x}"
    assert tags["TryEach"].get("items") == '["a", "b"]'
    assert [el.tag for el in tags["both"]] == ["AlwaysSuccess", "Running"]


def test_export_errors_are_located(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["export", str(VALID / "common.yaml"), "--format", "btcpp", "--out", str(tmp_path / "x.xml")]) == 2
    assert "no 'root'" in capsys.readouterr().err
    assert run(["export", str(tmp_path / "missing.jsonl"), "--format", "btlog", "--out", str(tmp_path / "x")]) == 2
    assert "cannot read tick log" in capsys.readouterr().err
    with pytest.raises(ExportError, match="not XML"):
        read_btcpp("<root", "x.xml")


# --------------------------------------------------------------------------- btlog
@pytest.fixture
def tick_log(tmp_path: Path) -> Path:
    path = tmp_path / "run.jsonl"
    with Executive(str(VALID / "pick_and_place.yaml"), log_path=path) as ex:
        ex.run(max_ticks=50)
    return path


def test_btlog_bytes_follow_the_layout(tick_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.btlog"
    assert run(["export", str(tick_log), "--format", "btlog", "--out", str(out)]) == 0
    data = out.read_bytes()
    log = read_log(tick_log)
    # header: 18 magic bytes, protocol 1, u32 XML length, the XML, i64 first timestamp
    assert data[:18] == b"BTCPP4-FileLogger2" == MAGIC and data[18] == 1
    (n,) = struct.unpack_from("<I", data, 19)
    xml = data[23:23 + n].decode()
    (first,) = struct.unpack_from("<q", data, 23 + n)
    assert first == int(log.header.get("started_us") or 0)
    body = data[23 + n + 8:]
    assert len(body) % 9 == 0 and len(body) > 0
    # the XML: every node once, with _uid = id + 1 and its path
    root = ET.fromstring(xml)
    uids = {int(el.get("_uid")): el for el in root.iter() if el.get("_uid")}
    assert sorted(uids) == [n["id"] + 1 for n in log.nodes]
    for node in log.nodes:
        el = uids[node["id"] + 1]
        assert el.get("_fullpath") == node["path"]
        assert (el.get("ID") if el.tag == "SubTree" else el.get("name")) == node["name"]
    assert len(root.findall("BehaviorTree")) == 1 + sum(n["type"] == "Subtree" for n in log.nodes)
    # records: 6-byte little-endian microseconds, u16 uid, u8 status; statuses replay the log
    records = [(int.from_bytes(body[i:i + 6], "little"), body[i + 6] | body[i + 7] << 8, body[i + 8])
               for i in range(0, len(body), 9)]
    assert records == [(t.usec, t.uid, t.status) for t in transitions(log)]
    assert read_btlog(data)[2] == transitions(log)
    state = {n["id"] + 1: 0 for n in log.nodes}
    for _usec, uid, status in records:
        assert status in (0, 1, 2, 3) and state[uid] != status
        state[uid] = status
    final = dict(zip((n["id"] + 1 for n in log.nodes), (s for s, _ in list(log.states())[-1][1]), strict=True))
    assert state == {uid: STATUS_CODES[s] for uid, s in final.items()}
    stamps = [r[0] for r in records]
    assert stamps == sorted(stamps) and stamps[0] == 0
    assert root.find("BehaviorTree").get("ID") == log.header["tree"]


def test_btlog_stamps_world_time(tmp_path: Path) -> None:
    log = tmp_path / "t.jsonl"
    log.write_text('{"type": "header", "tree": "t", "nodes": [{"id": 0, "name": "w", "type": "Wait", '
                   '"kind": "behaviour", "depth": 0, "parent": -1, "path": "w"}], "blackboard": {}}\n'
                   '{"type": "tick", "tick": 1, "time": 2.0, "status": "RUNNING", "changes": '
                   '[{"id": 0, "name": "w", "type": "Wait", "status": "RUNNING", "feedback": ""}], "writes": []}\n'
                   '{"type": "tick", "tick": 2, "time": 2.25, "status": "SUCCESS", "changes": '
                   '[{"id": 0, "name": "w", "type": "Wait", "status": "SUCCESS", "feedback": "done"}], "writes": []}\n')
    xml, first, recs = read_btlog(btlog_bytes(read_log(log)))
    assert [(r.usec, r.uid, r.status) for r in recs] == [(0, 1, 1), (250000, 1, 2)]
    with pytest.raises(ExportError, match="not a .btlog"):
        read_btlog(b"nope")
