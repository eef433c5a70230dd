"""The ``bt-manip`` command line.

Sub-commands live in :mod:`bt_manip.commands`: each module there (but the ``_``-prefixed helpers)
defines ``register(subparsers)`` which adds its parsers and sets ``func`` (``args -> exit status``).
Bad input (any :class:`~bt_manip.errors.BtManipError`) is printed without a traceback and
exits with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import pkgutil
import sys
from collections.abc import Sequence

from bt_manip import __version__
from bt_manip.errors import BtManipError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command of :mod:`bt_manip.commands`."""
    import bt_manip.commands as commands

    parser = argparse.ArgumentParser(prog="bt-manip", description="Behaviour-tree pick and place.")
    parser.add_argument("--version", action="version", version=f"bt-manip {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):  # helpers shared by the commands, not commands
            continue
        module = importlib.import_module(f"bt_manip.commands.{info.name}")
        module.register(sub)
    return parser


def run(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the sub-command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except BtManipError as exc:
        print(f"error: {exc}" if "\n" not in str(exc) else str(exc), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def main(argv: Sequence[str] | None = None) -> None:
    """Console entry point. Exits without interpreter finalisation so that native extensions'
    shutdown chatter (nanobind's leak report from the OMPL bindings) stays out of the output."""
    code = run(argv)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    main()
