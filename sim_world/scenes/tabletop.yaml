# One box on the table in front of the robot: the smallest pick-and-place scene.
description: one 5 x 5 x 10 cm box on a table
robot: panda
table: {center: [0.55, 0.0], size: [0.8, 1.2], top_z: 0.0}
objects:
  - {name: box1, shape: box, size: [0.05, 0.05, 0.10], xy: [0.5, 0.0], yaw: 0.0, mass: 0.1}
