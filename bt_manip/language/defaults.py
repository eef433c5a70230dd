"""The default registry: the built-ins, the project's nodes and the plug-ins.

The one place that puts the tree language and the project's behaviours together; the project's
nodes are imported when the registry is made, not when this module is imported (the behaviours
import the tree language).
"""

from __future__ import annotations

from bt_manip.language.builtins import register_builtins
from bt_manip.language.registry import Registry


def default_registry() -> Registry:
    """A new registry of the built-in node types, :mod:`bt_manip.behaviours`
    (:func:`bt_manip.behaviours.register`) and the ``bt_manip.nodes`` entry points
    (:meth:`Registry.load_entry_points`; failures in :attr:`Registry.load_errors`).

    Each call makes its own registry, so adding to one changes no other.
    """
    from bt_manip import behaviours

    registry = Registry()
    register_builtins(registry)
    behaviours.register(registry)
    registry.load_entry_points()
    return registry
