"""A known object model: a row of the grasp database's ``models``, what the recogniser fits
(:mod:`bt_manip.services.recognition`) and what simulated perception registers for a scene's
known objects (:mod:`sim_world.perception`).
"""

from __future__ import annotations

from dataclasses import dataclass

from bt_manip.geometry import FloatArray, rot_x, rot_y


@dataclass(frozen=True)
class ModelRecord:
    """A known object model (a row of the grasp database's ``models``).

    Attributes:
        model_id: The recogniser's model id.
        key: Canonical shape description (unique), e.g. ``cylinder r=0.0300 h=0.1200``.
        name: A human name (the scene object's name it was first built for).
        shape: ``box``, ``cylinder``, ``sphere`` or ``mesh``.
        dimensions: As :class:`~bt_manip.msgs.CollisionObject` (m).
        mesh: URDF file for meshes (a path, or a name in pybullet_data).
        scale: Mesh scale.
        tags: Free labels.
        resting: (roll, pitch) (rad) of the model resting on a support.
    """

    model_id: int
    key: str
    name: str
    shape: str
    dimensions: tuple[float, ...] = ()
    mesh: str = ""
    scale: float = 1.0
    tags: tuple[str, ...] = ()
    resting: tuple[float, float] = (0.0, 0.0)

    @property
    def resting_rotation(self) -> FloatArray:
        """The model frame's rotation in the resting frame."""
        return rot_y(self.resting[1]) @ rot_x(self.resting[0])
