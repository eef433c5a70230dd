# Goal of trees/examples/clear_table.yaml. Its inputs are templates (no single target), so they
# are given in an `inputs:` section, passed to the tree as they are.
inputs:
  pickup_template:
    lift: {direction: [0, 0, 1], desired_distance: 0.10, min_distance: 0.05}
    allow_gripper_support_collision: true
  place_template:
    region: {surface: tray, yaws: [0.0, 1.5708], spacing: 0.03}
    collision_support_surface_name: tray
    approach: {direction: [0, 0, -1], desired_distance: 0.10, min_distance: 0.05}
    desired_retreat_distance: 0.10
    min_retreat_distance: 0.05
