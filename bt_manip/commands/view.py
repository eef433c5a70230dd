"""``bt-manip view LOG``: replay a tick log in the browser (the tree, the 3D scene, a timeline)."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("view", help="replay a tick log in the browser viewer",
                       description="Serve the viewer page for a tick log (bt-manip run --log): the tree with each "
                                   "node's status, feedback and the blackboard per tick, the 3D scene (robot, "
                                   "objects, point clusters, grasp candidates by result code, paths) and a "
                                   "timeline. Serves on the loopback address unless --host says otherwise; "
                                   "Ctrl-C stops it.")
    p.add_argument("log", metavar="LOG")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1, this machine only)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 picks a free one)")
    p.set_defaults(func=cmd_view)


def cmd_view(args: argparse.Namespace) -> int:
    import threading

    from bt_manip.viewer.server import Source, Viewer, log_records

    records = log_records(args.log)
    ticks = sum(r.get("type") == "tick" for r in records)
    with Viewer(Source(records), args.host, args.port) as viewer:
        print(f"viewing {args.log} ({ticks} ticks) at {viewer.url} (Ctrl-C to stop)", flush=True)
        try:
            threading.Event().wait()
        except KeyboardInterrupt:
            pass
    return 0
