"""OMPL's console output routed into Python logging (the ``bt_manip.ompl`` logger).

The bindings cannot subclass ``OutputHandler``. OMPL's console output is therefore sent to an
``OutputHandlerFile`` on an unlinked temporary file, which :class:`OmplLogBridge` reads after each
request and re-emits through the ``bt_manip.ompl`` Python logger (OMPL's own level follows that
logger's effective level). Nothing reaches stdout or stderr.
"""

from __future__ import annotations

import logging
import os
import tempfile

import ompl.util as ou

ompl_logger = logging.getLogger("bt_manip.ompl")


class OmplLogBridge:
    """Routes OMPL's console messages into Python logging (see the module docstring)."""

    _LEVELS = {"Debug": logging.DEBUG, "Info": logging.INFO, "Warning": logging.WARNING, "Error": logging.ERROR}
    _DEMOTED = ("Random number generation already started",)

    def __init__(self) -> None:
        fd, path = tempfile.mkstemp(prefix="bt_manip_ompl_", suffix=".log")
        os.close(fd)
        self._handler = ou.OutputHandlerFile(path)  # must stay alive: OMPL keeps a raw pointer
        ou.useOutputHandler(self._handler)
        self._file = open(path, encoding="utf-8", errors="replace")  # noqa: SIM115 - lives with the process
        os.unlink(path)
        self._level: int | None = None

    def sync_level(self) -> None:
        """Set OMPL's log level from the ``bt_manip.ompl`` logger's effective level."""
        level = ompl_logger.getEffectiveLevel()
        if level == self._level:
            return
        self._level = level
        if level <= logging.DEBUG:
            ou.setLogLevel(ou.LOG_DEBUG)
        elif level <= logging.INFO:
            ou.setLogLevel(ou.LOG_INFO)
        elif level <= logging.WARNING:
            ou.setLogLevel(ou.LOG_WARN)
        else:
            ou.setLogLevel(ou.LOG_ERROR)

    def drain(self) -> None:
        """Re-emit every OMPL message written since the last call."""
        text = self._file.read()
        if not text:
            return
        records: list[list[str]] = []
        for line in text.splitlines():
            head, sep, rest = line.partition(":")
            if sep and head in self._LEVELS:
                records.append([head, rest.strip()])
            elif records and line.strip():
                records[-1][1] += " (" + line.strip() + ")"
        for head, message in records:
            level = self._LEVELS[head]
            if message.startswith(self._DEMOTED):
                level = logging.DEBUG
            ompl_logger.log(level, "%s", message)


_bridge: OmplLogBridge | None = None


def log_bridge() -> OmplLogBridge:
    """The process's one bridge (OMPL's output handler is process-wide), created on first use."""
    global _bridge
    if _bridge is None:
        _bridge = OmplLogBridge()
    return _bridge
