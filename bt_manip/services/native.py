"""Native libraries with their console chatter kept out of users' output.

pybullet's C code prints to the process's stdout and stderr (its build time on import,
``argv[0]=`` on connect, URDF warnings). :func:`quiet` redirects those file descriptors to the
null device around such calls; :func:`pybullet_module` imports pybullet that way. Services (and
``sim_world``) import pybullet through it.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import sys
from collections.abc import Iterator
from typing import Any


def _flush_c_stdio() -> None:
    """Flush the C library's stdio buffers (native prints are buffered when stdout is a pipe)."""
    name = ctypes.util.find_library("c") or "libc.so.6"
    try:
        ctypes.CDLL(name).fflush(None)
    except (OSError, AttributeError):  # no C library to flush on this platform
        pass


@contextlib.contextmanager
def quiet(stderr: bool = False) -> Iterator[None]:
    """Silence native writes to stdout (fd 1), and to stderr (fd 2) with ``stderr``, within the block.

    Does nothing for a stream that is not a real file descriptor (e.g. captured by a test runner).
    """
    saved: list[tuple[int, int]] = []
    for stream, wanted in ((sys.stdout, True), (sys.stderr, stderr)):
        if not wanted:
            continue
        try:
            stream.flush()
            fd = stream.fileno()
        except (AttributeError, OSError, ValueError):
            continue
        saved.append((fd, os.dup(fd)))
    try:
        with open(os.devnull, "w") as null:
            for fd, _ in saved:
                os.dup2(null.fileno(), fd)
        yield
    finally:
        _flush_c_stdio()
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


def pybullet_module() -> Any:
    """The ``pybullet`` module, imported quietly (its build-time banner goes to stderr)."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    with quiet(stderr=True):
        import pybullet
    return pybullet
