"""The world recorded beside the statuses: Executive.recorders / add_record, and SceneRecorder's fields."""

from __future__ import annotations

import json
from pathlib import Path

from bt_manip.executive import Executive, read_log

VALID = Path(__file__).resolve().parents[1] / "fixtures" / "trees" / "valid"


def test_recorders_add_fields_and_extra_records_are_kept(tmp_path: Path) -> None:
    log = tmp_path / "t.jsonl"
    seen: list[list[str]] = []
    with Executive(str(VALID / "scripted.yaml"), log_path=log) as ex:
        ex.add_record({"type": "note", "text": "hello"})
        ex.recorders.append(lambda: (seen.append([k for k, _ in ex.blackboard.writes]), {"extra": ex.tick_count})[1])
        hooks: list[int] = []

        class Ends:
            def node_entered(self, node: object) -> None:
                pass

            def tick_ended(self, tick: int) -> None:
                hooks.append(tick)

        ex.add_observer(Ends())
        ex.run(max_ticks=3)
    tl = read_log(log)
    assert [t["extra"] for t in tl.ticks] == [t["tick"] for t in tl.ticks] == hooks
    assert tl.extras == [{"type": "note", "text": "hello"}]
    assert isinstance(tl.header["started_us"], int) and tl.header["started_us"] > 1.6e15
    # recorders see the tick's blackboard writes before they are cleared
    assert [w["key"] for t in tl.ticks for w in t["writes"]] == [k for keys in seen for k in keys]


def test_pickup_log_has_the_world(pickup_log: Path) -> None:
    tl = read_log(pickup_log)
    scene = next(r for r in tl.extras if r["type"] == "scene")
    assert scene["support"] == "table"
    names = {o["name"]: o for o in scene["objects"]}
    assert names["table"]["support"] and names["box1"]["shape"] == "box"
    assert scene["clusters"][0]["name"] == "box1" and 50 < len(scene["clusters"][0]["points"]) <= 400
    assert scene["links"][0] == "panda_link0" and len(scene["links"]) >= 8
    worlds = [t["world"] for t in tl.ticks]
    assert all(len(w["q"]) == 7 and len(w["links"]) == len(scene["links"]) and "box1" in w["objects"] for w in worlds)
    # the box is lifted by the end; the hand moved
    assert worlds[-1]["objects"]["box1"][2] > worlds[0]["objects"]["box1"][2] + 0.05
    assert worlds[0]["hand"][:3] != worlds[-1]["hand"][:3]
    tested = [c for w in worlds for c in w.get("candidates", []) if c["key"].split("/")[-1] == "tested"]
    assert tested and tested[0]["stage"] == "test"
    codes = [i["code"] for i in tested[0]["items"]]
    assert "SUCCESS" in codes and all(len(i["pose"]) == 7 for i in tested[0]["items"])
    attempts = [c for w in worlds for c in w.get("candidates", []) if c["key"].split("/")[-1] == "attempts"]
    assert attempts[-1]["stage"] == "attempt" and attempts[-1]["items"][-1]["code"] == "SUCCESS"
    paths = [p["node"] for w in worlds for p in w.get("paths", [])]
    assert paths[:3] == ["move_to_pregrasp", "approach", "lift"]
    plain = sorted(len(json.dumps(w)) for w in worlds)
    assert plain[len(plain) // 2] < 1000  # a few hundred bytes on a tick without candidates or paths
