"""``bt-manip bench faults``: the fault campaign (see :mod:`bt_manip.bench.faults`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from bt_manip.bench.scale_out import add_ray_argument
from bt_manip.commands.bench import add_bench
from bt_manip.errors import BtManipError, choices_text


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--episodes", type=int, default=30, help="number of episodes (default 30)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scenes, the faults and the runs")
    p.add_argument("--first", type=int, default=0, metavar="I",
                   help="start at episode I (to rerun an example: --first I --episodes 1)")
    p.add_argument("--kinds", default=None, metavar="K1,K2", help="only these fault kinds (default: every kind)")
    p.add_argument("--workers", type=int, default=None,
                   help="episodes run in this many processes (default 1); with --ray: at most this many actors "
                        "(default one per CPU)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="with --workers > 1: seconds an episode may take before it counts as a hang")
    p.add_argument("--json", metavar="OUT", help="write the figures, the examples and the per-episode rows here")
    add_ray_argument(p)


def _run(args: argparse.Namespace) -> int:
    from bt_manip.bench.faults import CAMPAIGN, EPISODE_TIMEOUT, run_campaign, summarise
    from bt_manip.bench.report import machine_info

    if args.episodes < 1 or (args.workers is not None and args.workers < 1) or args.first < 0:
        raise BtManipError("--episodes and --workers must be at least 1, --first at least 0")
    kinds = args.kinds.split(",") if args.kinds else None
    unknown = [k for k in kinds or [] if k not in CAMPAIGN]
    if unknown:
        raise BtManipError(f"unknown fault kind {', '.join(unknown)}; kinds: {choices_text(CAMPAIGN)}")
    if args.ray is not None:
        from bt_manip.bench.scale_out import check_ray

        check_ray()  # before any episode runs

    def progress(done: int, total: int, row: dict[str, Any]) -> None:
        verdict = ("VIOLATION " + "; ".join(row["violations"])) if row.get("violations") else \
            ("as expected" if row.get("as_expected") else ("not injected" if not row.get("fired") else "unexpected"))
        print(f"[{done}/{total}] episode {row['index']} {row['kind']}: {row.get('pickup')}"
              f"{'/' + str(row.get('place')) if row.get('tree') == 'pick_and_place' else ''}  {verdict}",
              file=sys.stderr, flush=True)

    rows = run_campaign(args.episodes, args.seed, args.workers if args.ray else (args.workers or 1), kinds, progress,
                        args.timeout or EPISODE_TIMEOUT, first=args.first, ray=args.ray)
    figures = summarise(rows)
    print(f"fault campaign: {figures['episodes']} episodes (seed {args.seed}), {figures['fault_kinds']} fault kinds, "
          f"{figures['injected']} faults injected")
    print(f"  violations {figures['violations']}, tracebacks {figures['tracebacks']}, hangs {figures['hangs']}")
    print(f"  {'kind':22s} {'episodes':>8s} {'injected':>8s} {'as expected':>12s} {'violations':>10s}")
    for name, k in figures["by_fault"].items():
        rate = f"{100 * k['as_expected_rate']:.1f}%" if k["as_expected_rate"] is not None else "-"
        print(f"  {name:22s} {k['episodes']:8d} {k['injected']:8d} {k['as_expected']:5d} {rate:>6s} {k['violations']:10d}")
    if args.json:
        out = Path(args.json)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps({**figures, "seed": args.seed, "first": args.first, "kinds": kinds,
                                       "machine": machine_info(),
                                       "rows": [{k: r.get(k) for k in ("index", "seed", "kind", "scene_kind", "shape",
                                                                      "entry", "status", "pickup", "place", "executed",
                                                                      "place_executed", "fired", "as_expected",
                                                                      "ticks", "wall_s")}
                                                for r in rows]}, indent=1) + "\n")
        except OSError as exc:
            raise BtManipError(f"cannot write {out}: {exc}") from None
        print(f"wrote {out}")
    return 0 if not (figures["violations"] or figures["tracebacks"] or figures["hangs"]) else 1


def register(subparsers: Any) -> None:
    """Adds ``bench faults`` to the bench group (this module has no command of its own)."""
    add_bench("faults", "fault campaign: one injected fault per randomised scene, the original's semantics checked",
              _configure, _run)
