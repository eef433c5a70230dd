"""bt_manip: a behaviour-tree task executive for robot pick and place."""

from __future__ import annotations

__version__ = "0.1.0"
