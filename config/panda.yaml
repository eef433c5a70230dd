# Franka Emika Panda with its parallel gripper (pybullet_data's franka_panda/panda.urdf).
# Joint limits are the manufacturer's figures (Franka Control Interface documentation):
# position, velocity (rad/s), acceleration (rad/s^2), effort (N m).
name: panda
urdf: franka_panda/panda.urdf        # relative to this file, absolute, or a file in pybullet_data
base_pose: {position: [0.0, 0.0, 0.0], orientation: [0.0, 0.0, 0.0, 1.0]}
control_rate_hz: 120.0               # one executive tick = one control period
home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

joint_limits:
  panda_joint1: {lower: -2.8973, upper: 2.8973, velocity: 2.1750, acceleration: 15.0, effort: 87.0}
  panda_joint2: {lower: -1.7628, upper: 1.7628, velocity: 2.1750, acceleration: 7.5, effort: 87.0}
  panda_joint3: {lower: -2.8973, upper: 2.8973, velocity: 2.1750, acceleration: 10.0, effort: 87.0}
  panda_joint4: {lower: -3.0718, upper: -0.0698, velocity: 2.1750, acceleration: 12.5, effort: 87.0}
  panda_joint5: {lower: -2.8973, upper: 2.8973, velocity: 2.6100, acceleration: 15.0, effort: 12.0}
  panda_joint6: {lower: -0.0175, upper: 3.7525, velocity: 2.6100, acceleration: 20.0, effort: 12.0}
  panda_joint7: {lower: -2.8973, upper: 2.8973, velocity: 2.6100, acceleration: 20.0, effort: 12.0}

# The hand description, with every key of the original object_manipulator's hand description.
hand:
  hand_frame: panda_grasptarget      # the grasp frame: z is the approach axis, fingers close along y
  robot_frame: panda_link0
  attached_objects_name: attached_objects
  attach_link: panda_hand
  hand_group_name: panda_hand
  arm_group_name: panda_arm
  hand_database_name: franka_hand
  hand_joints: [panda_finger_joint1, panda_finger_joint2]
  hand_touch_links: [panda_hand, panda_leftfinger, panda_rightfinger]
  hand_fingertip_links: [panda_leftfinger, panda_rightfinger]
  hand_approach_direction: [0.0, 0.0, 1.0]   # in hand_frame
  arm_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]

gripper:
  open_position: 0.04                # each finger joint (m); opening = 2 x 0.04 = 8 cm
  closed_position: 0.0
  max_effort: 70.0                   # N, continuous grasp force of the Franka Hand
  velocity: 0.1                      # finger joint speed (m/s)
  finger_depth: 0.045                # how far an object can enter between the fingers (m)
  finger_width: 0.02                 # finger pad width across the closing direction (m)
  occupied_threshold: 0.004          # fingers stopped further apart than this (m) mean "holding"

collision:
  default_padding: 0.02              # m, added to every link of the arm in planning
