"""Recognition of known objects from the point cloud, on randomised scenes of the bench's ``known`` kind.

Each scene (``bt_manip.bench.scenes``, kind ``known``: a known target among 1 to 3 neighbours, the
first 2 to 5 cm from it, some of them known too, the others unknown shapes) is opened with the
shipped grasp database and perceived once, as a task would (the session's perception: the
recogniser fitted to every segmented cluster). Perception never reads the scene's ``known`` flags
or poses; this script does, to score it:

- a known object (its shape is a database model) is *recognised* when the accepted model is its
  model; *missed* when nothing is accepted; *misidentified* when another model is;
- an unknown object accepted as any model is a *false recognition*;
- the pose error of a recognised object: position (m) and angle (rad) modulo the model's symmetry.

    .venv/bin/python benchmarks/bench_recognition.py --scenes 100 --json out/recognition.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml


def run_scene(index: int, seed: int) -> list[dict[str, Any]]:
    """One row per object of scene ``index``."""
    from bt_manip.bench.scenes import random_scene
    from bt_manip.services.recognition import pose_error
    from sim_world.backend import open_session
    from sim_world.perception import model_id_of, model_key

    scene = random_scene(np.random.default_rng([seed, index]), "known", index)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"recognition_{index}.yaml"
        path.write_text(yaml.safe_dump(scene.data, sort_keys=False))
        with open_session(path, seed=seed + index) as session:
            result = session.last_perception
            assert result is not None
            recogniser = session.services.recogniser
            assert recogniser is not None
            truth = session.object_poses()
            seconds = session.services.perception.last_timing.get(  # type: ignore[attr-defined]  # the sim's
                "recognition_s", 0.0)
            for name, rec in result.recognitions:
                spec = session.world.specs[name]
                expected = model_id_of(model_key(spec)) if spec.known else None
                fit = rec.accepted
                row: dict[str, Any] = {"scene": index, "object": name, "shape": spec.shape, "known": spec.known,
                                       "expected": expected, "accepted": fit.model_id if fit else None,
                                       "score": fit.score if fit else (rec.fits[0].score if rec.fits else None),
                                       "recognition_s": seconds, "reason": rec.reason}
                if fit is not None and fit.model_id == expected:
                    dpos, dang = pose_error(fit.pose, truth[name], recogniser.symmetry(fit.model_id))
                    row.update(position_error_m=dpos, angle_error_rad=dang)
                rows.append(row)
    return rows


def summarise(rows: list[dict[str, Any]], scenes: int) -> dict[str, Any]:
    known = [r for r in rows if r["known"]]
    unknown = [r for r in rows if not r["known"]]
    recognised = [r for r in known if r["accepted"] == r["expected"]]
    missed = [r for r in known if r["accepted"] is None]
    wrong = [r for r in known if r["accepted"] is not None and r["accepted"] != r["expected"]]
    false = [r for r in unknown if r["accepted"] is not None]
    pos = [r["position_error_m"] for r in recognised]
    ang = [r["angle_error_rad"] for r in recognised]
    per_scene = {r["scene"]: r["recognition_s"] for r in rows}

    def q(v: list[float], p: float) -> float | None:
        return float(np.percentile(v, p)) if v else None

    return {
        "scenes": scenes, "known_objects": len(known), "recognised": len(recognised), "missed": len(missed),
        "misidentified": len(wrong), "recognition_rate": len(recognised) / len(known) if known else None,
        "unknown_objects": len(unknown), "false_recognitions": len(false),
        "position_error_m": {"median": q(pos, 50), "p95": q(pos, 95), "max": max(pos, default=None)},
        "angle_error_rad": {"median": q(ang, 50), "p95": q(ang, 95), "max": max(ang, default=None)},
        "recognition_s_per_scene": {"median": q(list(per_scene.values()), 50), "p95": q(list(per_scene.values()), 95)},
        "missed_objects": [{k: r[k] for k in ("scene", "object", "shape", "score", "reason")} for r in missed + wrong],
        "false_objects": [{k: r[k] for k in ("scene", "object", "shape", "accepted", "score")} for r in false],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None, help="write the figures and every row here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for i in range(args.scenes):
        rows.extend(run_scene(i, args.seed))
        print(f"\rscene {i + 1}/{args.scenes}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    s = summarise(rows, args.scenes)
    mm = 1e3
    print(f"scenes {s['scenes']}: known objects {s['known_objects']}, recognised {s['recognised']} "
          f"({100 * (s['recognition_rate'] or 0):.1f}%), missed {s['missed']}, misidentified {s['misidentified']}")
    print(f"unknown objects {s['unknown_objects']}: false recognitions {s['false_recognitions']}")
    pe, ae = s["position_error_m"], s["angle_error_rad"]
    if pe["median"] is not None:
        print(f"pose error: position median {pe['median'] * mm:.2f} mm, p95 {pe['p95'] * mm:.2f} mm, max "
              f"{pe['max'] * mm:.2f} mm; angle median {ae['median']:.4f} rad, p95 {ae['p95']:.4f} rad, max {ae['max']:.4f} rad")
    rt = s["recognition_s_per_scene"]
    print(f"recognition time per scene: median {rt['median'] * 1e3:.0f} ms, p95 {rt['p95'] * 1e3:.0f} ms; "
          f"wall {time.perf_counter() - t0:.0f} s")
    for r in s["missed_objects"]:
        print(f"  missed: scene {r['scene']} {r['object']} ({r['shape']}): {r['reason']}")
    for r in s["false_objects"]:
        print(f"  FALSE: scene {r['scene']} {r['object']} ({r['shape']}) as model {r['accepted']} score {r['score']:.2f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"summary": s, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
