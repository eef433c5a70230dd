"""bt_manip's domain nodes (py_trees leaves and decorators).

Thin by design: each reads its ports, calls the services (``self.services``), writes its ports.

Registration is explicit (BT.CPP's factory model): :func:`register` adds the port types of
:data:`PORT_TYPES` and the node classes of :data:`NODES` to a registry, and
:func:`bt_manip.language.default_registry` calls it. A new node class goes in :data:`NODES` (a test
fails for a node class of this package that is not listed); a new port type in :data:`PORT_TYPES`
(``name: converter``), unless it is a message class of :data:`bt_manip.msgs.MESSAGES`, which every
registry knows already.
"""

from __future__ import annotations

from bt_manip.behaviours import (
    hand,
    motion,
    outcome,
    pickup,
    place,
    place_aware,
    reactive,
    reactive_grasp,
    reactive_held,
    reactive_lift,
    reactive_place,
    scene_nodes,
    task,
)
from bt_manip.goals import place_section
from bt_manip.language.ports import Converter
from bt_manip.language.registry import Registry

PORT_TYPES: dict[str, Converter] = {"PlaceGoalSpec": place_section}
"""Port types the nodes below use beyond the standard ones, registered before the nodes."""

NODES: tuple[type, ...] = (
    hand.SetHandPosture, hand.CheckGrasp,
    motion.MoveArmTo, motion.InterpolatedMove,
    outcome.Attempt, outcome.Fail,
    pickup.PlanGrasps, pickup.TestGrasps, pickup.MakePickupResult,
    place.PlanPlaceLocations, place.TestPlaceLocations, place.MakePlaceResult,
    place_aware.OrderGraspsByPlace,
    reactive.RequireHandSensors,
    reactive_grasp.ReactiveApproach, reactive_grasp.CompliantClose, reactive_grasp.AdjustGrasp,
    reactive_grasp.ReactiveCheckGrasp, reactive_held.EstimateHeldPose, reactive_lift.ReactiveLift,
    reactive_place.ReactiveDescend,
    scene_nodes.AttachObject, scene_nodes.DetachObject,
    task.ListObjects, task.MakePickupGoal, task.MakePlaceGoal,
)
"""Every node class of the project, registered under its ``NODE_TYPE`` or class name."""


def register(registry: Registry) -> None:
    """Add the project's port types and node types to ``registry``."""
    for name, converter in PORT_TYPES.items():
        registry.add_port_type(name, converter)
    for cls in NODES:
        registry.register(cls)
