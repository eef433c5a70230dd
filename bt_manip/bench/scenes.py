"""Randomised scenes for the pick-and-place benchmark (scene-file data for the ``sim`` backend).

The distribution (all positions in the robot frame, metres; yaws uniform in [-pi, pi)):

- target ``box``: footprint sides uniform in [0.03, 0.065], height in [0.04, 0.12];
  ``cylinder``: radius in [0.018, 0.032], height in [0.05, 0.12]; ``mixed`` adds ``sphere``
  (radius in [0.025, 0.035]) and the pybullet_data duck mesh (scale in [0.6, 0.8]); kinds are
  equally likely.
- target position: x in [0.38, 0.62], y in [-0.22, 0.22].
- place location: x in [0.38, 0.62], y in [-0.25, 0.25], yaw uniform, at least 0.12 m from the
  target (centre to centre), and its footprint 6 cm clear of every other object's (room for the
  open hand).
- ``clutter``: 2 to 4 distractors (boxes and cylinders of the same sizes) anywhere in x in
  [0.3, 0.66], y in [-0.32, 0.32], and with probability 0.5 a low wall (0.02 x 0.3 x 0.06 m) beyond
  x = 0.72.
- No two footprints (bounding circles + 1.5 cm) overlap. Every size fits the hand's 8 cm opening
  across at least one horizontal axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

KINDS = ("single", "mixed", "clutter")
TABLE = {"center": [0.55, 0.0], "size": [0.8, 1.2], "top_z": 0.0}


@dataclass(frozen=True)
class BenchScene:
    """A generated scene: its scene-file data, the target's name and the chosen place location."""

    data: dict[str, Any]
    target: str
    place_xy: tuple[float, float]
    place_yaw: float
    shape: str

    @property
    def symmetry(self) -> float:
        """The target's rotational symmetry about z (rad): pi/2 for square boxes, pi for boxes,
        0 (any angle about z) for cylinders, 2 pi for meshes; -1 for spheres (any orientation)."""
        if self.shape == "sphere":
            return -1.0
        if self.shape == "cylinder":
            return 0.0
        if self.shape == "box":
            obj = self.data["objects"][0]
            sx, sy = obj["size"][0], obj["size"][1]
            return math.pi / 2 if abs(sx - sy) < 1e-3 else math.pi
        return 2 * math.pi


def _object(rng: np.random.Generator, name: str, shape: str) -> tuple[dict[str, Any], float]:
    """An object's scene entry without position, and its footprint radius."""
    if shape == "box":
        sx, sy = rng.uniform(0.03, 0.065, size=2)
        sz = rng.uniform(0.04, 0.12)
        return ({"name": name, "shape": "box", "size": [round(float(sx), 4), round(float(sy), 4), round(float(sz), 4)],
                 "mass": 0.1}, 0.5 * math.hypot(sx, sy))
    if shape == "cylinder":
        r, h = rng.uniform(0.018, 0.032), rng.uniform(0.05, 0.12)
        return {"name": name, "shape": "cylinder", "radius": round(float(r), 4), "height": round(float(h), 4),
                "mass": 0.12}, float(r)
    if shape == "sphere":
        r = rng.uniform(0.025, 0.035)
        return {"name": name, "shape": "sphere", "radius": round(float(r), 4), "mass": 0.05}, float(r)
    scale = rng.uniform(0.6, 0.8)
    return {"name": name, "shape": "urdf", "urdf": "duck_vhacd.urdf", "scale": round(float(scale), 3),
            "roll": 1.5708, "mass": 0.1}, 0.06 * scale / 0.7


def _free(xy: np.ndarray, r: float, placed: list[tuple[float, float, float]], gap: float = 0.015) -> bool:
    return all(math.hypot(xy[0] - x, xy[1] - y) >= r + rr + gap for x, y, rr in placed)


def random_scene(rng: np.random.Generator, kind: str = "single", index: int = 0) -> BenchScene:
    """One scene of the distribution above.

    Raises:
        ValueError: an unknown kind.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown scene kind '{kind}'; valid: {', '.join(KINDS)}")
    shapes = ("box", "cylinder") if kind != "mixed" else ("box", "cylinder", "sphere", "duck")
    shape = str(rng.choice(shapes))
    target, r = _object(rng, "target", shape)
    xy = np.array([rng.uniform(0.38, 0.62), rng.uniform(-0.22, 0.22)])
    target.update(xy=[round(float(xy[0]), 4), round(float(xy[1]), 4)], yaw=round(float(rng.uniform(-math.pi, math.pi)), 4))
    placed = [(float(xy[0]), float(xy[1]), r)]
    objects = [target]
    obstacles: list[dict[str, Any]] = []
    if kind == "clutter":
        for k in range(int(rng.integers(2, 5))):
            other, rr = _object(rng, f"distractor{k}", str(rng.choice(("box", "cylinder"))))
            for _ in range(100):
                p = np.array([rng.uniform(0.3, 0.66), rng.uniform(-0.32, 0.32)])
                if _free(p, rr, placed):
                    other.update(xy=[round(float(p[0]), 4), round(float(p[1]), 4)],
                                 yaw=round(float(rng.uniform(-math.pi, math.pi)), 4))
                    objects.append(other)
                    placed.append((float(p[0]), float(p[1]), rr))
                    break
        if rng.random() < 0.5:
            obstacles.append({"name": "wall", "shape": "box", "size": [0.02, 0.3, 0.06],
                              "position": [0.74, round(float(rng.uniform(-0.2, 0.2)), 3), 0.03]})
    for _ in range(1000):
        p = np.array([rng.uniform(0.38, 0.62), rng.uniform(-0.25, 0.25)])
        if math.hypot(*(p - xy)) >= 0.12 and _free(p, r, placed[1:], gap=0.06):
            break
    else:  # pragma: no cover - the distribution always leaves room
        raise RuntimeError("no free place location")
    data = {"description": f"bench scene {index} ({kind})", "robot": "panda", "table": dict(TABLE),
            "objects": objects, "obstacles": obstacles}
    return BenchScene(data, "target", (round(float(p[0]), 4), round(float(p[1]), 4)),
                      round(float(rng.uniform(-math.pi, math.pi)), 4), shape)


def goal_for(scene: BenchScene) -> dict[str, Any]:
    """The pick-and-place goal of a bench scene (the README's goal shape): the place location at four
    yaws a quarter turn apart, tried in order (the wrist may reach only some)."""
    return {
        "pickup": {"target": scene.target, "allow_gripper_support_collision": True,
                   "lift": {"direction": [0, 0, 1], "desired_distance": 0.10, "min_distance": 0.05}},
        "place": {"locations": [{"xy": list(scene.place_xy), "yaw": round(scene.place_yaw + k * math.pi / 2, 4)}
                                for k in range(4)],
                  "approach": {"direction": [0, 0, -1], "desired_distance": 0.10, "min_distance": 0.05},
                  "desired_retreat_distance": 0.10, "min_retreat_distance": 0.05},
    }
