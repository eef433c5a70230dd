"""How a world (simulated or real) plugs into bt_manip: backends found by entry point.

``bt_manip`` never imports a backend package directly. A backend registers a factory under the
entry-point group ``bt_manip.backends``; the default is ``sim`` (``sim_world``'s pybullet world).
A factory is called as ``factory(scene, *, robot=None, seed=0, gui=False, options=None)`` and
returns a :class:`Session`. A factory may carry a ``describe(scene) -> SceneInfo`` attribute: the
names in a scene (objects, surfaces, the robot frame) read without starting a world, with which a
task is checked before anything moves (:func:`describe_scene`).
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any, Protocol, runtime_checkable

from bt_manip.errors import BtManipError, choices_text
from bt_manip.geometry import Pose
from bt_manip.goals import SceneInfo
from bt_manip.services.base import Services

GROUP = "bt_manip.backends"


@runtime_checkable
class Session(Protocol):
    """A running world: its services, and ground truth for results and pictures only.

    Attributes:
        services: The services the tree's behaviours call.
        scene_name: The scene's name (file stem).
    """

    services: Services
    scene_name: str

    def object_poses(self) -> dict[str, Pose]:
        """Ground-truth world poses of the movable objects (for result files, never for planning)."""
        ...

    def render(self, width: int = 640, height: int = 480) -> Any:
        """An RGB image (H, W, 3) uint8 of the world from the scene camera."""
        ...

    def close(self) -> None:
        """Release the world's resources."""
        ...


@runtime_checkable
class ResettableSession(Session, Protocol):
    """A session that can put its world back as it opened it, in this process (a task's ``reload``
    re-opens the world otherwise)."""

    def reset(self) -> None:
        """Back to the scene as opened: the world, the controllers and perception anew, the planning
        scene refilled from a new perception, the recorded timings and trajectories cleared."""
        ...


# Optional session methods (a backend without them cannot run the world faults of
# :mod:`bt_manip.faults` or the fault campaign's ground-truth checks):
#   world_faults() -> list[str]: the world faults it offers;
#   apply_world_fault(name, params, target) -> str: apply one (target: the goal's object), say what was done;
#   ground_truth() -> dict: ``held`` (objects between the fingers), ``arm_speed`` (rad/s), ``contacts``
#   (``[link, other, force]`` of arm links beyond the hand's touch links).


def backend_names() -> list[str]:
    """Names of the installed backends."""
    return sorted(ep.name for ep in entry_points(group=GROUP))


def load_backend(name: str = "sim") -> Callable[..., Session]:
    """The session factory registered as ``name``.

    Raises:
        BtManipError: no such backend; the message lists the installed ones.
    """
    for ep in entry_points(group=GROUP):
        if ep.name == name:
            return ep.load()  # type: ignore[no-any-return]
    raise BtManipError(f"no backend '{name}'; installed backends: {choices_text(backend_names()) or 'none'}")


@runtime_checkable
class DescribingFactory(Protocol):
    """A session factory that also reads a scene's names without starting a world."""

    def __call__(self, scene: Any, **kwargs: Any) -> Session: ...

    def describe(self, scene: Any) -> SceneInfo:
        """The objects, surfaces and robot frame of ``scene``."""
        ...


def describe_scene(scene: Any, backend: str = "sim") -> SceneInfo | None:
    """The scene's names from the backend's ``describe`` (None when the backend has none).

    Raises:
        BtManipError: a bad scene or robot file (located), or no such backend.
    """
    factory = load_backend(backend)
    return factory.describe(scene) if isinstance(factory, DescribingFactory) else None
