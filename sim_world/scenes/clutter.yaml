# Seven objects between a wall and the robot: crowded pickups, obstacles in the way.
description: seven objects and a wall
robot: panda
table: {center: [0.55, 0.0], size: [0.8, 1.2], top_z: 0.0}
objects:
  - {name: box1, shape: box, size: [0.05, 0.05, 0.10], xy: [0.45, 0.0], yaw: 0.2, mass: 0.1}
  - {name: box2, shape: box, size: [0.04, 0.06, 0.08], xy: [0.55, 0.10], yaw: -0.4, mass: 0.1}
  - {name: can, shape: cylinder, radius: 0.03, height: 0.12, xy: [0.60, -0.08], mass: 0.2, known: true}
  - {name: can2, shape: cylinder, radius: 0.025, height: 0.09, xy: [0.40, -0.18], mass: 0.15}
  - {name: ball, shape: sphere, radius: 0.03, xy: [0.65, 0.05], mass: 0.05}
  - {name: block, shape: box, size: [0.06, 0.03, 0.05], xy: [0.40, 0.14], yaw: 0.8, mass: 0.08, known: true}
  - {name: duck, shape: urdf, urdf: duck_vhacd.urdf, scale: 0.7, roll: 1.5708, xy: [0.52, -0.25], yaw: 0.5, mass: 0.1}
obstacles:
  - {name: wall, shape: box, size: [0.02, 0.6, 0.3], position: [0.74, 0.0, 0.15]}
camera: {eye: [0.62, 0.0, 1.35], target: [0.55, 0.0, 0.0]}   # more overhead: the wall would hide the objects behind it
