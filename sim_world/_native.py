"""Access to pybullet with its native console chatter kept out of users' output.

pybullet's C code prints to the process's stdout (``argv[0]=`` on connect, the build time on
import, URDF warnings). :func:`quiet` redirects file descriptor 1 to the null device around such
calls; :func:`new_client` opens a client of its own (no module-level simulator state).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Silence native writes to stdout (fd 1) for the duration of the block."""
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # captured or replaced stdout: nothing to silence
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        _flush_c_stdio()
        os.dup2(saved, fd)
        os.close(saved)


def _flush_c_stdio() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library handle on this platform
        pass


def pybullet_module() -> Any:
    """The ``pybullet`` module, imported quietly."""
    with quiet():
        import pybullet
    return pybullet


def new_client(gui: bool = False) -> Any:
    """A new :class:`pybullet_utils.bullet_client.BulletClient` (DIRECT unless ``gui``)."""
    p = pybullet_module()
    from pybullet_utils.bullet_client import BulletClient

    with quiet():
        return BulletClient(p.GUI if gui else p.DIRECT)
