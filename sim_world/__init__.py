"""sim_world: the embedded pybullet world, its scenes, simulated robot and perception.

``bt_manip`` never imports this package; the simulation plugs into bt_manip through the
service protocols, as a real robot would.
"""

from __future__ import annotations
