# Three objects to clear onto a tray (a flat plate on the table, right of the robot).
description: three objects and a tray to put them on
robot: panda
table: {center: [0.55, 0.0], size: [0.8, 1.2], top_z: 0.0}
objects:
  - {name: box1, shape: box, size: [0.05, 0.05, 0.08], xy: [0.45, 0.15], yaw: 0.2, mass: 0.1}
  - {name: can, shape: cylinder, radius: 0.03, height: 0.10, xy: [0.55, 0.05], mass: 0.15}
  - {name: block, shape: box, size: [0.06, 0.04, 0.05], xy: [0.40, 0.0], yaw: -0.5, mass: 0.08}
obstacles:
  - {name: tray, shape: box, size: [0.26, 0.30, 0.01], position: [0.48, -0.32, 0.005]}
