"""``bt-manip export``: a tree as BT.CPP v4 XML (Groot2 opens it), or a tick log as Groot2's ``.btlog``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from bt_manip.errors import BtManipError

FORMATS = ("btcpp", "btlog")


def register(sub: Any) -> None:
    p = sub.add_parser("export", help="export a tree to BT.CPP v4 XML, or a tick log to a Groot2 .btlog",
                       description="--format btcpp: INPUT is a tree file (or a shipped tree's name); writes "
                                   "BT.CPP v4 XML with a TreeNodesModel. --format btlog: INPUT is a tick log "
                                   "(bt-manip run --log); writes Groot2's FileLogger2 replay file.")
    p.add_argument("input", metavar="TREE|LOG")
    p.add_argument("--format", choices=FORMATS, required=True)
    p.add_argument("--out", metavar="FILE", required=True, help="the file to write (.xml / .btlog)")
    p.set_defaults(func=cmd_export)


def cmd_export(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if args.format == "btcpp":
        from bt_manip.api import tree_path
        from bt_manip.export.btcpp import export_btcpp
        from bt_manip.language import load_tree

        data = export_btcpp(load_tree(tree_path(args.input))).encode("utf-8")
    else:
        from bt_manip.executive import read_log
        from bt_manip.export.btlog import btlog_bytes
        from bt_manip.language import default_registry

        data = btlog_bytes(read_log(args.input), default_registry())
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(data)
    except OSError as exc:
        raise BtManipError(f"{out}: cannot write: {exc.strerror or exc}") from None
    print(f"{args.format} written to {out} ({len(data)} bytes)")
    return 0
