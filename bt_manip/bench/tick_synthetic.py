"""Executive tick overhead against a bare py_trees ``BehaviourTree.tick()`` on the same 50-node tree.

Run: ``python benchmarks/bench_tick.py [--ticks N] [--repeats R]``. Prints the time per tick of
each variant (best of R runs of N ticks) and the ratio to the bare tick. Target: at most 1.3x
without the tick log.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import py_trees

from bt_manip.executive import Executive, read_log
from bt_manip.language import build, loads_tree


def tree_text(groups: int = 7, leaves: int = 6) -> str:
    """A Parallel (no synchronisation) of ``groups`` memory-less Sequences of ``leaves`` leaves
    (1 + 7 + 42 = 50 nodes), all ticked every tick. Each group holds a ``Wait`` that alternates
    RUNNING/SUCCESS and a ``SetBlackboard``, so every tick changes statuses and writes the blackboard
    (work for the tick log)."""
    lines = ["tree: bench", "root:", "  Parallel:", "    name: root", "    synchronise: false", "    children:"]
    for g in range(groups):
        lines += ["      - Sequence:", f"          name: group{g}", "          memory: false", "          children:"]
        lines.append(f"            - SetBlackboard: {{name: set{g}, key: $k{g}, value: {g}}}")
        for i in range(leaves - 2):
            lines.append(f"            - Success: {{name: leaf{g}_{i}}}")
        lines.append(f"            - Wait: {{name: wait{g}, ticks: 1}}")
    return "\n".join(lines) + "\n"


def best(fns: list[Callable[[], object]], ticks: int, repeats: int) -> list[float]:
    """Best time per call (seconds) of each function over ``repeats`` runs of ``ticks`` calls; the
    runs of the functions are interleaved so that machine noise affects them alike."""
    out = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(ticks):
                fn()
            out[i] = min(out[i], (time.perf_counter() - t0) / ticks)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()

    spec = loads_tree(tree_text(), "bench.yaml")
    bare_tree = py_trees.trees.BehaviourTree(build(spec).root)
    n_nodes = sum(1 for _ in bare_tree.root.iterate())
    ex = Executive(spec)
    with tempfile.TemporaryDirectory() as tmp:
        ex_log = Executive(spec, log_path=Path(tmp) / "bench.jsonl")
        for f in (bare_tree.tick, ex.tick, ex_log.tick):  # warm up
            for _ in range(50):
                f()
        bare, plain, logged = best([bare_tree.tick, ex.tick, ex_log.tick], args.ticks, args.repeats)
        ex_log.close()
        records = read_log(Path(tmp) / "bench.jsonl").ticks
        changes = sum(len(r["changes"]) for r in records) / len(records)
        writes = sum(len(r["writes"]) for r in records) / len(records)
        log_bytes = (Path(tmp) / "bench.jsonl").stat().st_size / len(records)
    print(f"tree: {n_nodes} nodes, all ticked every tick; {args.ticks} ticks x {args.repeats} runs (best, interleaved)")
    print(f"tick log: {changes:.1f} node changes, {writes:.1f} blackboard writes, {log_bytes:.0f} bytes per tick")
    print(f"{'variant':36s} {'us/tick':>9s} {'ratio':>7s}")
    for label, t in (("py_trees BehaviourTree.tick()", bare), ("Executive.tick(), no tick log", plain),
                     ("Executive.tick(), tick log to file", logged)):
        print(f"{label:36s} {t * 1e6:9.1f} {t / bare:7.2f}")
    verdict = "met" if plain / bare <= 1.3 else "NOT met"
    print(f"target <= 1.30x without the log: {verdict} ({plain / bare:.2f}x)")


if __name__ == "__main__":
    main()
