# One object of each shape: an unknown box, a known cylinder, an unknown sphere and a mesh (the duck
# of pybullet_data, scaled to about 6 cm).
description: box, cylinder, sphere and a mesh on a table
robot: panda
table: {center: [0.55, 0.0], size: [0.8, 1.2], top_z: 0.0}
objects:
  - {name: box1, shape: box, size: [0.05, 0.05, 0.10], xy: [0.5, 0.12], yaw: 0.3, mass: 0.1}
  - {name: can, shape: cylinder, radius: 0.03, height: 0.12, xy: [0.5, -0.12], mass: 0.2, known: true}
  - {name: ball, shape: sphere, radius: 0.03, xy: [0.62, 0.0], mass: 0.05}
  - {name: duck, shape: urdf, urdf: duck_vhacd.urdf, scale: 0.7, roll: 1.5708, xy: [0.4, 0.25], yaw: 1.0, mass: 0.1}
