"""``bt-manip schema``: the JSON Schema of tree files; ``bt-manip result-codes``: the result-code reference."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from bt_manip.errors import BtManipError


def register(sub: Any) -> None:
    p = sub.add_parser("schema", help="write the JSON Schema of tree files (for editors' YAML language servers)",
                       description="Generate the JSON Schema (draft-07) of the tree format from the node registry: "
                                   "node types, their ports, types and choices. See docs/tree_format.md.")
    p.add_argument("--out", metavar="FILE", help="write here (default: standard output)")
    p.set_defaults(func=cmd_schema)
    p = sub.add_parser("result-codes", help="write the result-code reference (Markdown)",
                       description="Every result code: when it happens, whether continuation is possible, "
                                   "what a user can do (docs/result_codes.md).")
    p.add_argument("--out", metavar="FILE", help="write here (default: standard output)")
    p.set_defaults(func=cmd_result_codes)


def write_text(text: str, out: str | None) -> None:
    """``text`` to ``out`` (parents created), or to standard output.

    Raises:
        BtManipError: the file cannot be written.
    """
    if out is None:
        sys.stdout.write(text)
        return
    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise BtManipError(f"{out}: cannot write: {exc.strerror or exc}") from None
    print(f"written to {out}")


def cmd_schema(args: argparse.Namespace) -> int:
    from bt_manip.export.schema import tree_schema

    write_text(json.dumps(tree_schema(), indent=1) + "\n", args.out)
    return 0


def cmd_result_codes(args: argparse.Namespace) -> int:
    from bt_manip.export.result_codes import render

    write_text(render(), args.out)
    return 0
