"""sim_world: the embedded pybullet world, its scenes, simulated robot and perception.

``bt_manip`` never imports this package; the simulation plugs into bt_manip through the
service protocols, as a real robot would, and is reached through the backend entry point
``sim = "sim_world.backend:open_session"``.

Modules:
    scene: scene files (YAML) -> a validated :class:`~sim_world.scene.Scene`.
    world: :class:`~sim_world.world.SimWorld`, the physics ground truth (its own pybullet client).
    controllers: simulated arm (computed-torque trajectory following), hand and clock.
    camera: the depth camera with segmentation (pybullet's TINY renderer).
    perception: clusters, recognised models, fitted boxes -> ``PerceptionResult``.
    backend: :func:`~sim_world.backend.open_session` -> a session with its ``Services``.
"""

from __future__ import annotations
