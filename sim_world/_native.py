"""Access to pybullet for the simulated world: a client of its own per world (no module-level
simulator state), opened with pybullet's native chatter kept out of users' output (see
:mod:`bt_manip.services.native`, whose :func:`quiet` and :func:`pybullet_module` are re-exported).
"""

from __future__ import annotations

from typing import Any

from bt_manip.services.native import pybullet_module, quiet

__all__ = ["new_client", "pybullet_module", "quiet"]


def new_client(gui: bool = False) -> Any:
    """A new :class:`pybullet_utils.bullet_client.BulletClient` (DIRECT unless ``gui``)."""
    p = pybullet_module()
    from pybullet_utils.bullet_client import BulletClient

    with quiet():
        client = BulletClient(p.GUI if gui else p.DIRECT)
    return client
