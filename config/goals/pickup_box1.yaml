# Pick up the box of sim_world/scenes/tabletop.yaml and lift it 10 cm.
pickup:
  target: box1
  lift: {direction: [0, 0, 1], desired_distance: 0.10, min_distance: 0.05}
  allow_gripper_support_collision: true
  max_contact_force: 40.0
