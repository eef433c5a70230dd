# Pick up the box of sim_world/scenes/tabletop.yaml and place it 25 cm to the right.
pickup:
  target: box1
  lift: {direction: [0, 0, 1], desired_distance: 0.10, min_distance: 0.05}
  allow_gripper_support_collision: true
  max_contact_force: 40.0
place:
  locations:                    # tried in order
    - {xy: [0.45, -0.25], yaw: 0.0}
    - {position: [0.5, -0.2, 0.05], orientation: [0, 0, 0, 1]}
  approach: {direction: [0, 0, -1], desired_distance: 0.10, min_distance: 0.05}
  desired_retreat_distance: 0.10
  min_retreat_distance: 0.05
  place_padding: 0.0
